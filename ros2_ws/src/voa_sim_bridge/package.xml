<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>voa_sim_bridge</name>
  <version>0.1.0</version>
  <description>MuJoCo stand-ins for the lab hardware behind the same topics and wire protocols (sim lidar, depth camera, UR controller on loopback, 2FG7), drop scenarios, grasp trials, bag recorder and player.</description>
  <maintainer email="voa-grasp@example.org">VOA-Grasp team</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>voa_core</exec_depend>
  <exec_depend>voa_interfaces</exec_depend>
  <exec_depend>voa_ros_common</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-trimesh-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
