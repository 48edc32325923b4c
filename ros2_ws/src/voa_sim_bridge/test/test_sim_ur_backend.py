"""Motion planning and the kinematic arm backend of the simulated UR controller."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest

try:
    import voa_sim_bridge  # noqa: F401
except ImportError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from voa_core import ur5e_kinematics as kin
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_sim_bridge.ur_controller import (
    ArmBackend,
    GripperBackend,
    JointTrajectory,
    KinematicArmBackend,
    KinematicGripperBackend,
    SimulatedURController,
    plan_movej,
    plan_movel,
)
from voa_sim_bridge.ur_controller.trajectory import trapezoid_duration, trapezoid_progress

Q_HOME = np.array(UR5E_HOME_Q)


def test_trapezoid_duration_and_progress():
    # long move: accelerate 1 s, cruise, decelerate 1 s
    assert trapezoid_duration(3.0, 1.0, 1.0) == pytest.approx(4.0)
    # short move: triangle
    assert trapezoid_duration(0.25, 1.0, 1.0) == pytest.approx(1.0)
    s = trapezoid_progress([0.0, 0.5, 2.0, 4.0, 5.0], 3.0, 1.0, 1.0)
    np.testing.assert_allclose(s, [0.0, 0.125 / 3, 0.5, 1.0, 1.0])
    assert np.all(np.diff(trapezoid_progress(np.linspace(0, 4, 100), 3.0, 1.0, 1.0)) >= 0)
    with pytest.raises(ValueError):
        trapezoid_duration(1.0, 0.0, 1.0)


def test_plan_movej_synchronised_and_limited():
    q1 = Q_HOME + np.array([1.0, -0.5, 0.25, 0.0, 0.0, 0.1])
    traj = plan_movej(Q_HOME, q1, a=2.0, v=1.0)
    assert traj.duration == pytest.approx(trapezoid_duration(1.0, 1.0, 2.0))
    np.testing.assert_array_equal(traj.goal, q1)
    np.testing.assert_array_equal(traj.positions[0], Q_HOME)
    speeds = np.abs(np.diff(traj.positions, axis=0) / np.diff(traj.times)[:, None])
    assert speeds[:, 0].max() <= 1.0 + 1e-9
    # all joints move in proportion (synchronised)
    frac = (traj.positions - Q_HOME) / np.where(q1 != Q_HOME, q1 - Q_HOME, 1.0)
    np.testing.assert_allclose(frac[:, 0], frac[:, 1], atol=1e-12)
    # fixed duration overrides v
    assert plan_movej(Q_HOME, q1, a=2.0, v=1.0, t=5.0).duration == pytest.approx(5.0)
    with pytest.raises(ValueError):
        plan_movej(Q_HOME, q1, a=-1.0)


def test_plan_movel_straight_line_and_orientation():
    start = kin.forward_kinematics(Q_HOME)
    goal = start.copy()
    goal[:3, 3] += [0.05, 0.05, -0.05]
    traj = plan_movel(Q_HOME, kin.matrix_to_pose_vector(goal), a=1.0, v=0.2)
    frames = kin.forward_kinematics(traj.positions)
    p0, d = start[:3, 3], goal[:3, 3] - start[:3, 3]
    s = (frames[:, :3, 3] - p0) @ d / (d @ d)
    off = frames[:, :3, 3] - (p0 + s[:, None] * d)
    assert np.abs(off).max() < 1e-5
    np.testing.assert_allclose(
        frames[:, :3, :3], np.broadcast_to(start[:3, :3], frames[:, :3, :3].shape), atol=1e-4
    )
    np.testing.assert_allclose(frames[-1], goal, atol=1e-5)
    with pytest.raises(kin.IKError):
        plan_movel(Q_HOME, [3.0, 0.0, 0.3, 0.0, 3.14, 0.0])  # out of reach


def test_trajectory_validation_and_evaluate():
    with pytest.raises(ValueError):
        JointTrajectory(np.array([0.0, 0.0]), np.zeros((2, 6)))
    with pytest.raises(ValueError):
        JointTrajectory(np.array([0.1]), np.zeros((1, 6)))
    traj = JointTrajectory(np.array([0.0, 1.0]), np.stack([np.zeros(6), np.ones(6)]))
    q, qd = traj.evaluate(0.25)
    np.testing.assert_allclose(q, 0.25)
    np.testing.assert_allclose(qd, 1.0)
    q, qd = traj.evaluate(2.0)
    np.testing.assert_allclose(q, 1.0)
    np.testing.assert_allclose(qd, 0.0)


def test_kinematic_backend_protocol_and_following():
    arm = KinematicArmBackend(Q_HOME)
    assert isinstance(arm, ArmBackend)
    assert isinstance(KinematicGripperBackend(), GripperBackend)
    q1 = Q_HOME + 0.3
    arm.set_joint_target(q1, velocity=1.0, acceleration=4.0)
    assert arm.is_moving()
    n = 0
    while arm.is_moving():
        assert arm.step(0.002) is None
        n += 1
    np.testing.assert_array_equal(arm.joint_positions(), q1)
    assert n * 0.002 == pytest.approx(trapezoid_duration(0.3, 1.0, 4.0), abs=0.0021)
    np.testing.assert_allclose(arm.tool_pose(), kin.forward_kinematics(q1))


def test_kinematic_backend_stops_at_table():
    arm = KinematicArmBackend(Q_HOME)
    q_bad = np.array([0.0, -0.6, 2.0, -1.5708, -1.5708, 0.0])
    arm.set_joint_target(q_bad, 1.0, 4.0)
    reason = None
    for _ in range(5000):
        reason = arm.step(0.002)
        if reason is not None:
            break
    assert reason is not None and "table" in reason
    assert not arm.is_moving()
    assert arm.safety_violation(arm.joint_positions()) is None  # held at the last safe state
    np.testing.assert_array_equal(arm.joint_velocities(), 0.0)


def test_kinematic_backend_table_height_and_tcp():
    tcp = np.eye(4)
    tcp[2, 3] = 0.5  # a 0.5 m tool reaches below the table from home
    with pytest.raises(ValueError, match="unsafe"):
        KinematicArmBackend(Q_HOME, tcp=tcp)
    lifted = np.eye(4)
    lifted[2, 3] = 0.6  # base mounted 0.6 m above the table surface
    arm = KinematicArmBackend(Q_HOME, tcp=tcp, base_in_world=lifted)
    assert arm.safety_violation(Q_HOME) is None
    with pytest.raises(ValueError):
        KinematicArmBackend(Q_HOME, base_in_world=np.eye(3))


def test_controller_steps_extra_backends_and_stops_twice():
    g = KinematicGripperBackend()
    g.command(0.02, 40.0, 0.1, True)
    ctl = SimulatedURController(script_port=None, rtde_port=None, dashboard_port=None)
    ctl.add_stepper(g.step)
    with ctl:
        ctl.wait_until(lambda s: s.timestamp > 0.3, 5.0, "0.3 s of simulated time")
    ctl.stop()  # idempotent
    assert g.width() == pytest.approx(0.02)
    assert not ctl.threads()


def test_controller_rejects_non_loopback():
    ctl = SimulatedURController(host="0.0.0.0", script_port=0, rtde_port=None, dashboard_port=None)
    with pytest.raises(ValueError):
        ctl.start()
    assert not ctl.threads()


def test_realtime_factor_speeds_up_simulated_time():
    with SimulatedURController(
        script_port=None, rtde_port=None, dashboard_port=None, realtime_factor=4.0
    ) as ctl:
        t0, s0 = time.monotonic(), ctl.state().timestamp
        st = ctl.wait_until(lambda s: s.timestamp >= s0 + 1.0, 5.0, "1 s of simulated time")
        ratio = (st.timestamp - s0) / (time.monotonic() - t0)
    assert ratio > 1.5  # nominally 4 simulated seconds per wall second
