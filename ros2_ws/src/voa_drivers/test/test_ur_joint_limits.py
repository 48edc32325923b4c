"""UR5e joint limits, the same everywhere: +-2 pi for every joint but the elbow (+-pi), pi rad/s
for every joint. voa_core's IK refuses solutions outside them (the driver's movel path check and
the grasp planner use it), the driver's safety check refuses targets outside them, and the
simulated controller protectively stops an arm that a program (sent past the driver) drives
into them.
"""

from __future__ import annotations

import numpy as np
import pytest

from voa_core.ur5e_kinematics import (
    JOINT_LIMITS,
    JOINT_SPEED_LIMITS,
    IKError,
    forward_kinematics,
    inverse_kinematics,
    joint_limit_violation,
)
from voa_drivers.ur import LimitViolation, MotionTimeouts, SafetyLimits, URController

sim_ur = pytest.importorskip("voa_sim_bridge.ur_controller")

pytestmark = pytest.mark.timeout(60)

ELBOW = 2
#: A folded arm with the elbow at 3.0 rad, 0.11 rad short of its limit, clear of the table.
NEAR_LIMIT_Q = np.array([0.0, -2.2, 3.0, 0.0, -1.57, 0.0])
#: The same with the elbow at 3.25 rad: past the limit (the upper arm meets the forearm).
PAST_LIMIT_Q = np.array([0.0, -2.2, 3.25, 0.0, -1.57, 0.0])


def test_the_limits_are_urs():
    np.testing.assert_array_equal(JOINT_LIMITS[ELBOW], [-np.pi, np.pi])
    others = [j for j in range(6) if j != ELBOW]
    np.testing.assert_array_equal(JOINT_LIMITS[others], [[-2 * np.pi, 2 * np.pi]] * 5)
    np.testing.assert_array_equal(JOINT_SPEED_LIMITS, np.full(6, np.pi))
    assert joint_limit_violation(NEAR_LIMIT_Q) is None
    assert "elbow at 3.2500 rad" in str(joint_limit_violation(PAST_LIMIT_Q))


def test_ik_refuses_a_solution_past_the_elbow_limit():
    goal = forward_kinematics(PAST_LIMIT_Q)
    with pytest.raises(IKError, match="outside the joint limits: elbow at 3.25"):
        inverse_kinematics(goal, NEAR_LIMIT_Q)
    # within the limits nothing changes
    q = inverse_kinematics(forward_kinematics(NEAR_LIMIT_Q), NEAR_LIMIT_Q + 0.05)
    np.testing.assert_allclose(q, NEAR_LIMIT_Q, atol=1e-4)


def test_the_safety_check_uses_the_elbow_limit():
    limits = SafetyLimits()
    np.testing.assert_array_equal(limits.joint_upper, JOINT_LIMITS[:, 1])
    with pytest.raises(LimitViolation, match=r"joint 2 target 3.2500 rad outside \[-3.1416"):
        limits.check_movej(PAST_LIMIT_Q, 0.5, 1.0)
    limits.check_movej(NEAR_LIMIT_Q, 0.5, 1.0)


def test_limits_beyond_the_ur5e_are_refused():
    upper = JOINT_LIMITS[:, 1].copy()
    upper[ELBOW] = 2 * np.pi
    with pytest.raises(ValueError, match="exceed the UR5e hardware limits"):
        SafetyLimits(joint_upper=upper)
    with pytest.raises(ValueError, match="exceeds the UR5e joint speed limit 3.14159"):
        SafetyLimits(max_joint_speed=3.5)
    SafetyLimits(max_joint_speed=np.pi)


@pytest.fixture
def sim():
    with sim_ur.SimulatedURController(
        sim_ur.KinematicArmBackend(NEAR_LIMIT_Q),
        script_port=0,
        rtde_port=0,
        dashboard_port=0,
        realtime_factor=4.0,
    ) as ctl:
        yield ctl


def _ur(sim) -> URController:
    return URController(
        "127.0.0.1",
        rtde_port=sim.rtde_port,
        script_port=sim.script_port,
        dashboard_port=sim.dashboard_port,
        timeouts=MotionTimeouts(start=3.0),
    )


def test_the_driver_refuses_a_movej_past_the_elbow_limit(sim):
    with _ur(sim) as ur:
        with pytest.raises(LimitViolation, match="joint 2 target 3.2500 rad outside"):
            ur.movej(PAST_LIMIT_Q)
        assert ur.programs_sent == 0
    assert sim.programs_received == []


def _program(move: str) -> str:
    return f"def past_the_driver():\n  {move}\nend\n"


def test_the_simulated_controller_stops_a_movej_at_the_elbow_limit(sim):
    joints = ", ".join(f"{x:.4f}" for x in PAST_LIMIT_Q)
    sim.submit_script(_program(f"movej([{joints}], a=1.4, v=1.0)"))
    st = sim.wait_until(lambda s: s.safety_mode == 3, 10.0, "a protective stop")
    assert st.actual_q[ELBOW] <= np.pi
    assert st.actual_q[ELBOW] > NEAR_LIMIT_Q[ELBOW]  # it moved, and stopped at the limit
    assert "Joint limit violation: elbow" in (sim.protective_stop_reason or "")


def test_a_simulated_arm_cannot_start_past_the_elbow_limit():
    with pytest.raises(ValueError, match="Joint limit violation: elbow"):
        sim_ur.KinematicArmBackend(PAST_LIMIT_Q)
