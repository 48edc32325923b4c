<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>voa_bringup</name>
  <version>0.1.0</version>
  <description>Launch files and parameter YAML of VOA-Grasp for the lab and for simulation.</description>
  <maintainer email="voa-grasp@example.org">VOA-Grasp team</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>voa_actor</exec_depend>
  <exec_depend>voa_core</exec_depend>
  <exec_depend>voa_drivers</exec_depend>
  <exec_depend>voa_helper</exec_depend>
  <exec_depend>voa_interfaces</exec_depend>
  <exec_depend>voa_recording</exec_depend>
  <exec_depend>voa_ros_common</exec_depend>
  <exec_depend>voa_sim_bridge</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <!-- the arm models in RViz (lab.launch.py starts them when installed) -->
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>ur_description</exec_depend>
  <exec_depend>xacro</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
