<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default profile of every ift-ros process (set through FASTRTPS_DEFAULT_PROFILES_FILE by
  ift_ros.ros_env.ensure_fastdds_profile unless that variable, or FASTDDS_DEFAULT_PROFILES_FILE, is already set).

  Transports: UDPv4 only (4 MiB socket buffers requested; the kernel caps them at net.core.rmem_max/wmem_max).
  Shared memory, Fast DDS's builtin default beside UDP, was measured and left out: with a 4 MiB segment an IFT
  triple took 16 ms instead of 30 ms, but the fault tests SIGKILL nodes, and every killed process left its
  segments in /dev/shm (206 MB after a day of test runs); in 1 of 27 repeated fault-test runs, new participants
  then no longer discovered the nodes that had not been restarted (Fast DDS logged "Failed init_port ...:
  open_and_lock_file failed"), so `get_parameters` to /controller found no service for minutes.

  Reliable writers announce what they hold every 50 ms instead of Fast DDS's default 3 s, so a sample a reader
  missed (a burst of telemetry at the end of an experiment, say) is repaired within tens of milliseconds, not
  seconds. Measured: without it, the last telemetry of 2 in 20 short campaigns reached the recorder 1.5 and 2.4 s
  after the campaign ended; with it, none was later than 1 s. QoS that ROS sets (reliability, durability,
  history, depth) still comes from the ROS side: RMW_FASTRTPS_USE_QOS_FROM_XML stays unset.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ift_ros_udp</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ift_ros_default_participant" is_default_profile="true">
    <rtps>
      <userTransports>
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
