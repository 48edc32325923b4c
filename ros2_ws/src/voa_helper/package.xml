<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>voa_helper</name>
  <version>0.1.0</version>
  <description>Helper side of VOA-Grasp: the VOA planner node, sensor driver nodes (LDS-01 lidar, depth camera) and sensor movers.</description>
  <maintainer email="voa-grasp@example.org">VOA-Grasp team</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>voa_core</exec_depend>
  <exec_depend>voa_drivers</exec_depend>
  <exec_depend>voa_interfaces</exec_depend>
  <exec_depend>voa_ros_common</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>voa_sim_bridge</test_depend>
  <test_depend>diagnostic_msgs</test_depend>
  <test_depend>rosgraph_msgs</test_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
