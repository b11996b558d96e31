rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 4652083274
  starting_time:
    nanoseconds_since_epoch: 1798072504925291246
  message_count: 62
  topics_with_message_count:
  - topic_metadata:
      name: /controller/params
      type: ift_ros_msgs/msg/ControllerParams
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_3373fa7b98661519cbc029db2f8cd24068e4d706c01adf2f07fcc30af5a18132
    message_count: 4
  - topic_metadata:
      name: /controller/realisation
      type: ift_ros_msgs/msg/ControllerRealisation
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a205c9b269bfa849614a877a58bc235e1002f31f738902c5373ade83c05a7c91
    message_count: 4
  - topic_metadata:
      name: /parameter_events
      type: rcl_interfaces/msg/ParameterEvent
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204
    message_count: 5
  - topic_metadata:
      name: /tuner/campaign
      type: ift_ros_msgs/msg/CampaignInfo
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_c5d81f3b217d423857a3c2d51872775bfc5ea1f6fd5047a5fe75e3493c4b940e
    message_count: 1
  - topic_metadata:
      name: /stage/telemetry
      type: ift_ros_msgs/msg/TelemetryBatch
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_43b31cfd9f13fcb91e6558313068b416056872aaac0f0dc93c73ff8903386d49
    message_count: 40
  - topic_metadata:
      name: /stage/trace
      type: ift_ros_msgs/msg/Trace
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_92648cc8587f170e651cea61aa8a72961afffbc830616e187d8e0c8f60019efe
    message_count: 4
  - topic_metadata:
      name: /tuner/progress
      type: ift_ros_msgs/msg/TuningProgress
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_6332d700d46d1a7cc41201c537e71ca0f1d34f1c716569461c7e3aa794ff072e
    message_count: 4
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - example_feedforward_0.mcap
  files:
  - path: example_feedforward_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1798072504925291246
    duration:
      nanoseconds: 4652083274
    message_count: 62
  custom_data: {}
  ros_distro: jazzy
