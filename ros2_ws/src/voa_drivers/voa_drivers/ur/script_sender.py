"""Send one URScript ``def ... end`` program to the controller's script port (30002 default).

Each :meth:`ScriptSender.send` opens a fresh TCP connection, sends the whole program, drains
whatever state bytes the secondary interface pushes back for a short linger time (so that closing
does not reset a connection with unread data before the controller has read the program) and
closes. The program keeps running on the controller after the socket closes.

On e-Series in *local* control mode the controller refuses URScript on 30001-30003 and drops the
connection: switch the robot to Remote Control (see ``docs/lab.md``).
"""

from __future__ import annotations

import logging
import select
import socket
import time

from ..errors import ConnectionFailed, ConnectionLost
from .urscript import URScriptProgram

__all__ = ["ScriptSender", "SECONDARY_PORT", "CONNECT_TIMEOUT_S", "SEND_TIMEOUT_S", "LINGER_S"]

_LOG = logging.getLogger(__name__)

#: Secondary client interface: accepts URScript, streams state at 10 Hz.
SECONDARY_PORT = 30002
#: Seconds to wait for the TCP connection to the script port.
CONNECT_TIMEOUT_S = 2.0
#: Seconds allowed for sending one program.
SEND_TIMEOUT_S = 2.0
#: Seconds to keep draining the connection after sending, before closing it.
LINGER_S = 0.1


class ScriptSender:
    """Client for the URScript port.

    Parameters
    ----------
    host : str
        Controller address.
    port : int
        Script port, 30002 by default.
    connect_timeout, send_timeout, linger : float
        Seconds; see :data:`CONNECT_TIMEOUT_S`, :data:`SEND_TIMEOUT_S`, :data:`LINGER_S`.
    """

    def __init__(
        self,
        host: str,
        port: int = SECONDARY_PORT,
        *,
        connect_timeout: float = CONNECT_TIMEOUT_S,
        send_timeout: float = SEND_TIMEOUT_S,
        linger: float = LINGER_S,
    ) -> None:
        self.host = host
        self.port = int(port)
        self.connect_timeout = float(connect_timeout)
        self.send_timeout = float(send_timeout)
        self.linger = float(linger)
        self.programs_sent = 0

    def send(self, program: URScriptProgram) -> str:
        """Send ``program`` and return the exact text sent.

        Raises
        ------
        ConnectionFailed
            If the port cannot be reached (nothing was sent).
        ConnectionLost
            If the connection drops while sending (the controller may have a partial program;
            a partial ``def`` block is not executed).
        """
        if not isinstance(program, URScriptProgram):
            raise TypeError("ScriptSender.send accepts only URScriptProgram objects")
        text = program.build()
        data = text.encode("ascii")
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout)
        except OSError as exc:
            raise ConnectionFailed(
                f"could not connect to the script port {self.host}:{self.port} "
                f"within {self.connect_timeout} s (is the robot in Remote Control?)"
            ) from exc
        try:
            sock.settimeout(self.send_timeout)
            try:
                sock.sendall(data)
            except OSError as exc:
                raise ConnectionLost(
                    f"script port {self.host}:{self.port} dropped while sending program "
                    f"{program.name!r}"
                ) from exc
            self.programs_sent += 1
            self._drain(sock)
        finally:
            sock.close()
        _LOG.debug(
            "sent program %s (%d bytes) to %s:%d", program.name, len(data), self.host, self.port
        )
        return text

    def _drain(self, sock: socket.socket) -> None:
        """Read and discard incoming bytes for ``linger`` seconds (or until the peer closes)."""
        deadline = time.monotonic() + self.linger
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            try:
                ready, _, _ = select.select([sock], [], [], remaining)
                if not ready:
                    return
                if not sock.recv(65536):
                    return
            except OSError:
                return
