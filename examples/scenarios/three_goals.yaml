# The proportional go-to-goal controller (examples/go_to_goal.py) through three goals in the
# sample map (a 10 m x 8 m room, walls' inner faces at x = +-4.8 m, y = +-3.8 m), in lockstep.
#   ./robodyn run scenario examples/scenarios/three_goals.yaml
name: three goals in the sample map
config: unicycle                    # config/unicycle.yaml: |v| <= 0.75 m/s, |omega| <= 1 rad/s
params:
  map: ../../config/sample_map.yaml
  footprint_radius: 0.2             # [m]
  publish_rate: 10.0                # [Hz]
  linear.x.max_acceleration: 0.5    # [m/s^2]
lockstep: true
duration: 60.0                      # [s] simulated
pose: [0.0, 0.0, 0.0]
goals:
  topic: goal_pose
  type: geometry_msgs/msg/PoseStamped
  frame_id: odom
  tolerance: 0.1                    # [m]
  points: [[4.3, 0.0], [1.0, -3.0], [-3.5, 2.5]]
processes:
  - cmd: [python3, ../go_to_goal.py]
    params: {k_linear: 1.0, k_angular: 2.0, max_speed: 0.75}
criteria:
  reach_by: 60.0                    # [s]
  no_collision: true
  min_clearance_map: 0.1            # [m]
  max_path_length: 20.0             # [m]
  max_control_effort: 40.0          # sum |u|^2 dt [m^2/s + rad^2/s]
