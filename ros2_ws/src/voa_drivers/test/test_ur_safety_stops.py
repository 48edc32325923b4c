"""E-stops (robot and system), safeguard stops and power-off (#22 part 2, item 2): the simulated
controller reports them as a UR e-Series does on RTDE (safety_mode, safety_status_bits,
robot_mode) and on the dashboard (``safetystatus``, ``robotmode``); the driver sends no motion
and its error names the state and the operator's step, before a motion and during one."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pytest

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_drivers.errors import MotionAborted, RobotNotReady, SafetyStop
from voa_drivers.ur import DashboardClient, MotionTimeouts, URController
from voa_drivers.ur.dashboard import DashboardSafetyStatus
from voa_drivers.ur.rtde import RobotMode, SafetyMode, SafetyStatusBit
from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

pytestmark = pytest.mark.timeout(60)
HOME = np.array(UR5E_HOME_Q)
FAST = MotionTimeouts(stale=1.0, start=1.5, reconnect=1.5)
RESEND_WATCH_S = 0.3


def _sim(realtime_factor: float = 8.0) -> SimulatedURController:
    return SimulatedURController(
        KinematicArmBackend(HOME), script_port=0, rtde_port=0, dashboard_port=0, dt=0.008,
        realtime_factor=realtime_factor,
    )  # fmt: skip


def _controller(sim: SimulatedURController) -> URController:
    return URController(
        "127.0.0.1", rtde_port=sim.rtde_port, script_port=sim.script_port,
        dashboard_port=sim.dashboard_port, timeouts=FAST, clock_drift=1.0,
    )  # fmt: skip


#: (name, inject, RTDE safety_mode, robot_mode, safety status bits set, dashboard safetystatus,
#: robotmode, exc.stop, operator-step pattern)
STOPS: list[tuple[str, Callable[[SimulatedURController], object], int, int, set[int], str, str,
                  str, str]] = [  # fmt: skip
    (
        "robot e-stop", lambda s: s.emergency_stop("robot"), SafetyMode.ROBOT_EMERGENCY_STOP,
        RobotMode.POWER_OFF,
        {SafetyStatusBit.ROBOT_EMERGENCY_STOPPED, SafetyStatusBit.EMERGENCY_STOPPED},
        "ROBOT_EMERGENCY_STOP", "POWER_OFF", "robot_emergency_stop",
        r"robot emergency stop .*: release the e-stop, then power on and brake release in "
        r"PolyScope",
    ),
    (
        "system e-stop", lambda s: s.emergency_stop("system"), SafetyMode.SYSTEM_EMERGENCY_STOP,
        RobotMode.POWER_OFF,
        {SafetyStatusBit.SYSTEM_EMERGENCY_STOPPED, SafetyStatusBit.EMERGENCY_STOPPED},
        "SYSTEM_EMERGENCY_STOP", "POWER_OFF", "system_emergency_stop",
        r"system emergency stop .*: release the e-stop, then power on and brake release",
    ),
    (
        "safeguard stop", lambda s: s.safeguard_stop(), SafetyMode.SAFEGUARD_STOP,
        RobotMode.RUNNING, {SafetyStatusBit.SAFEGUARD_STOPPED}, "SAFEGUARD_STOP", "RUNNING",
        "safeguard_stop", r"safeguard stop .*: clear and close the safeguard, reset it",
    ),
    (
        "power off", lambda s: s.power_off(), SafetyMode.NORMAL, RobotMode.POWER_OFF, set(),
        "NORMAL", "POWER_OFF", "power_off",
        r"powered off\): power on and brake release in PolyScope",
    ),
]  # fmt: skip
IDS = [s[0] for s in STOPS]


def _wait_state(ur: URController, cond: Callable[[object], bool], timeout: float = 3.0):
    deadline = time.monotonic() + timeout
    while True:
        st = ur.rtde.read_latest(0.2)
        if st is not None and cond(st):
            return st
        assert time.monotonic() < deadline, "state never showed"


@pytest.mark.parametrize(
    ("name", "inject", "safety", "robot", "bits", "dash_safety", "dash_robot", "kind", "step"),
    STOPS,
    ids=IDS,
)
def test_a_stop_is_reported_as_urs_and_refuses_every_motion(
    name, inject, safety, robot, bits, dash_safety, dash_robot, kind, step
):
    with _sim() as sim, _controller(sim) as ur:
        inject(sim)
        st = _wait_state(ur, lambda s: s.safety_mode == safety and s.robot_mode == robot)
        for bit in SafetyStatusBit:
            assert bool(st.safety_status_bits >> bit & 1) == (
                bit in bits or (bit == SafetyStatusBit.NORMAL_MODE and safety == 1)
                or (bit == SafetyStatusBit.STOPPED_DUE_TO_SAFETY and bool(bits))
            ), bit.name  # fmt: skip
        assert bool(st.robot_status_bits & 1) == (robot >= RobotMode.POWER_ON)  # power on bit
        with DashboardClient("127.0.0.1", sim.dashboard_port) as dash:
            assert dash.safetystatus() == DashboardSafetyStatus(dash_safety)
            assert dash.robotmode() == dash_robot
        before = len(sim.programs_received)
        for motion in (lambda: ur.movej(HOME + 0.1), lambda: ur.movel(st.actual_tcp_pose),
                       ur.check_ready):  # fmt: skip
            with pytest.raises(RobotNotReady, match=step) as info:
                motion()
            assert info.value.stop == kind
            assert "nothing was sent" in str(info.value)
            assert info.value.operator_step and info.value.operator_step in str(info.value)
        assert len(sim.programs_received) == before and ur.programs_sent == 0


@pytest.mark.parametrize(
    ("name", "inject", "safety", "robot", "bits", "dash_safety", "dash_robot", "kind", "step"),
    STOPS,
    ids=IDS,
)
def test_a_stop_during_a_motion_names_the_state_and_sends_nothing_more(
    name, inject, safety, robot, bits, dash_safety, dash_robot, kind, step
):
    with _sim() as sim:
        sim.when_motion_reaches(0.3, lambda: inject(sim))
        with _controller(sim) as ur:
            # A power-off alone leaves the safety mode NORMAL: the robot mode says it.
            expected = MotionAborted if kind == "power_off" else SafetyStop
            with pytest.raises(expected, match=step) as info:
                ur.movej(HOME + 0.3)
            assert info.value.stop == kind and info.value.operator_step
            time.sleep(RESEND_WATCH_S)
            assert len(sim.programs_received) == 1  # the motion only, never resent
            with pytest.raises(RobotNotReady, match=step):
                ur.movej(HOME)
            assert len(sim.programs_received) == 1


def test_after_an_e_stop_the_operator_steps_bring_the_arm_back():
    with _sim() as sim, _controller(sim) as ur:
        sim.emergency_stop("robot")
        _wait_state(ur, lambda s: s.safety_mode == SafetyMode.ROBOT_EMERGENCY_STOP)
        with DashboardClient("127.0.0.1", sim.dashboard_port) as dash:
            dash._command("power on")
            dash._command("brake release")
            assert dash.robotmode() == "POWER_OFF"  # nothing powers on while it is pressed
            with pytest.raises(RobotNotReady, match="release the e-stop"):
                ur.movej(HOME + 0.1)
            sim.release_emergency_stop()
            assert dash.safetystatus() == DashboardSafetyStatus.NORMAL
            with pytest.raises(RobotNotReady, match=r"powered off\): power on and brake release"):
                ur.movej(HOME + 0.1)
            dash._command("power on")
            assert dash.robotmode() == "IDLE"
            with pytest.raises(RobotNotReady, match=r"brakes engaged\): brake release"):
                ur.movej(HOME + 0.1)
            dash._command("stop")  # the paused program of before is not resumed
            dash._command("brake release")
        assert ur.movej(HOME + 0.1).sent


def test_a_reset_safeguard_lets_the_arm_move_again():
    with _sim() as sim, _controller(sim) as ur:
        sim.safeguard_stop()
        _wait_state(ur, lambda s: s.safety_mode == SafetyMode.SAFEGUARD_STOP)
        with pytest.raises(RobotNotReady, match="safeguard stop"):
            ur.movej(HOME + 0.1)
        sim.reset_safeguard()
        _wait_state(ur, lambda s: s.safety_mode == SafetyMode.NORMAL)
        assert ur.movej(HOME + 0.1).sent
