rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    robodyn_ros.parameters: "# Parameters of golden bag unicycle_limits: config/unicycle.yaml\n\
      robodyn_sim:\n  ros__parameters:\n    model: unicycle\n    integrator: auto\n\
      \    publish_rate: 50.0\n    linear.x.max_velocity: 0.75\n    angular.z.max_velocity:
      1.0\n    cmd_vel_timeout: 0.5\n    odom_frame_id: odom\n    base_frame_id: base_link\n\
      \    publish_joint_states: false\n"
  duration:
    nanoseconds: 10680316274
  files:
  - duration:
      nanoseconds: 10680316274
    message_count: 1190
    path: unicycle_limits.mcap
    starting_time:
      nanoseconds_since_epoch: 1797156976417346031
  message_count: 1190
  relative_file_paths:
  - unicycle_limits.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797156976417346031
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 535
    topic_metadata:
      name: /cmd_vel_applied
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/TwistStamped
      type_description_hash: 
        RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64
  - message_count: 534
    topic_metadata:
      name: /odom
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 121
    topic_metadata:
      name: /cmd_vel
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Twist
      type_description_hash: 
        RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a
  version: 9
