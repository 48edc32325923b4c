"""Simulated lab: MuJoCo world (sensors, UR controller, 2FG7 on loopback), helper, actor.

    ros2 launch voa_bringup sim.launch.py object:=mug sensor:=lidar \
        artifact_dir:=$HOME/.local/share/voa/artifacts/mug_lidar
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context, *_args, **_kwargs):
    share = get_package_share_directory("voa_bringup")
    obj = LaunchConfiguration("object").perform(context)
    sensor = LaunchConfiguration("sensor").perform(context)
    artifact = LaunchConfiguration("artifact_dir").perform(context) or os.path.expanduser(
        f"~/.local/share/voa/artifacts/{obj}_{sensor}"
    )
    sim_yaml = os.path.join(share, "config", "sim.yaml")
    object_yaml = os.path.join(share, "config", "objects", f"{obj}_{sensor}.yaml")
    common = {"artifact_dir": artifact}
    return [
        Node(
            package="voa_sim_bridge",
            executable="sim_world",
            name="voa_sim_world",
            parameters=[sim_yaml, common],
            output="screen",
        ),
        Node(
            package="voa_helper",
            executable="helper",
            name="voa_helper",
            parameters=[sim_yaml, object_yaml, common],
            output="screen",
        ),
        Node(
            package="voa_actor",
            executable="actor",
            name="voa_actor",
            parameters=[sim_yaml, object_yaml, common],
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
    ]


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "object",
                default_value="mug",
                description="mug, marker, spray_flask, mouse, endstop_holder",
            ),
            DeclareLaunchArgument("sensor", default_value="lidar", description="lidar or depth"),
            DeclareLaunchArgument(
                "artifact_dir",
                default_value="",
                description="voa prepare output; default ~/.local/share/voa/...",
            ),
            DeclareLaunchArgument("record", default_value="true", description="record a bag"),
            DeclareLaunchArgument("bag", default_value="voa_sim_bag", description="bag folder"),
            OpaqueFunction(function=_nodes),
        ]
    )
