"""Each arm's safety limits are ROS parameters: values set in a parameter YAML reach the
SafetyLimits the arm's URController checks (the actor's arm and the helper's camera arm, each
its own, in-process nodes started with ``--params-file``)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml

from voa_actor.actor_node import ActorNode
from voa_core.artifact import build_model, save_artifact
from voa_core.spec import parse_spec
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_core.ur5e_kinematics import matrix_to_pose_vector
from voa_drivers.ur.rtde import MAX_CLOCK_DRIFT
from voa_helper.helper_node import HelperNode
from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

pytestmark = pytest.mark.ros

BRINGUP_CONFIG = Path(__file__).resolve().parents[1] / "ros2_ws/src/voa_bringup/config"


#: A depth model with camera-arm joint configurations (the camera_arm mover needs them).
DEPTH_SPEC: dict[str, Any] = {
    "object": {"builtin": "endstop_holder"},
    "drop_point": [0.5, 0.0],
    "gripper": {"name": "onrobot_2fg7_inward"},
    "pose_set": {
        "mode": "explicit",
        "prior": "uniform",
        "poses": [
            {"category": 0, "yaw": 0.0, "x": 0.5, "y": 0.0},
            {"category": 1, "yaw": 1.0, "x": 0.51, "y": 0.0},
        ],
    },
    "grasps": {"mode": "generated", "n_poses": 2, "per_pose": 1},
    "grasp_scores": {"provider": "analytic", "params": {"sigma_xy": 0.01, "n_samples": 2}},
    "sensor": {
        "type": "depth",
        "intrinsics": {"preset": "realsense_1280x720", "scale": 0.0625},
        "arm": {"base_xyz": [0.5, -0.45, 0.0], "k": 2, "n_samples": 4000, "d_max": 0.9},
        "downsample": 2,
    },
}

#: Values different from every SafetyLimits default, so only the YAML can have set them.
ACTOR_SAFETY = {
    "workspace_min": [-0.55, -0.65, 0.02],
    "workspace_max": [0.75, 0.7, 1.05],
    "joint_lower": [-6.0, -3.2, -3.1, -6.0, -6.0, -6.1],
    "joint_upper": [6.0, 0.1, 3.1, 6.0, 6.0, 6.1],
    "max_joint_speed": 0.8,
    "max_joint_acc": 1.1,
    "max_tool_speed": 0.2,
    "max_tool_acc": 0.9,
    "max_tcp_offset_m": 0.3,
}
ACTOR_TCP = [0.0, 0.0, 0.19, 0.0, 0.0, 0.0]
CAMERA_SAFETY = {"workspace_min": [-0.8, -0.7, 0.01], "workspace_max": [0.85, 0.6, 1.1]}


@pytest.fixture
def ros_args() -> Iterator[Any]:
    """A private rclpy context initialised with the given command-line arguments (a node made
    with ``context=`` reads its parameter overrides from it), shut down after the test; the
    session's default context is left alone."""
    contexts: list[rclpy.Context] = []

    def init(*args: str) -> rclpy.Context:
        ctx = rclpy.Context()
        rclpy.init(args=["test", "--ros-args", *args], context=ctx)
        contexts.append(ctx)
        return ctx

    yield init
    for ctx in contexts:
        rclpy.try_shutdown(context=ctx)


def _params_file(tmp_path: Path, node: str, params: dict[str, Any]) -> Path:
    path = tmp_path / f"{node}.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
    return path


def _assert_limits(limits: Any, expected: dict[str, Any]) -> None:
    for name, value in expected.items():
        np.testing.assert_allclose(getattr(limits, name), value, err_msg=name)


def test_the_actor_arm_takes_its_limits_from_the_params_file(ros_args, tmp_path, mug_artifact):
    params = {
        "artifact_dir": str(mug_artifact),
        "execution": "ur",  # builds the URController (it connects at the first grasp)
        "tcp_offset": ACTOR_TCP,
        "joint_speed": 0.5,
        "tool_speed": 0.1,
        "safety": ACTOR_SAFETY,
    }
    ctx = ros_args("--params-file", str(_params_file(tmp_path, "voa_actor", params)))
    node = ActorNode(context=ctx)
    try:
        assert node._controller is not None
        limits = node._controller.limits
        _assert_limits(limits, {**ACTOR_SAFETY, "tcp_offset": ACTOR_TCP})
        assert limits is node.limits
    finally:
        node.destroy_node()


def test_a_speed_above_the_configured_cap_is_refused_at_start(ros_args, tmp_path, mug_artifact):
    params = {
        "artifact_dir": str(mug_artifact),
        "execution": "ur",
        "joint_speed": 0.6,  # within the default cap 1.0, above this arm's 0.4
        "safety": {"max_joint_speed": 0.4},
    }
    ctx = ros_args("--params-file", str(_params_file(tmp_path, "voa_actor", params)))
    with pytest.raises(ValueError, match=r"joint_speed must be in \(0, 0.4\]"):
        node = ActorNode(context=ctx)
        node.destroy_node()  # not refused: stop its worker so the test fails instead of hanging


