"""LDS-01 serial driver (plain Python, no ROS), modelled on python-can's bus classes.

``Lds01Driver(port).read(timeout)`` returns the next :class:`~voa_drivers.lds01.scan.LaserScanData`
or ``None`` on timeout; ``close()`` stops the motor and is idempotent; the driver is a context
manager. The port is opened with :func:`serial.serial_for_url`, so a device path, a pty slave
path (tests) or ``loop://`` all work.

Connection handling: when a read or write fails (device unplugged, pty master closed) the driver
closes the port, logs once, and tries to reopen it on later ``read`` calls with exponential
backoff (``reconnect_initial_s`` doubling up to ``reconnect_max_s``), restarting the motor when
it succeeds. When no valid packet arrives for ``stall_timeout_s`` it re-sends the motor start
byte (once per stall period). Every state change (:class:`DriverState`) is logged exactly once.

Time: each packet's arrival is taken on the monotonic clock (``monotonic_clock``), and the
revolution's first-beam time is estimated on it from the packets' byte times
(:class:`~voa_drivers.lds01.protocol.RevolutionAssembler`); ``LaserScan.header.stamp`` is the
time of the first beam. When a scan is complete that time is mapped to the stamp clock
(``wall_clock``: system time by default; the ROS node passes its ROS clock) *at that moment*:
``stamp = wall_clock() - (monotonic_clock() - first_beam_time)``. The offset between the two
clocks is read for every scan, not once at start, so after an NTP step (or slew) of the system
clock the next scan's stamps follow the new time, as every other node's stamps and the
recorder's receive times do; within a scan the beam times keep the monotonic clock's precision.
(Before #22 the offset was taken once at construction: after a step the stamps stayed off by
the step for the driver's whole life.)

Stamps never run backwards by less than :data:`MAX_STAMP_REORDER_S`: the first-beam estimate
assumes bytes at the line rate, and bytes that arrive in bursts (a USB-serial adapter's latency
timer, a pty faster than the line, a reader thread scheduled late) can put a revolution's
estimate a few ms before its predecessor's. Such a scan is stamped 1 us after the previous one
(counted: ``Lds01Stats.stamps_corrected``); a larger step back is the stamp clock's own (NTP)
and is followed as above.
"""

from __future__ import annotations

import collections
import enum
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import serial

from voa_core.laser_scan import LaserScanData

from ..errors import DriverInitError, DriverOperationError
from .protocol import (
    DEFAULT_RPM_RANGE,
    LdsPacketParser,
    RejectReason,
    Revolution,
    RevolutionAssembler,
)
from .scan import DEFAULT_RANGE_MAX, DEFAULT_RANGE_MIN, revolution_to_scan

__all__ = [
    "CMD_START_MOTOR",
    "CMD_STOP_MOTOR",
    "DriverState",
    "Lds01Driver",
    "Lds01Stats",
]

CMD_START_MOTOR = b"b"
CMD_STOP_MOTOR = b"e"
DEFAULT_BAUD = 230400
POLL_S = 0.05  # longest single blocking serial read [s]; bounds close() latency
WRITE_TIMEOUT_S = 0.5  # serial write timeout [s]
MAX_QUEUED_SCANS = 4  # scans kept when the caller reads slower than the device spins

_LOG = logging.getLogger(__name__)


class DriverState(enum.Enum):
    """Connection state of :class:`Lds01Driver` (each change is logged once)."""

    CONNECTED = "connected"
    """Port open, motor start sent, no valid packet yet."""
    STREAMING = "streaming"
    """Valid packets are arriving."""
    MOTOR_STOPPED = "motor_stopped"
    """Packets arrive but report 0 rpm."""
    NO_DATA = "no_data"
    """Port open but no valid packet for ``stall_timeout_s``."""
    DISCONNECTED = "disconnected"
    """Port lost; reopening with backoff."""
    CLOSED = "closed"
    """``close()`` was called."""


@dataclass(frozen=True)
class Lds01Stats:
    """Snapshot of the driver's counters (see :meth:`Lds01Driver.stats`)."""

    state: DriverState
    bytes_read: int
    packets_ok: int
    rejects: dict[str, int]
    """Parser rejections by :class:`~voa_drivers.lds01.protocol.RejectReason` value."""
    revolutions_complete: int
    revolutions_incomplete: int
    """Emitted with a few packets missing (NaN beams)."""
    revolutions_dropped: int
    scans_published: int
    scans_overflowed: int
    """Scans discarded because the caller did not read them in time."""
    disconnects: int
    reconnects: int
    stamps_corrected: int = 0
    """Scans stamped just after their predecessor because their estimated first-beam time
    was not after it (bursty arrival; see the module docstring)."""


