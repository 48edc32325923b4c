"""The lab: the LDS-01 (or the depth camera), the helper, the actor on the real UR5e + 2FG7.

    ros2 launch voa_bringup lab.launch.py object:=mug sensor:=lidar \
        robot_ip:=<actor controller> gripper_ip:=<compute box> [execution:=dry_run] \
        [data_dir:=~/voa_data] [bag:=<folder>] [rviz:=true] [namespace:=cell1]

The robot must be in remote-control mode (docs/lab.md). robot_ip and gripper_ip have no
default on purpose. ``execution:=dry_run`` plans and checks every grasp and sends nothing to the
arm or the gripper (``ur``, the default, executes). The bag is a new folder
``<data_dir>/<UTC time>_<object>_<sensor>`` for every launch (``bag:=`` names one; an existing
one stops the launch before any node starts), and ``<data_dir>/session.yaml`` tells the
operator's ``voa lab`` commands what runs. A recorder that exits for any reason but a full disk
is started again into a new bag ``<bag>_r2``, ``_r3``, ... next to it (the session's ``bag`` and
``bags`` follow; ``voa_bringup.recorder_respawn``); a full disk stops the recording. The node
parameters are the files of
``voa_bringup.params.parameter_files("lab", ..., gripper=<the artifact's gripper>)``: the
actor's TCP is the one of the 2FG7 finger mounting the artifact was built for
(``config/grippers/``). A missing parameter file or artifact, or an artifact built for a
gripper the lab does not have, stops the launch with an error.
"""

import os
import time
from pathlib import Path

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import Command, LaunchConfiguration
from launch_ros.actions import Node, PushRosNamespace
from launch_ros.parameter_descriptions import ParameterValue

from voa_bringup.arm_models import artifact_camera_arm, lab_arm_models
from voa_bringup.lab_session import default_data_dir, new_bag_path, write_session
from voa_bringup.params import (
    ParameterFileError,
    artifact_gripper,
    check_artifact,
    node_parameters,
    parameter_files,
)
from voa_bringup.recorder_respawn import RecorderRespawner

#: Seconds before a sensor driver that exited is started again (the device may be replugging).
SENSOR_RESPAWN_DELAY_S = 2.0
#: tf2 frames are not namespaced by ROS: in a cell namespace rviz2 and robot_state_publisher
#: read and write the cell's own tf / tf_static (the graph publishes them relative).
TF_REMAPS = [("/tf", "tf"), ("/tf_static", "tf_static")]


def _have_package(name):
    try:
        get_package_share_directory(name)
    except PackageNotFoundError:
        return False
    return True


def _arm_state_publishers(share, models):
    """One robot_state_publisher per arm model (``voa_bringup.arm_models``): ur_description's
    UR5e hung from ``world`` at the arm's base (the pose the nodes give its base_link on
    tf_static), reading the ``joint_states`` its node publishes from RTDE (the actor's; the
    helper's camera arm, prefixed ``camera_arm_``, with the ``camera_arm`` mover) and publishing
    its ``robot_description`` on the model's own topic, which voa.rviz's RobotModel displays
    read; none when ur_description, xacro or robot_state_publisher is not installed (RViz then
    shows the frames only)."""
    if not all(_have_package(p) for p in ("ur_description", "xacro", "robot_state_publisher")):
        return []
    xacro_file = os.path.join(share, "urdf", "voa_ur5e.urdf.xacro")
    return [
        Node(
            package="robot_state_publisher",
            executable="robot_state_publisher",
            name=model.node_name,
            parameters=[
                {
                    "robot_description": ParameterValue(
                        Command(model.xacro_command(xacro_file)), value_type=str
                    )
                }
            ],
            remappings=[*TF_REMAPS, ("robot_description", model.description_topic)],
            output="screen",
        )
        for model in models
    ]


