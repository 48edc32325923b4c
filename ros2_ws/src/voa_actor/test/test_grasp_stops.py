"""A grasp against a stopped arm (#22 part 2, item 2): e-stop (robot, system), safeguard stop,
power off. Nothing is commanded, not even the gripper; the GraspOutcome's reason names the
stop and the operator's step is logged on its own line."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest
from rclpy.clock import Clock, ClockType

from voa_actor.actor_node import ActorNode
from voa_actor.grasp_execution import GraspExecutor, GraspPlan, GraspReport, grasp_report
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_core.ur5e_kinematics import (
    forward_kinematics,
    matrix_to_pose_vector,
    pose_vector_to_matrix,
)
from voa_drivers.errors import MotionAborted, RobotNotReady, SafetyStop
from voa_drivers.twofg7 import TwoFG7Client
from voa_drivers.ur import MotionTimeouts, SafetyLimits, URController
from voa_sim_bridge.twofg7_server import SimulatedTwoFG7
from voa_sim_bridge.ur_controller import (
    KinematicArmBackend,
    KinematicGripperBackend,
    SimulatedURController,
)

pytestmark = pytest.mark.timeout(60)
HOME = np.array(UR5E_HOME_Q)

STOPS = {
    "robot_emergency_stop": (lambda s: s.emergency_stop("robot"), "release the e-stop, then "
                             "power on and brake release in PolyScope"),
    "system_emergency_stop": (lambda s: s.emergency_stop("system"), "release the e-stop, then "
                              "power on and brake release in PolyScope"),
    "safeguard_stop": (lambda s: s.safeguard_stop(), "clear and close the safeguard, reset it"),
    "power_off": (lambda s: s.power_off(), "power on and brake release in PolyScope"),
}  # fmt: skip


def _plan() -> GraspPlan:
    pre = HOME + np.array([0.2, 0.1, 0.1, -0.1, 0.0, 0.0])
    tcp = pose_vector_to_matrix(SafetyLimits().tcp_offset)
    at_pre = matrix_to_pose_vector(forward_kinematics(pre) @ tcp)
    approach, lift = at_pre.copy(), at_pre.copy()
    approach[2] -= 0.05
    lift[2] += 0.03
    return GraspPlan(pre, approach, lift, HOME, grip_width_mm=5.0)


@pytest.fixture
def cell():
    sim = SimulatedURController(
        KinematicArmBackend(HOME), script_port=0, rtde_port=0, dashboard_port=0, dt=0.008,
        realtime_factor=8.0,
    )  # fmt: skip
    grip = SimulatedTwoFG7(KinematicGripperBackend(object_width=0.03), port=0)
    with sim, grip:
        arm = URController(
            "127.0.0.1", rtde_port=sim.rtde_port, script_port=sim.script_port,
            dashboard_port=sim.dashboard_port, clock_drift=1.0,
            timeouts=MotionTimeouts(stale=1.0, start=1.5, reconnect=1.5),
        )  # fmt: skip
        gripper = TwoFG7Client("127.0.0.1", grip.port)
        with arm, gripper:
            yield SimpleNamespace(sim=sim, grip=grip, arm=arm, gripper=gripper)


def _gripper_moves(cell) -> list[str]:
    return [n for n, _ in list(cell.grip.calls) if n.startswith("twofg_grip")]


@pytest.mark.parametrize("kind", list(STOPS))
def test_a_grasp_on_a_stopped_arm_commands_nothing_and_names_the_stop(cell, kind):
    inject, step = STOPS[kind]
    inject(cell.sim)
    time.sleep(0.1)
    with pytest.raises(RobotNotReady) as info:
        GraspExecutor(cell.arm, cell.gripper).execute(_plan())
    assert _gripper_moves(cell) == [] and cell.sim.programs_received == []
    report = grasp_report(error=info.value)
    assert not report.executed and report.commands_sent == 0 and report.failed_step == "open"
    assert report.reason.startswith(f"open: {kind}: RobotNotReady: ")
    assert step in report.reason and step in report.operator_step


@pytest.mark.parametrize("kind", ["robot_emergency_stop", "safeguard_stop", "power_off"])
def test_a_stop_during_the_pre_grasp_names_the_stop(cell, kind):
    inject, step = STOPS[kind]
    cell.sim.when_motion_reaches(0.3, lambda: inject(cell.sim))
    with pytest.raises((SafetyStop, MotionAborted)) as info:
        GraspExecutor(cell.arm, cell.gripper).execute(_plan())
    report = grasp_report(error=info.value)
    assert report.executed and report.failed_step == "pre_grasp"
    assert report.reason.startswith(f"pre_grasp: {kind}: ")
    assert step in report.operator_step
    assert len(cell.sim.programs_received) == 1  # nothing after the stop


class _Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, m: str) -> None:
        self.lines.append(("info", m))

    def error(self, m: str) -> None:
        self.lines.append(("error", m))


def test_the_actor_logs_the_operator_step_and_publishes_the_reason():
    """ActorNode._grasp on a stand-in node: the outcome's reason and the operator's line."""
    step = "release the e-stop, then power on and brake release in PolyScope"
    reason = f"open: robot_emergency_stop: RobotNotReady: robot emergency stop: {step}"
    log, published = _Log(), []
    node = SimpleNamespace(
        belief=SimpleNamespace(choose_grasp=lambda: (3, 0.8), belief=np.array([1.0])),
        model=SimpleNamespace(object_id="mug"),
        _attempt=lambda ep, g: GraspReport(False, False, "open", reason, (), 0, step),
        pub_outcome=SimpleNamespace(publish=published.append),
        get_clock=lambda: Clock(clock_type=ClockType.SYSTEM_TIME),
        get_logger=lambda: log,
    )
    ActorNode._grasp(node, SimpleNamespace(episode_id="ep-1"), False, 0)
    assert published[0].reason == reason and not published[0].executed
    assert ("error", f"episode ep-1: operator: {step}") in log.lines
