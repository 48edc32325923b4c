<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>voa_actor</name>
  <version>0.1.0</version>
  <description>Actor side of VOA-Grasp: the actor node (belief, Bayes update, grasp choice), grasp planning and grasp execution over the voa_drivers UR5e and 2FG7 drivers.</description>
  <maintainer email="voa-grasp@example.org">VOA-Grasp team</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>voa_core</exec_depend>
  <exec_depend>voa_drivers</exec_depend>
  <exec_depend>voa_interfaces</exec_depend>
  <exec_depend>voa_ros_common</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>voa_sim_bridge</test_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
