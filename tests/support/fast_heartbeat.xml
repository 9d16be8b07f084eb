<?xml version="1.0" encoding="UTF-8"?>
<!-- For a probe or player that waits until its messages are acknowledged: a reliable writer asks for
     acknowledgements every 0.1 s instead of Fast DDS's default 3 s. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="fast_heartbeat" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
