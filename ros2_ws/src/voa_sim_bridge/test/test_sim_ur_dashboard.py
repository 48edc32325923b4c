"""Dashboard server replies and the protective stop of the simulated UR controller."""

from __future__ import annotations

import socket
import sys
import threading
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
    KinematicArmBackend,
    RuntimeState,
    SafetyMode,
    SimulatedURController,
)
from voa_sim_bridge.ur_controller.state import UNLOCK_REFUSED

pytestmark = pytest.mark.timeout(60)

TIMEOUT_REPLY = 5.0
TIMEOUT_MOTION = 10.0
# Long enough that the "too early" unlock, sent right after the stop is seen, stays too early
# on a loaded machine; the sleeps that wait it out scale with it.
UNLOCK_DELAY = 2.0
Q_HOME = np.array(UR5E_HOME_Q)
Q_INTO_TABLE = np.array([0.0, -0.6, 2.0, -1.5708, -1.5708, 0.0])  # wrist and tool below z = 0
Q_SAFE = np.array([0.3, -1.4, 1.4, -1.5708, -1.5708, 0.0])


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.9f}" for x in v) + "]"


class Dashboard:
    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT_REPLY)
        self.file = self.sock.makefile("rb")
        self.banner = self.readline()

    def readline(self) -> str:
        line = self.file.readline()
        assert line.endswith(b"\n"), f"no reply line (got {line!r})"
        return line.decode().rstrip("\n")

    def cmd(self, text: str) -> str:
        self.sock.sendall((text + "\n").encode())
        return self.readline()

    def close(self) -> None:
        self.file.close()
        self.sock.close()


@pytest.fixture
def controller():
    ctl = SimulatedURController(
        KinematicArmBackend(Q_HOME),
        script_port=0,
        rtde_port=None,
        dashboard_port=0,
        unlock_delay=UNLOCK_DELAY,
    )
    ctl.start()
    yield ctl
    ctl.stop()
    alive = [t.name for t in threading.enumerate() if t.name.startswith("ur-")]
    assert not alive, f"threads left after stop(): {alive}"


@pytest.fixture
def dash(controller):
    d = Dashboard(controller.dashboard_port)
    yield d
    d.close()


def _send(ctl: SimulatedURController, text: str) -> None:
    with socket.create_connection(("127.0.0.1", ctl.script_port), timeout=TIMEOUT_REPLY) as s:
        s.sendall(text.encode())


def test_banner_and_status_queries(dash):
    assert dash.banner == "Connected: Universal Robots Dashboard Server"
    assert dash.cmd("robotmode") == "Robotmode: RUNNING"
    assert dash.cmd("safetystatus") == "Safetystatus: NORMAL"
    assert dash.cmd("safetymode") == "Safetymode: NORMAL"
    assert dash.cmd("programState") == "STOPPED <unnamed>"
    assert dash.cmd("running") == "Program running: false"
    assert dash.cmd("is in remote control") == "true"
    assert dash.cmd("get robot model") == "UR5"
    assert dash.cmd("version") == "5.15.2.0"
    assert dash.cmd("close safety popup") == "closing safety popup"
    assert dash.cmd("close popup") == "closing popup"
    assert dash.cmd("popup hello") == "showing popup"
    assert dash.cmd("addToLog  hi there") == "Added log message"
    assert dash.cmd("get loaded program") == "No program loaded"
    assert dash.cmd("load /programs/x.urp") == "File not found: /programs/x.urp"
    assert dash.cmd("ROBOTMODE") == "Robotmode: RUNNING"  # case-insensitive


def test_unknown_command(dash):
    assert dash.cmd("make coffee") == "could not understand: 'make coffee'"


def test_play_pause_stop_without_program(dash):
    assert dash.cmd("play") == "Failed to execute: play"
    assert dash.cmd("pause") == "Failed to execute: pause"
    assert dash.cmd("stop") == "Stopped"


def test_program_state_pause_play_stop(controller, dash):
    far = Q_HOME + np.array([1.2, 0, 0, 0, 0, 0])
    _send(controller, f"def wave():\n  movej({_fmt(far)}, a=0.5, v=0.2)\nend\n")
    controller.wait_until(
        lambda s: s.runtime_state == RuntimeState.PLAYING, TIMEOUT_MOTION, "program start"
    )
    assert dash.cmd("programState") == "PLAYING wave"
    assert dash.cmd("running") == "Program running: true"
    assert dash.cmd("pause") == "Pausing program"
    assert dash.cmd("programState") == "PAUSED wave"
    assert dash.cmd("play") == "Starting program"
    assert dash.cmd("programState") == "PLAYING wave"
    assert dash.cmd("stop") == "Stopped"
    assert dash.cmd("programState") == "STOPPED wave"
    q = controller.state().actual_q
    time.sleep(0.1)
    np.testing.assert_allclose(controller.state().actual_q, q, atol=0)  # stopped means still


