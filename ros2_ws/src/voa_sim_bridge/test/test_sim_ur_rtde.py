"""RTDE server of the simulated UR controller, checked byte by byte with a raw socket client."""

from __future__ import annotations

import socket
import struct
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

from voa_core.ur5e_kinematics import forward_kinematics, matrix_to_pose_vector
from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController
from voa_sim_bridge.ur_controller.rtde_server import OUTPUT_TYPES, TYPE_FORMATS

pytestmark = pytest.mark.timeout(60)

TIMEOUT_REPLY = 5.0
Q_START = np.array([0.1, -1.4, 1.3, -1.5, -1.6, 0.2])


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        assert chunk, f"connection closed while waiting for {n} bytes"
        buf += chunk
    return buf


class RawClient:
    """Minimal RTDE client: sends raw packages, returns (type, payload) of replies."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT_REPLY)

    def send(self, cmd: str, payload: bytes = b"") -> None:
        self.sock.sendall(struct.pack(">HB", len(payload) + 3, ord(cmd)) + payload)

    def recv_raw(self) -> bytes:
        head = _recv_exact(self.sock, 3)
        (size,) = struct.unpack(">H", head[:2])
        return head + _recv_exact(self.sock, size - 3)

    def recv(self) -> tuple[str, bytes]:
        raw = self.recv_raw()
        return chr(raw[2]), raw[3:]

    def request(self, cmd: str, payload: bytes = b"") -> tuple[str, bytes]:
        self.send(cmd, payload)
        while True:
            kind, body = self.recv()
            if kind != "U":  # skip data packages that were already under way
                return kind, body

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def controller():
    ctl = SimulatedURController(
        KinematicArmBackend(Q_START), script_port=None, rtde_port=0, dashboard_port=None
    )
    ctl.start()
    yield ctl
    ctl.stop()
    alive = [t.name for t in threading.enumerate() if t.name.startswith("ur-")]
    assert not alive, f"threads left after stop(): {alive}"


@pytest.fixture
def client(controller):
    c = RawClient(controller.rtde_port)
    yield c
    c.close()


def _negotiate(c: RawClient, version: int = 2) -> None:
    kind, body = c.request("V", struct.pack(">H", version))
    assert (kind, body) == ("V", b"\x01")


def test_protocol_version_negotiation_bytes(client):
    client.send("V", struct.pack(">H", 2))
    assert client.recv_raw() == b"\x00\x04V\x01"
    client.send("V", struct.pack(">H", 3))
    assert client.recv_raw() == b"\x00\x04V\x00"


def test_controller_version_bytes(client, controller):
    _negotiate(client)
    client.send("v")
    raw = client.recv_raw()
    assert raw[:3] == b"\x00\x13v"
    assert struct.unpack(">IIII", raw[3:]) == controller.controller_version
    assert controller.controller_version[0] == 5  # answers like an e-Series


def test_setup_outputs_reply_types_and_recipe_id(client):
    _negotiate(client)
    names = "timestamp,actual_q,actual_qd,actual_TCP_pose,robot_mode,safety_mode,runtime_state,"
    names += "robot_status_bits,safety_status_bits,joint_mode,speed_scaling,output_int_register_3"
    client.send("O", struct.pack(">d", 125.0) + names.encode())
    raw = client.recv_raw()
    expected_types = (
        b"DOUBLE,VECTOR6D,VECTOR6D,VECTOR6D,INT32,INT32,UINT32,UINT32,UINT32,VECTOR6INT32,"
        b"DOUBLE,INT32"
    )
    assert raw[2:3] == b"O"
    assert raw[3] == 1  # first output recipe of this connection
    assert raw[4:] == expected_types
    assert struct.unpack(">H", raw[:2])[0] == len(raw) == 4 + len(expected_types)
    # a second set-up gets the next id
    client.send("O", struct.pack(">d", 10.0) + b"timestamp")
    raw = client.recv_raw()
    assert raw[3] == 2 and raw[4:] == b"DOUBLE"


def test_unknown_field_not_found_gives_invalid_recipe(client):
    _negotiate(client)
    kind, body = client.request("O", struct.pack(">d", 125.0) + b"timestamp,no_such_field,actual_q")
    assert kind == "O"
    assert body[0] == 0
    assert body[1:] == b"DOUBLE,NOT_FOUND,VECTOR6D"
    kind, body = client.request("S")
    assert (kind, body) == ("S", b"\x00")  # nothing valid to start


def test_invalid_frequency_rejected(client):
    _negotiate(client)
    for f in (0.0, -1.0, 501.0):
        kind, body = client.request("O", struct.pack(">d", f) + b"timestamp")
        assert kind == "O" and body[0] == 0, f


def test_data_package_layout_and_values(client, controller):
    _negotiate(client)
    names = [
        "timestamp",
        "actual_q",
        "robot_mode",
        "safety_mode",
        "runtime_state",
        "robot_status_bits",
        "safety_status_bits",
        "joint_mode",
        "actual_TCP_pose",
    ]
    kind, body = client.request("O", struct.pack(">d", 100.0) + ",".join(names).encode())
    assert body[0] == 1
    types = body[1:].decode().split(",")
    fmt = ">B" + "".join(TYPE_FORMATS[t] for t in types)
    assert client.request("S") == ("S", b"\x01")
    kind, data = client.recv()
    assert kind == "U"
    assert len(data) == struct.calcsize(fmt) == 1 + 8 + 48 + 4 + 4 + 4 + 4 + 4 + 24 + 48
    vals = struct.unpack(fmt, data)
    assert vals[0] == 1
    ts = vals[1]
    q = np.array(vals[2:8])
    np.testing.assert_allclose(q, Q_START, atol=1e-12)
    assert vals[8:11] == (7, 1, 1)  # RUNNING, NORMAL, STOPPED
    assert vals[11] == 0b01  # powered on, no program running
    assert vals[12] == 0b1  # normal mode
    assert vals[13:19] == (253,) * 6  # JOINT_MODE_RUNNING
    np.testing.assert_allclose(
        vals[19:25], matrix_to_pose_vector(forward_kinematics(Q_START)), atol=1e-9
    )
    assert ts >= 0.0
    assert client.request("P") == ("P", b"\x01")


def test_data_rate_and_timestamps(client, controller):
    _negotiate(client)
    freq = 50.0
    client.request("O", struct.pack(">d", freq) + b"timestamp")
    # Not request(): the first data package may overtake the reply to S and would be dropped,
    # but it is the one that fixes the schedule the later packages are checked against.
    client.send("S")
    stamps, replies = [], []
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        kind, body = client.recv()
        if kind == "U":
            stamps.append(struct.unpack(">d", body[1:9])[0])
        else:
            replies.append((kind, body))
    assert replies == [("S", b"\x01")]
    client.request("P")
    # Loose wall-clock bound (shared CI cores), tight bounds on the simulated timestamps. A sender
    # that wakes late sends the state it finds (a later tick, or a gap if it overslept a whole
    # period), so single periods vary; what must hold is that packages are tick states, never
    # ahead of the schedule, and on schedule on average.
    assert 10 <= len(stamps) <= 60, len(stamps)
    stamps = np.asarray(stamps)
    dt = controller.dt
    assert np.abs(stamps - np.round(stamps / dt) * dt).max() <= 1e-9
    k = np.arange(len(stamps))
    assert np.all(stamps - stamps[0] >= k / freq - 1e-9), np.diff(stamps)
    mean_period = (stamps[-1] - stamps[0]) / (len(stamps) - 1)
    assert mean_period == pytest.approx(1.0 / freq, abs=dt), np.diff(stamps)
    assert np.all(np.diff(stamps) > 0)


def test_pause_stops_stream_and_start_resumes(client):
    _negotiate(client)
    client.request("O", struct.pack(">d", 250.0) + b"timestamp")
    client.request("S")
    client.recv()
    assert client.request("P") == ("P", b"\x01")
    client.sock.settimeout(0.3)
    with pytest.raises(TimeoutError):
        while True:  # drain anything sent before the pause, then expect silence
            client.recv()
    client.sock.settimeout(TIMEOUT_REPLY)
    assert client.request("S") == ("S", b"\x01")
    assert client.recv()[0] == "U"


def test_protocol_v1_outputs_have_no_frequency_or_id(client):
    _negotiate(client, 1)
    kind, body = client.request("O", b"timestamp,actual_q")
    assert (kind, body) == ("O", b"DOUBLE,VECTOR6D")


def test_inputs_setup_in_use_and_write(controller, client):
    _negotiate(client)
    kind, body = client.request("I", b"input_int_register_0,input_double_register_1")
    assert kind == "I" and body[0] >= 1 and body[1:] == b"INT32,DOUBLE"
    rid = body[0]
    other = RawClient(controller.rtde_port)
    try:
        _negotiate(other)
        kind, body2 = other.request("I", b"input_int_register_0,nope")
        assert body2[0] == 0 and body2[1:] == b"IN_USE,NOT_FOUND"
    finally:
        other.close()
    client.request("O", struct.pack(">d", 125.0) + b"input_int_register_0,input_double_register_1")
    client.request("S")
    client.send("U", bytes([rid]) + struct.pack(">id", -42, 2.5))
    deadline = time.monotonic() + TIMEOUT_REPLY
    while True:
        kind, body = client.recv()
        if kind == "U" and struct.unpack(">id", body[1:]) == (-42, 2.5):
            break
        assert time.monotonic() < deadline, "input registers never read back"


def test_text_message_from_client_is_logged(client, controller):
    _negotiate(client)
    msg, src = b"hello controller", b"pytest"
    client.send("M", bytes([len(msg)]) + msg + bytes([len(src)]) + src + bytes([3]))
    client.request("v")  # round trip: the message was handled before this reply
    assert any(
        e.text == "hello controller" and e.source == "pytest" for e in controller.log_messages()
    )


def test_unknown_input_recipe_answers_text_message(client):
    _negotiate(client)
    client.send("U", bytes([99]) + b"\x00\x00\x00\x01")
    kind, body = client.recv()
    assert kind == "M"
    n = body[0]
    assert b"recipe" in body[1 : 1 + n]


def test_two_clients_stream_independently(controller):
    a, b = RawClient(controller.rtde_port), RawClient(controller.rtde_port)
    try:
        for c, f in ((a, 20.0), (b, 100.0)):
            _negotiate(c)
            c.request("O", struct.pack(">d", f) + b"timestamp,actual_q")
            c.request("S")
        for c in (a, b):
            kind, body = c.recv()
            assert kind == "U" and len(body) == 1 + 8 + 48
    finally:
        a.close()
        b.close()


def test_every_output_type_is_known():
    assert set(OUTPUT_TYPES.values()) <= set(TYPE_FORMATS)
    for k, size in {
        "BOOL": 1,
        "UINT8": 1,
        "UINT32": 4,
        "INT32": 4,
        "UINT64": 8,
        "DOUBLE": 8,
        "VECTOR3D": 24,
        "VECTOR6D": 48,
        "VECTOR6INT32": 24,
        "VECTOR6UINT32": 24,
    }.items():
        assert struct.calcsize(">" + TYPE_FORMATS[k]) == size


def test_speed_slider_input_sets_speed_scaling(client):
    _negotiate(client)
    kind, body = client.request("I", b"speed_slider_mask,speed_slider_fraction")
    assert body[1:] == b"UINT32,DOUBLE"
    rid = body[0]
    client.request("O", struct.pack(">d", 125.0) + b"speed_scaling,target_speed_fraction")
    client.request("S")
    client.send("U", bytes([rid]) + struct.pack(">Id", 1, 0.25))
    deadline = time.monotonic() + TIMEOUT_REPLY
    while True:
        kind, body = client.recv()
        if kind == "U" and struct.unpack(">dd", body[1:]) == (0.25, 0.25):
            break
        assert time.monotonic() < deadline, "speed scaling never changed"
