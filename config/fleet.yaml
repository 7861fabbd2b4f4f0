# A mixed fleet in one node: three differential-drive robots (TurtleBot3 burger geometry) and
# three car-like robots (kinematic bicycle), on a 3 x 2 grid 2 m apart, all facing +x.
# Each robot NAME has its own topics (NAME/cmd_vel, NAME/odom, NAME/pose, ...), frames
# NAME/odom -> NAME/base_link and per-robot parameters NAME.<parameter>; a parameter a robot
# does not set is the node's own (the values below the robots list).
#   ros2 launch robodyn_ros sim.launch.py config:=fleet
#   ros2 run robodyn_ros sim_node --ros-args --params-file config/fleet.yaml
#   ros2 topic pub -r 10 /car1/cmd_vel geometry_msgs/msg/Twist "{linear: {x: 0.5}, angular: {z: 0.3}}"
# In the sample map's room (every start below is free of its walls, box and pillar): one map
# for the node, per robot NAME/scan, NAME/ground_truth, map -> NAME/odom; the footprints keep
# the robots off the walls and off each other, and each robot's scan sees the others.
#   ./robodyn sim --ros-args --params-file config/fleet.yaml -p map:=config/sample_map.yaml \
#       -p publish_map_odom_tf:=true
robodyn_sim:
  ros__parameters:
    robots: [tb0, tb1, tb2, car0, car1, car2]
    # --- node defaults: every robot's unless it sets its own ---
    model: diff_drive
    publish_rate: 50.0          # [Hz], one tick for the whole fleet
    wheel_radius: 0.033         # [m]
    wheel_separation: 0.160     # [m]
    linear.x.max_velocity: 0.22       # [m/s]
    angular.z.max_velocity: 2.84      # [rad/s]
    cmd_vel_timeout: 0.5        # [s]
    footprint_radius: 0.105     # [m] the burger's disc; the cars set their own
    # --- the grid: x = 0, 2, 4 m; diff_drive robots at y = 0, cars at y = 2 m ---
    tb0:
      initial_pose: {x: 0.0, y: 0.0}
    tb1:
      initial_pose: {x: 2.0, y: 0.0}
    tb2:
      initial_pose: {x: 4.0, y: 0.0}
    car0:
      model: bicycle
      wheelbase: 0.33           # [m]
      linear.x.max_velocity: 3.0
      max_steering_angle: 0.4189      # [rad] (24 deg)
      publish_joint_states: false
      footprint_radius: 0.2     # [m]
      initial_pose: {x: 0.0, y: 2.0}
    car1:
      model: bicycle
      wheelbase: 0.33
      linear.x.max_velocity: 3.0
      max_steering_angle: 0.4189
      publish_joint_states: false
      footprint_radius: 0.2     # [m]
      initial_pose: {x: 2.0, y: 2.0}
    car2:
      model: bicycle
      wheelbase: 0.33
      linear.x.max_velocity: 3.0
      max_steering_angle: 0.4189
      publish_joint_states: false
      footprint_radius: 0.2     # [m]
      initial_pose: {x: 4.0, y: 2.0}
