"""Every robot state used for a decision is the newest the controller sent.

After the RTDE link idles (nobody reads it between motions), the kernel holds seconds of
packages; the driver must drain the socket, not only its own buffer, before the ready check and
the IK start point of the next motion, take a package that arrived after the socket was empty,
and measure its age on the controller's clock (a late package looks new when it is read). Runs
against the simulated controller in real time.
"""

from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
import pytest

from voa_drivers.errors import DriverTimeout, ProtocolError
from voa_drivers.ur import MotionTimeouts, RTDEClient, URController
from voa_drivers.ur.motion import MIN_STATE_AGE_S, STATE_AGE_PERIODS
from voa_drivers.ur.rtde import RuntimeState

sim_ur = pytest.importorskip("voa_sim_bridge.ur_controller")

pytestmark = pytest.mark.timeout(60)
#: How long the link idles: as long as a grasp plan or an operator pause takes.
IDLE_S = 10.0
#: Allowed lag of a drained state behind the controller (s): a few RTDE periods at 125 Hz.
FRESH_S = 0.1
#: The lab review's reproduction: a 2-s idle, then another client's program starts while the
#: link holds back the stream; the driver decided on a state 2.74 s old.
REVIEW_IDLE_S = 2.0
REVIEW_LATE_S = 2.7
#: The other client's program: joint 0 by +0.15 rad, then it keeps running.
OTHER_MOVE_RAD = 0.15


@pytest.fixture(scope="module")
def sim():
    with sim_ur.SimulatedURController(script_port=0, rtde_port=0, dashboard_port=0) as ctl:
        yield ctl


def test_read_latest_after_an_idle_link_returns_the_newest_state(sim):
    with RTDEClient("127.0.0.1", sim.rtde_port, frequency=125.0) as client:
        assert client.read_latest(1.0) is not None
        time.sleep(IDLE_S)
        st = client.read_latest(1.0)
        behind = sim.state().timestamp - st.timestamp
        assert st is not None
        assert behind < FRESH_S, f"drained state is {behind:.3f} s behind the controller"
        assert client.age(st) < FRESH_S


def test_controller_state_after_an_idle_link_is_fresh(sim):
    with URController(
        "127.0.0.1", rtde_port=sim.rtde_port, script_port=sim.script_port, dashboard_port=None
    ) as ur:
        ur.state()
        time.sleep(IDLE_S)
        st = ur.state()
        assert sim.state().timestamp - st.timestamp < FRESH_S
        assert ur.rtde.age(st) <= ur.max_state_age


def test_a_stalled_stream_refuses_the_decision(sim, monkeypatch):
    """The newest state is older than max_state_age and no newer one comes: refused, nothing
    sent (a stream that stops after its last package was received)."""
    with URController(
        "127.0.0.1", rtde_port=sim.rtde_port, script_port=sim.script_port, dashboard_port=None
    ) as ur:
        last = ur.state()
        time.sleep(2 * ur.max_state_age)
        monkeypatch.setattr(ur.rtde, "read_latest", lambda timeout=0.5: last)
        monkeypatch.setattr(ur.rtde, "read", lambda timeout=0.1: None)
        stale = r"s old by the controller clock \(max_state_age .*stream stalled"
        with pytest.raises(DriverTimeout, match=stale):
            ur.movej(last.actual_q + 0.05)
        assert ur.programs_sent == 0


def test_a_package_is_stamped_when_its_bytes_arrived_not_when_parsed():
    from voa_drivers.ur.rtde import MessageType, PacketReader, encode_packet

    reader = PacketReader()
    first, second = encode_packet(MessageType.TEXT_MESSAGE, b"a"), encode_packet(85, b"b")
    reader.feed(first + second[:2], received_at=10.0)
    reader.feed(second[2:], received_at=12.5)
    assert reader.pop() is not None and reader.last_received_at == 10.0
    assert reader.pop() is not None and reader.last_received_at == 12.5


def test_default_max_state_age_is_a_few_rtde_periods():
    ur = URController("127.0.0.1", rtde_frequency=125.0, dry_run=True)
    assert ur.max_state_age == pytest.approx(max(MIN_STATE_AGE_S, STATE_AGE_PERIODS / 125.0))
    with pytest.raises(ValueError, match="max_state_age"):
        URController("127.0.0.1", dry_run=True, max_state_age=0.0)


# -- the review's scenario: idle link, stalled stream, another client's program --------------
def _other_program(q: np.ndarray) -> str:
    target = q.copy()
    target[0] += OTHER_MOVE_RAD
    joints = ", ".join(f"{x:.6f}" for x in target)
    return f"def other_client():\n  movej([{joints}], a=3.0, v=1.0)\n  sleep(30.0)\nend\n"


