"""Fault state of the simulated RTDE stream, for tests of clients that must survive a bad wire.

:class:`RTDEFaults` only *holds* the faults; they are set through the fault-injection methods
of :class:`~.controller.SimulatedURController` (``inject_rtde_garbage``, ``silence_rtde``,
``delay_rtde``, ``resume_rtde``, ``refuse_rtde_protocol``, ``send_rtde_text_message``) and
applied by :class:`~.rtde_server.RTDEServer`, which reads them through
:class:`~.ports.ControllerPort`. Every member is thread-safe (set from a test or the clock
thread, read by the RTDE threads).
"""

from __future__ import annotations

import math
import threading
import time

__all__ = ["RTDEFaults", "RTDE_GARBAGE"]

#: Bytes that are no RTDE package: a header announcing 9 bytes of the unknown type 0x42 ('B').
RTDE_GARBAGE = b"\x00\x09\x42garbage!"


class RTDEFaults:
    """What the RTDE server does wrong on purpose.

    Attributes
    ----------
    refuse_protocol : bool
        Answer every ``REQUEST_PROTOCOL_VERSION`` with "not accepted".
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.refuse_protocol = False
        self._silenced_until: float | None = None
        self._delay_s = 0.0
        self._drip_bps = 0.0
        self._garbage: list[bytes] = []
        self._texts: list[tuple[str, str, int]] = []

    # --- garbage ---------------------------------------------------------------------------
    def inject_garbage(self, data: bytes) -> None:
        """Queue ``data`` for every connection streaming now, in place of its next package."""
        if not data:
            raise ValueError("garbage must be at least one byte")
        with self._lock:
            self._garbage.append(bytes(data))

    def garbage_count(self) -> int:
        """How many garbage injections were made so far (a new connection's start cursor)."""
        with self._lock:
            return len(self._garbage)

    def garbage_since(self, seen: int) -> list[bytes]:
        """The injections after the first ``seen`` ones, oldest first."""
        with self._lock:
            return self._garbage[seen:]

    # --- silence ---------------------------------------------------------------------------
    def silence(self, seconds: float | None) -> None:
        """Stop every data package for ``seconds`` of wall time (``None``: until resumed)."""
        if seconds is not None and not seconds > 0:
            raise ValueError(f"seconds must be > 0 or None, got {seconds}")
        with self._lock:
            span = math.inf if seconds is None else float(seconds)
            self._silenced_until = time.monotonic() + span

    def resume(self) -> None:
        """End a silence and a delay (packages held by a delay then go out at once)."""
        with self._lock:
            self._silenced_until = None
            self._delay_s = 0.0
            self._drip_bps = 0.0

    # --- delay -----------------------------------------------------------------------------
    def delay(self, seconds: float) -> None:
        """Hold every data package ``seconds`` of wall time after it was due, then send it (in
        order): a stalled link that later delivers its backlog, paced as it was produced."""
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"seconds must be finite and >= 0, got {seconds}")
        with self._lock:
            self._delay_s = float(seconds)

    def delay_s(self) -> float:
        """Current delay of data packages (s of wall time; 0 = none)."""
        with self._lock:
            return self._delay_s

    def silenced(self) -> bool:
        """True while data packages are withheld."""
        with self._lock:
            until = self._silenced_until
        return until is not None and time.monotonic() < until

    # --- slow drip --------------------------------------------------------------------------
    def drip(self, bytes_per_s: float) -> None:
        """Send everything (data packages and answers) at ``bytes_per_s``, a few bytes at a
        time: a server that still talks, too slowly (``0`` ends it)."""
        if not (math.isfinite(bytes_per_s) and bytes_per_s >= 0):
            raise ValueError(f"bytes_per_s must be finite and >= 0, got {bytes_per_s}")
        with self._lock:
            self._drip_bps = float(bytes_per_s)

    def drip_bps(self) -> float:
        """Current slow-drip rate (bytes/s; 0 = none)."""
        with self._lock:
            return self._drip_bps

    # --- text messages -----------------------------------------------------------------------
    def add_text_message(self, message: str, source: str, level: int) -> None:
        """Queue a text message for every connection, streaming now or starting later."""
        if not 0 <= int(level) <= 255:
            raise ValueError(f"level must fit one byte, got {level}")
        with self._lock:
            self._texts.append((str(message), str(source), int(level)))

    def text_messages_since(self, seen: int) -> list[tuple[str, str, int]]:
        """``(message, source, level)`` queued after the first ``seen`` ones, oldest first."""
        with self._lock:
            return self._texts[seen:]
