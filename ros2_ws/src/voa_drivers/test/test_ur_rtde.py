"""RTDE client: handshake against the simulated controller (voa_sim_bridge), strict framing
against scripted servers."""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_drivers.errors import ConnectionFailed, ConnectionLost, DriverTimeout, ProtocolError
from voa_drivers.ur.rtde import (
    DEFAULT_OUTPUTS,
    MessageType,
    PacketReader,
    RobotMode,
    RTDEClient,
    SafetyMode,
    encode_packet,
)
from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

pytestmark = pytest.mark.timeout(60)

HOME = np.array(UR5E_HOME_Q)


def _sim(**kw) -> SimulatedURController:
    """A simulated UR5e at HOME serving RTDE only, on an ephemeral port."""
    return SimulatedURController(
        KinematicArmBackend(HOME), script_port=None, rtde_port=0, dashboard_port=None, **kw
    )


# -- against the simulated controller ----------------------------------------------------------
def test_handshake_types_and_state():
    with _sim(controller_version=(5, 15, 0, 4242)) as sim:
        with RTDEClient("127.0.0.1", sim.rtde_port, frequency=250.0) as c:
            assert str(c.controller_version) == "5.15.0.4242"
            assert c.types == ["DOUBLE", "VECTOR6D", "VECTOR6D", "INT32", "INT32", "UINT32",
                               "UINT32", "UINT32"]  # fmt: skip
            assert sim.rtde_server.output_setups == [(250.0, list(DEFAULT_OUTPUTS))]
            s = c.read(timeout=1.0)
            assert s is not None
            assert s.actual_q.shape == (6,) and s.actual_q.dtype == np.float64
            np.testing.assert_allclose(s.actual_q, HOME)
            assert s.robot_mode == RobotMode.RUNNING and s.safety_mode == SafetyMode.NORMAL
            assert not s.protective_stopped
            latest = c.read_latest(1.0)
            assert latest is not None and latest.timestamp >= s.timestamp
            c.pause()
            with pytest.raises(RuntimeError, match="paused"):
                c.read(0.1)
            c.start()
            assert c.read(1.0) is not None
        assert not c.connected
        c.close()  # idempotent


def test_text_message_in_stream_is_recorded():
    with _sim() as sim:
        sim.send_rtde_text_message("hello from the simulator", source="sim", level=3)
        with RTDEClient("127.0.0.1", sim.rtde_port) as c:
            assert c.read(1.0) is not None
            assert c.text_messages == [(3, "sim", "hello from the simulator")]


def test_protocol_version_refused():
    with _sim() as sim:
        sim.refuse_rtde_protocol()
        c = RTDEClient("127.0.0.1", sim.rtde_port)
        with pytest.raises(ProtocolError, match="refused RTDE protocol version 2"):
            c.connect()
        assert not c.connected


def test_unknown_variable_is_reported():
    with _sim() as sim:
        c = RTDEClient("127.0.0.1", sim.rtde_port, variables=["actual_q", "no_such_field"])
        with pytest.raises(ProtocolError, match="no_such_field"):
            c.connect()


def test_extra_register_field_and_reconnect():
    with _sim() as sim:
        sim.write_register("output_int_register_3", -7)
        names = [*DEFAULT_OUTPUTS, "output_int_register_3"]
        with RTDEClient("127.0.0.1", sim.rtde_port, variables=names) as c:
            s = c.read(1.0)
            assert s is not None and s.fields["output_int_register_3"] == -7
            c.reconnect(timeout=2.0)
            assert c.read(1.0) is not None
        assert sim.rtde_server.connections_accepted == 2


def test_connection_refused_is_connection_failed():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ConnectionFailed, match="could not connect to RTDE"):
        RTDEClient("127.0.0.1", port, connect_timeout=0.5).connect()
    c = RTDEClient("127.0.0.1", port, connect_timeout=0.2)
    t0 = time.monotonic()
    with pytest.raises(ConnectionFailed, match="reconnect"):
        c.reconnect(timeout=0.4)
    assert time.monotonic() - t0 < 2.0


def test_bad_arguments():
    with pytest.raises(ValueError, match="frequency"):
        RTDEClient("127.0.0.1", frequency=0.0)
    with pytest.raises(ValueError, match="invalid RTDE variable"):
        RTDEClient("127.0.0.1", variables=["actual_q,robot_mode"])
    with pytest.raises(ValueError, match="unique"):
        RTDEClient("127.0.0.1", variables=["actual_q", "actual_q"])


# -- scripted servers for framing faults --------------------------------------------------------
TYPES = "DOUBLE,VECTOR6D,VECTOR6D,INT32,INT32,UINT32,UINT32,UINT32"
DATA_FMT = ">B d 6d 6d i i I I I".replace(" ", "")


def _pkt(t: str, payload: bytes = b"") -> bytes:
    return struct.pack(">HB", 3 + len(payload), ord(t)) + payload


def _data(recipe: int = 1) -> bytes:
    return _pkt("U", struct.pack(DATA_FMT, recipe, 1.5, *range(6), *range(6), 7, 1, 1, 1, 1))


def _recv_packet(conn: socket.socket) -> tuple[str, bytes]:
    head = b""
    while len(head) < 3:
        chunk = conn.recv(3 - len(head))
        if not chunk:
            raise ConnectionError
        head += chunk
    size, t = struct.unpack(">HB", head)
    body = b""
    while len(body) < size - 3:
        body += conn.recv(size - 3 - len(body))
    return chr(t), body


