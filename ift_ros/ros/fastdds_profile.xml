<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default profile of every ift-ros process opened to other hosts (ROS_STATIC_PEERS, or a discovery range
  other than LOCALHOST), set through FASTRTPS_DEFAULT_PROFILES_FILE by ift_ros.ros_env.ensure_fastdds_profile unless
  that variable, or FASTDDS_DEFAULT_PROFILES_FILE, is already set. A process on plain LOCALHOST gets
  fastdds_loopback_profile.xml instead: these settings over UDPv4 on 127.0.0.1, without shared memory (see there).

  Transports: Fast DDS's builtin ones (UDPv4 and shared memory with its 512 KiB segment). Measured and left out: a
  4 MiB shared-memory segment (IFT triple 16 ms instead of ~30 ms, but SIGKILLed processes left 206 MB
  in /dev/shm and in 1 of 27 fault-test runs new participants stopped discovering the nodes not restarted) and
  UDPv4 alone with 4 MiB buffers (2 of 3 clean-clone CI runs had a bag that received nothing from one node for a
  whole campaign). The builtin transports are what the clean-clone CI runs of the two-host tests pass with.

  Reliable writers announce what they hold every 50 ms instead of Fast DDS's default 3 s, so a sample a reader
  missed (a burst of telemetry at the end of an experiment, say) is repaired within tens of milliseconds, not
  seconds. Measured: without it, the last telemetry of 2 in 20 short campaigns reached the recorder 1.5 and 2.4 s
  after the campaign ended; with it, none was later than 1 s. QoS that ROS sets (reliability, durability,
  history, depth) still comes from the ROS side: RMW_FASTRTPS_USE_QOS_FROM_XML stays unset.

  Participants announce themselves every 1 s and are dropped 5 s after their last announcement, instead of Fast
  DDS's 3 s and 20 s. Why: while a SIGKILLed node's participant lingers, answers between other, live nodes were
  lost (every answer from /stage to the orchestrator, for 5-15 s after the recorder was killed; the callers' re-sends
  recover once it is dropped). With re-sending callers and the 20 s lease, 1 of the first 5 runs of
  tests/ros/test_faults.py under scripts/stress still ran into its 15 s timeout; with 5 s, a repro that kills the
  recorder 1 s into each of 14 paced campaigns lost answers in 6 of them, the last one 0.5-7.5 s after the kill,
  and all 14 completed. (The nodes' own heartbeats, not the lease, tell the graph that a node died: within about
  2 s.)
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="ift_ros_default_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration>
            <sec>5</sec>
          </leaseDuration>
          <leaseAnnouncement>
            <sec>1</sec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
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
