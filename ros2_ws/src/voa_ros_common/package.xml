<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>voa_ros_common</name>
  <version>0.1.0</version>
  <description>ROS 2 conventions shared by every VOA-Grasp node package: QoS profiles, topic and frame names, message to numpy conversions, the node main() runner.</description>
  <maintainer email="voa-grasp@example.org">VOA-Grasp team</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>voa_core</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-yaml</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
