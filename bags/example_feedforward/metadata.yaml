rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1070798260
  starting_time:
    nanoseconds_since_epoch: 1797711095985734352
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
      type_description_hash: RIHS01_66a15383a398d6be946e63b08490f58e4bf1a6f3b8ce678c1bfd070fa1712c58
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
      type_description_hash: RIHS01_c2c6819ad8a1a4b4ae7ee51279de4a5befd81f7490ab77e331d3f65ed0fb861c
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
      type_description_hash: RIHS01_3a9d3b6f67c18096091e8665089f0fad37ab6278f083276240725e99825fa97d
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
      nanoseconds_since_epoch: 1797711095985734352
    duration:
      nanoseconds: 1070798260
    message_count: 62
  custom_data: {}
  ros_distro: jazzy
