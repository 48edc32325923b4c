"""OnRobot 2FG7 client over the Compute Box XML-RPC server (port 41414 by default).

XML-RPC calls used (``t`` = tool index, 0 for a single gripper):
``cb_is_device_connected(t, 0xC0)``, ``twofg_grip_external(t, width_mm: float, force_N: int,
speed_pct: int)``, ``twofg_stop(t)``, ``twofg_get_external_width(t)`` (mm),
``twofg_get_min_external_width(t)``, ``twofg_get_max_external_width(t)`` (mm),
``twofg_get_busy(t)``, ``twofg_get_grip_detected(t)`` (bool), ``twofg_get_force(t)`` (N).
Force range 20-140 N, speed 10-100 %. Opening ("release") is an external grip command to the open
width, which ends without a grip.

Grip success (:attr:`GripResult.success`): the gripper reports a grip **and** the measured width
is above the fully-closed width (the model's minimum external width) plus a margin; an empty
close ends near the minimum width.

Replies are typed and bounded: a flag must be an XML-RPC boolean, a width or force a finite
number within :data:`WIDTH_BOUNDS_MM` / :data:`FORCE_BOUNDS_N`; anything else (a string
``"False"``, ``inf``, ``nil``) is a :class:`~voa_drivers.errors.ProtocolError`, never a grip
success or a raw ``TypeError``. Every call has a total deadline of ``timeout`` seconds (connect,
send and the whole reply), not a timeout per socket operation that a slowly dripping server
never trips.

The same calls can be embedded in a URScript program through ``rpc_factory``
(:meth:`TwoFG7Client.urscript_calls`), with every value validated and formatted as a number.
"""

from __future__ import annotations

import http.client
import io
import logging
import math
import socket
import time
import xmlrpc.client
from dataclasses import dataclass
from typing import Any
from xml.parsers.expat import ExpatError

from .errors import (
    ConnectionFailed,
    DriverTimeout,
    GripperError,
    LimitViolation,
    ProtocolError,
)
from .ur import urscript

__all__ = [
    "TwoFG7Client",
    "WidthRange",
    "GripResult",
    "XMLRPC_PORT",
    "FORCE_RANGE_N",
    "SPEED_RANGE_PCT",
    "TWOFG_DEVICE_ID",
]

_LOG = logging.getLogger(__name__)

#: Compute Box XML-RPC port.
XMLRPC_PORT = 41414
#: Device id of the 2FG family for ``cb_is_device_connected``.
TWOFG_DEVICE_ID = 0xC0
#: Accepted grip force (N).
FORCE_RANGE_N = (20, 140)
#: Accepted finger speed (% of maximum).
SPEED_RANGE_PCT = (10, 100)
#: Seconds for one XML-RPC call.
CALL_TIMEOUT_S = 2.0
#: Seconds to wait for a grip / release to finish (busy flag cleared).
GRIP_TIMEOUT_S = 5.0
#: Seconds between busy polls.
POLL_INTERVAL_S = 0.05
#: Seconds to wait before the first busy poll (the busy flag may lag the command).
BUSY_SETTLE_S = 0.1
#: Fallback external width range (mm) when the device cannot report it: the 38 mm stroke with the
#: fingers mounted inwards. *Unverified*: the true range depends on finger length/orientation
#: (outward fingers shift it up); the client logs when it uses the fallback.
FALLBACK_WIDTH_RANGE_MM = (1.0, 39.0)
#: Width above the fully-closed width that counts as holding an object (mm).
GRIP_MARGIN_MM = 1.0
#: Plausible reported external widths (mm): the 2FG7's widest finger arrangement opens to about
#: 73 mm, so a reply outside this range is no measurement.
WIDTH_BOUNDS_MM = (0.0, 100.0)
#: Plausible reported grip forces (N): the 2FG7 grips with at most 140 N.
FORCE_BOUNDS_N = (0.0, 200.0)


