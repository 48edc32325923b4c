<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>voa_drivers</name>
  <version>0.1.0</version>
  <description>Lab hardware drivers of VOA-Grasp as plain Python libraries (no ROS): UR5e (URScript builder and sender, RTDE client, dashboard client, motion safety limits, arm controller), OnRobot 2FG7 (XML-RPC, URScript rpc_factory), ROBOTIS LDS-01 (serial protocol, scans), Intel RealSense; one exception tree.</description>
  <maintainer email="voa-grasp@example.org">VOA-Grasp team</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>voa_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <test_depend>voa_sim_bridge</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
