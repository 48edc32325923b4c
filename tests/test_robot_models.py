"""The arms' models in RViz (issue #22): ``voa_ur5e.urdf.xacro`` processes without arguments and
with each arm's (the camera arm's links prefixed ``camera_arm_``), ``voa.rviz`` has a RobotModel
display per arm on that arm's description topic, and the lab launch (read statically, as
tests/test_launch_static.py does) starts one robot_state_publisher per arm model, the camera
arm's with a depth artifact.

ur_description (apt ``ros-jazzy-ur-description``) is not on PyPI: where it is not installed the
xacro runs against a stand-in package in a temporary ament prefix whose ``ur_robot`` macro has
the real one's parameters without defaults (a parameter the wrapper does not pass fails) and
makes the prefixed links and the origin joint from them. On a lab PC with ur_description the
real macro is used."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest
import yaml

from voa_bringup.arm_models import (
    ACTOR_ARM,
    CAMERA_ARM,
    artifact_camera_arm,
    lab_arm_models,
)
from voa_bringup.params import ParameterFileError, parameter_files
from voa_core import names
from voa_ros_common.tf import CAMERA_ARM_PREFIX

BRINGUP = Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "voa_bringup"
XACRO_FILE = BRINGUP / "urdf" / "voa_ur5e.urdf.xacro"
#: The venv's xacro (requirements/python.txt), else the one on PATH (a lab PC's apt ROS).
XACRO = next(
    (
        p
        for p in (Path(sys.executable).with_name("xacro"), shutil.which("xacro"))
        if p and Path(p).exists()
    ),
    "xacro",
)
#: s: one xacro run (interpreter start-up on the shared machine).
TIMEOUT_XACRO = 60.0

#: The stand-in's ur_robot: the real macro's parameters (ur_description, urdf/ur_macro.xacro).
STAND_IN_MACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://wiki.ros.org/xacro">
  <xacro:macro name="ur_robot" params="name tf_prefix parent *origin
      joint_limits_parameters_file kinematics_parameters_file physical_parameters_file
      visual_parameters_file">
    <xacro:property name="limits" value="${xacro.load_yaml(joint_limits_parameters_file)}"/>
    <xacro:property name="kin" value="${xacro.load_yaml(kinematics_parameters_file)}"/>
    <xacro:property name="phys" value="${xacro.load_yaml(physical_parameters_file)}"/>
    <xacro:property name="vis" value="${xacro.load_yaml(visual_parameters_file)}"/>
    <link name="${tf_prefix}base_link"/>
    <link name="${tf_prefix}base"/>
    <link name="${tf_prefix}shoulder_link"/>
    <joint name="${tf_prefix}base_link-${parent}" type="fixed">
      <parent link="${parent}"/>
      <child link="${tf_prefix}base_link"/>
      <xacro:insert_block name="origin"/>
    </joint>
    <joint name="${tf_prefix}shoulder_pan_joint" type="revolute">
      <parent link="${tf_prefix}base_link"/>
      <child link="${tf_prefix}shoulder_link"/>
    </joint>
  </xacro:macro>
</robot>
"""


@pytest.fixture(scope="module")
def ament_env(tmp_path_factory) -> dict[str, str]:
    """The environment for xacro: the real ur_description when installed, else a stand-in."""
    import os

    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    env = dict(os.environ)
    try:
        get_package_share_directory("ur_description")
        return env
    except (PackageNotFoundError, OSError):  # OSError: no AMENT_PREFIX_PATH at all
        pass
    prefix = tmp_path_factory.mktemp("ament_prefix")
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / "ur_description").write_text("")
    share = prefix / "share" / "ur_description"
    (share / "urdf").mkdir(parents=True)
    (share / "urdf" / "ur_macro.xacro").write_text(STAND_IN_MACRO)
    (share / "config" / "ur5e").mkdir(parents=True)
    for name in ("joint_limits", "default_kinematics", "physical_parameters", "visual_parameters"):
        (share / "config" / "ur5e" / f"{name}.yaml").write_text("{}\n")
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(
        p for p in (str(prefix), env.get("AMENT_PREFIX_PATH", "")) if p
    )
    return env


def _xacro(env: dict[str, str], *args: str) -> ET.Element:
    run = subprocess.run(
        [str(XACRO), str(XACRO_FILE), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=TIMEOUT_XACRO,
    )
    assert run.returncode == 0, f"xacro {' '.join(args)} failed: {run.stderr}"
    return ET.fromstring(run.stdout)


def _origin(robot: ET.Element, child: str) -> tuple[list[float], list[float]]:
    joint = next(j for j in robot.iter("joint") if j.find("child").get("link") == child)
    origin = joint.find("origin")
    return (
        [float(v) for v in origin.get("xyz").split()],
        [float(v) for v in origin.get("rpy").split()],
    )


def test_the_xacro_wrapper_processes_without_arguments(ament_env) -> None:
    robot = _xacro(ament_env)  # was: "Undefined substitution argument name"
    assert robot.get("name") == ACTOR_ARM
    links = {link.get("name") for link in robot.iter("link")}
    assert {"world", "base_link", "base"} <= links
    assert _origin(robot, "base_link") == ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])