class _Deadline:
    """The end of the XML-RPC call in progress (``time.monotonic()`` s), shared by the
    transport's connection and socket."""

    def __init__(self) -> None:
        self.at = math.inf

    def remaining(self) -> float:
        """Seconds left; raises :class:`TimeoutError` once the deadline has passed."""
        left = self.at - time.monotonic()
        if left <= 0.0:
            raise TimeoutError("XML-RPC call deadline passed")
        return left


class _DeadlineSocket:
    """A socket whose every send and receive waits at most until the call's deadline (a plain
    socket timeout restarts with every byte)."""

    def __init__(self, sock: socket.socket, deadline: _Deadline) -> None:
        self._sock = sock
        self._deadline = deadline
        # Like socket.socket: close() waits until the reply file made by makefile() is closed
        # (http.client closes the connection while the response is still being read).
        self._files = 0
        self._close_requested = False

    def _arm(self) -> None:
        self._sock.settimeout(self._deadline.remaining())

    def recv_into(self, buffer: Any, nbytes: int = 0, flags: int = 0) -> int:
        self._arm()
        return self._sock.recv_into(buffer, nbytes, flags)

    def recv(self, bufsize: int, flags: int = 0) -> bytes:
        self._arm()
        return self._sock.recv(bufsize, flags)

    def sendall(self, data: Any, flags: int = 0) -> None:
        self._arm()
        self._sock.sendall(data, flags)

    def makefile(self, mode: str = "rb", *args: Any, **kwargs: Any) -> io.BufferedReader:
        # http.client reads the reply through this file: it must read through _DeadlineSocket.
        if mode != "rb":
            raise ValueError(f"only binary reads are supported, got mode {mode!r}")
        self._files += 1
        return io.BufferedReader(socket.SocketIO(self, "rb"))  # type: ignore[arg-type]

    def _decref_socketios(self) -> None:
        self._files -= 1
        if self._close_requested and self._files <= 0:
            self._sock.close()

    def close(self) -> None:
        self._close_requested = True
        if self._files <= 0:
            self._sock.close()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


class _DeadlineHTTPConnection(http.client.HTTPConnection):
    def __init__(self, host: str, deadline: _Deadline) -> None:
        super().__init__(host)
        self._deadline = deadline

    def connect(self) -> None:
        sock = socket.create_connection((self.host, self.port), self._deadline.remaining())
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock = _DeadlineSocket(sock, self._deadline)


class _TimeoutTransport(xmlrpc.client.Transport):
    """XML-RPC transport whose calls end at :attr:`deadline` (set before each call)."""

    def __init__(self) -> None:
        super().__init__()
        self.deadline = _Deadline()

    def make_connection(self, host: Any) -> http.client.HTTPConnection:
        cached = self._connection[1]
        if cached is not None and host == self._connection[0]:
            return cached
        chost, self._extra_headers, _ = self.get_host_info(host)
        conn = _DeadlineHTTPConnection(chost, self.deadline)
        self._connection = host, conn
        return conn


@dataclass(frozen=True)
class WidthRange:
    """External width range of the mounted 2FG7 (mm), as the device reports it (or the
    fallback). The gripper's geometry for grasp planning is :class:`voa_core.grasps.GripperModel`
    (metres); this is only what the device accepts."""

    min_width_mm: float
    max_width_mm: float
    source: str  # "device" or "fallback"


@dataclass(frozen=True)
class GripResult:
    """Outcome of a grip.

    Attributes
    ----------
    grip_detected : bool
        The gripper's own grip report.
    width_mm : float
        Measured external width after the motion (mm).
    min_width_mm : float
        Fully-closed width of the model (mm).
    success : bool
        ``grip_detected and width_mm > min_width_mm + margin``.
    """

    grip_detected: bool
    width_mm: float
    min_width_mm: float
    success: bool