def test_power_cycle(dash):
    assert dash.cmd("power off") == "Powering off"
    assert dash.cmd("robotmode") == "Robotmode: POWER_OFF"
    assert dash.cmd("power on") == "Powering on"
    assert dash.cmd("robotmode") == "Robotmode: IDLE"
    assert dash.cmd("brake release") == "Brake releasing"
    assert dash.cmd("robotmode") == "Robotmode: RUNNING"


def test_quit_closes_connection(controller):
    d = Dashboard(controller.dashboard_port)
    try:
        assert d.cmd("quit") == "Disconnected"
        assert d.file.readline() == b""
    finally:
        d.close()


def test_protective_stop_on_table_collision(controller, dash):
    z_tool = (kin.forward_kinematics(Q_INTO_TABLE))[2, 3]
    assert z_tool < 0.0  # precondition: the target is inside the table
    _send(
        controller,
        f"def crash():\n  movej({_fmt(Q_INTO_TABLE)}, a=3.0, v=1.5)\n"
        '  textmsg("after crash")\nend\n',
    )
    state = controller.wait_until(
        lambda s: s.safety_mode == SafetyMode.PROTECTIVE_STOP, TIMEOUT_MOTION, "protective stop"
    )
    assert dash.cmd("unlock protective stop") == UNLOCK_REFUSED  # too early
    assert state.runtime_state == RuntimeState.PAUSED
    assert state.safety_status_bits & (1 << 2)
    assert "table" in controller.protective_stop_reason
    assert any("Protective Stop" in e.text for e in controller.log_messages())
    # the arm halted above the table, short of the target
    pts, _ = controller.arm.checked_points(state.actual_q)
    assert pts[:, 2].min() >= 0.0
    assert np.abs(state.actual_q - Q_INTO_TABLE).max() > 0.05
    assert dash.cmd("safetystatus") == "Safetystatus: PROTECTIVE_STOP"
    assert dash.cmd("programState") == "PAUSED crash"
    assert dash.cmd("play") == "Failed to execute: play"
    time.sleep(UNLOCK_DELAY + 0.1)
    assert dash.cmd("unlock protective stop") == "Protective stop releasing"
    assert dash.cmd("safetystatus") == "Safetystatus: NORMAL"
    assert dash.cmd("programState") == "PAUSED crash"  # unlocking does not resume
    # resuming drives into the table again: a second protective stop, still no textmsg
    assert dash.cmd("play") == "Starting program"
    controller.wait_until(
        lambda s: s.safety_mode == SafetyMode.PROTECTIVE_STOP,
        TIMEOUT_MOTION,
        "second protective stop",
    )
    assert not any("after crash" in e.text for e in controller.log_messages())
    time.sleep(UNLOCK_DELAY + 0.1)
    assert dash.cmd("unlock protective stop") == "Protective stop releasing"
    assert dash.cmd("stop") == "Stopped"
    # a safe program runs normally afterwards
    _send(controller, f"def away():\n  movej({_fmt(Q_SAFE)}, a=3.0, v=1.5)\nend\n")
    controller.wait_until(
        lambda s: s.runtime_state == RuntimeState.PLAYING, TIMEOUT_MOTION, "program start"
    )
    controller.wait_program_finished(TIMEOUT_MOTION)
    np.testing.assert_allclose(controller.state().actual_q, Q_SAFE, atol=1e-9)


def test_joint_limit_protective_stop():
    limits = np.array([[-2 * np.pi, 2 * np.pi]] * 6)
    limits[0] = [-1.0, 1.0]
    arm = KinematicArmBackend(Q_HOME, joint_limits=limits)
    with SimulatedURController(arm, script_port=0, rtde_port=None, dashboard_port=None) as ctl:
        target = Q_HOME + np.array([1.5, 0, 0, 0, 0, 0])
        _send(ctl, f"def far():\n  movej({_fmt(target)}, a=5.0, v=2.0)\nend\n")
        state = ctl.wait_until(
            lambda s: s.safety_mode == SafetyMode.PROTECTIVE_STOP,
            TIMEOUT_MOTION,
            "joint-limit protective stop",
        )
        assert "Joint limit" in ctl.protective_stop_reason
        assert state.actual_q[0] <= 1.0


def test_program_refused_during_protective_stop(controller, dash):
    controller.trigger_protective_stop("test stop")
    _send(controller, f"def go():\n  movej({_fmt(Q_SAFE)}, a=3.0, v=1.5)\nend\n")
    deadline = time.monotonic() + TIMEOUT_REPLY
    while not any("Cannot start program 'go'" in e.text for e in controller.log_messages()):
        assert time.monotonic() < deadline, "the refusal was never logged"
        time.sleep(0.01)
    assert dash.cmd("programState") == "STOPPED <unnamed>"
    assert dash.cmd("play") == "Failed to execute: play"
    np.testing.assert_allclose(controller.state().actual_q, Q_HOME, atol=0)
