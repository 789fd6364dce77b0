<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profiles of the heart tracking graph (tracking_common_pkg/ros_env.py: every node, the
  cardiac tools and the runner point FASTRTPS_DEFAULT_PROFILES_FILE here unless you set your own).

  Why: our topics are reliable. A sample a lagging reader lost (a full shared-memory port or socket
  buffer on a loaded machine) is resent when the writer's heartbeat makes the reader ask for it.
  Fast DDS sends the periodic heartbeat every 3 s by default (WriterTimes::heartbeat_period), so
  a lockstep graph waiting for that sample stood still for up to 3 s, and a node shutting down
  waited as long for the acknowledgement. Measured here: a reader stopped while 3000 small
  messages were published had all of them 5.7-6.1 s after it resumed with the default, 0.6-0.8 s
  with 100 ms (test_ros_env.py::test_a_lagging_reader_gets_every_lost_sample_back_within_a_second_or_two).

  Only the writers' heartbeat period is set; QoS policies stay the ones the nodes give (rclpy's
  reliability, durability, history and depth always win over XML; rmw_fastrtps README).
  To use a profile of your own, set FASTRTPS_DEFAULT_PROFILES_FILE yourself (Fast DDS 3:
  FASTDDS_DEFAULT_PROFILES_FILE); copy this data_writer element into it to keep the fast repair.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="heart_tracking_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
