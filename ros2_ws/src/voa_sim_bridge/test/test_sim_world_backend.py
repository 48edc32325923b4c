"""MuJoCo arm and gripper backends of the simulated controller and 2FG7."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from voa_core.ur5e_constants import MENAGERIE_UR5E_HOME_Q
from voa_core.ur5e_kinematics import forward_kinematics
from voa_sim_bridge.mujoco_backend import MuJoCoArmBackend, MuJoCoGripperBackend
from voa_sim_bridge.scene import build_world
from voa_sim_bridge.scene_object import ObjectSpec
from voa_sim_bridge.ur_controller import RuntimeState, SafetyMode, SimulatedURController
from voa_sim_bridge.ur_controller.arm_backend import ArmBackend, GripperBackend
from voa_sim_bridge.ur_controller.trajectory import plan_movej
from voa_sim_bridge.world_config import WorldConfig

HOME = np.array(MENAGERIE_UR5E_HOME_Q)


def _arm(**kw) -> MuJoCoArmBackend:
    w = build_world(WorldConfig(gripper="2fg7", camera=None, lidar=False))
    return MuJoCoArmBackend(w, **kw)


def _run(arm: MuJoCoArmBackend, max_time: float = 5.0, dt: float = 0.008) -> str | None:
    t = 0.0
    while arm.is_moving() and t < max_time:
        reason = arm.step(dt)
        if reason is not None:
            return reason
        t += dt
    return None


def test_protocols_are_implemented() -> None:
    arm = _arm()
    assert isinstance(arm, ArmBackend)
    assert isinstance(MuJoCoGripperBackend(arm.world), GripperBackend)


def test_movej_reaches_the_target_and_tool_pose_is_ur_forward_kinematics() -> None:
    arm = _arm()
    np.testing.assert_allclose(arm.joint_positions(), HOME, atol=1e-12)
    goal = HOME + np.array([0.3, -0.2, 0.3, 0.1, 0.2, 0.5])
    arm.set_joint_target(goal, velocity=1.0, acceleration=2.0)
    assert arm.is_moving()
    assert _run(arm) is None
    assert not arm.is_moving()
    np.testing.assert_allclose(arm.target_joint_positions(), goal, atol=1e-12)
    np.testing.assert_allclose(arm.joint_positions(), goal, atol=2e-3)
    arm.step(0.3)
    np.testing.assert_allclose(arm.joint_positions(), goal, atol=5e-4)
    np.testing.assert_allclose(arm.target_joint_velocities(), 0.0)
    np.testing.assert_allclose(
        arm.tool_pose(), forward_kinematics(arm.joint_positions()), atol=1e-9
    )


def test_tracking_follows_the_trajectory_closely() -> None:
    arm = _arm()
    traj = plan_movej(HOME, HOME + 0.5, 2.0, 1.0)
    arm.follow_trajectory(traj)
    worst = 0.0
    while arm.is_moving():
        assert arm.step(0.004) is None
        err = np.abs(arm.joint_positions() - arm.target_joint_positions()).max()
        worst = max(worst, float(err))
    assert worst < 5e-3


def test_hold_and_teleport() -> None:
    arm = _arm()
    arm.set_joint_target(HOME + 0.4, 1.0, 2.0)
    arm.step(0.2)
    arm.hold()
    assert not arm.is_moving()
    np.testing.assert_allclose(arm.joint_velocities(), 0.0)
    q = arm.joint_positions()
    arm.step(0.3)
    np.testing.assert_allclose(arm.joint_positions(), q, atol=1e-3)
    arm.set_joint_positions(HOME)
    np.testing.assert_allclose(arm.joint_positions(), HOME)
    with pytest.raises(ValueError):
        arm.set_joint_positions([0.0] * 5)
    with pytest.raises(ValueError):
        arm.step(0.0)


def test_protective_stop_on_table_contact() -> None:
    arm = _arm()
    goal = HOME.copy()
    goal[1] = 0.0  # shoulder down: flange forward_kinematics z = -0.33 m, below the table
    assert forward_kinematics(goal)[2, 3] < -0.2
    arm.set_joint_target(goal, velocity=1.0, acceleration=2.0)
    reason = _run(arm)
    assert reason is not None and "table" in reason
    assert not arm.is_moving()
    # it stopped at the table, not below it
    assert arm.flange_in_world()[2, 3] > 0.0
    np.testing.assert_allclose(arm.joint_velocities(), 0.0)


def test_protective_stop_on_joint_limit() -> None:
    limits = np.array([[-2 * np.pi, 2 * np.pi]] * 6)
    limits[5] = [-0.2, 0.2]
    arm = _arm(joint_limits=limits)
    goal = HOME.copy()
    goal[5] = 0.5
    arm.set_joint_target(goal, velocity=1.0, acceleration=2.0)
    reason = _run(arm)
    assert reason is not None and "wrist 3" in reason and "limit" in reason


def _gripper_world(box_width: float | None):
    obj = None
    if box_width is not None:
        obj = ObjectSpec(trimesh.creation.box([0.05, box_width, 0.06]))
    w = build_world(
        WorldConfig(obj=obj, arm=False, gripper="2fg7", floating_gripper=True, camera=None)
    )
    t = np.diag([1.0, -1.0, -1.0, 1.0])
    t[2, 3] = 0.035
    w.teleport_gripper(t)
    if obj is not None:
        p = np.eye(4)
        p[2, 3] = 0.03
        w.set_object_pose(p)
    return w


def test_gripper_closes_empty_to_min_width_without_grip() -> None:
    g = MuJoCoGripperBackend(_gripper_world(None), step_physics=True)
    assert g.width() == pytest.approx(g.max_width, abs=1e-6)
    g.command(0.0, force=40.0, speed=0.1, external=True)
    assert g.is_busy()
    for _ in range(200):
        g.step(0.005)
        if not g.is_busy():
            break
    assert not g.is_busy()
    assert g.width() == pytest.approx(g.min_width, abs=5e-4)
    assert not g.grip_detected() and g.force() == 0.0


def test_gripper_detects_a_grip_on_a_box() -> None:
    g = MuJoCoGripperBackend(_gripper_world(0.025), step_physics=True)
    g.command(0.0, force=40.0, speed=0.1, external=True)
    for _ in range(300):
        g.step(0.005)
        if not g.is_busy():
            break
    assert g.grip_detected()
    assert g.width() == pytest.approx(0.025, abs=1.5e-3)
    assert g.force() == 40.0
    g.command(0.039, force=40.0, speed=0.1, external=True)  # release
    for _ in range(300):
        g.step(0.005)
    assert g.width() == pytest.approx(0.039, abs=5e-4)
    assert not g.grip_detected()
    with pytest.raises(ValueError):
        g.command(0.01, force=40.0, speed=0.0, external=True)


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.9f}" for x in v) + "]"


@pytest.mark.timeout(60)
def test_simulated_controller_drives_the_mujoco_arm() -> None:
    """URScript movej through the simulated controller moves MuJoCo's joints to the target;
    a move into the table ends in a protective stop (safety mode 3, program paused)."""
    arm = _arm()
    ctl = SimulatedURController(
        arm, script_port=None, rtde_port=None, dashboard_port=None, realtime_factor=4.0
    )
    ctl.start()
    try:
        goal = HOME + np.array([0.3, -0.2, 0.3, 0.1, 0.2, 0.5])
        ctl.submit_script(f"def move():\n  movej({_fmt(goal)}, a=2.0, v=1.5)\nend\n")
        ctl.wait_program_finished(20.0)
        np.testing.assert_allclose(arm.joint_positions(), goal, atol=3e-3)
        np.testing.assert_allclose(ctl.state().actual_q, arm.joint_positions(), atol=1e-2)
        down = HOME.copy()
        down[1] = 0.0
        ctl.submit_script(f"def crash():\n  movej({_fmt(down)}, a=2.0, v=1.0)\nend\n")
        st = ctl.wait_until(
            lambda s: s.safety_mode == SafetyMode.PROTECTIVE_STOP, 20.0, "a protective stop"
        )
        assert st.runtime_state == RuntimeState.PAUSED
        assert "table" in (ctl.protective_stop_reason or "")
    finally:
        ctl.stop()
