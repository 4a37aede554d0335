rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 1999500000
  files:
  - duration:
      nanoseconds: 1999500000
    message_count: 11669
    path: sponge_contact_ks500_ros2.db3
    starting_time:
      nanoseconds_since_epoch: 1700000000000100000
  message_count: 11669
  relative_file_paths:
  - sponge_contact_ks500_ros2.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000100000
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 1667
    topic_metadata:
      name: /ft_sensor/wrench
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  - message_count: 1667
    topic_metadata:
      name: /end_effector/pose
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 1667
    topic_metadata:
      name: /force_controller/command
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  - message_count: 1667
    topic_metadata:
      name: /force_controller/reference
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  - message_count: 1667
    topic_metadata:
      name: /force_controller/active_state
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  - message_count: 1667
    topic_metadata:
      name: /force_controller/nominal_stiffness
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  - message_count: 1667
    topic_metadata:
      name: /simulation/stiffness
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  version: 9
