<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default profile of every ift-ros process (set through FASTRTPS_DEFAULT_PROFILES_FILE by
  ift_ros.ros_env.ensure_fastdds_profile unless that variable, or FASTDDS_DEFAULT_PROFILES_FILE, is already set).

  Transports: shared memory with a 4 MiB segment for peers on this host, UDPv4 for everything else. Fast DDS's
  builtin shared-memory segment is 512 KiB, smaller than the answer of an IFT triple (three 420 kB traces): such a
  sample went over UDP fragments instead, and an IFT triple through the orchestrator took 13.8-46.1 ms (median
  30.5 ms); with this segment, 13.3-19.5 ms (median 16.3 ms). Each process maps one segment (5 processes:
  20 MiB of /dev/shm). Larger samples (an FRF experiment's trace) still go over UDP.

  Reliable writers announce what they hold every 50 ms instead of Fast DDS's default 3 s, so a sample a reader
  missed (a burst of telemetry at the end of an experiment, say) is repaired within tens of milliseconds, not
  seconds. Measured: without it, the last telemetry of 2 in 20 short campaigns reached the recorder 1.5 and 2.4 s
  after the campaign ended; with it, none was later than 1 s. QoS that ROS sets (reliability, durability,
  history, depth) still comes from the ROS side: RMW_FASTRTPS_USE_QOS_FROM_XML stays unset.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ift_ros_shm</transport_id>
      <type>SHM</type>
      <segment_size>4194304</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>ift_ros_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ift_ros_default_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>ift_ros_shm</transport_id>
        <transport_id>ift_ros_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <publisher profile_name="ift_ros_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </publisher>
</profiles>
