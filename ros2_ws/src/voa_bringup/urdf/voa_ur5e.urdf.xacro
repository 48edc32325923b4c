<?xml version="1.0"?>
<!-- One UR5e of the cell for robot_state_publisher (RViz): ur_description's ur_robot macro,
     hung from our "world" at the pose the VOA nodes publish on tf_static (world -> base_link),
     so the two publishers of that transform agree. Arguments (all optional; voa_bringup's
     arm_models gives them per arm): name (default actor_arm), tf_prefix ("" for the actor arm,
     "camera_arm_" for the helper's camera arm), xyz (m) and rpy (rad) of the arm's base_link
     in world. The robot's name is set by xacro:attribute after the arguments are declared: an
     $(arg name) in the robot element itself is evaluated before them ("Undefined substitution
     argument name" without name:=). -->
<robot xmlns:xacro="http://wiki.ros.org/xacro">
  <xacro:arg name="name" default="actor_arm"/>
  <xacro:arg name="tf_prefix" default=""/>
  <xacro:arg name="xyz" default="0 0 0"/>
  <xacro:arg name="rpy" default="0 0 0"/>
  <xacro:attribute name="name" value="$(arg name)"/>
  <xacro:include filename="$(find ur_description)/urdf/ur_macro.xacro"/>
  <link name="world"/>
  <xacro:ur_robot
    name="$(arg name)"
    tf_prefix="$(arg tf_prefix)"
    parent="world"
    joint_limits_parameters_file="$(find ur_description)/config/ur5e/joint_limits.yaml"
    kinematics_parameters_file="$(find ur_description)/config/ur5e/default_kinematics.yaml"
    physical_parameters_file="$(find ur_description)/config/ur5e/physical_parameters.yaml"
    visual_parameters_file="$(find ur_description)/config/ur5e/visual_parameters.yaml">
    <origin xyz="$(arg xyz)" rpy="$(arg rpy)"/>
  </xacro:ur_robot>
</robot>
