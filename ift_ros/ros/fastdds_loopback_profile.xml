<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default profile of an ift-ros process asked for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (the default of
  the launcher, the clients, the tests and the benchmarks). ift_ros.ros_env.ensure_fastdds_profile then runs the
  process with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT and this file, which keeps it on this host by itself:
  UDPv4 on 127.0.0.1 only, discovery by unicast to 127.0.0.1 (no multicast), no shared memory. Its discovery and
  writer settings are those of fastdds_profile.xml (a test checks that they agree); see that file for why.

  Why not rmw_fastrtps's own LOCALHOST: rmw_fastrtps 8.4 (Jazzy) then replaces the profile's transports with its
  own, UDPv4 on 127.0.0.1 and a shared-memory transport with Fast DDS's defaults, whatever the profile says
  (measured: a node with a UDPv4-only profile held fastrtps_port* files in /proc/<pid>/fd under LOCALHOST, none
  under SYSTEM_DEFAULT). What this profile buys: large answers several times faster (below), no segments left in
  /dev/shm by SIGKILLed processes, and every socket bound to 127.0.0.1. It does not prevent the deadlock inside
  Fast DDS 2.14.5 that can leave a node deaf after a peer is killed (eProsima/Fast-DDS#6502,
  docs/fastdds_deadlock.md).

  Socket buffers of 4 MiB (the kernel caps them at net.core.rmem_max / wmem_max, 4 MiB on the machine measured):
  an answer of the stage (100-400 kB, 64 kB datagrams) is more than the default 208 KiB receive buffer holds, and
  is slow with it (what a full buffer drops waits for Fast DDS's repair: the cause as read, not traced).
  benchmarks/bench_graph.py on this profile (docs/bench/bench_graph_loopback_run*.json): the triple with whole traces
  11.5-16.1 ms (33-36 ms over shared memory, whose 512 KiB segment the 1.26 MB answer overflows:
  docs/bench/bench_graph_shared_memory_run*.json); with the
  kernel's caps at 208 KiB (docs/bench/bench_graph_loopback_rmem208k_run*.json) 28.5-35.3 ms.

  A participant with rmw_fastrtps's own LOCALHOST (the stock ros2 CLI with scripts/env.sh, say) still finds these
  ones: both announce themselves to 127.0.0.1, and they talk over UDPv4, which both have. maxInitialPeersRange 120:
  a participant announces itself to every participant port of its domain on 127.0.0.1 (120 is the limit of the
  RTPS port formula per domain). Measured with fewer: at 32, a 37th participant found 32 of 36 others, at 120 all
  36; Fast DDS's default, 4, would leave a graph's fifth and later participants unable to find each other. The idle
  CPU of a graph's four node processes was 3.9-4.6 % of a core at 32 and at 120.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ift_ros_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <maxInitialPeersRange>120</maxInitialPeersRange>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ift_ros_loopback_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>ift_ros_loopback_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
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