def test_the_lab_yaml_box_reaches_the_actor_controller(ros_args, mug_artifact):
    lab = yaml.safe_load((BRINGUP_CONFIG / "lab.yaml").read_text())
    box = lab["/**/voa_actor"]["ros__parameters"]["safety"]
    assert box["workspace_min"] == [-0.9, -0.9, 0.0]  # the lab's box: z >= 0, +-0.9 m
    assert box["workspace_max"][:2] == [0.9, 0.9]
    ctx = ros_args(
        "--params-file",
        str(BRINGUP_CONFIG / "lab.yaml"),
        "-p",
        f"artifact_dir:={mug_artifact}",
    )
    node = ActorNode(context=ctx)
    try:
        assert node.execution == "ur" and node._controller is not None
        _assert_limits(node._controller.limits, box)
    finally:
        node.destroy_node()


def test_the_lab_arm_body_keeps_a_clearance_and_the_fingers_are_the_artifacts(
    ros_args, mug_artifact
):
    """#22 part 2 item 1: lab.yaml's clearance (every link's surface >= 0.03 m from the box and
    the table) reaches the controller; the fingers' box defaults to the artifact's gripper."""
    lab = yaml.safe_load((BRINGUP_CONFIG / "lab.yaml").read_text())
    assert lab["/**/voa_actor"]["ros__parameters"]["safety"]["clearance"] >= 0.03
    ctx = ros_args("--params-file", str(BRINGUP_CONFIG / "lab.yaml"), "-p",
                   f"artifact_dir:={mug_artifact}")  # fmt: skip
    node = ActorNode(context=ctx)
    try:
        limits = node._controller.limits
        assert limits.clearance >= 0.03 and limits.table_z == 0.0
        g = node.model.gripper
        half_y = g.max_width / 2 + g.finger_thickness
        np.testing.assert_allclose(limits.finger_box_max, [g.finger_width / 2, half_y,
                                                           g.pad_length / 2])  # fmt: skip
        np.testing.assert_allclose(limits.finger_box_min[2], -g.finger_length)
    finally:
        node.destroy_node()


@pytest.fixture(scope="module")
def depth_artifact(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("depth") / "art"
    save_artifact(out, build_model(parse_spec(DEPTH_SPEC)))
    return out


def test_the_camera_arm_has_its_own_limits_and_the_camera_tcp(ros_args, tmp_path, depth_artifact):
    with SimulatedURController(
        KinematicArmBackend(np.array(UR5E_HOME_Q)),
        script_port=0,
        rtde_port=0,
        dashboard_port=0,
    ) as sim:
        params = {
            "artifact_dir": str(depth_artifact),
            "mover": "camera_arm",
            "camera_arm_host": "127.0.0.1",
            "camera_arm_script_port": sim.script_port,
            "camera_arm_rtde_port": sim.rtde_port,
            "camera_arm_dashboard_port": sim.dashboard_port,
            "camera_arm_safety": CAMERA_SAFETY,
        }
        ctx = ros_args("--params-file", str(_params_file(tmp_path, "voa_helper", params)))
        node = HelperNode(context=ctx)
        try:
            limits = node.mover.controller.limits
            _assert_limits(limits, CAMERA_SAFETY)
            # The TCP is the artifact's camera frame, not the actor's gripper default (0.175 m).
            camera = matrix_to_pose_vector(
                np.asarray(node.model.spec["sensor"]["arm"]["camera_offset"])
            )
            np.testing.assert_allclose(limits.tcp_offset, camera)
            assert limits.tcp_offset[2] != pytest.approx(0.175)
        finally:
            node.destroy_node()


def test_the_camera_arm_tcp_is_a_parameter(ros_args, tmp_path, depth_artifact):
    params = {
        "artifact_dir": str(depth_artifact),
        "mover": "none",
        "camera_arm_tcp_offset": [0.01, -0.1, 0.04, 0.0, 0.0, 0.0],
        "camera_arm_safety": {"max_joint_speed": 0.3},
    }
    ctx = ros_args("--params-file", str(_params_file(tmp_path, "voa_helper", params)))
    node = HelperNode(context=ctx)
    try:
        np.testing.assert_allclose(node.camera_arm_limits.tcp_offset, [0.01, -0.1, 0.04, 0, 0, 0])
        assert node.camera_arm_limits.max_joint_speed == 0.3
    finally:
        node.destroy_node()


@pytest.mark.parametrize(("setup", "drift"), [("sim.yaml", 1.0), ("lab.yaml", MAX_CLOCK_DRIFT)])
def test_the_rtde_clock_drift_is_the_setups(ros_args, mug_artifact, setup, drift):
    """The simulator's clock falls behind under load (the lab's controller clock does not):
    sim.yaml tells the actor's RTDE client so, lab.yaml keeps the strict default."""
    ctx = ros_args(
        "--params-file",
        str(BRINGUP_CONFIG / setup),
        "-p",
        f"artifact_dir:={mug_artifact}",
        "-p",
        "execution:=ur",
    )
    node = ActorNode(context=ctx)
    try:
        assert node._controller is not None
        assert node._controller.rtde.clock_drift == drift
    finally:
        node.destroy_node()
