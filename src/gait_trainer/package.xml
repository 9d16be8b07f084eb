<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gait_trainer</name>
  <version>0.1.0</version>
  <description>GA and Q-learning runs, in-process experiments, the trainer node, launcher, recorder and replay.</description>
  <maintainer email="climber@example.org">climber maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>climber_msgs_py</exec_depend>
  <exec_depend>climber_sim</exec_depend>
  <exec_depend>leg_agent</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
