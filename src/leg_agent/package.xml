<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>leg_agent</name>
  <version>0.1.0</version>
  <description>Per-leg controllers (classifier system, Q-table) and the leg agent node.</description>
  <maintainer email="climber@example.org">climber maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>climber_msgs_py</exec_depend>
  <exec_depend>climber_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
