# The same scenario with k_linear 10: at full speed until 7.5 cm from the first goal, the
# robot cannot brake within 0.5 m/s^2 and runs into the wall 0.3 m beyond it (this fails).
#   ./robodyn run scenario examples/scenarios/wall_overshoot.yaml
name: three goals, a linear gain that overshoots into the east wall
config: unicycle                    # config/unicycle.yaml: |v| <= 0.75 m/s, |omega| <= 1 rad/s
params:
  map: ../../config/sample_map.yaml
  footprint_radius: 0.2             # [m]
  publish_rate: 10.0                # [Hz]
  linear.x.max_acceleration: 0.5    # [m/s^2]
lockstep: true
duration: 10.0                      # [s] simulated (the collision comes at about 7 s)
pose: [0.0, 0.0, 0.0]
goals:
  topic: goal_pose
  type: geometry_msgs/msg/PoseStamped
  frame_id: odom
  tolerance: 0.1                    # [m]
  points: [[4.3, 0.0], [1.0, -3.0], [-3.5, 2.5]]
processes:
  - cmd: [python3, ../go_to_goal.py]
    params: {k_linear: 10.0, k_angular: 2.0, max_speed: 0.75}
criteria:
  reach_by: 60.0                    # [s]
  no_collision: true
  min_clearance_map: 0.1            # [m]
  max_path_length: 20.0             # [m]
  max_control_effort: 40.0          # sum |u|^2 dt [m^2/s + rad^2/s]
