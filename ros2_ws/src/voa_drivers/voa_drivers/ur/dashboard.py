"""Dashboard server client (port 29999): one text command per line, one reply line each.

Reply facts (UR dashboard server, e-Series): the server greets with
``Connected: Universal Robots Dashboard Server``; ``robotmode`` -> ``Robotmode: <MODE>``;
``safetystatus`` -> ``Safetystatus: <STATUS>``; ``programState`` -> ``<STATE> <program>``
(STOPPED, PLAYING, PAUSED); ``play`` -> ``Starting program`` / ``Failed to execute: play``;
``stop`` -> ``Stopped`` / ``Failed to execute: stop``; ``pause`` -> ``Pausing program`` /
``Failed to execute: pause``; ``unlock protective stop`` -> ``Protective stop releasing`` (refused
for 5 s after the stop); ``close safety popup`` -> ``closing safety popup``;
``is in remote control`` -> ``true`` / ``false``; ``running`` -> ``Program running: true|false``.

Only the fixed commands below are sent; no caller string reaches the socket.
"""

from __future__ import annotations

import enum
import logging
import select
import socket
import time
from dataclasses import dataclass

from ..errors import CommandRejected, ConnectionFailed, ConnectionLost, DriverTimeout, ProtocolError

__all__ = ["DashboardClient", "ProgramState", "DASHBOARD_PORT", "DashboardSafetyStatus"]

_LOG = logging.getLogger(__name__)

#: Dashboard server port.
DASHBOARD_PORT = 29999
#: Seconds for the TCP connect.
CONNECT_TIMEOUT_S = 2.0
#: Seconds to wait for one reply line (e-Series ``play``/``stop`` return when done).
REPLY_TIMEOUT_S = 5.0
#: Longest reply line accepted (bytes).
MAX_LINE = 4096
GREETING_PREFIX = "Connected: Universal Robots Dashboard Server"

ROBOT_MODES = frozenset(
    {"NO_CONTROLLER", "DISCONNECTED", "CONFIRM_SAFETY", "BOOTING", "POWER_OFF", "POWER_ON",
     "IDLE", "BACKDRIVE", "RUNNING", "UPDATING_FIRMWARE"}
)  # fmt: skip


class DashboardSafetyStatus(enum.Enum):
    """Values of the ``safetystatus`` reply."""

    NORMAL = "NORMAL"
    REDUCED = "REDUCED"
    PROTECTIVE_STOP = "PROTECTIVE_STOP"
    RECOVERY = "RECOVERY"
    SAFEGUARD_STOP = "SAFEGUARD_STOP"
    SYSTEM_EMERGENCY_STOP = "SYSTEM_EMERGENCY_STOP"
    ROBOT_EMERGENCY_STOP = "ROBOT_EMERGENCY_STOP"
    VIOLATION = "VIOLATION"
    FAULT = "FAULT"
    AUTOMATIC_MODE_SAFEGUARD_STOP = "AUTOMATIC_MODE_SAFEGUARD_STOP"
    SYSTEM_THREE_POSITION_ENABLING_STOP = "SYSTEM_THREE_POSITION_ENABLING_STOP"


@dataclass(frozen=True)
class ProgramState:
    """Parsed ``programState`` reply: ``state`` in STOPPED/PLAYING/PAUSED, program name or ''."""

    state: str
    program: str


