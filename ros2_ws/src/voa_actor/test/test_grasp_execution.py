"""GraspExecutor (the actor's grasp task) over the real drivers, against the simulated UR5e
controller and 2FG7 on loopback sockets.

The simulator records every program and every gripper call, so the tests assert what was
commanded, step by step, and that nothing is commanded after a failing or cancelled step.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from voa_actor.grasp_execution import GRASP_STEPS, GraspExecutor, GraspPlan, grasp_report
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_core.ur5e_kinematics import (
    forward_kinematics,
    matrix_to_pose_vector,
    pose_vector_to_matrix,
)
from voa_drivers.errors import LimitViolation, MotionCancelled, ProtectiveStop, RobotNotReady
from voa_drivers.twofg7 import TwoFG7Client
from voa_drivers.ur import MotionTimeouts, SafetyLimits, URController
from voa_drivers.ur.rtde import MAX_CLOCK_DRIFT
from voa_sim_bridge.twofg7_server import SimulatedTwoFG7
from voa_sim_bridge.ur_controller import (
    KinematicArmBackend,
    KinematicGripperBackend,
    SimulatedURController,
)

pytestmark = pytest.mark.timeout(60)
HOME = np.array(UR5E_HOME_Q)
#: Simulated seconds per wall second: fast for whole grasps, slow to cancel one part-way.
FAST_SIM, SLOW_SIM = 8.0, 0.25
#: Seconds to keep watching for a forbidden late program after a fault.
LATE_PROGRAM_WATCH_S = 0.3
OPEN_MM = 39.0  # the simulated 2FG7's maximum external width


def _plan(width_mm: float = 5.0, **kw: float) -> GraspPlan:
    pre = HOME + np.array([0.2, 0.1, 0.1, -0.1, 0.0, 0.0])
    tcp = pose_vector_to_matrix(SafetyLimits().tcp_offset)
    at_pre = matrix_to_pose_vector(forward_kinematics(pre) @ tcp)
    approach, lift = at_pre.copy(), at_pre.copy()
    approach[2] -= 0.05
    lift[2] += 0.03
    return GraspPlan(pre, approach, lift, HOME, grip_width_mm=width_mm, **kw)


class Cell:
    """One simulated arm + gripper and the drivers connected to them."""

    def __init__(self, realtime_factor: float, object_width_mm: float | None) -> None:
        self.sim = SimulatedURController(
            KinematicArmBackend(HOME),
            script_port=0,
            rtde_port=0,
            dashboard_port=0,
            dt=0.008,
            realtime_factor=realtime_factor,
        )
        width = None if object_width_mm is None else object_width_mm / 1000.0
        self.grip = SimulatedTwoFG7(KinematicGripperBackend(object_width=width), port=0)

    def __enter__(self) -> Cell:
        self.sim.start()
        self.grip.start()
        self.arm = URController(
            "127.0.0.1",
            rtde_port=self.sim.rtde_port,
            script_port=self.sim.script_port,
            dashboard_port=self.sim.dashboard_port,
            timeouts=MotionTimeouts(stale=1.0, start=1.5, reconnect=1.5),
            # A simulation slower than real time is a controller clock falling behind: the
            # ready check before the open and the pre-grasp are a gripper motion apart.
            clock_drift=max(MAX_CLOCK_DRIFT, 1.0 - self.sim.realtime_factor),
        )
        self.arm.connect()
        self.gripper = TwoFG7Client("127.0.0.1", self.grip.port)
        self.gripper.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.gripper.close()
        self.arm.close()
        self.grip.stop()
        self.sim.stop()

    def grip_commands(self) -> list[tuple]:
        """The ``twofg_grip_external`` calls received, as ``(width, force, speed)``."""
        return [tuple(a[1:]) for n, a in list(self.grip.calls) if n == "twofg_grip_external"]

    def programs_after(self, seconds: float = LATE_PROGRAM_WATCH_S) -> int:
        time.sleep(seconds)
        return len(self.sim.programs_received)


@pytest.fixture
def cell() -> Iterator[Cell]:
    with Cell(FAST_SIM, object_width_mm=30.0) as c:
        yield c


def test_a_grasp_on_an_object_succeeds_step_by_step(cell):
    res = GraspExecutor(cell.arm, cell.gripper).execute(_plan())
    assert res.success
    assert list(res.motions) == [s for s in GRASP_STEPS if s not in ("open", "close")]
    assert res.grip_after_close is not None and res.grip_after_close.width_mm == pytest.approx(30)
    assert len(cell.sim.programs_received) == 4
    assert cell.grip_commands() == [(OPEN_MM, 20, 50), (5.0, 40, 50)]  # open, then close
    np.testing.assert_allclose(res.motions["retreat"].final_state.actual_q, HOME, atol=5e-3)


def test_an_empty_close_is_not_a_success_but_the_arm_still_retreats():
    with Cell(FAST_SIM, object_width_mm=None) as c:
        res = GraspExecutor(c.arm, c.gripper).execute(_plan(width_mm=1.0))
        assert not res.success
        assert res.grip_after_close is not None and not res.grip_after_close.grip_detected
        assert len(c.sim.programs_received) == 4


def test_a_protective_stop_ends_the_grasp_at_its_step():
    with Cell(FAST_SIM, object_width_mm=30.0) as c:
        c.sim.when_motion_reaches(0.4, lambda: c.sim.trigger_protective_stop("test"))
        with pytest.raises(ProtectiveStop) as info:
            GraspExecutor(c.arm, c.gripper).execute(_plan())
        assert info.value.step == "pre_grasp"
        assert "grasp stopped at step 'pre_grasp'" in info.value.__notes__
        assert c.programs_after() == 1
        assert c.grip_commands() == [(OPEN_MM, 20, 50)]  # opened, never closed


def test_everything_is_checked_before_anything_moves(cell):
    plan = _plan()
    executor = GraspExecutor(cell.arm, cell.gripper)
    with pytest.raises(LimitViolation, match="force"):
        executor.execute(_plan(grip_force_n=200.0))
    low_lift = plan.lift_pose.copy()
    low_lift[2] = -0.5
    with pytest.raises(LimitViolation, match="workspace"):
        executor.execute(
            GraspPlan(plan.pre_grasp_q, plan.approach_pose, low_lift, plan.retreat_q, 5.0)
        )
    assert cell.sim.programs_received == [] and cell.grip_commands() == []
    # A close "to 0 mm" is clamped to the fully-closed width and an over-wide open to the
    # widest, not refused.
    res = executor.execute(_plan(width_mm=0.0, open_width_mm=100.0))
    assert res.success
    assert cell.grip_commands() == [(OPEN_MM, 20, 50), (1.0, 40, 50)]


def test_a_grasp_needs_a_gripper(cell):
    with pytest.raises(RobotNotReady, match="TwoFG7Client"):
        GraspExecutor(cell.arm, None).execute(_plan())
    assert cell.sim.programs_received == []


def test_a_dry_run_arm_checks_and_returns_scripts_without_the_gripper():
    arm = URController("127.0.0.1", dry_run=True)
    res = GraspExecutor(arm, None).execute(_plan())
    assert not res.success and res.grip_after_close is None
    assert [m.sent for m in res.motions.values()] == [False] * 4
    assert res.motions["approach"].script.startswith("def voa_movel_")


def test_a_cancelled_grasp_commands_nothing_after_the_cancelled_step():
    with Cell(SLOW_SIM, object_width_mm=30.0) as c:

        def cancel_while_moving() -> None:
            deadline = time.monotonic() + 10.0
            while not (c.sim.programs_received and c.sim.state().runtime_state == 2):
                if time.monotonic() > deadline:
                    return  # the test then fails on the missing MotionCancelled
                time.sleep(0.005)
            time.sleep(0.1)
            c.arm.cancel_motion("operator stop")

        t = threading.Thread(target=cancel_while_moving)
        t.start()
        with pytest.raises(MotionCancelled) as info:
            GraspExecutor(c.arm, c.gripper).execute(_plan())
        t.join()
        assert info.value.step == "pre_grasp"
        assert c.programs_after() == 1
        assert c.grip_commands() == [(OPEN_MM, 20, 50)]  # only the opening
        with pytest.raises(MotionCancelled):  # refused before the gripper opens again
            GraspExecutor(c.arm, c.gripper).execute(_plan())
        assert c.grip_commands() == [(OPEN_MM, 20, 50)]


def test_a_limit_violation_at_the_approach_after_motion_is_reported_as_executed(cell):
    """The approach target passes the target checks, but the driver's IK path check refuses
    the movel (beyond the arm's reach) after the gripper opened and the arm reached the
    pre-grasp: the outcome must say that something moved, and where it stopped."""
    plan = _plan()
    far = plan.approach_pose.copy()
    far[:3] = [0.88, 0.0, 0.3]  # inside the workspace box, outside the UR5e's reach
    plan = GraspPlan(plan.pre_grasp_q, far, plan.lift_pose, plan.retreat_q, 5.0)
    with pytest.raises(LimitViolation) as info:
        GraspExecutor(cell.arm, cell.gripper).execute(plan)
    exc = info.value
    assert exc.step == "approach"
    assert exc.steps_completed == ("open", "pre_grasp")
    assert exc.commands_sent == 2  # the open command and the pre-grasp program
    assert cell.programs_after() == 1 and cell.grip_commands() == [(OPEN_MM, 20, 50)]
    report = grasp_report(error=exc)
    assert report.executed and not report.success
    assert report.failed_step == "approach" and report.commands_sent == 2
    assert report.reason.startswith("approach: LimitViolation: ")
    assert report.steps_completed == ("open", "pre_grasp")


def test_a_refused_plan_names_its_step_and_sent_nothing(cell):
    plan = _plan()
    low_lift = plan.lift_pose.copy()
    low_lift[2] = -0.5
    with pytest.raises(LimitViolation) as info:
        GraspExecutor(cell.arm, cell.gripper).execute(
            GraspPlan(plan.pre_grasp_q, plan.approach_pose, low_lift, plan.retreat_q, 5.0)
        )
    report = grasp_report(error=info.value)
    assert not report.executed and report.commands_sent == 0
    assert report.failed_step == "lift" and report.steps_completed == ()
    assert cell.sim.programs_received == [] and cell.grip_commands() == []


def test_the_report_of_a_grasp_run_through(cell):
    report = grasp_report(result=GraspExecutor(cell.arm, cell.gripper).execute(_plan()))
    assert report.executed and report.success and report.failed_step == "" == report.reason
    assert report.steps_completed == GRASP_STEPS and report.commands_sent == 6


def test_the_report_of_an_empty_close():
    with Cell(FAST_SIM, object_width_mm=None) as c:
        report = grasp_report(result=GraspExecutor(c.arm, c.gripper).execute(_plan(width_mm=1.0)))
    assert report.executed and not report.success
    assert (report.failed_step, report.reason) == ("close", "no_grip_detected")


def test_a_protective_stop_mid_pre_grasp_was_executed():
    with Cell(FAST_SIM, object_width_mm=30.0) as c:
        c.sim.when_motion_reaches(0.4, lambda: c.sim.trigger_protective_stop("test"))
        with pytest.raises(ProtectiveStop) as info:
            GraspExecutor(c.arm, c.gripper).execute(_plan())
    report = grasp_report(error=info.value)
    assert report.executed and report.failed_step == "pre_grasp"
    assert report.commands_sent == 2 and report.steps_completed == ("open",)


def test_a_dry_run_sends_nothing():
    arm = URController("127.0.0.1", dry_run=True)
    report = grasp_report(result=GraspExecutor(arm, None).execute(_plan()))
    assert not report.executed and report.commands_sent == 0
    assert report.steps_completed == ("pre_grasp", "approach", "lift", "retreat")


def test_a_grasp_wider_than_the_gripper_is_refused_not_capped(cell):
    """#26 finding 9: 27 % of the shipped mug's grasps (made for the 2F-85) are wider than the
    2FG7's 39 mm; the executor used to cap the opening at 39 mm and land the fingers on the
    object. Now the grasp is refused at the ``open`` step and nothing is sent."""
    hi = (
        cell.gripper.model.max_width_mm
        if cell.gripper.model
        else cell.gripper.connect().max_width_mm
    )
    with pytest.raises(LimitViolation, match="exceeds the gripper's maximum") as info:
        GraspExecutor(cell.arm, cell.gripper).execute(
            _plan(width_mm=hi - 1.0, object_width_mm=hi + 5.0)
        )
    report = grasp_report(error=info.value)
    assert not report.executed and report.commands_sent == 0 and report.failed_step == "open"
    assert cell.sim.programs_received == [] and cell.grip_commands() == []
    # Within the range the grasp runs as before.
    result = GraspExecutor(cell.arm, cell.gripper).execute(_plan(object_width_mm=hi - 10.0))
    assert result.steps_completed == GRASP_STEPS
