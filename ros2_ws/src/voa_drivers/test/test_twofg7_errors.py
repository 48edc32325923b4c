"""The 2FG7 client maps every transport or parse failure into the driver's error tree."""

from __future__ import annotations

import http.server
import threading
from collections.abc import Iterator

import pytest

from voa_drivers.errors import DriverOperationError, ProtocolError, VoaDriverError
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
