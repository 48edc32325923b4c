"""Simulated lab: MuJoCo world (sensors, UR controller, 2FG7 on loopback), helper, actor.

    ros2 launch voa_bringup sim.launch.py object:=mug sensor:=lidar \
        artifact_dir:=$HOME/.local/share/voa/artifacts/mug_lidar [rviz:=true] [namespace:=cell1]

The node parameters are the files of ``voa_bringup.params.parameter_files("sim", ...)`` (the
same files ``make demo`` and the node-graph tests use); only ``artifact_dir`` and the bag folder
come from arguments. A missing parameter file or artifact stops the launch with an error.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node, PushRosNamespace

from voa_bringup.params import check_artifact, node_parameters, parameter_files


def _nodes(context, *_args, **_kwargs):
    share = get_package_share_directory("voa_bringup")
    obj = LaunchConfiguration("object").perform(context)
    sensor = LaunchConfiguration("sensor").perform(context)
    artifact = LaunchConfiguration("artifact_dir").perform(context) or os.path.expanduser(
        f"~/.local/share/voa/artifacts/{obj}_{sensor}"
    )
    # Raised here, the error ends the launch before any node starts (no half-configured graph).
    # Each node gets its sections as a dict (node_parameters): that holds in a namespace too.
    files = [str(f) for f in parameter_files("sim", obj, sensor, os.path.join(share, "config"))]
    common = {"artifact_dir": str(check_artifact(artifact, obj, sensor))}
    nodes = [
        Node(
            package="voa_sim_bridge",
            executable="sim_world",
            name="voa_sim_world",
            parameters=[node_parameters(files, "voa_sim_world"), common],
            output="screen",
        ),
        Node(
            package="voa_helper",
            executable="helper",
            name="voa_helper",
            parameters=[node_parameters(files, "voa_helper"), common],
            output="screen",
        ),
        Node(
            package="voa_actor",
            executable="actor",
            name="voa_actor",
            parameters=[node_parameters(files, "voa_actor"), common],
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
            # tf2 frames are not namespaced: in a namespace rviz2 reads the cell's own tf
            remappings=[("/tf", "tf"), ("/tf_static", "tf_static")],
            condition=IfCondition(LaunchConfiguration("rviz")),
            output="screen",
        ),
    ]
    namespace = LaunchConfiguration("namespace").perform(context)
    return [GroupAction([PushRosNamespace(namespace), *nodes])] if namespace else nodes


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
            DeclareLaunchArgument("rviz", default_value="false", description="start rviz2"),
            DeclareLaunchArgument(
                "namespace",
                default_value="",
                description="namespace of every node: the cell's topics, services and tf",
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
