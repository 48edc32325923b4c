"""Fault injection of the simulated controller and 2FG7, and the URScript it added for drivers.

The lab drivers' tests (voa_drivers/test) use these faults against their own clients; here each
fault is checked on the wire with raw sockets, independently of any driver.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
import xmlrpc.client

import numpy as np
import pytest

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_sim_bridge.twofg7_server import FAULT_INJECTED, FAULT_NOT_CONNECTED, SimulatedTwoFG7
from voa_sim_bridge.ur_controller import (
    KinematicArmBackend,
    RuntimeState,
    SafetyMode,
    SimulatedURController,
    URScriptCompileError,
)
from voa_sim_bridge.ur_controller.faults import RTDE_GARBAGE

pytestmark = pytest.mark.timeout(60)

HOME = np.array(UR5E_HOME_Q)
GOAL = HOME + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
#: movej to GOAL at v = 0.5 rad/s, a = 1.0 rad/s^2: 1.1 s of simulated time.
MOVE = "def move():\n  movej([" + ", ".join(f"{v:.6f}" for v in GOAL) + "], a=1.0, v=0.5)\nend\n"
TIMEOUT = 10.0


@pytest.fixture
def sim():
    ctl = SimulatedURController(
        KinematicArmBackend(HOME),
        script_port=0,
        rtde_port=0,
        dashboard_port=0,
        realtime_factor=4.0,
        dt=0.004,
    )
    with ctl:
        yield ctl
    alive = [t.name for t in threading.enumerate() if t.name.startswith("ur-")]
    assert not alive, f"threads left after stop(): {alive}"


def _moved(sim: SimulatedURController) -> float:
    return float(np.max(np.abs(sim.state().actual_q - HOME)))


# -- program statements the driver sends -----------------------------------------------------
def test_write_output_integer_register_and_stopj(sim):
    sim.submit_script("def reg():\n  write_output_integer_register(24, -7)\n  stopj(1.4)\nend\n")
    sim.wait_program_finished(TIMEOUT)
    assert sim.read_registers()["output_int_register_24"] == -7
    assert sim.programs_received[-1].startswith("def reg():")
    sim.submit_script("def bad():\n  write_output_integer_register(48, 1)\nend\n")
    sim.wait_program_finished(TIMEOUT)
    assert any("bad register 48" in e.text for e in sim.log_messages())
    with pytest.raises(URScriptCompileError, match="stopj is not allowed"):
        sim.submit_script("sec s():\n  stopj(1.0)\nend\n")


def test_stopj_program_replacing_a_move_stops_the_arm(sim):
    sim.submit_script(MOVE)
    sim.wait_until(lambda st: _moved_q(st) > 0.01, TIMEOUT, "the arm to move")
    sim.submit_script("def halt():\n  stopj(2.0)\nend\n")
    sim.wait_program_finished(TIMEOUT)
    q = sim.state().actual_q.copy()
    time.sleep(0.1)
    np.testing.assert_array_equal(sim.state().actual_q, q)
    assert 0.0 < _moved(sim) < 0.3


def _moved_q(st) -> float:
    return float(np.max(np.abs(st.actual_q - HOME)))


# -- controller faults -----------------------------------------------------------------------
def test_stall_keeps_the_program_playing_until_stopped(sim):
    sim.when_motion_reaches(0.4, sim.stall_motion)
    sim.submit_script(MOVE)
    sim.wait_until(lambda st: st.runtime_state == RuntimeState.PLAYING, TIMEOUT, "PLAYING")
    time.sleep(1.1 / 4.0 + 0.3)  # past the end of the unstalled motion
    st = sim.state()
    assert st.runtime_state == RuntimeState.PLAYING
    assert 0.0 < _moved(sim) < 0.3
    q = st.actual_q.copy()
    time.sleep(0.1)
    np.testing.assert_array_equal(sim.state().actual_q, q)  # frozen
    sim.stop_program()
    assert sim.state().runtime_state == RuntimeState.STOPPED
    sim.submit_script(MOVE)  # the next motion is not stalled
    sim.wait_program_finished(TIMEOUT)
    np.testing.assert_allclose(sim.state().actual_q, GOAL, atol=1e-9)


def test_abort_program_ends_the_motion_early(sim):
    sim.when_motion_reaches(0.4, sim.abort_program)
    sim.submit_script(MOVE)
    sim.wait_until(lambda st: _moved_q(st) > 0.0, TIMEOUT, "the arm to move")
    sim.wait_program_finished(TIMEOUT)
    assert sim.state().runtime_state == RuntimeState.STOPPED
    assert 0.0 < _moved(sim) < 0.3
    assert any("Runtime exception in program 'move'" in e.text for e in sim.log_messages())


def test_reduced_mode_keeps_moving_and_protective_stop_is_refused(sim):
    sim.when_motion_reaches(0.4, lambda: sim.set_safety_mode(SafetyMode.REDUCED))
    sim.submit_script(MOVE)
    sim.wait_until(lambda st: st.safety_mode == SafetyMode.REDUCED, TIMEOUT, "REDUCED")
    sim.wait_program_finished(TIMEOUT)
    np.testing.assert_allclose(sim.state().actual_q, GOAL, atol=1e-9)
    with pytest.raises(ValueError, match="trigger_protective_stop"):
        sim.set_safety_mode(SafetyMode.PROTECTIVE_STOP)
    sim.set_safety_mode(SafetyMode.NORMAL)
    assert sim.state().safety_mode == SafetyMode.NORMAL


def test_protective_stop_part_way(sim):
    sim.when_motion_reaches(0.5, lambda: sim.trigger_protective_stop("test"))
    sim.submit_script(MOVE)
    st = sim.wait_until(
        lambda s: s.safety_mode == SafetyMode.PROTECTIVE_STOP, TIMEOUT, "protective stop"
    )
    assert st.runtime_state == RuntimeState.PAUSED
    assert 0.0 < _moved(sim) < 0.3


def test_program_end_delay_and_realtime_factor(sim):
    sim.program_end_delay = 0.4  # simulated s
    sim.submit_script('def quick():\n  textmsg("x")\nend\n')
    st = sim.wait_until(lambda s: s.runtime_state == RuntimeState.PLAYING, TIMEOUT, "PLAYING")
    sim.wait_program_finished(TIMEOUT)
    assert sim.state().timestamp - st.timestamp >= 0.4 - sim.dt
    with pytest.raises(ValueError):
        sim.realtime_factor = 0.0
    sim.realtime_factor = 1.0
    t0, s0 = time.monotonic(), sim.state().timestamp
    time.sleep(0.3)
    rate = (sim.state().timestamp - s0) / (time.monotonic() - t0)
    assert rate < 1.5  # no longer 4x


def test_drop_connections_closes_clients_and_keeps_listening(sim):
    with socket.create_connection(("127.0.0.1", sim.rtde_port), timeout=TIMEOUT) as c:
        sim.wait_until(lambda st: sim.rtde_server.connection_count() == 1, TIMEOUT, "accept")
        assert sim.drop_connections("rtde") == 1
        assert c.recv(16) == b""  # closed by the controller
    with socket.create_connection(("127.0.0.1", sim.rtde_port), timeout=TIMEOUT):
        sim.wait_until(lambda st: sim.rtde_server.connections_accepted == 2, TIMEOUT, "accept")
    with pytest.raises(ValueError, match="unknown servers"):
        sim.drop_connections("secondary")


# -- RTDE stream faults (raw protocol) ---------------------------------------------------------
def _pkt(cmd: str, payload: bytes = b"") -> bytes:
    return struct.pack(">HB", len(payload) + 3, ord(cmd)) + payload


def _recv(sock: socket.socket) -> bytes:
    head = b""
    while len(head) < 3:
        chunk = sock.recv(3 - len(head))
        assert chunk, "connection closed"
        head += chunk
    body = b""
    size = struct.unpack(">H", head[:2])[0]
    while len(body) < size - 3:
        chunk = sock.recv(size - 3 - len(body))
        assert chunk, "connection closed"
        body += chunk
    return head + body


def _stream(port: int, frequency: float = 125.0) -> socket.socket:
    """A raw RTDE client that negotiated protocol 2, set up ``timestamp`` and started."""
    s = socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT)
    s.sendall(_pkt("V", struct.pack(">H", 2)))
    assert _recv(s) == b"\x00\x04V\x01"
    s.sendall(_pkt("O", struct.pack(">d", frequency) + b"timestamp"))
    assert _recv(s)[2:3] == b"O"
    s.sendall(_pkt("S"))
    while _recv(s)[2:3] != b"S":
        pass
    return s


def test_garbage_replaces_one_data_package(sim):
    with _stream(sim.rtde_port) as s:
        assert _recv(s)[2:3] == b"U"
        sim.inject_rtde_garbage()
        raw = b""
        deadline = time.monotonic() + TIMEOUT
        while RTDE_GARBAGE not in raw and time.monotonic() < deadline:
            raw += s.recv(4096)
        assert RTDE_GARBAGE in raw
    with _stream(sim.rtde_port) as s:  # a later connection gets clean packages
        for _ in range(5):
            assert _recv(s)[2:3] == b"U"


def test_silence_withholds_packages_until_resumed(sim):
    with _stream(sim.rtde_port) as s:
        assert _recv(s)[2:3] == b"U"
        sim.silence_rtde()
        time.sleep(0.1)  # let packages already sent arrive
        s.settimeout(0.05)
        try:
            while s.recv(4096):
                pass
        except TimeoutError:
            pass
        s.settimeout(0.3)
        with pytest.raises(TimeoutError):
            s.recv(1)
        s.settimeout(TIMEOUT)
        sim.resume_rtde()
        assert _recv(s)[2:3] == b"U"
    sim.silence_rtde(0.2)
    assert sim.rtde_faults.silenced()
    time.sleep(0.25)
    assert not sim.rtde_faults.silenced()


def _bytes_within(s: socket.socket, seconds: float) -> int:
    n, end = 0, time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        s.settimeout(left)
        try:
            n += len(s.recv(4096))
        except TimeoutError:
            break
    return n


def test_slow_drip_keeps_the_connection_open_and_sends_at_the_rate(sim):
    """A slow-drip server: bytes still come on the open connection, at the fault's rate (an
    11-byte package per 0.28 s at 40 B/s, not 125 per s), until resumed."""
    with _stream(sim.rtde_port) as s:
        assert _recv(s)[2:3] == b"U"
        normal = _bytes_within(s, 0.4)
        sim.drip_rtde(40.0)
        _bytes_within(s, 0.2)  # what was sent before the drip
        dripped = _bytes_within(s, 1.0)
        assert 4 <= dripped <= 40 + 2 * 4, (normal, dripped)
        assert normal > 10 * dripped / 2.5, (normal, dripped)
        sim.resume_rtde()
        assert sim.rtde_faults.drip_bps() == 0.0
        _bytes_within(s, 0.1)
        s.settimeout(TIMEOUT)
        for _ in range(5):  # whole packages again, at the stream's pace
            assert _recv(s)[2:3] == b"U"
    with pytest.raises(ValueError):
        sim.drip_rtde(-1.0)


def test_refused_protocol_and_text_message_and_recorded_setups(sim):
    sim.refuse_rtde_protocol()
    with socket.create_connection(("127.0.0.1", sim.rtde_port), timeout=TIMEOUT) as s:
        s.sendall(_pkt("V", struct.pack(">H", 2)))
        assert _recv(s) == b"\x00\x04V\x00"
    sim.refuse_rtde_protocol(False)
    sim.send_rtde_text_message("hello", source="sim", level=3)
    with _stream(sim.rtde_port, frequency=50.0) as s:
        assert _recv(s) == _pkt("M", b"\x05hello\x03sim\x03")
        assert _recv(s)[2:3] == b"U"
    assert sim.rtde_server.output_setups == [(50.0, ["timestamp"])]


def test_faster_than_real_time_the_stream_keeps_the_wall_clock_rate():
    with SimulatedURController(
        script_port=None, rtde_port=0, dashboard_port=None, realtime_factor=8.0, dt=0.008
    ) as ctl:
        with _stream(ctl.rtde_port, frequency=125.0) as s:
            _recv(s)
            t0, n, stamps = time.monotonic(), 0, []
            while time.monotonic() - t0 < 0.5:
                stamps.append(struct.unpack(">d", _recv(s)[4:12])[0])
                n += 1
        rate = n / (time.monotonic() - t0)
        assert 60.0 < rate < 140.0  # 125/s, not 1000/s
        assert np.all(np.diff(stamps) >= 1.0 / 125.0 - 1e-9)  # and never faster simulated


# -- 2FG7 faults -----------------------------------------------------------------------------
def test_twofg7_faults():
    with SimulatedTwoFG7(port=0) as dev:
        proxy = xmlrpc.client.ServerProxy(dev.url)
        dev.fail_calls("twofg_get_max_external_width")
        with pytest.raises(xmlrpc.client.Fault) as info:
            proxy.twofg_get_max_external_width(0)
        assert info.value.faultCode == FAULT_INJECTED
        assert proxy.twofg_get_min_external_width(0) == 1.0  # only the named calls fail
        dev.fail_calls()
        assert proxy.twofg_get_max_external_width(0) == 39.0
        dev.jam_busy()
        assert proxy.twofg_get_busy(0) is True
        dev.jam_busy(False)
        assert proxy.twofg_get_busy(0) is False
        dev.set_device_connected(False)
        assert proxy.cb_is_device_connected(0, 0xC0) is False
        with pytest.raises(xmlrpc.client.Fault) as info:
            proxy.twofg_get_external_width(0)
        assert info.value.faultCode == FAULT_NOT_CONNECTED
        dev.set_device_connected(True)
        assert proxy.cb_is_device_connected(0, 0xC0) is True
        assert ("twofg_get_busy", (0,)) in dev.calls
        with pytest.raises(ValueError):
            dev.fail_calls("grip")