class TwoFG7Client:
    """XML-RPC client of one 2FG7 on an OnRobot Compute Box.

    Parameters
    ----------
    host : str
        Compute Box (or robot) address as seen from this PC.
    port : int
        XML-RPC port (41414).
    tool_index : int
        0 single gripper, 1 dual primary, 2 dual secondary.
    script_host : str, optional
        The Compute Box address as seen from the robot controller (literal IPv4), for
        :meth:`urscript_calls`; defaults to ``host``.
    timeout : float
        Seconds per XML-RPC call, in total (connect, request and the whole reply).
    fallback_width_range_mm : (float, float)
        Used when the device does not report its width range.
    grip_margin_mm : float
        See :data:`GRIP_MARGIN_MM`.
    """

    def __init__(
        self,
        host: str,
        port: int = XMLRPC_PORT,
        *,
        tool_index: int = 0,
        script_host: str | None = None,
        timeout: float = CALL_TIMEOUT_S,
        fallback_width_range_mm: tuple[float, float] = FALLBACK_WIDTH_RANGE_MM,
        grip_margin_mm: float = GRIP_MARGIN_MM,
    ) -> None:
        if tool_index not in (0, 1, 2):
            raise ValueError(f"tool_index must be 0, 1 or 2, got {tool_index!r}")
        lo, hi = (float(v) for v in fallback_width_range_mm)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
            raise ValueError(f"invalid fallback width range {fallback_width_range_mm!r}")
        if not (math.isfinite(grip_margin_mm) and grip_margin_mm >= 0):
            raise ValueError("grip_margin_mm must be finite and >= 0")
        self.host = host
        self.port = int(port)
        self.tool_index = tool_index
        self.script_host = script_host if script_host is not None else host
        self.timeout = float(timeout)
        self.grip_margin_mm = float(grip_margin_mm)
        self._fallback = (lo, hi)
        self._proxy: xmlrpc.client.ServerProxy | None = None
        self._transport: _TimeoutTransport | None = None
        self.model: WidthRange | None = None

    # -- lifecycle ---------------------------------------------------------------------------
    def __enter__(self) -> TwoFG7Client:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def connect(self) -> WidthRange:
        """Create the proxy, check the device is connected, read its width range."""
        self._transport = _TimeoutTransport()
        self._proxy = xmlrpc.client.ServerProxy(
            f"http://{self.host}:{self.port}/", transport=self._transport, allow_none=False
        )
        try:
            ok = self._call_flag("cb_is_device_connected", self.tool_index, TWOFG_DEVICE_ID)
        except (ConnectionFailed, ProtocolError):
            self.close()
            raise
        if not ok:
            self.close()
            raise GripperError(f"no 2FG device connected at tool index {self.tool_index}")
        self.model = self._read_model()
        return self.model

    def close(self) -> None:
        """Drop the proxy (idempotent)."""
        proxy, self._proxy = self._proxy, None
        self._transport = None
        if proxy is not None:
            try:
                proxy("close")()
            except Exception:
                pass

    def _read_model(self) -> WidthRange:
        try:
            lo = self._call_number("twofg_get_min_external_width", WIDTH_BOUNDS_MM, "mm")
            hi = self._call_number("twofg_get_max_external_width", WIDTH_BOUNDS_MM, "mm")
            if lo < hi:
                return WidthRange(lo, hi, "device")
            _LOG.warning("2FG7 reported an invalid width range (%r, %r); using fallback", lo, hi)
        except (GripperError, ProtocolError) as exc:
            _LOG.warning(
                "2FG7 width range not readable (%s); using fallback %s mm", exc, self._fallback
            )
        return WidthRange(self._fallback[0], self._fallback[1], "fallback")

    def _call(self, method: str, *args: Any) -> Any:
        if self._proxy is None or self._transport is None:
            raise ConnectionFailed("2FG7 client is not connected; call connect() first")
        self._transport.deadline.at = time.monotonic() + self.timeout
        try:
            return getattr(self._proxy, method)(*args)
        except xmlrpc.client.Fault as exc:
            raise GripperError(f"2FG7 {method} failed: {exc.faultString}") from exc
        except xmlrpc.client.ProtocolError as exc:
            raise ProtocolError(f"2FG7 {method}: HTTP {exc.errcode} {exc.errmsg}") from exc
        except TimeoutError as exc:
            raise DriverTimeout(f"2FG7 {method} got no answer within {self.timeout} s") from exc
        except (OSError, http.client.HTTPException) as exc:
            raise ConnectionFailed(
                f"2FG7 XML-RPC at {self.host}:{self.port} unreachable ({method})"
            ) from exc
        except (xmlrpc.client.ResponseError, ExpatError, ValueError, TypeError) as exc:
            # A reply that is not XML-RPC (an HTML error page, a proxy, garbage) is a protocol
            # error of this driver, never a raw parser exception.
            raise ProtocolError(f"2FG7 {method}: malformed XML-RPC response ({exc})") from exc
        finally:
            self._transport.deadline.at = math.inf

    def _call_flag(self, method: str, *args: Any) -> bool:
        """``method``'s reply, which must be an XML-RPC boolean."""
        reply = self._call(method, *args)
        if not isinstance(reply, bool):
            raise ProtocolError(
                f"2FG7 {method} replied {reply!r} ({type(reply).__name__}), expected a boolean"
            )
        return reply

    def _call_number(self, method: str, bounds: tuple[float, float], unit: str) -> float:
        """``method(tool_index)``'s reply, which must be a finite number within ``bounds``."""
        reply = self._call(method, self.tool_index)
        if isinstance(reply, bool) or not isinstance(reply, (int, float)):
            raise ProtocolError(
                f"2FG7 {method} replied {reply!r} ({type(reply).__name__}), expected a number"
            )
        value = float(reply)
        if not (math.isfinite(value) and bounds[0] <= value <= bounds[1]):
            raise ProtocolError(
                f"2FG7 {method} replied {value!r} {unit}, outside the plausible "
                f"[{bounds[0]:g}, {bounds[1]:g}] {unit}"
            )
        return value

    # -- validation --------------------------------------------------------------------------
    def _require_model(self) -> WidthRange:
        if self.model is None:
            raise ConnectionFailed("2FG7 model unknown; call connect() first")
        return self.model

    def validate(self, width_mm: float, force_n: float, speed_pct: float) -> tuple[float, int, int]:
        """Check width (model range, mm), force (20-140 N), speed (10-100 %); return call values.

        Raises
        ------
        LimitViolation
            On non-finite or out-of-range values (including ``bool``).
        """
        model = self._require_model()
        vals = []
        for name, v in (("width_mm", width_mm), ("force_n", force_n), ("speed_pct", speed_pct)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise LimitViolation(f"{name} must be a finite number, got {v!r}")
            vals.append(float(v))
        w, f, s = vals
        if not (model.min_width_mm <= w <= model.max_width_mm):
            raise LimitViolation(
                f"width {w} mm outside the 2FG7 range [{model.min_width_mm}, {model.max_width_mm}]"
            )
        fi, si = int(round(f)), int(round(s))
        if not (FORCE_RANGE_N[0] <= fi <= FORCE_RANGE_N[1]):
            raise LimitViolation(f"force {f} N outside {FORCE_RANGE_N[0]}-{FORCE_RANGE_N[1]} N")
        if not (SPEED_RANGE_PCT[0] <= si <= SPEED_RANGE_PCT[1]):
            raise LimitViolation(f"speed {s} % outside {SPEED_RANGE_PCT[0]}-{SPEED_RANGE_PCT[1]} %")
        return w, fi, si

    # -- queries -----------------------------------------------------------------------------
    def width(self) -> float:
        """Measured external width (mm); :class:`ProtocolError` unless a number in
        :data:`WIDTH_BOUNDS_MM`."""
        return self._call_number("twofg_get_external_width", WIDTH_BOUNDS_MM, "mm")

    def busy(self) -> bool:
        """True while the fingers move (:class:`ProtocolError` unless a boolean)."""
        return self._call_flag("twofg_get_busy", self.tool_index)

    def grip_detected(self) -> bool:
        """The gripper's grip report (:class:`ProtocolError` unless a boolean)."""
        return self._call_flag("twofg_get_grip_detected", self.tool_index)

    def force(self) -> float:
        """Current grip force (N); :class:`ProtocolError` unless a number in
        :data:`FORCE_BOUNDS_N`."""
        return self._call_number("twofg_get_force", FORCE_BOUNDS_N, "N")

    def status(self) -> GripResult:
        """Current grip evaluation (see :class:`GripResult`)."""
        model = self._require_model()
        detected = self.grip_detected()
        w = self.width()
        ok = detected and w > model.min_width_mm + self.grip_margin_mm
        return GripResult(detected, w, model.min_width_mm, ok)

    # -- actions -----------------------------------------------------------------------------
    def wait_idle(self, timeout: float = GRIP_TIMEOUT_S) -> None:
        """Wait until the busy flag clears (raises :class:`DriverTimeout` naming the wait)."""
        time.sleep(BUSY_SETTLE_S)
        deadline = time.monotonic() + timeout
        while self.busy():
            if time.monotonic() > deadline:
                raise DriverTimeout(f"2FG7 still busy after {timeout} s (waiting for motion end)")
            time.sleep(POLL_INTERVAL_S)

    def grip(
        self,
        width_mm: float,
        force_n: float = 40,
        speed_pct: float = 50,
        *,
        wait: bool = True,
        timeout: float = GRIP_TIMEOUT_S,
    ) -> GripResult | None:
        """External grip towards ``width_mm`` with ``force_n`` and ``speed_pct``.

        Returns the :class:`GripResult` after the fingers stop (``wait=True``), else None.
        """
        w, f, s = self.validate(width_mm, force_n, speed_pct)
        self._call("twofg_grip_external", self.tool_index, w, f, s)
        if not wait:
            return None
        self.wait_idle(timeout)
        return self.status()

    def release(
        self,
        width_mm: float | None = None,
        speed_pct: float = 50,
        *,
        force_n: float = FORCE_RANGE_N[0],
        wait: bool = True,
        timeout: float = GRIP_TIMEOUT_S,
    ) -> float | None:
        """Open to ``width_mm`` (default: the maximum width); returns the measured width."""
        model = self._require_model()
        target = model.max_width_mm if width_mm is None else width_mm
        w, f, s = self.validate(target, force_n, speed_pct)
        self._call("twofg_grip_external", self.tool_index, w, f, s)
        if not wait:
            return None
        self.wait_idle(timeout)
        return self.width()

    def stop(self) -> None:
        """Stop the fingers."""
        self._call("twofg_stop", self.tool_index)

    # -- URScript ----------------------------------------------------------------------------
    def urscript_calls(
        self,
        width_mm: float,
        force_n: float = 40,
        speed_pct: float = 50,
        *,
        handle: str = "twofg",
        wait: bool = True,
        poll_s: float = POLL_INTERVAL_S,
    ) -> list[urscript.Statement]:
        """URScript statements that grip through ``rpc_factory`` (values validated here).

        Produces ``handle = rpc_factory("xmlrpc", "http://<script_host>:<port>")``, the
        ``twofg_grip_external`` call and, with ``wait``, a busy-wait loop.
        """
        w, f, s = self.validate(width_mm, force_n, speed_pct)
        out = [
            urscript.rpc_factory(handle, self.script_host, self.port),
            urscript.rpc_call(
                handle,
                "twofg_grip_external",
                [("int", self.tool_index), ("float", w), ("int", f), ("int", s)],
            ),
        ]
        if wait:
            out.append(urscript.sleep(BUSY_SETTLE_S))
            out.extend(
                urscript.wait_while_rpc_true(handle, "twofg_get_busy", self.tool_index, poll_s)
            )
        return out