def test_each_arm_model_makes_its_urdf_prefixed_and_placed(ament_env, tmp_path) -> None:
    camera_base = (0.5, -0.45, 0.0, 0.3)
    actor, camera = lab_arm_models(parameter_files("lab", "mug", "depth"), camera_base)
    robot = _xacro(ament_env, *camera.xacro_args())
    assert robot.get("name") == CAMERA_ARM
    links = {link.get("name") for link in robot.iter("link")} - {"world"}
    assert links and all(name.startswith(CAMERA_ARM_PREFIX) for name in links)
    joints = {j.get("name") for j in robot.iter("joint")}
    assert "camera_arm_shoulder_pan_joint" in joints  # the names its joint_states carry
    xyz, rpy = _origin(robot, "camera_arm_base_link")
    assert xyz == pytest.approx([0.5, -0.45, 0.0])
    # base_link is the controller base turned by pi about z (ur_description's convention)
    assert rpy == pytest.approx([0.0, 0.0, 0.3 + 3.141592653589793])
    robot = _xacro(ament_env, *actor.xacro_args())
    assert robot.get("name") == ACTOR_ARM
    lab = yaml.safe_load((BRINGUP / "config" / "lab.yaml").read_text())
    bx, by, bz, yaw = lab["/**/voa_actor"]["ros__parameters"]["base_in_world"]
    xyz, rpy = _origin(robot, "base_link")
    assert xyz == pytest.approx([bx, by, bz]) and rpy[2] == pytest.approx(yaw + 3.141592653589793)


def test_the_rviz_config_has_a_robot_model_per_arm_on_its_description_topic() -> None:
    config = yaml.safe_load((BRINGUP / "rviz" / "voa.rviz").read_text())
    models = [
        d
        for d in config["Visualization Manager"]["Displays"]
        if d["Class"] == "rviz_default_plugins/RobotModel"
    ]
    topics = {d["Description Topic"]["Value"] for d in models}
    assert topics == {names.ACTOR_ARM_DESCRIPTION_TOPIC, names.CAMERA_ARM_DESCRIPTION_TOPIC}
    assert len(models) == 2
    for d in models:
        assert d["Enabled"] and d["Description Source"] == "Topic"
        assert d["TF Prefix"] == ""  # the camera arm's URDF carries its prefix itself
        # robot_state_publisher latches robot_description: a late RViz still gets it
        assert d["Description Topic"]["Durability Policy"] == "Transient Local"


def _artifact(tmp_path: Path, name: str, sensor: dict[str, Any]) -> Path:
    folder = tmp_path / name
    folder.mkdir()
    (folder / "model.yaml").write_text(yaml.safe_dump({"spec": {"sensor": sensor}}))
    return folder


def test_a_depth_artifact_with_a_camera_arm_adds_the_camera_arm_model(tmp_path) -> None:
    depth = _artifact(
        tmp_path,
        "depth",
        {"type": "depth", "arm": {"base_xyz": [0.5, -0.45, 0.0], "base_yaw": 0.25}},
    )
    lidar = _artifact(tmp_path, "lidar", {"type": "lidar"})
    assert artifact_camera_arm(lidar) is None
    base = artifact_camera_arm(depth)
    assert base == (0.5, -0.45, 0.0, 0.25)
    files = parameter_files("lab", "mug", "depth")
    models = lab_arm_models(files, base)
    assert [(m.name, m.tf_prefix, m.description_topic) for m in models] == [
        (ACTOR_ARM, "", names.ACTOR_ARM_DESCRIPTION_TOPIC),
        (CAMERA_ARM, CAMERA_ARM_PREFIX, names.CAMERA_ARM_DESCRIPTION_TOPIC),
    ]
    assert models[1].node_name == "camera_arm_state_publisher"
    assert "tf_prefix:=camera_arm_" in models[1].xacro_command(XACRO_FILE)
    assert [m.name for m in lab_arm_models(files, None)] == [ACTOR_ARM]
    broken = _artifact(tmp_path, "broken", {"type": "depth", "arm": {"base_xyz": [0, 0, 0]}})
    with pytest.raises(ParameterFileError, match="base_yaw"):
        artifact_camera_arm(broken)


def test_the_lab_launch_starts_a_robot_state_publisher_per_arm_model() -> None:
    """Statically: the lab launch takes the camera arm from a depth artifact, builds the models
    with lab_arm_models, and makes one robot_state_publisher per model with the model's name,
    xacro command and description-topic remapping."""
    tree = ast.parse((BRINGUP / "launch" / "lab.launch.py").read_text())
    source = ast.unparse(tree)
    assert "camera_arm = artifact_camera_arm(artifact) if sensor == 'depth' else None" in source
    assert "arm_models = lab_arm_models(files, camera_arm)" in source
    assert "_arm_state_publishers(share, arm_models)" in source
    comps = [
        c
        for c in ast.walk(tree)
        if isinstance(c, ast.ListComp)
        and isinstance(c.elt, ast.Call)
        and getattr(c.elt.func, "id", None) == "Node"
    ]
    rsp = [c for c in comps if "'robot_state_publisher'" in ast.unparse(c.elt)]
    assert len(rsp) == 1, "one robot_state_publisher Node built per arm model"
    comp = rsp[0]
    assert ast.unparse(comp.generators[0].iter) == "models"
    var = ast.unparse(comp.generators[0].target)
    kw = {k.arg: ast.unparse(k.value) for k in comp.elt.keywords}
    assert kw["name"] == f"{var}.node_name"
    assert f"('robot_description', {var}.description_topic)" in kw["remappings"]
    assert f"{var}.xacro_command(xacro_file)" in kw["parameters"]
    assert "TF_REMAPS" in kw["remappings"]
    fn = next(
        f
        for f in ast.walk(tree)
        if isinstance(f, ast.FunctionDef) and f.name == "_arm_state_publishers"
    )
    assert [a.arg for a in fn.args.args] == ["share", "models"]
