"""URController against the simulated controller (voa_sim_bridge) on loopback sockets.

Faults are injected into the simulator part-way through a motion. Each fault must end in a
clear exception and no further motion program: the simulator records every program it receives,
and the tests assert the count after the fault (also a little later, so a late resend would be
caught). Motions run faster than commanded (``realtime_factor``) to keep the tests short.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_drivers.ur import (
    ConnectionLost,
    LimitViolation,
    MotionAborted,
    MotionCancelled,
    MotionTimeout,
    MotionTimeouts,
    ProtectiveStop,
    ProtocolError,
    RobotNotReady,
    SafetyLimits,
    SafetyStop,
    URController,
)
from voa_drivers.ur.motion import RTDE_WATCH_PERIOD_S, estimate_duration
from voa_drivers.ur.rtde import MAX_CLOCK_DRIFT
from voa_drivers.ur.script_sender import LINGER_S
from voa_sim_bridge.twofg7_server import SimulatedTwoFG7
from voa_sim_bridge.ur_controller import (
    KinematicArmBackend,
    KinematicGripperBackend,
    SafetyMode,
    SimulatedURController,
)

pytestmark = pytest.mark.timeout(60)


HOME = np.array(UR5E_HOME_Q)
#: Seconds to keep watching for a late (forbidden) resend after a fault.
RESEND_WATCH_S = 0.3
FAST = MotionTimeouts(stale=1.0, start=1.5, reconnect=1.5)
#: Simulated seconds per wall second: motions take an eighth of their commanded time.
QUICK = 8.0
#: Simulation step (s): 125 Hz, the RTDE rate the driver asks for; finer steps cannot keep
#: ahead of the wall clock at QUICK on a loaded machine.
SIM_DT = 0.008
#: Real time, for faults of the connections: the motion is still running when they fire.
REAL_TIME = 1.0
#: A 0.3-rad movej at the driver's default speed takes 4.4 s: cancelled part-way.
SLOW = 0.25
#: Fraction of the first motion's duration at which a fault fires.
FAULT_AT = 0.4
#: Wall seconds a lagging simulation clock may make up at full speed (SimulatedURController).
CLOCK_CATCH_UP_S = 0.1


@pytest.fixture(autouse=True)
def _no_thread_leak():
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        extra = [t for t in threading.enumerate() if t not in before and t.is_alive()]
        if not extra:
            return
        time.sleep(0.05)
    pytest.fail(f"threads leaked: {extra}")


def _sim(realtime_factor: float = QUICK, **kw) -> SimulatedURController:
    """A simulated UR5e at HOME, every server on an ephemeral port."""
    return SimulatedURController(
        KinematicArmBackend(HOME),
        script_port=0,
        rtde_port=0,
        dashboard_port=0,
        dt=SIM_DT,
        realtime_factor=realtime_factor,
        **kw,
    )


def _sim_at_fault(fault: Callable[[SimulatedURController], object], **kw) -> SimulatedURController:
    """A simulator that runs ``fault(sim)`` when its first motion is FAULT_AT done."""
    sim = _sim(**kw)
    sim.when_motion_reaches(FAULT_AT, lambda: fault(sim))
    return sim


def _gripper(object_width_mm: float | None = 30.0) -> SimulatedTwoFG7:
    """A simulated 2FG7 (open, 39 mm) with an object of that width between its fingers."""
    width = None if object_width_mm is None else object_width_mm / 1000.0
    return SimulatedTwoFG7(KinematicGripperBackend(object_width=width), port=0)


def _grip_calls(grip: SimulatedTwoFG7) -> list[tuple]:
    """Received XML-RPC calls as ``(method, *args)``."""
    return [(name, *args) for name, args in list(grip.calls)]


def _controller(sim: SimulatedURController, **kw) -> URController:
    kw.setdefault("timeouts", FAST)
    kw.setdefault("dashboard_port", sim.dashboard_port)
    # A simulation slower than real time is a controller clock falling behind the wall clock:
    # the driver must be told, or every state would look older than it is.
    kw.setdefault("clock_drift", max(MAX_CLOCK_DRIFT, 1.0 - sim.realtime_factor))
    return URController("127.0.0.1", rtde_port=sim.rtde_port, script_port=sim.script_port, **kw)


def _dashboard_commands(sim: SimulatedURController) -> list[str]:
    assert sim.dashboard_server is not None
    return sim.dashboard_server.commands_received


def _assert_no_resend(sim: SimulatedURController, expected: int) -> None:
    time.sleep(RESEND_WATCH_S)
    assert len(sim.programs_received) == expected, sim.programs_received


def test_movej_and_movel_reach_targets_and_report_states():
    with _sim() as sim, _controller(sim, done_register=24) as ur:
        res = ur.movej(HOME + 0.1)
        assert res.sent and res.kind == "movej"
        np.testing.assert_allclose(res.final_state.actual_q, HOME + 0.1, atol=5e-3)
        assert res.final_state.fields["output_int_register_24"] == 1
        target = res.final_state.actual_tcp_pose.copy()
        target[2] -= 0.04
        res2 = ur.movel(target)
        np.testing.assert_allclose(res2.final_state.actual_tcp_pose[:3], target[:3], atol=2e-3)
        assert len(sim.programs_received) == 2
        assert sim.programs_received[0].startswith("def voa_movej_1():\n")
        assert "write_output_integer_register(24, 1)" in sim.programs_received[0]
        assert sim.programs_received[1].rstrip().endswith("end")
        # The recipe asked for the default fields plus the done register.
        assert sim.rtde_server.output_setups[0][1][-1] == "output_int_register_24"
        assert _dashboard_commands(sim) == []


def test_completion_token_continues_from_the_register_value():
    with _sim() as sim:
        sim.write_register("output_int_register_24", 41)  # left by an earlier session
        with _controller(sim, done_register=24) as ur:
            res = ur.movej(HOME + 0.1)
        assert "write_output_integer_register(24, 42)" in sim.programs_received[0]
        assert res.final_state.fields["output_int_register_24"] == 42


def test_waits_for_the_program_to_end_after_reaching_the_target():
    # The program plays on 0.3 s (wall) after the sender's linger, in which the motion ends
    # (the simulator keeps the script connection open, as the controller does), plus what the
    # simulation clock may catch up after a lag.
    linger = (0.3 + LINGER_S + CLOCK_CATCH_UP_S) * QUICK
    with _sim(program_end_delay=linger) as sim, _controller(sim) as ur:
        res = ur.movej(HOME + 0.1)
        assert res.final_state.runtime_state == 1  # STOPPED, not still PLAYING
        assert res.duration_s >= 0.3
        ur.movej(HOME)  # the next motion is not refused as "another program is running"
        assert len(sim.programs_received) == 2


def test_move_to_the_current_position_waits_for_the_program():
    with _sim(program_end_delay=0.2 * QUICK) as sim, _controller(sim) as ur:
        ur.movej(HOME)  # already there: must still not return while the program runs
        ur.movej(HOME + 0.05)
        assert len(sim.programs_received) == 2


def test_a_timed_out_program_is_stopped_without_a_dashboard_too():
    with _sim_at_fault(SimulatedURController.stall_motion) as sim:
        with _controller(sim, dashboard_port=None) as ur:
            with pytest.raises(MotionTimeout):
                ur.movej(HOME + 0.3, timeout=0.5)
            # No dashboard: the stalled program is replaced by a stopj, never left running.
            _wait_for_programs(sim, 2)
            programs = sim.programs_received
            assert len(programs) == 2 and "stopj(" in programs[1] and "movej" not in programs[1]
            deadline = time.monotonic() + 2.0
            while ur.state().runtime_state == 2 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert ur.state().runtime_state == 1
        _assert_no_resend(sim, 2)


def test_running_program_is_never_replaced_blindly():
    """A program this driver did not start (here: another client's slow move) is running:
    the next motion is refused, nothing is sent."""
    with _sim(SLOW) as sim:
        with _controller(sim, dashboard_port=None) as other, _controller(sim) as ur:
            mover = threading.Thread(target=other.movej, args=(HOME + 0.3,))
            mover.start()
            try:
                deadline = time.monotonic() + 3.0
                while ur.state().runtime_state != 2 and time.monotonic() < deadline:
                    time.sleep(0.02)
                assert ur.state().runtime_state == 2
                with pytest.raises(RobotNotReady, match="another program is running"):
                    ur.movej(HOME)
                assert len(sim.programs_received) == 1
            finally:
                mover.join(timeout=20.0)
        _assert_no_resend(sim, 1)


def test_dry_run_returns_script_without_connecting():
    printed: list[str] = []
    ur = URController(
        "127.0.0.1", rtde_port=1, script_port=1, dry_run=True, dry_run_output=printed.append
    )
    with ur:
        res = ur.movej(HOME)
        assert not res.sent and res.final_state is None
        assert "movej([0.0, -1.57080000" in res.script
        assert printed == [res.script]
        pose = [0.3, -0.2, 0.3, 0.0, 3.14, 0.0]
        assert "movel(p[0.30000000, -0.20000000" in ur.movel(pose).script


def test_limits_checked_before_anything_is_sent():
    limits = SafetyLimits(workspace_min=[-0.9, -0.9, 0.2], workspace_max=[0.9, 0.9, 1.2])
    with _sim() as sim, _controller(sim, limits=limits) as ur:
        with pytest.raises(LimitViolation, match="speed"):
            ur.movej(HOME, speed=limits.max_joint_speed * 2)
        with pytest.raises(LimitViolation, match="workspace"):
            ur.movel([0.4, 0.1, 0.05, 0.0, 3.14, 0.0])
        with pytest.raises(LimitViolation, match="joint 0"):
            ur.movej([7.0, -1.57, 1.57, -1.57, -1.57, 0.0])
        with pytest.raises(LimitViolation, match="finite"):
            ur.movej([np.nan, -1.57, 1.57, -1.57, -1.57, 0.0])
        with pytest.raises(LimitViolation, match="unreachable"):
            ur.movel([0.0, 0.0, 1.15, 0.0, 0.0, 0.0])
        assert sim.programs_received == []


def _protective_stop(sim: SimulatedURController) -> None:
    sim.trigger_protective_stop("injected by the test")


def test_protective_stop_mid_motion_raises_and_sends_nothing_more():
    with _sim_at_fault(_protective_stop) as sim, _controller(sim) as ur:
        with pytest.raises(ProtectiveStop, match="protective stop") as info:
            ur.movej(HOME + 0.3)
        assert info.value.safety_mode == 3
        _assert_no_resend(sim, 1)
        assert _dashboard_commands(sim) == ["stop"]
        # Still protectively stopped: the next motion is refused before sending.
        with pytest.raises(RobotNotReady, match="protective stop"):
            ur.movej(HOME)
        assert len(sim.programs_received) == 1


def _reduced_mode(sim: SimulatedURController) -> None:
    sim.set_safety_mode(SafetyMode.REDUCED)


def test_any_safety_mode_change_aborts():
    with _sim_at_fault(_reduced_mode) as sim, _controller(sim) as ur:
        with pytest.raises(SafetyStop, match="safety mode changed") as info:
            ur.movej(HOME + 0.3)
        assert not isinstance(info.value, ProtectiveStop)
        assert info.value.safety_mode == 2
        _assert_no_resend(sim, 1)


def test_target_never_reached_times_out():
    with _sim_at_fault(SimulatedURController.stall_motion) as sim, _controller(sim) as ur:
        t0 = time.monotonic()
        with pytest.raises(MotionTimeout, match="target not reached within 0.80 s"):
            ur.movej(HOME + 0.3, timeout=0.8)
        assert 0.8 <= time.monotonic() - t0 < 3.0
        _assert_no_resend(sim, 1)
        assert _dashboard_commands(sim) == ["stop"]


def test_a_controller_slower_than_real_time_is_timed_on_its_own_clock():
    """Soak finding 7: on a loaded machine the simulated controller runs slower than real time,
    so its arm does too, and a motion's timeout passed on the wall clock though the arm had
    not been slow in its own time. The timeout counts controller time now (the smaller of the
    two clocks)."""
    with _sim(0.5) as sim, _controller(sim) as ur:
        ts0 = ur.state().timestamp
        first = ur.movej(HOME + 0.1)
        on_controller = first.final_state.timestamp - ts0
        assert first.duration_s > 1.6 * on_controller  # the clock runs at half speed
        timeout = 1.3 * on_controller
        # the same distance back, with a timeout the wall clock passes and the controller not
        back = ur.movej(HOME, timeout=timeout)
        assert back.duration_s > timeout
        np.testing.assert_allclose(back.final_state.actual_q, HOME, atol=5e-3)


def test_a_crawling_controller_clock_still_ends_the_motion_at_the_wall_backstop():
    """A controller clock at a tenth of real time (allowed drift 0.9): the motion timeout ends
    at the wall-clock backstop, timeout / 0.25, not when the crawling clock gets there."""
    with _sim(0.1) as sim, _controller(sim) as ur:
        t0 = time.monotonic()
        with pytest.raises(MotionTimeout, match="controller time"):
            ur.movej(HOME + 0.3, timeout=0.5)
        assert 2.0 <= time.monotonic() - t0 < 3.5
        _assert_no_resend(sim, 1)


def test_program_stopping_early_aborts():
    with _sim_at_fault(SimulatedURController.abort_program) as sim, _controller(sim) as ur:
        with pytest.raises(MotionAborted, match="halted before the target"):
            ur.movej(HOME + 0.3)
        _assert_no_resend(sim, 1)


class _CancelWhileMoving(threading.Thread):
    """Cancels ``ur``'s motion 0.1 s after the simulator started running a program (as a node
    shutting down from another thread does); ``cancelled_at`` is the monotonic time."""

    def __init__(self, ur: URController, sim: SimulatedURController) -> None:
        super().__init__(name="test-canceller")
        self.ur, self.sim = ur, sim
        self.cancelled_at: float | None = None
        self.start()

    def run(self) -> None:
        deadline = time.monotonic() + 10.0
        while not (self.sim.programs_received and self.sim.state().runtime_state == 2):
            if time.monotonic() > deadline:
                return  # the test then fails on the missing MotionCancelled
            time.sleep(0.005)
        time.sleep(0.1)
        self.cancelled_at = time.monotonic()
        self.ur.cancel_motion("operator stop")


def _wait_for_programs(sim: SimulatedURController, n: int, timeout: float = 2.0) -> None:
    deadline = time.monotonic() + timeout
    while len(sim.programs_received) < n and time.monotonic() < deadline:
        time.sleep(0.01)


def test_cancel_motion_stops_the_running_move_and_refuses_the_next():
    # A 4.4-s move (1.1 s simulated), cancelled from another thread while it runs.
    with _sim(SLOW) as sim, _controller(sim) as ur:
        canceller = _CancelWhileMoving(ur, sim)
        with pytest.raises(MotionCancelled, match="operator stop; program stopped"):
            ur.movej(HOME + 0.3)
        raised_at = time.monotonic()
        canceller.join()
        assert canceller.cancelled_at is not None
        # within one RTDE period and a dashboard round trip (generous for a loaded machine)
        assert raised_at - canceller.cancelled_at < 1.7
        assert _dashboard_commands(sim) == ["stop"]
        moved = float(np.max(np.abs(ur.state().actual_q - HOME)))
        assert 0.0 < moved < 0.2  # stopped part-way, short of the 0.3-rad target
        with pytest.raises(MotionCancelled, match="motion refused: operator stop"):
            ur.movej(HOME)
        _assert_no_resend(sim, 1)
        assert ur.motion_cancelled
        ur.resume_motion()
        sim.realtime_factor = QUICK
        ur.movej(HOME)
        assert len(sim.programs_received) == 2


def test_cancel_without_dashboard_replaces_the_program_with_stopj():
    with _sim(SLOW) as sim:
        with _controller(sim, dashboard_port=None) as ur:
            canceller = _CancelWhileMoving(ur, sim)
            with pytest.raises(MotionCancelled):
                ur.movej(HOME + 0.3)
            canceller.join()
            _wait_for_programs(sim, 2)  # the sender may return before the sim stores it
            programs = sim.programs_received
            assert len(programs) == 2 and "stopj(1.40000000)" in programs[1]
            assert "movej" not in programs[1]
            deadline = time.monotonic() + 2.0
            while ur.state().runtime_state == 2 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert ur.state().runtime_state == 1  # the move program no longer runs
            _assert_no_resend(sim, 2)
        assert _dashboard_commands(sim) == []


def test_socket_closed_mid_program_reconnects_but_does_not_resend():
    drop = SimulatedURController.drop_connections  # RTDE and script
    with _sim_at_fault(drop, realtime_factor=REAL_TIME) as sim:
        with _controller(sim) as ur:
            with pytest.raises(ConnectionLost, match="not resent; RTDE reconnected"):
                ur.movej(HOME + 0.3)
            _assert_no_resend(sim, 1)
            assert sim.rtde_server.connections_accepted == 2
            # The reconnected stream delivers fresh state.
            assert ur.state().robot_mode == 7


def test_a_fault_that_drops_every_socket_still_stops_the_program():
    """The dashboard socket drops with the others: the first ``stop`` fails, the driver sends
    it again on a fresh connection, and the program ends part-way (it is not left running to
    its target)."""

    def drop_all(sim: SimulatedURController) -> None:
        sim.drop_connections("script", "rtde", "dashboard")

    with _sim_at_fault(drop_all, realtime_factor=SLOW) as sim:
        with _controller(sim) as ur:
            ur.state()
            assert ur.dashboard is not None
            ur.dashboard.robotmode()  # the dashboard connection is open when the fault hits
            with pytest.raises(ConnectionLost, match="not resent"):
                ur.movej(HOME + 0.3)
            assert _dashboard_commands(sim)[-1] == "stop"
            deadline = time.monotonic() + 1.0
            while ur.state().runtime_state == 2 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert ur.state().runtime_state == 1  # stopped, long before the 4-s move's end
            moved = float(np.max(np.abs(ur.state().actual_q - HOME)))
            assert moved < 0.25, moved  # short of the 0.3-rad target
            _assert_no_resend(sim, 1)


def test_garbage_rtde_packets_raise_protocol_error():
    garbage = SimulatedURController.inject_rtde_garbage
    with (
        _sim_at_fault(garbage, realtime_factor=REAL_TIME) as sim,
        _controller(sim) as ur,
    ):
        with pytest.raises(ProtocolError, match="unknown RTDE packet type 0x42"):
            ur.movej(HOME + 0.3)
        _assert_no_resend(sim, 1)


def test_silent_rtde_stream_counts_as_lost():
    silence = SimulatedURController.silence_rtde  # until the simulator stops
    with (
        _sim_at_fault(silence, realtime_factor=REAL_TIME) as sim,
        _controller(sim) as ur,
    ):
        with pytest.raises(ConnectionLost, match="no RTDE package"):
            ur.movej(HOME + 0.3)
        _assert_no_resend(sim, 1)


#: The lab review's stall: RTDE stops at 20 % of a 1.5-rad movej and the reconnect is refused.
STALL_AT, STALL_MOVE_RAD = 0.2, 1.5


def test_a_stalled_stream_with_a_refused_reconnect_stops_first():
    """The stop goes out within one watch period of the stream counting as lost (stale), not
    after the reconnect attempts; the reconnect is still tried, and reported, afterwards."""

    def stall() -> None:
        sim.refuse_rtde_protocol()
        sim.silence_rtde()

    with _sim(REAL_TIME) as sim, _controller(sim) as ur:
        sim.when_motion_reaches(STALL_AT, stall)
        assert ur.dashboard is not None
        stops: list[float] = []
        send_stop = ur.dashboard.stop

        def timed_stop() -> str:
            reply = send_stop()
            stops.append(time.monotonic())  # the controller has answered: the stop is out
            return reply

        ur.dashboard.stop = timed_stop  # type: ignore[method-assign]
        reconnects: list[float] = []
        reconnect = ur.rtde.reconnect

        def timed_reconnect(timeout: float) -> None:
            reconnects.append(time.monotonic())
            reconnect(timeout)

        ur.rtde.reconnect = timed_reconnect  # type: ignore[method-assign]
        target = HOME.copy()
        target[0] += STALL_MOVE_RAD
        with pytest.raises(ConnectionLost, match="not resent; RTDE reconnect failed"):
            ur.movej(target)
        assert ur.last_state is not None
        lost_at = ur.last_state.received_at + FAST.stale
        assert len(stops) == 1
        assert stops[0] - lost_at <= RTDE_WATCH_PERIOD_S, stops[0] - lost_at
        assert len(reconnects) == 1 and reconnects[0] >= stops[0]
        assert _dashboard_commands(sim) == ["stop"]
        moved = float(sim.state().actual_q[0] - HOME[0])
        assert moved < STALL_MOVE_RAD * 0.6, moved  # stopped part-way
        _assert_no_resend(sim, 1)


def test_script_port_unreachable_sends_nothing():
    with _sim() as sim:
        ur = URController(
            "127.0.0.1", rtde_port=sim.rtde_port, script_port=_free_port(), dashboard_port=None
        )
        with ur:
            with pytest.raises(Exception, match="could not connect to the script port"):
                ur.movej(HOME + 0.1)
        assert sim.programs_received == []


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_estimate_duration_trapezoid():
    assert estimate_duration(0.0, 1.0, 1.0) == 0.0
    assert estimate_duration(2.0, 1.0, 1.0) == pytest.approx(3.0)  # cruise: d/v + v/a
    assert estimate_duration(0.25, 1.0, 1.0) == pytest.approx(1.0)  # triangle: 2 sqrt(d/a)
