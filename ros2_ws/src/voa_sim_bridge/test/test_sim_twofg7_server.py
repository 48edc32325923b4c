"""The simulated 2FG7 XML-RPC server and its kinematic finger model."""

from __future__ import annotations

import http.client
import socket
import sys
import threading
import time
import xmlrpc.client
from pathlib import Path

import pytest

try:
    import voa_sim_bridge  # noqa: F401
except ImportError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from voa_sim_bridge.twofg7_server import (
    FAULT_INVALID_PARAMS,
    FAULT_NOT_CONNECTED,
    STATUS_GRIPPED,
    STATUS_NO_GRIP,
    TWOFG_DEVICE_ID,
    SimulatedTwoFG7,
)
from voa_sim_bridge.ur_controller import KinematicGripperBackend

pytestmark = pytest.mark.timeout(60)

TIMEOUT_MOTION = 5.0
#: Client-side socket timeout of a normal call (s): far above a loopback call's duration.
CLIENT_TIMEOUT_S = 3.0
#: How long a test waits on a silent connection before failing (s).
HALF_OPEN_WATCH_S = 10.0


class _TimeoutTransport(xmlrpc.client.Transport):
    """XML-RPC transport with a socket timeout, so a blocked server fails the test instead of
    hanging it."""

    def __init__(self, timeout: float) -> None:
        super().__init__()
        self._timeout = timeout

    def make_connection(self, host: str) -> http.client.HTTPConnection:
        conn = super().make_connection(host)
        conn.timeout = self._timeout
        return conn


def _wait_idle(proxy, timeout: float = TIMEOUT_MOTION) -> None:
    deadline = time.monotonic() + timeout
    time.sleep(0.02)
    while proxy.twofg_get_busy(0):
        if time.monotonic() > deadline:
            raise TimeoutError("gripper still busy")
        time.sleep(0.01)


@pytest.fixture
def gripper():
    return KinematicGripperBackend()


def _serve(gripper, **kwargs):
    srv = SimulatedTwoFG7(gripper, port=0, **kwargs).start()
    yield srv
    srv.stop()
    alive = [t.name for t in threading.enumerate() if t.name.startswith("twofg7-")]
    assert not alive, f"threads left after stop(): {alive}"


@pytest.fixture
def server(gripper):
    yield from _serve(gripper)


@pytest.fixture
def proxy(server):
    return xmlrpc.client.ServerProxy(server.url)


@pytest.fixture
def stepped_server(gripper):
    """Fingers move only when the test calls ``step``: assertions on a motion in progress
    must not depend on how fast this process gets scheduled."""
    yield from _serve(gripper, drive_backend=False)


@pytest.fixture
def stepped_proxy(stepped_server):
    return xmlrpc.client.ServerProxy(stepped_server.url)


def test_device_and_range_queries(proxy):
    assert proxy.cb_is_device_connected(0, TWOFG_DEVICE_ID) is True
    assert proxy.cb_is_device_connected(0, 0x20) is False
    assert proxy.cb_is_device_connected(1, TWOFG_DEVICE_ID) is False
    assert proxy.twofg_get_min_external_width(0) == pytest.approx(1.0)
    assert proxy.twofg_get_max_external_width(0) == pytest.approx(39.0)
    assert proxy.twofg_get_min_internal_width(0) == pytest.approx(11.0)
    assert proxy.twofg_get_max_internal_width(0) == pytest.approx(49.0)
    assert proxy.twofg_get_external_width(0) == pytest.approx(39.0)
    assert proxy.twofg_get_max_force(0) == 140
    assert proxy.twofg_get_status(0) == STATUS_NO_GRIP
    assert proxy.twofg_get_busy(0) is False


def test_empty_close_ends_at_min_width_without_grip(proxy):
    assert proxy.twofg_grip_external(0, 1.0, 40, 100) == 0
    _wait_idle(proxy)
    assert proxy.twofg_get_external_width(0) == pytest.approx(1.0)
    assert proxy.twofg_get_grip_detected(0) is False
    assert proxy.twofg_get_force(0) == 0.0


def test_close_on_object_detects_grip_then_release(gripper, stepped_server, stepped_proxy):
    proxy = stepped_proxy
    gripper.object_width = 0.020
    proxy.twofg_grip_external(0, 5.0, 60, 50)
    assert proxy.twofg_get_busy(0) is True
    stepped_server.step(0.05)  # 19 mm to the object at 0.225 m/s takes ~84 ms
    assert proxy.twofg_get_busy(0) is True
    stepped_server.step(1.0)
    assert proxy.twofg_get_busy(0) is False
    assert proxy.twofg_get_external_width(0) == pytest.approx(20.0)
    assert proxy.twofg_get_grip_detected(0) is True
    assert proxy.twofg_get_status(0) == STATUS_GRIPPED
    assert proxy.twofg_get_force(0) == pytest.approx(60.0)
    # release = grip to the max width
    proxy.twofg_grip_external(0, proxy.twofg_get_max_external_width(0), 40, 100)
    stepped_server.step(1.0)
    assert proxy.twofg_get_busy(0) is False
    assert proxy.twofg_get_external_width(0) == pytest.approx(39.0)
    assert proxy.twofg_get_grip_detected(0) is False


def test_internal_grip_blocked_by_hole(gripper, proxy):
    proxy.twofg_grip_external(0, 1.0, 40, 100)
    _wait_idle(proxy)
    gripper.object_width = 0.030  # a 30 mm hole around the closed fingers
    proxy.twofg_grip_internal(0, 45.0, 40, 100)
    _wait_idle(proxy)
    assert proxy.twofg_get_internal_width(0) == pytest.approx(30.0)
    assert proxy.twofg_get_grip_detected(0) is True