def _nodes(context, *_args, **_kwargs):
    share = get_package_share_directory("voa_bringup")
    obj = LaunchConfiguration("object").perform(context)
    sensor = LaunchConfiguration("sensor").perform(context)
    artifact = LaunchConfiguration("artifact_dir").perform(context) or os.path.expanduser(
        f"~/.local/share/voa/artifacts/{obj}_{sensor}"
    )
    # Raised here, the error ends the launch before any node starts (no half-configured graph).
    # Each node gets its sections as a dict (node_parameters): that holds in a namespace too.
    artifact = str(check_artifact(artifact, obj, sensor))
    gripper = artifact_gripper(artifact)
    config = Path(share) / "config"
    files = [str(f) for f in parameter_files("lab", obj, sensor, config, gripper=gripper)]
    extra = LaunchConfiguration("params_file").perform(context)
    if extra:
        # The operator's overrides (a copy of lab.yaml's sections), applied after the shipped
        # files: a missing file is an error, as for the shipped ones.
        if not Path(extra).expanduser().is_file():
            raise ParameterFileError(f"params_file:={extra}: no such file")
        files.append(str(Path(extra).expanduser().absolute()))
    execution = LaunchConfiguration("execution").perform(context)
    if execution not in ("ur", "dry_run"):
        raise ParameterFileError(f"execution:={execution!r}: use ur or dry_run")
    robot = {
        "robot_host": LaunchConfiguration("robot_ip").perform(context),
        "gripper_host": LaunchConfiguration("gripper_ip").perform(context),
        "execution": execution,
    }
    record = LaunchConfiguration("record").perform(context).lower() in ("true", "1", "yes")
    data_dir = default_data_dir(LaunchConfiguration("data_dir").perform(context))
    bag_arg = LaunchConfiguration("bag").perform(context)
    bag = Path(bag_arg).expanduser().absolute() if bag_arg else new_bag_path(data_dir, obj, sensor)
    if record and bag.exists() and (not bag.is_dir() or any(bag.iterdir())):
        raise ParameterFileError(
            f"bag:={bag} exists: name a new folder or leave bag:= out (a new folder under "
            f"data_dir {data_dir} for every launch)"
        )
    namespace = LaunchConfiguration("namespace").perform(context)
    lab_info = {
        "setup": "lab",
        "object_id": obj,
        "sensor_type": sensor,
        "artifact_dir": str(Path(artifact).expanduser().absolute()),
        "gripper": gripper,
        "execution": execution,
    }
    write_session(
        data_dir,
        {
            **lab_info,
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "bag": str(bag) if record else "",
            "bags": [str(bag)] if record else [],
            "recorder": "recording" if record else "off (record:=false)",
            "namespace": namespace,
            "robot_ip": robot["robot_host"],
            "gripper_ip": robot["gripper_host"],
            "parameter_files": files,
        },
    )
    # The actor arm, and with a depth artifact the helper's camera arm (its spec's base).
    camera_arm = artifact_camera_arm(artifact) if sensor == "depth" else None
    arm_models = lab_arm_models(files, camera_arm)
    lidar = node_parameters(files, "lds01_driver")
    port = LaunchConfiguration("lidar_port").perform(context)
    if port:
        lidar["port"] = port
    sensor_node = (
        Node(
            package="voa_helper",
            executable="lds01_driver",
            name="lds01_driver",
            # The one LDS-01 driver of the cell: do not start another on the same port (it is
            # opened exclusively; a second driver would fail and retry).
            parameters=[lidar],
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
    # The recorder is started again into a new bag (<bag>_r2, _r3, ...) when it exits for any
    # reason but a full disk (exit code 3; voa_bringup.recorder_respawn). Its namespace is given
    # absolute: a respawned recorder starts from an event handler, outside the namespace group.
    recorder_ns = f"/{namespace.strip('/')}" if namespace.strip("/") else None

    def make_recorder(bag_path, generation):
        return Node(
            package="voa_recording",
            executable="recorder",
            name="voa_recorder",
            namespace=recorder_ns,
            parameters=[{"output": str(bag_path), "lab_info": yaml.safe_dump(lab_info)}],
            output="screen",
        )

    recorder = RecorderRespawner(bag, make_recorder, data_dir=data_dir).actions() if record else []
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
        *recorder,
        Node(
            package="rviz2",
            executable="rviz2",
            name="rviz2",
            arguments=["-d", os.path.join(share, "rviz", "voa.rviz")],
            remappings=TF_REMAPS,
            condition=IfCondition(LaunchConfiguration("rviz")),
            output="screen",
        ),
        *_arm_state_publishers(share, arm_models),
    ]
    return [GroupAction([PushRosNamespace(namespace), *nodes])] if namespace else nodes


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument("object", default_value="mug"),
            DeclareLaunchArgument("sensor", default_value="lidar", description="lidar or depth"),
            DeclareLaunchArgument("artifact_dir", default_value=""),
            DeclareLaunchArgument("robot_ip", description="actor UR5e controller address"),
            DeclareLaunchArgument("gripper_ip", description="OnRobot Compute Box address"),
            DeclareLaunchArgument(
                "execution",
                default_value="ur",
                description="ur (execute on the arm) or dry_run (plan and check, send nothing)",
            ),
            DeclareLaunchArgument(
                "lidar_port",
                default_value="",
                description="LDS-01 serial port (default lab.yaml's /dev/lds01, the udev link)",
            ),
            DeclareLaunchArgument(
                "params_file",
                default_value="",
                description="YAML of /**/<node> sections applied after the shipped files",
            ),
            DeclareLaunchArgument("record", default_value="true"),
            DeclareLaunchArgument(
                "data_dir",
                default_value="",
                description="folder of the day's bags and session.yaml (default $VOA_DATA_DIR "
                "or ~/voa_data)",
            ),
            DeclareLaunchArgument(
                "bag",
                default_value="",
                description="bag folder to create (default <data_dir>/<UTC time>_<obj>_<sensor>)",
            ),
            DeclareLaunchArgument("rviz", default_value="false", description="start rviz2"),
            DeclareLaunchArgument(
                "namespace",
                default_value="",
                description="namespace of every node: the cell's topics, services and tf",
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