def _start_other_program(sim, q: np.ndarray) -> None:
    sim.submit_script(_other_program(q))
    sim.wait_until(
        lambda s: (
            s.runtime_state == RuntimeState.PLAYING
            and abs(s.actual_q[0] - (q[0] + OTHER_MOVE_RAD)) < 1e-4
        ),
        5.0,
        "the other program playing with joint 0 moved",
    )


@pytest.fixture
def own_sim():
    """A controller of the test's own (the faults here are for every client)."""
    with sim_ur.SimulatedURController(script_port=0, rtde_port=0, dashboard_port=None) as ctl:
        yield ctl


def _ur(sim) -> URController:
    return URController(
        "127.0.0.1", rtde_port=sim.rtde_port, script_port=sim.script_port, dashboard_port=None
    )


def test_a_late_stream_after_an_idle_link_refuses_the_decision(own_sim):
    """The review: idle, the stream held back (delivered 2.7 s late), another program starts.
    The packages the driver then reads arrive after the socket was empty but show the arm
    STOPPED at its old joints: by the controller's clock they are 2.7 s old, so movej is
    refused and the other program is not replaced."""
    sim = own_sim
    with _ur(sim) as ur:
        q0 = ur.state().actual_q
        sim.delay_rtde(REVIEW_LATE_S)
        stalled_at = time.monotonic()
        time.sleep(REVIEW_IDLE_S)
        _start_other_program(sim, q0)
        # Decide once the held-back packages have been arriving for a while (2.7 s behind).
        time.sleep(max(0.0, stalled_at + REVIEW_LATE_S + 0.3 - time.monotonic()))
        with pytest.raises(DriverTimeout, match=r"s old by the controller clock.*nothing was sent"):
            ur.movej(q0 + 0.05)
        assert len(sim.programs_received) == 1  # only the other client's program
        assert sim.state().runtime_state == RuntimeState.PLAYING
        newest = ur.rtde.last_state
        assert newest is not None and newest.runtime_state == RuntimeState.STOPPED
        true_age = sim.state().timestamp - newest.timestamp
        assert ur.rtde.age(newest) == pytest.approx(true_age, abs=FRESH_S)


def test_a_stalled_stream_after_an_idle_link_refuses_the_decision(own_sim):
    """The same with the stream stopped: the buffered packages look new when drained, but
    none arrives after the socket was empty."""
    sim = own_sim
    with _ur(sim) as ur:
        q0 = ur.state().actual_q
        sim.silence_rtde()
        time.sleep(REVIEW_IDLE_S)
        _start_other_program(sim, q0)
        t0 = time.monotonic()
        with pytest.raises(DriverTimeout, match=r"s old by the controller clock.*stream stalled"):
            ur.movej(q0 + 0.05)
        assert time.monotonic() - t0 < ur.timeouts.state + 0.5
        assert len(sim.programs_received) == 1
        assert ur.rtde.age(ur.rtde.last_state) > REVIEW_IDLE_S


def test_after_an_idle_link_the_decision_sees_the_other_program(own_sim):
    """The ordinary case: the stream flows, so after the same idle the driver sees the other
    program PLAYING and the arm where it stands, and refuses for the right reason."""
    sim = own_sim
    with _ur(sim) as ur:
        q0 = ur.state().actual_q
        time.sleep(REVIEW_IDLE_S)
        _start_other_program(sim, q0)
        with pytest.raises(Exception, match="another program is running"):
            ur.movej(q0 + 0.05)
        st = ur.last_state
        assert st is not None and st.runtime_state == RuntimeState.PLAYING
        assert st.actual_q[0] == pytest.approx(q0[0] + OTHER_MOVE_RAD, abs=1e-3)
        assert ur.rtde.age(st) < FRESH_S
        assert len(sim.programs_received) == 1


def test_an_idle_link_with_a_flowing_stream_still_moves(own_sim):
    sim = own_sim
    with _ur(sim) as ur:
        q0 = ur.state().actual_q
        time.sleep(REVIEW_IDLE_S)
        res = ur.movej(q0 + 0.02, speed=1.0, acc=1.4)
        assert res.sent and len(sim.programs_received) == 1


# -- controller clock checks against a scripted server ---------------------------------------
_TYPES = "DOUBLE,VECTOR6D,VECTOR6D,INT32,INT32,UINT32,UINT32,UINT32"
_DATA = struct.Struct(">B d 6d 6d i i I I I".replace(" ", ""))


def _pkt(t: str, payload: bytes = b"") -> bytes:
    return struct.pack(">HB", 3 + len(payload), ord(t)) + payload


