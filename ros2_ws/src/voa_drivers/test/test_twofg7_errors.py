"""The 2FG7 client maps every transport or parse failure into the driver's error tree."""

from __future__ import annotations

import http.server
import socket
import threading
import time
import xmlrpc.client
import xmlrpc.server
from collections.abc import Iterator

import pytest

from voa_drivers.errors import DriverOperationError, DriverTimeout, ProtocolError, VoaDriverError
from voa_drivers.twofg7 import TwoFG7Client

pytestmark = pytest.mark.timeout(30)


class _Replies(http.server.BaseHTTPRequestHandler):
    body = b""
    content_type = "text/xml"

    def do_POST(self) -> None:
        self.rfile.read(int(self.headers.get("Content-Length", 0)))
        self.send_response(200)
        self.send_header("Content-Type", self.content_type)
        self.send_header("Content-Length", str(len(self.body)))
        self.end_headers()
        self.wfile.write(self.body)

    def log_message(self, *args: object) -> None:
        pass


def _server(body: bytes, content_type: str = "text/xml") -> Iterator[int]:
    handler = type("H", (_Replies,), {"body": body, "content_type": content_type})
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    t = threading.Thread(target=srv.serve_forever, daemon=True)
    t.start()
    try:
        yield srv.server_address[1]
    finally:
        srv.shutdown()
        srv.server_close()
        t.join(5.0)


@pytest.mark.parametrize(
    "body",
    [
        b"<html><body>502 Bad Gateway</body></html>",  # a proxy's page: not XML-RPC
        b"\x00\xffgarbage",  # not XML at all (ExpatError inside xmlrpc.client)
        b"<?xml version='1.0'?><methodResponse><params><param><value><int>x</int></value>"
        b"</param></params></methodResponse>",  # XML-RPC with a malformed value
    ],
    ids=["html", "garbage", "bad-value"],
)
def test_a_reply_that_is_not_xml_rpc_is_a_protocol_error(body):
    gen = _server(body)
    port = next(gen)
    try:
        client = TwoFG7Client("127.0.0.1", port, timeout=2.0)
        with pytest.raises(ProtocolError, match="malformed XML-RPC response") as info:
            client.connect()
        assert isinstance(info.value, DriverOperationError)
        assert isinstance(info.value, VoaDriverError)
        assert info.value.__cause__ is not None  # raised from the parser's error
    finally:
        next(gen, None)


# -- typed, bounded replies ---------------------------------------------------------------------
class _Device:
    """A 2FG7 on a real XML-RPC server whose replies a test sets (``replies[method]``)."""

    def __init__(self, **replies: object) -> None:
        self.replies: dict[str, object] = {
            "cb_is_device_connected": True,
            "twofg_get_min_external_width": 1.0,
            "twofg_get_max_external_width": 39.0,
            "twofg_grip_external": 0,
            "twofg_get_busy": False,
            "twofg_get_grip_detected": False,
            "twofg_get_external_width": 30.0,
            "twofg_get_force": 40.0,
        }
        self.replies.update(replies)
        self.server = xmlrpc.server.SimpleXMLRPCServer(
            ("127.0.0.1", 0), allow_none=True, logRequests=False
        )
        for name in self.replies:
            self.server.register_function(self._reply(name), name)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def _reply(self, name: str):
        def reply(*args: object) -> object:
            return self.replies[name]

        return reply

    def __enter__(self) -> int:
        self.thread.start()
        return self.server.server_address[1]

    def __exit__(self, *exc: object) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join(5.0)


@pytest.mark.parametrize(
    ("method", "reply", "match"),
    [
        ("twofg_get_grip_detected", "False", r"replied 'False' \(str\), expected a boolean"),
        ("twofg_get_grip_detected", None, r"replied None \(NoneType\), expected a boolean"),
        ("twofg_get_grip_detected", 1, r"replied 1 \(int\), expected a boolean"),
        ("twofg_get_external_width", float("inf"), r"replied inf mm, outside the plausible"),
        ("twofg_get_external_width", float("nan"), r"replied nan mm"),
        ("twofg_get_external_width", None, r"replied None \(NoneType\), expected a number"),
        ("twofg_get_external_width", "30.0", r"replied '30.0' \(str\), expected a number"),
        ("twofg_get_external_width", -3.0, r"replied -3.0 mm, outside the plausible \[0, 100\]"),
        ("twofg_get_busy", "no", r"twofg_get_busy replied 'no'"),
    ],
)
def test_a_reply_of_the_wrong_type_is_a_protocol_error_not_a_grip(method, reply, match):
    """A detected grip with a held object (30 mm) would be a success; one bad reply is not."""
    with _Device(**{"twofg_get_grip_detected": True, method: reply}) as port:
        with TwoFG7Client("127.0.0.1", port, timeout=2.0) as client:
            with pytest.raises(ProtocolError, match=match):
                client.grip(10.0, 40, 50)


def test_well_typed_replies_still_grip():
    with _Device(twofg_get_grip_detected=True) as port:
        with TwoFG7Client("127.0.0.1", port, timeout=2.0) as client:
            res = client.grip(10.0, 40, 50)
            assert res is not None and res.success and res.width_mm == 30.0
            assert client.force() == 40.0


def test_a_device_flag_of_the_wrong_type_fails_connect():
    with _Device(cb_is_device_connected="False") as port:
        with pytest.raises(ProtocolError, match="cb_is_device_connected replied 'False'"):
            TwoFG7Client("127.0.0.1", port, timeout=2.0).connect()


# -- a total deadline per call ------------------------------------------------------------------
#: The slow server's pace: one byte per this many seconds, below the client's timeout, so a
#: timeout per socket operation never fires.
DRIP_S = 0.8
CALL_TIMEOUT_S = 1.0


class _SlowDrip:
    """A loopback server that answers every request with a valid XML-RPC reply, one byte every
    DRIP_S seconds."""

    REPLY = xmlrpc.client.dumps((True,), methodresponse=True).encode()

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
        self.port = self.sock.getsockname()[1]
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            with conn:
                conn.recv(65536)  # the request (small: one segment)
                head = (
                    f"HTTP/1.1 200 OK\r\nContent-Type: text/xml\r\n"
                    f"Content-Length: {len(self.REPLY)}\r\n\r\n"
                ).encode()
                for b in head + self.REPLY:
                    if self.stop.wait(DRIP_S):
                        return
                    try:
                        conn.sendall(bytes([b]))
                    except OSError:
                        break

    def __enter__(self) -> _SlowDrip:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.sock.close()
        self.thread.join(5.0)


def test_a_slowly_dripping_server_hits_the_total_deadline():
    with _SlowDrip() as srv:
        client = TwoFG7Client("127.0.0.1", srv.port, timeout=CALL_TIMEOUT_S)
        t0 = time.monotonic()
        with pytest.raises(DriverTimeout, match=f"no answer within {CALL_TIMEOUT_S} s"):
            client.connect()
        elapsed = time.monotonic() - t0
        # the deadline, plus the wake-up of the blocked receive that notices it
        assert elapsed < CALL_TIMEOUT_S + DRIP_S / 2, elapsed
