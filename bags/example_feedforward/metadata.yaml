rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1353695298
  starting_time:
    nanoseconds_since_epoch: 1798068267979900865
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
      type_description_hash: RIHS01_a38528b262b35d163d289bafeb87a93b2a3ad25e8e989af118c1e589e1e1cdd8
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
      type_description_hash: RIHS01_7bb55bcf81f827864b4879528b5815648cf24c0d336ff64b23a9d122a5f03607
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
      type_description_hash: RIHS01_b6f071d4eeaeeae1ded70484c05c27e599360feb720428ea4c10f9b4ede9c5bc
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
      nanoseconds_since_epoch: 1798068267979900865
    duration:
      nanoseconds: 1353695298
    message_count: 62
  custom_data: {}
  ros_distro: jazzy