def _data(timestamp: float, q: tuple[float, ...] = (0.0,) * 6) -> bytes:
    return _pkt("U", _DATA.pack(1, timestamp, *q, *[0.0] * 6, 7, 1, 1, 0, 0))


def _serve(
    packages: list[bytes], connections: int = 1
) -> tuple[socket.socket, threading.Thread, threading.Event]:
    """An RTDE server on 127.0.0.1 for ``connections`` sessions one after the other: the
    handshake, then ``packages``, then it waits for the client to close."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    done = threading.Event()

    def recv_packet(conn: socket.socket) -> str:
        head = b""
        while len(head) < 3:
            head += conn.recv(3 - len(head))
        size, t = struct.unpack(">HB", head)
        left = size - 3
        while left:
            left -= len(conn.recv(left))
        return chr(t)

    def session(conn: socket.socket) -> None:
        for reply in (
            _pkt("V", b"\x01"),
            _pkt("v", struct.pack(">IIII", 5, 15, 0, 0)),
            _pkt("O", b"\x01" + _TYPES.encode()),
            _pkt("S", b"\x01"),
        ):
            recv_packet(conn)
            conn.sendall(reply)
        for p in packages:
            conn.sendall(p)
            time.sleep(0.01)
        conn.settimeout(0.05)
        while not done.is_set():
            try:
                if not conn.recv(4096):
                    return  # the client closed
            except TimeoutError:
                continue

    def run() -> None:
        for _ in range(connections):
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            with conn:
                try:
                    session(conn)
                except OSError:
                    pass

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return srv, th, done


@pytest.mark.parametrize(
    ("stamps", "match"),
    [((5.0, 5.008, 4.0), "ran backwards from 5.0080 s to 4.0000 s"), ((float("nan"),), "finite")],
)
def test_a_timestamp_running_backwards_is_a_protocol_error(stamps, match):
    srv, th, done = _serve([_data(t) for t in stamps])
    try:
        with RTDEClient("127.0.0.1", srv.getsockname()[1], reply_timeout=1.0) as c:
            with pytest.raises(ProtocolError, match=match):
                for _ in stamps:
                    assert c.read(2.0) is not None
            assert not c.connected
    finally:
        done.set()
        srv.close()
        th.join(5.0)


def test_age_follows_the_controller_clock_not_the_read_time():
    """Packages stamped 1 s apart but sent 10 ms apart: the older one is 1 s old by the
    controller's clock although both were received within milliseconds."""
    srv, th, done = _serve([_data(10.0), _data(11.0)])
    try:
        with RTDEClient("127.0.0.1", srv.getsockname()[1], reply_timeout=1.0) as c:
            a, b = c.read(2.0), c.read(2.0)
            assert a is not None and b is not None
            now = time.monotonic()
            assert c.age(b, now) < FRESH_S
            # b travelled 1 s faster than a, so a was produced 1 s before its receive time
            assert c.age(a, now) == pytest.approx(1.0 + (now - b.received_at), abs=0.05)
            assert now - a.received_at < FRESH_S  # what the old rule measured
    finally:
        done.set()
        srv.close()
        th.join(5.0)


def test_clock_drift_must_be_a_rate():
    with pytest.raises(ValueError, match="clock_drift"):
        RTDEClient("127.0.0.1", clock_drift=-0.1)
    with pytest.raises(ValueError, match="clock_drift"):
        RTDEClient("127.0.0.1", clock_drift=float("nan"))


def test_a_state_with_nan_joints_is_a_protocol_error_and_nothing_is_sent():
    """Not the plain ValueError of the limit check: a driver error naming the field."""
    nan_q = (0.0, -1.57, float("nan"), -1.57, -1.57, 0.0)
    srv, th, done = _serve([_data(1.0 + 0.008 * i, nan_q) for i in range(3)], connections=5)
    with socket.socket() as unused:
        unused.bind(("127.0.0.1", 0))
        script_port = unused.getsockname()[1]  # nothing listens: a sent program would fail
    try:
        ur = URController(
            "127.0.0.1",
            rtde_port=srv.getsockname()[1],
            script_port=script_port,
            dashboard_port=None,
            timeouts=MotionTimeouts(state=0.5, reconnect=1.0),
        )
        with ur:
            with pytest.raises(ProtocolError, match=r"RTDE actual_q has non-finite values"):
                ur.movej([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
            with pytest.raises(ProtocolError, match="non-finite"):
                ur.movel([0.3, -0.1, 0.3, 0.0, 3.14, 0.0])
        assert ur.programs_sent == 0
    finally:
        done.set()
        srv.close()
        th.join(5.0)