def test_stop_halts_fingers(stepped_server, stepped_proxy):
    proxy = stepped_proxy
    proxy.twofg_grip_external(0, 1.0, 40, 10)  # slow: 38 mm at 45 mm/s
    stepped_server.step(0.2)
    assert proxy.twofg_stop(0) == 0
    w = proxy.twofg_get_external_width(0)
    assert 1.0 < w < 39.0
    assert proxy.twofg_get_busy(0) is False
    stepped_server.step(0.1)
    assert proxy.twofg_get_external_width(0) == pytest.approx(w)


@pytest.mark.parametrize(
    ("args", "needle", "code"),
    [
        ((0, 20.0, 10, 50), "force", FAULT_INVALID_PARAMS),
        ((0, 20.0, 150, 50), "force", FAULT_INVALID_PARAMS),
        ((0, 20.0, 40, 5), "speed", FAULT_INVALID_PARAMS),
        ((0, 20.0, 40, 101), "speed", FAULT_INVALID_PARAMS),
        ((0, 0.5, 40, 50), "width", FAULT_INVALID_PARAMS),
        ((0, 45.0, 40, 50), "width", FAULT_INVALID_PARAMS),
        ((0, "wide", 40, 50), "number", FAULT_INVALID_PARAMS),
        ((1, 20.0, 40, 50), "no 2FG", FAULT_NOT_CONNECTED),
    ],
)
def test_bad_arguments_are_faults_and_do_nothing(proxy, args, needle, code):
    with pytest.raises(xmlrpc.client.Fault) as err:
        proxy.twofg_grip_external(*args)
    assert err.value.faultCode == code
    assert needle in err.value.faultString
    assert proxy.twofg_get_busy(0) is False
    assert proxy.twofg_get_external_width(0) == pytest.approx(39.0)


def test_wrong_arity_and_unknown_method_are_faults(proxy):
    with pytest.raises(xmlrpc.client.Fault):
        proxy.twofg_grip_external(0, 20.0)
    with pytest.raises(xmlrpc.client.Fault):
        proxy.twofg_release_external(0, 30.0, 50)


def test_externally_stepped_backend():
    gripper = KinematicGripperBackend()
    with SimulatedTwoFG7(gripper, port=0, drive_backend=False) as srv:
        proxy = xmlrpc.client.ServerProxy(srv.url)
        proxy.twofg_grip_external(0, 29.0, 40, 100)
        time.sleep(0.1)
        assert proxy.twofg_get_external_width(0) == pytest.approx(39.0)  # nobody stepped it
        srv.step(0.01)  # 0.45 m/s * 10 ms = 4.5 mm
        assert proxy.twofg_get_external_width(0) == pytest.approx(34.5)
        srv.step(1.0)
        assert proxy.twofg_get_external_width(0) == pytest.approx(29.0)


def test_loopback_only():
    with pytest.raises(ValueError):
        SimulatedTwoFG7(host="0.0.0.0")


def test_kinematic_gripper_validation():
    with pytest.raises(ValueError):
        KinematicGripperBackend(min_width=0.04, max_width=0.01)
    g = KinematicGripperBackend()
    with pytest.raises(ValueError):
        g.command(0.01, 40, 0.0, True)
    with pytest.raises(ValueError):
        g.step(0.0)


def _half_open(port: int) -> socket.socket:
    """A client that connects, sends the start of a request and then stays silent."""
    s = socket.create_connection(("127.0.0.1", port), timeout=HALF_OPEN_WATCH_S)
    s.sendall(
        b"POST /RPC2 HTTP/1.0\r\nContent-Type: text/xml\r\nContent-Length: 400\r\n\r\n"
        b"<?xml version='1.0'?><methodCall><methodName>twofg_get_busy"
    )
    return s


def test_a_silent_half_open_client_does_not_block_other_clients(gripper) -> None:
    with SimulatedTwoFG7(gripper, port=0, connection_timeout=30.0) as srv:
        silent = _half_open(srv.port)
        try:
            # The old single-threaded server read the silent client's body first: this call got
            # no answer within its client timeout (socket.timeout).
            proxy = xmlrpc.client.ServerProxy(
                srv.url, transport=_TimeoutTransport(CLIENT_TIMEOUT_S)
            )
            assert proxy.twofg_get_max_external_width(0) == pytest.approx(39.0)
            assert proxy.twofg_get_busy(0) is False
        finally:
            silent.close()


def test_a_silent_connection_is_closed_after_the_connection_timeout(gripper) -> None:
    with SimulatedTwoFG7(gripper, port=0, connection_timeout=0.2) as srv:
        silent = _half_open(srv.port)
        try:
            # The server gives up on the silent client: it answers the cut-short request with
            # an HTTP 500 and closes the connection (the end of the stream arrives well before
            # the watch timeout; the old server never answered: socket.timeout).
            received = b""
            while chunk := silent.recv(1024):
                received += chunk
            assert received.startswith(b"HTTP/1.0 500")
        finally:
            silent.close()
        proxy = xmlrpc.client.ServerProxy(srv.url, transport=_TimeoutTransport(CLIENT_TIMEOUT_S))
        assert proxy.twofg_get_busy(0) is False


def test_connection_timeout_must_be_positive(gripper) -> None:
    with pytest.raises(ValueError, match="connection_timeout"):
        SimulatedTwoFG7(gripper, port=0, connection_timeout=0.0)
