"""The lab: the LDS-01 (or the depth camera), the helper, the actor on the real UR5e + 2FG7.

    ros2 launch voa_bringup lab.launch.py object:=mug sensor:=lidar \
        robot_ip:=<actor controller> gripper_ip:=<compute box> [rviz:=true] [namespace:=cell1]

The robot must be in remote-control mode (docs/lab.md). robot_ip and gripper_ip have no
default on purpose. The node parameters are the files of
``voa_bringup.params.parameter_files("lab", ...)``; a missing parameter file or artifact stops
the launch with an error.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node, PushRosNamespace

from voa_bringup.params import check_artifact, node_parameters, parameter_files

#: Seconds before a sensor driver that exited is started again (the device may be replugging).
SENSOR_RESPAWN_DELAY_S = 2.0


def _nodes(context, *_args, **_kwargs):
    share = get_package_share_directory("voa_bringup")
    obj = LaunchConfiguration("object").perform(context)
    sensor = LaunchConfiguration("sensor").perform(context)
    artifact = LaunchConfiguration("artifact_dir").perform(context) or os.path.expanduser(
        f"~/.local/share/voa/artifacts/{obj}_{sensor}"
    )
    # Raised here, the error ends the launch before any node starts (no half-configured graph).
    # Each node gets its sections as a dict (node_parameters): that holds in a namespace too.
    files = [str(f) for f in parameter_files("lab", obj, sensor, os.path.join(share, "config"))]
    artifact = str(check_artifact(artifact))
    robot = {
        "robot_host": LaunchConfiguration("robot_ip").perform(context),
        "gripper_host": LaunchConfiguration("gripper_ip").perform(context),
    }
    sensor_node = (
        Node(
            package="voa_helper",
            executable="lds01_driver",
            name="lds01_driver",
            parameters=[node_parameters(files, "lds01_driver")],
            # A dead reader thread ends the driver with exit code 2: start it again.
            respawn=True,
            respawn_delay=SENSOR_RESPAWN_DELAY_S,
            output="screen",
        )
        if sensor == "lidar"
        else Node(
            package="voa_helper",
            executable="depth_camera",
            name="depth_camera",
            parameters=[node_parameters(files, "depth_camera")],
            # A dead reader thread ends the driver with exit code 2: start it again.
            respawn=True,
            respawn_delay=SENSOR_RESPAWN_DELAY_S,
            output="screen",
        )
    )
    nodes = [
        sensor_node,
        Node(
            package="voa_helper",
            executable="helper",
            name="voa_helper",
            parameters=[node_parameters(files, "voa_helper"), {"artifact_dir": artifact}],
            output="screen",
        ),
        Node(
            package="voa_actor",
            executable="actor",
            name="voa_actor",
            parameters=[node_parameters(files, "voa_actor"), {"artifact_dir": artifact}, robot],
            output="screen",
        ),
        Node(
            package="voa_recording",
            executable="recorder",
            name="voa_recorder",
            parameters=[{"output": LaunchConfiguration("bag").perform(context)}],
            condition=IfCondition(LaunchConfiguration("record")),
            output="screen",
        ),
        Node(
            package="rviz2",
            executable="rviz2",
            name="rviz2",
            arguments=["-d", os.path.join(share, "rviz", "voa.rviz")],
            condition=IfCondition(LaunchConfiguration("rviz")),
            output="screen",
        ),
    ]
    namespace = LaunchConfiguration("namespace").perform(context)
    return [GroupAction([PushRosNamespace(namespace), *nodes])] if namespace else nodes


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument("object", default_value="mug"),
            DeclareLaunchArgument("sensor", default_value="lidar", description="lidar or depth"),
            DeclareLaunchArgument("artifact_dir", default_value=""),
            DeclareLaunchArgument("robot_ip", description="actor UR5e controller address"),
            DeclareLaunchArgument("gripper_ip", description="OnRobot Compute Box address"),
            DeclareLaunchArgument("record", default_value="true"),
            DeclareLaunchArgument("bag", default_value="voa_lab_bag"),
            DeclareLaunchArgument("rviz", default_value="false", description="start rviz2"),
            DeclareLaunchArgument(
                "namespace",
                default_value="",
                description="namespace of every node (the graph topics stay absolute)",
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