class DashboardClient:
    """Text client for the dashboard server.

    Parameters
    ----------
    host : str
        Controller address.
    port : int
        Dashboard port (29999).
    connect_timeout, reply_timeout : float
        Seconds (see :data:`CONNECT_TIMEOUT_S`, :data:`REPLY_TIMEOUT_S`).
    """

    def __init__(
        self,
        host: str,
        port: int = DASHBOARD_PORT,
        *,
        connect_timeout: float = CONNECT_TIMEOUT_S,
        reply_timeout: float = REPLY_TIMEOUT_S,
    ) -> None:
        self.host = host
        self.port = int(port)
        self.connect_timeout = float(connect_timeout)
        self.reply_timeout = float(reply_timeout)
        self._sock: socket.socket | None = None
        self._buf = bytearray()

    def __enter__(self) -> DashboardClient:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def connect(self) -> None:
        """Connect and check the greeting line.

        Raises
        ------
        ConnectionFailed, ProtocolError, DriverTimeout
        """
        self.close()
        try:
            self._sock = socket.create_connection(
                (self.host, self.port), timeout=self.connect_timeout
            )
        except OSError as exc:
            raise ConnectionFailed(
                f"could not connect to the dashboard server {self.host}:{self.port}"
            ) from exc
        self._buf = bytearray()
        try:
            greeting = self._read_line("the dashboard greeting")
            if not greeting.startswith(GREETING_PREFIX):
                raise ProtocolError(f"unexpected dashboard greeting {greeting!r}")
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Close the connection (idempotent)."""
        sock, self._sock = self._sock, None
        if sock is not None:
            try:
                sock.close()
            except OSError:
                pass

    def _read_line(self, what: str) -> str:
        deadline = time.monotonic() + self.reply_timeout
        while b"\n" not in self._buf:
            if len(self._buf) > MAX_LINE:
                self.close()
                raise ProtocolError(f"dashboard reply longer than {MAX_LINE} bytes")
            if self._sock is None:
                raise ConnectionLost("dashboard connection is closed")
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.close()
                raise DriverTimeout(f"no dashboard reply ({what}) within {self.reply_timeout} s")
            try:
                ready, _, _ = select.select([self._sock], [], [], remaining)
                data = self._sock.recv(4096) if ready else None
            except OSError as exc:
                self.close()
                raise ConnectionLost(f"dashboard connection dropped waiting for {what}") from exc
            if data is None:
                continue
            if not data:
                self.close()
                raise ConnectionLost(f"dashboard server closed the connection ({what})")
            self._buf += data
        idx = self._buf.index(b"\n")
        raw = bytes(self._buf[:idx])
        del self._buf[: idx + 1]
        try:
            return raw.decode("utf-8").strip()
        except UnicodeDecodeError as exc:
            raise ProtocolError("dashboard reply is not UTF-8") from exc

    def _command(self, command: str) -> str:
        if self._sock is None:
            self.connect()
        assert self._sock is not None
        try:
            self._sock.sendall(command.encode("ascii") + b"\n")
        except OSError as exc:
            self.close()
            raise ConnectionLost(f"dashboard connection dropped sending {command!r}") from exc
        reply = self._read_line(f"reply to {command!r}")
        _LOG.debug("dashboard %r -> %r", command, reply)
        return reply

    def _expect(self, command: str, success_prefix: str) -> str:
        reply = self._command(command)
        if not reply.lower().startswith(success_prefix.lower()):
            raise CommandRejected(f"dashboard {command!r} failed: {reply!r}")
        return reply

    # -- queries -----------------------------------------------------------------------------
    def robotmode(self) -> str:
        """Robot mode name (e.g. ``'RUNNING'``) from ``Robotmode: <MODE>``."""
        reply = self._command("robotmode")
        prefix = "Robotmode:"
        if not reply.startswith(prefix):
            raise ProtocolError(f"unexpected robotmode reply {reply!r}")
        mode = reply[len(prefix) :].strip()
        if mode not in ROBOT_MODES:
            raise ProtocolError(f"unknown robot mode {mode!r}")
        return mode

    def safetystatus(self) -> DashboardSafetyStatus:
        """Safety status from ``Safetystatus: <STATUS>``."""
        reply = self._command("safetystatus")
        prefix = "Safetystatus:"
        if not reply.startswith(prefix):
            raise ProtocolError(f"unexpected safetystatus reply {reply!r}")
        try:
            return DashboardSafetyStatus(reply[len(prefix) :].strip())
        except ValueError as exc:
            raise ProtocolError(f"unknown safety status in {reply!r}") from exc

    def program_state(self) -> ProgramState:
        """``programState``: first word the state, the rest the program name (may be empty)."""
        reply = self._command("programState")
        state, _, program = reply.partition(" ")
        if state not in {"STOPPED", "PLAYING", "PAUSED"}:
            raise ProtocolError(f"unexpected programState reply {reply!r}")
        return ProgramState(state, program.strip())

    def is_in_remote_control(self) -> bool:
        """``is in remote control`` -> bool (SW 5.6+)."""
        reply = self._command("is in remote control").lower()
        if reply not in {"true", "false"}:
            raise ProtocolError(f"unexpected 'is in remote control' reply {reply!r}")
        return reply == "true"

    def running(self) -> bool:
        """``running`` -> ``Program running: true|false``."""
        reply = self._command("running")
        prefix = "program running:"
        if not reply.lower().startswith(prefix):
            raise ProtocolError(f"unexpected 'running' reply {reply!r}")
        value = reply[len(prefix) :].strip().lower()
        if value not in {"true", "false"}:
            raise ProtocolError(f"unexpected 'running' reply {reply!r}")
        return value == "true"

    # -- actions -----------------------------------------------------------------------------
    def play(self) -> str:
        """Start the loaded program (raises :class:`CommandRejected` on failure)."""
        return self._expect("play", "Starting program")

    def stop(self) -> str:
        """Stop the running program."""
        return self._expect("stop", "Stopped")

    def pause(self) -> str:
        """Pause the running program."""
        return self._expect("pause", "Pausing program")

    def unlock_protective_stop(self) -> str:
        """Release a protective stop (refused within 5 s of it; inspect the cause first)."""
        return self._expect("unlock protective stop", "Protective stop releasing")

    def close_safety_popup(self) -> str:
        """Close the safety popup on the pendant."""
        return self._expect("close safety popup", "closing safety popup")