def _handshake(conn: socket.socket, types: str = TYPES, recipe: int = 1) -> None:
    for expect, reply in (
        ("V", _pkt("V", b"\x01")),
        ("v", _pkt("v", struct.pack(">IIII", 5, 9, 1, 0))),
        ("O", _pkt("O", bytes([recipe]) + types.encode())),
        ("S", _pkt("S", b"\x01")),
    ):
        t, _ = _recv_packet(conn)
        assert t == expect
        conn.sendall(reply)


class ScriptedServer:
    """One-connection server on 127.0.0.1 that runs ``script(conn)`` in a thread."""

    def __init__(self, script: Callable[[socket.socket], None]) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(1)
        self.port = self.sock.getsockname()[1]
        self.script = script
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            conn, _ = self.sock.accept()
        except OSError:
            return
        with conn:
            try:
                self.script(conn)
            except OSError:
                pass
            self.done.wait(5.0)

    def __enter__(self) -> ScriptedServer:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.done.set()
        self.sock.close()
        self.thread.join(timeout=5.0)


def _client(port: int) -> RTDEClient:
    return RTDEClient("127.0.0.1", port, reply_timeout=0.5)


def test_packets_split_byte_by_byte_are_reassembled():
    def script(conn):
        _handshake(conn)
        for b in _data() + _data():
            conn.sendall(bytes([b]))

    with ScriptedServer(script) as srv, _client(srv.port) as c:
        a, b = c.read(2.0), c.read(2.0)
        assert a is not None and b is not None
        np.testing.assert_array_equal(a.actual_q, np.arange(6.0))
        assert c.packets_received == 2


@pytest.mark.parametrize(
    ("stream", "match"),
    [
        (b"\x00\x02U", "smaller than the 3-byte header"),
        (b"\x00\x08Zabcde", "unknown RTDE packet type 0x5a"),
        (_pkt("U", b"\x01\x00\x00"), "recipe needs"),
        (_data(recipe=9), "for recipe 9"),
        (_pkt("O", b"\x01DOUBLE"), "unexpected RTDE packet type 0x4f"),
        (_pkt("M", b"\x05ab"), "malformed RTDE text message"),
    ],
)
def test_garbage_raises_protocol_error_and_closes(stream: bytes, match: str):
    def script(conn):
        _handshake(conn)
        conn.sendall(stream)

    with ScriptedServer(script) as srv, _client(srv.port) as c:
        with pytest.raises(ProtocolError, match=match):
            c.read(2.0)
        assert not c.connected
        with pytest.raises(ConnectionLost):
            c.read(0.1)


def test_peer_close_is_connection_lost_and_timeout_returns_none():
    timed_out = threading.Event()

    def script(conn):
        _handshake(conn)
        timed_out.wait(5.0)  # close only after the client saw the silent stream time out
        conn.shutdown(socket.SHUT_RDWR)

    with ScriptedServer(script) as srv, _client(srv.port) as c:
        assert c.read(0.1) is None  # nothing yet: timeout -> None
        timed_out.set()
        with pytest.raises(ConnectionLost, match="closed the connection"):
            c.read(2.0)


def test_handshake_faults():
    def no_reply(conn):
        _recv_packet(conn)

    with ScriptedServer(no_reply) as srv:
        with pytest.raises(DriverTimeout, match="REQUEST_PROTOCOL_VERSION"):
            _client(srv.port).connect()

    def wrong_reply(conn):
        _recv_packet(conn)
        conn.sendall(_pkt("S", b"\x01"))

    with ScriptedServer(wrong_reply) as srv:
        with pytest.raises(ProtocolError, match="expected RTDE reply REQUEST_PROTOCOL_VERSION"):
            _client(srv.port).connect()

    def unknown_type(conn):
        _handshake(conn, types="DOUBLE,VECTOR6D,VECTOR6D,INT32,INT32,UINT32,UINT32,STRING")

    with ScriptedServer(unknown_type) as srv:
        with pytest.raises(ProtocolError, match="unknown types"):
            _client(srv.port).connect()

    def short_version(conn):
        _recv_packet(conn)
        conn.sendall(_pkt("V", b"\x01"))
        _recv_packet(conn)
        conn.sendall(_pkt("v", b"\x00\x00\x00\x05"))

    with ScriptedServer(short_version) as srv:
        with pytest.raises(ProtocolError, match="expected 16"):
            _client(srv.port).connect()


# -- deframer properties -----------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_reader_never_raises_anything_but_protocol_error(data: bytes):
    r = PacketReader()
    r.feed(data)
    try:
        while r.pop() is not None:
            pass
    except ProtocolError:
        pass


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from([int(t) for t in MessageType]), st.binary(max_size=60)),
        max_size=10,
    ),
    st.integers(min_value=1, max_value=7),
)
def test_reader_roundtrip_with_any_chunking(packets: list[tuple[int, bytes]], chunk: int):
    stream = b"".join(encode_packet(t, p) for t, p in packets)
    r = PacketReader()
    out = []
    for i in range(0, len(stream), chunk):
        r.feed(stream[i : i + chunk])
        while (pkt := r.pop()) is not None:
            out.append(pkt)
    assert out == packets