#: Largest step back of a scan's stamp that is taken for arrival jitter and corrected
#: (half a revolution at 300 rpm); a larger one is the stamp clock's step and is followed.
MAX_STAMP_REORDER_S = 0.1


class Lds01Driver:
    """Driver for the ROBOTIS LDS-01 (HLS-LFCD2) 360-degree lidar.

    Parameters
    ----------
    port : str
        Device path (``/dev/ttyUSB0``, a udev symlink, a pty slave path) or any pyserial URL.
    baud : int
        Baud rate (the device uses 230400, 8N1).
    checksum : bool
        Enable the unverified packet checksum (see :mod:`voa_drivers.lds01.protocol`).
    rpm_range : (float, float)
        Plausible motor speed [rpm]; packets outside are rejected and counted.
    range_min, range_max : float
        Valid range interval [m] for the REP 117 mapping.
    max_missing_packets : int
        A revolution missing more packets than this is dropped (0..58).
    reconnect_initial_s, reconnect_max_s : float
        Backoff of reopen attempts [s]: doubles from initial up to max.
    stall_timeout_s : float
        After this long [s] without a valid packet the state becomes NO_DATA and the motor start
        byte is re-sent.
    logger : logging.Logger, optional
        Where state changes are logged (default ``voa_drivers.lds01.driver``).
    serial_factory : callable, optional
        Replaces :func:`serial.serial_for_url` (tests).
    wall_clock : callable, optional
        Clock of the stamps [s since the Unix epoch], read once per scan (default
        ``time.time``; the node passes its ROS clock; tests step it).
    monotonic_clock : callable, optional
        Clock of arrival times, backoff and stall timing [s] (default ``time.monotonic``).

    Raises
    ------
    DriverInitError
        If the port cannot be opened or the motor start cannot be written at construction.
    """

    def __init__(
        self,
        port: str,
        baud: int = DEFAULT_BAUD,
        *,
        checksum: bool = False,
        rpm_range: tuple[float, float] = DEFAULT_RPM_RANGE,
        range_min: float = DEFAULT_RANGE_MIN,
        range_max: float = DEFAULT_RANGE_MAX,
        max_missing_packets: int = 6,
        reconnect_initial_s: float = 0.25,
        reconnect_max_s: float = 5.0,
        stall_timeout_s: float = 2.0,
        logger: logging.Logger | None = None,
        serial_factory: Callable[..., Any] | None = None,
        wall_clock: Callable[[], float] = time.time,
        monotonic_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not isinstance(port, str) or not port:
            raise ValueError(f"port must be a non-empty string, got {port!r}")
        if int(baud) <= 0:
            raise ValueError(f"baud must be positive, got {baud!r}")
        if not 0.0 <= range_min < range_max:
            raise ValueError(f"need 0 <= range_min < range_max, got {range_min}, {range_max}")
        if not 0.0 < reconnect_initial_s <= reconnect_max_s:
            raise ValueError("need 0 < reconnect_initial_s <= reconnect_max_s")
        if not stall_timeout_s > 0.0:
            raise ValueError(f"stall_timeout_s must be positive, got {stall_timeout_s!r}")
        self.port = port
        self.baud = int(baud)
        self.range_min = float(range_min)
        self.range_max = float(range_max)
        self.reconnect_initial_s = float(reconnect_initial_s)
        self.reconnect_max_s = float(reconnect_max_s)
        self.stall_timeout_s = float(stall_timeout_s)
        self._log = logger if logger is not None else _LOG
        self._factory = serial_factory if serial_factory is not None else serial.serial_for_url
        self._mono = monotonic_clock
        self._wall = wall_clock
        byte_time = 10.0 / self.baud  # 8N1: start + 8 data + stop bits
        self._parser = LdsPacketParser(
            checksum=checksum, rpm_range=rpm_range, byte_time_s=byte_time
        )
        self._assembler = RevolutionAssembler(
            max_missing_packets=max_missing_packets, byte_time_s=byte_time
        )
        self._scans: collections.deque[LaserScanData] = collections.deque()
        self._io_lock = threading.Lock()  # serialises port I/O between read() and close()
        self._stats_lock = threading.Lock()
        self._serial: Any = None
        self._closed = False
        self._state: DriverState | None = None
        self._bytes_read = 0
        self._scans_published = 0
        self._scans_overflowed = 0
        self._disconnects = 0
        self._reconnects = 0
        self._stamps_corrected = 0
        self._last_stamp: float | None = None
        self._backoff_s = self.reconnect_initial_s
        self._next_attempt = 0.0
        self._last_packet_t = 0.0
        self._last_kick_t = 0.0
        try:
            self._open()
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DriverInitError(f"cannot open LDS-01 port {port!r}: {exc}") from exc

    # --- public API ---------------------------------------------------------------------------
    def now(self) -> float:
        """Current time of the stamp clock [s since the Unix epoch]."""
        return self._wall()

    @property
    def state(self) -> DriverState:
        """Current connection state."""
        with self._stats_lock:
            assert self._state is not None
            return self._state

    def read(self, timeout: float | None = None) -> LaserScanData | None:
        """Return the next complete scan, or None if none arrived within ``timeout``.

        Parameters
        ----------
        timeout : float or None
            Longest wait [s]; 0 polls once; None waits until a scan arrives.

        Returns
        -------
        LaserScanData or None

        Raises
        ------
        DriverOperationError
            If the driver was closed.
        """
        if timeout is not None and not timeout >= 0.0:
            raise ValueError(f"timeout must be >= 0 or None, got {timeout!r}")
        deadline = None if timeout is None else self._mono() + timeout
        while True:
            with self._io_lock:
                if self._closed:
                    raise DriverOperationError("Lds01Driver.read() after close()")
                if self._scans:
                    return self._scans.popleft()
                remaining = POLL_S if deadline is None else max(0.0, deadline - self._mono())
                wait = self._step(min(remaining, POLL_S))
                if self._scans:
                    return self._scans.popleft()
            if deadline is not None and self._mono() >= deadline:
                return None
            if wait > 0.0:
                if deadline is not None:
                    wait = min(wait, max(0.0, deadline - self._mono()))
                time.sleep(wait)

    def stats(self) -> Lds01Stats:
        """Return a consistent snapshot of all counters (thread-safe)."""
        with self._stats_lock:
            counts = self._assembler.counts
            assert self._state is not None
            return Lds01Stats(
                state=self._state,
                bytes_read=self._bytes_read,
                packets_ok=self._parser.packets_ok,
                rejects={r.value: n for r, n in self._parser.rejects.items()},
                revolutions_complete=counts.complete,
                revolutions_incomplete=counts.incomplete_emitted,
                revolutions_dropped=counts.dropped,
                scans_published=self._scans_published,
                scans_overflowed=self._scans_overflowed,
                disconnects=self._disconnects,
                reconnects=self._reconnects,
                stamps_corrected=self._stamps_corrected,
            )

    def close(self) -> None:
        """Stop the motor (``e``) and close the port. Safe to call more than once."""
        with self._io_lock:
            if self._closed:
                return
            self._closed = True
            ser, self._serial = self._serial, None
            if ser is not None:
                try:
                    ser.write(CMD_STOP_MOTOR)
                    ser.flush()
                except Exception as exc:  # close() must not fail on a broken transport
                    self._log.debug("LDS-01: could not send motor stop on %s: %s", self.port, exc)
                finally:
                    _close_quietly(ser)
            self._set_state(DriverState.CLOSED)

    def __enter__(self) -> Lds01Driver:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:  # best effort; close() is the contract
        try:
            if not self._closed and self._serial is not None:
                _close_quietly(self._serial)
        except AttributeError:
            pass

    # --- internals (called with _io_lock held) ------------------------------------------------
    def _open(self) -> None:
        ser = self._factory(
            self.port,
            baudrate=self.baud,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            timeout=POLL_S,
            write_timeout=WRITE_TIMEOUT_S,
            # flock(LOCK_EX): a second driver on the same port fails to open instead of
            # sharing the byte stream with this one (both would lose packets, #26).
            exclusive=True,
        )
        try:
            ser.reset_input_buffer()
            ser.write(CMD_START_MOTOR)
            ser.flush()
        except BaseException:
            _close_quietly(ser)
            raise
        self._serial = ser
        self._parser.reset()
        t = self._mono()
        self._last_packet_t = t
        self._last_kick_t = t
        self._backoff_s = self.reconnect_initial_s
        self._set_state(DriverState.CONNECTED, f"opened {self.port} at {self.baud} baud")

    def _step(self, max_block: float) -> float:
        """Do one unit of work; return how long the caller should sleep before the next."""
        if self._serial is None:
            t = self._mono()
            if t < self._next_attempt:
                return self._next_attempt - t
            try:
                self._open()
            except (serial.SerialException, OSError, ValueError) as exc:
                self._next_attempt = self._mono() + self._backoff_s
                self._log.debug("LDS-01: reopen of %s failed: %s", self.port, exc)
                self._backoff_s = min(2.0 * self._backoff_s, self.reconnect_max_s)
                return self._next_attempt - self._mono()
            with self._stats_lock:
                self._reconnects += 1
            return 0.0
        try:
            ser = self._serial
            if ser.timeout != max_block:  # the setter reconfigures the port: only on change
                ser.timeout = max_block
            waiting = ser.in_waiting
            data = ser.read(waiting if waiting > 0 else 1)
            if not data:
                self._on_idle()
                return 0.0
            more = ser.in_waiting
            if more:
                data += ser.read(more)
        except (serial.SerialException, OSError) as exc:
            self._on_lost(exc)
            return 0.0
        self._on_data(bytes(data))
        return 0.0

    def _on_data(self, data: bytes) -> None:
        t_rx = self._mono()  # arrival on the monotonic clock; mapped to the stamp clock per scan
        with self._stats_lock:
            self._bytes_read += len(data)
            stopped_before = self._parser.rejects[RejectReason.MOTOR_STOPPED]
            packets = self._parser.feed(data, t_rx)
            stopped_now = self._parser.rejects[RejectReason.MOTOR_STOPPED]
            revs = [r for r in (self._assembler.add(p) for p in packets) if r is not None]
        if packets:
            self._last_packet_t = self._mono()
            self._set_state(DriverState.STREAMING)
        elif stopped_now > stopped_before:
            self._set_state(DriverState.MOTOR_STOPPED, "packets report 0 rpm")
        for rev in revs:
            self._push(self._scan(rev))
        self._check_stall()

    def _scan(self, rev: Revolution) -> LaserScanData:
        """The published scan of ``rev``, its first-beam time (monotonic) mapped to the stamp
        clock now (see the module docstring)."""
        t0 = rev.first_beam_time
        stamp = None if t0 is None else self._wall() - (self._mono() - t0)
        if stamp is not None:
            last = self._last_stamp
            if last is not None and last - MAX_STAMP_REORDER_S < stamp <= last:
                stamp = last + 1e-6
                with self._stats_lock:
                    self._stamps_corrected += 1
            self._last_stamp = stamp
        return revolution_to_scan(
            rev, range_min=self.range_min, range_max=self.range_max, stamp=stamp
        )

    def _on_idle(self) -> None:
        # A pause in the stream: emit a final packet that only waited for its successor.
        with self._stats_lock:
            packets = self._parser.flush()
            revs = [r for r in (self._assembler.add(p) for p in packets) if r is not None]
        if packets:
            self._last_packet_t = self._mono()
        for rev in revs:
            self._push(self._scan(rev))
        self._check_stall()

    def _check_stall(self) -> None:
        t = self._mono()
        if t - self._last_packet_t < self.stall_timeout_s:
            return
        if self._state is not DriverState.MOTOR_STOPPED:
            self._set_state(
                DriverState.NO_DATA, f"no valid packet for {self.stall_timeout_s:.1f} s"
            )
        if t - self._last_kick_t >= self.stall_timeout_s and self._serial is not None:
            self._last_kick_t = t
            try:
                self._serial.write(CMD_START_MOTOR)
                self._serial.flush()
            except (serial.SerialException, OSError) as exc:
                self._on_lost(exc)

    def _on_lost(self, exc: BaseException) -> None:
        ser, self._serial = self._serial, None
        if ser is not None:
            _close_quietly(ser)
        with self._stats_lock:
            self._disconnects += 1
            self._assembler.reset()
        self._parser.reset()
        self._next_attempt = self._mono() + self._backoff_s
        self._set_state(DriverState.DISCONNECTED, f"{self.port}: {exc}; reopening with backoff")

    def _push(self, scan: LaserScanData) -> None:
        with self._stats_lock:
            if len(self._scans) >= MAX_QUEUED_SCANS:
                self._scans.popleft()
                self._scans_overflowed += 1
            self._scans.append(scan)
            self._scans_published += 1

    def _set_state(self, state: DriverState, detail: str = "") -> None:
        with self._stats_lock:
            if state is self._state:
                return
            old, self._state = self._state, state
        level = (
            logging.WARNING
            if state in (DriverState.DISCONNECTED, DriverState.NO_DATA)
            else (logging.ERROR if state is DriverState.MOTOR_STOPPED else logging.INFO)
        )
        self._log.log(
            level,
            "LDS-01 %s -> %s%s",
            "start" if old is None else old.value,
            state.value,
            f" ({detail})" if detail else "",
        )


def _close_quietly(ser: Any) -> None:
    try:
        ser.close()
    except Exception:
        pass
