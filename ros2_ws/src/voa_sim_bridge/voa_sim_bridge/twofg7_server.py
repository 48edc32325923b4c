"""Simulated OnRobot 2FG7 behind the Compute Box's XML-RPC interface (``http://host:41414``).

Methods (``t_index`` is the device position: 0 single, 1 dual primary, 2 dual secondary; only
0 is connected in the simulation; widths in mm, force in N, speed in % of the maximum):

===========================================================  ====================================
method                                                        returns
===========================================================  ====================================
``twofg_grip_external(t_index, width, force, speed)``         0; starts closing/opening to width
``twofg_grip_internal(t_index, width, force, speed)``         0; internal grip (fingers open)
``twofg_stop(t_index)``                                       0; halts the fingers
``twofg_get_external_width(t_index)``                         float mm
``twofg_get_internal_width(t_index)``                         float mm
``twofg_get_min_external_width`` / ``..._max_external_...``   float mm
``twofg_get_min_internal_width`` / ``..._max_internal_...``   float mm
``twofg_get_force(t_index)``                                  float N (0 without an object)
``twofg_get_max_force(t_index)``                              int N (140)
``twofg_get_busy(t_index)``                                   bool, True while the fingers move
``twofg_get_grip_detected(t_index)``                          bool
``twofg_get_status(t_index)``                                 int: 0 no grip, 2 gripped
``cb_is_device_connected(t_index, device_id)``                bool (2FG device id 0xC0 = 192)
===========================================================  ====================================

There is no separate release call on this interface: a release is a ``twofg_grip_external``
to a width above the object (usually ``twofg_get_max_external_width``), which is what the
OnRobot examples and the authors' lab code do. Bad arguments (force outside 20-140 N, speed
outside 10-100 %, width outside the stroke, a device index other than 0, wrong arity or types)
are answered with an XML-RPC fault (:data:`FAULT_INVALID_PARAMS`, :data:`FAULT_NOT_CONNECTED`;
a wrong number of arguments gives the server library's fault code 1); the real Compute Box's
behaviour on bad values is not documented (*unverified*).

Fault injection (for tests of clients): :meth:`SimulatedTwoFG7.fail_calls` makes methods
answer with an XML-RPC fault (e.g. a Compute Box firmware without the width-range calls),
:meth:`SimulatedTwoFG7.set_device_connected` unplugs the 2FG7 (``cb_is_device_connected`` is
False, every ``twofg_*`` call faults with :data:`FAULT_NOT_CONNECTED`) and
:meth:`SimulatedTwoFG7.jam_busy` keeps ``twofg_get_busy`` True (fingers that never settle).
:attr:`SimulatedTwoFG7.calls` records every call.

Connections: bound to loopback only; every client connection is served in its own thread with
a socket timeout (``connection_timeout``, default :data:`CONNECTION_TIMEOUT_S`), so a client
that connects and stays silent, or stops mid-request, neither blocks the other clients nor
holds a thread for longer than the timeout.

Stroke (2FG7 datasheet, standard fingertips; *unverified* exact figures, configurable):
external width 1-39 mm, internal width = external + 10 mm; finger closing speed at 100 % is
``max_speed`` (default 0.45 m/s, *unverified*).
"""

from __future__ import annotations

import collections
import logging
import socketserver
import threading
import time
import xmlrpc.client
from typing import Any
from xmlrpc.server import SimpleXMLRPCRequestHandler, SimpleXMLRPCServer

from .ur_controller.arm_backend import GripperBackend, KinematicGripperBackend

__all__ = [
    "CONNECTION_TIMEOUT_S",
    "SimulatedTwoFG7",
    "XMLRPC_METHODS",
    "TWOFG_DEVICE_ID",
    "FORCE_RANGE",
    "SPEED_RANGE",
    "FAULT_INVALID_PARAMS",
    "FAULT_NOT_CONNECTED",
    "FAULT_INJECTED",
    "STATUS_NO_GRIP",
    "STATUS_GRIPPED",
]

_LOG = logging.getLogger("voa_sim_bridge.twofg7")

#: OnRobot device id of the 2FG family (``cb_is_device_connected(t_index, 0xC0)``).
TWOFG_DEVICE_ID = 0xC0
#: Allowed grip force (N), inclusive.
FORCE_RANGE = (20, 140)
#: Allowed speed (% of maximum), inclusive.
SPEED_RANGE = (10, 100)
#: XML-RPC fault code for out-of-range or malformed arguments.
FAULT_INVALID_PARAMS = -32602
#: XML-RPC fault code for a device index with no 2FG7 on it.
FAULT_NOT_CONNECTED = -32000
#: XML-RPC fault code of a call made to fail by :meth:`SimulatedTwoFG7.fail_calls`.
FAULT_INJECTED = -32500
#: ``twofg_get_status`` value without a grip.
STATUS_NO_GRIP = 0
#: ``twofg_get_status`` value while an object is gripped.
STATUS_GRIPPED = 2

#: Default per-connection socket timeout (s): a client that connects and then stays silent
#: (a half-open connection, a request cut short) is dropped after this long.
CONNECTION_TIMEOUT_S = 5.0

_STEP_PERIOD = 0.005
_JOIN_TIMEOUT = 5.0


#: Every XML-RPC method the simulated Compute Box serves (the 2FG7 calls of the URCap).
XMLRPC_METHODS = (
    "twofg_grip_external",
    "twofg_grip_internal",
    "twofg_stop",
    "twofg_get_external_width",
    "twofg_get_internal_width",
    "twofg_get_min_external_width",
    "twofg_get_max_external_width",
    "twofg_get_min_internal_width",
    "twofg_get_max_internal_width",
    "twofg_get_force",
    "twofg_get_max_force",
    "twofg_get_busy",
    "twofg_get_grip_detected",
    "twofg_get_status",
    "cb_is_device_connected",
)


class _QuietHandler(SimpleXMLRPCRequestHandler):
    rpc_paths = ("/", "/RPC2")

    def log_message(self, format: str, *args: Any) -> None:
        _LOG.debug("%s - %s", self.address_string(), format % args)


class _Server(socketserver.ThreadingMixIn, SimpleXMLRPCServer):
    """One thread per connection (HTTP/1.0: one request per connection), so a slow or silent
    client cannot hold up the others; each connection's socket times out (the handler's
    ``timeout``, set per server in :meth:`SimulatedTwoFG7.start`)."""

    allow_reuse_address = True
    # Handler threads end by themselves (request done or socket timeout): stop() need not
    # wait for a silent client.
    daemon_threads = True
    block_on_close = False


class SimulatedTwoFG7:
    """An XML-RPC server acting on a :class:`GripperBackend`.

    Parameters
    ----------
    gripper : GripperBackend, optional
        The fingers; a :class:`KinematicGripperBackend` with the 2FG7 stroke by default.
    host : str
        Loopback address to bind.
    port : int
        TCP port (41414 on the Compute Box); 0 picks a free one (see :attr:`port`).
    max_speed : float
        Finger-width speed (m/s) at 100 %.
    drive_backend : bool
        If True the server steps the gripper in its own thread every 5 ms of wall time; set
        False when a simulation clock steps it (e.g. ``SimulatedURController.add_stepper``).
    connection_timeout : float
        Socket timeout (s) of every client connection: a connection that sends nothing (or
        stops mid-request) for this long is closed. Other clients are served meanwhile, each
        connection in its own thread; the gripper state is shared under one lock.
    """

    def __init__(
        self,
        gripper: GripperBackend | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 41414,
        max_speed: float = 0.45,
        drive_backend: bool = True,
        connection_timeout: float = CONNECTION_TIMEOUT_S,
    ) -> None:
        if host not in ("127.0.0.1", "localhost"):
            raise ValueError(f"the simulated 2FG7 binds loopback only, got {host!r}")
        if max_speed <= 0:
            raise ValueError("max_speed must be > 0")
        if not connection_timeout > 0:
            raise ValueError(f"connection_timeout must be > 0 s, got {connection_timeout!r}")
        self.connection_timeout = float(connection_timeout)
        self.gripper: GripperBackend = KinematicGripperBackend() if gripper is None else gripper
        self.host = host
        self.max_speed = float(max_speed)
        self.drive_backend = drive_backend
        self._requested_port = int(port)
        self._lock = threading.RLock()
        self._server: _Server | None = None
        self._threads: list[threading.Thread] = []
        self._stop_evt = threading.Event()
        #: The last XML-RPC calls received, (method, args), oldest first.
        self.calls: collections.deque[tuple[str, tuple[Any, ...]]] = collections.deque(maxlen=1000)
        self._failing: dict[str, str] = {}
        self._device_connected = True
        self._busy_jammed = False

    # --- lifecycle ---------------------------------------------------------------------
    @property
    def port(self) -> int:
        """The bound port (after :meth:`start`)."""
        if self._server is None:
            raise RuntimeError("server not started")
        return int(self._server.server_address[1])

    @property
    def url(self) -> str:
        """``http://host:port`` of the running server."""
        return f"http://{self.host}:{self.port}"

    def start(self) -> SimulatedTwoFG7:
        """Bind and serve in background threads; returns ``self``."""
        if self._server is not None:
            raise RuntimeError("already started")
        # A handler class per server carries this server's timeout (StreamRequestHandler sets
        # it on the connection's socket in setup()).
        handler = type("_Handler", (_QuietHandler,), {"timeout": self.connection_timeout})
        srv = _Server(
            (self.host, self._requested_port),
            requestHandler=handler,
            logRequests=False,
            allow_none=False,
        )
        srv.register_introspection_functions()
        for name in XMLRPC_METHODS:
            srv.register_function(self._wrap(name, getattr(self, name)), name)
        self._server = srv
        t = threading.Thread(
            target=srv.serve_forever,
            kwargs={"poll_interval": 0.1},
            name="twofg7-xmlrpc",
            daemon=True,
        )
        t.start()
        self._threads.append(t)
        if self.drive_backend:
            s = threading.Thread(target=self._step_loop, name="twofg7-clock", daemon=True)
            s.start()
            self._threads.append(s)
        _LOG.info("simulated 2FG7 XML-RPC on %s", self.url)
        return self

    def stop(self) -> None:
        """Shut down and join the threads; safe to call twice."""
        self._stop_evt.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
        for t in self._threads:
            t.join(_JOIN_TIMEOUT)
        self._threads = []

    def __enter__(self) -> SimulatedTwoFG7:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def step(self, dt: float) -> None:
        """Advance the gripper by ``dt`` s (what the clock thread or a simulation calls)."""
        with self._lock:
            self.gripper.step(dt)

    def _step_loop(self) -> None:
        last = time.monotonic()
        while not self._stop_evt.wait(_STEP_PERIOD):
            now = time.monotonic()
            self.step(now - last)
            last = now

    def _wrap(self, name: str, f: Any) -> Any:
        def call(*args: Any) -> Any:
            with self._lock:
                self.calls.append((name, args))
                if name in self._failing:
                    raise self._fault(FAULT_INJECTED, self._failing[name])
                if not self._device_connected and name.startswith("twofg_"):
                    raise self._fault(FAULT_NOT_CONNECTED, "no 2FG device connected")
                return f(*args)

        call.__name__ = name
        return call

    # --- fault injection -------------------------------------------------------------------
    def fail_calls(self, *methods: str, text: str = "not supported") -> None:
        """Answer every later call of ``methods`` with the XML-RPC fault
        :data:`FAULT_INJECTED` (``text`` as its message); no argument clears the list."""
        unknown = [m for m in methods if not m.startswith(("twofg_", "cb_"))]
        if unknown:
            raise ValueError(f"not 2FG7 methods: {unknown}")
        with self._lock:
            self._failing = dict.fromkeys(methods, text)

    def set_device_connected(self, connected: bool) -> None:
        """Plug (True) or unplug (False) the 2FG7 from its Compute Box."""
        with self._lock:
            self._device_connected = bool(connected)

    def jam_busy(self, jammed: bool = True) -> None:
        """While jammed, ``twofg_get_busy`` answers True whatever the fingers do."""
        with self._lock:
            self._busy_jammed = bool(jammed)

    # --- validation ------------------------------------------------------------------------
    @staticmethod
    def _fault(code: int, text: str) -> Exception:
        return xmlrpc.client.Fault(code, text)

    def _check_index(self, t_index: Any) -> None:
        if isinstance(t_index, bool) or not isinstance(t_index, int):
            raise self._fault(FAULT_INVALID_PARAMS, f"t_index must be an int, got {t_index!r}")
        if t_index != 0:
            raise self._fault(FAULT_NOT_CONNECTED, f"no 2FG device connected at index {t_index}")

    def _number(self, name: str, v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self._fault(FAULT_INVALID_PARAMS, f"{name} must be a number, got {v!r}")
        return float(v)

    def _grip(self, t_index: Any, width: Any, force: Any, speed: Any, external: bool) -> int:
        self._check_index(t_index)
        w = self._number("width", width)
        f = self._number("force", force)
        s = self._number("speed", speed)
        lo, hi = (
            (self.twofg_get_min_external_width(0), self.twofg_get_max_external_width(0))
            if external
            else (self.twofg_get_min_internal_width(0), self.twofg_get_max_internal_width(0))
        )
        kind = "external" if external else "internal"
        if not lo - 1e-9 <= w <= hi + 1e-9:
            raise self._fault(
                FAULT_INVALID_PARAMS, f"{kind} width {w} mm outside [{lo:.1f}, {hi:.1f}] mm"
            )
        if not FORCE_RANGE[0] <= f <= FORCE_RANGE[1]:
            raise self._fault(
                FAULT_INVALID_PARAMS, f"force {f} N outside [{FORCE_RANGE[0]}, {FORCE_RANGE[1]}] N"
            )
        if not SPEED_RANGE[0] <= s <= SPEED_RANGE[1]:
            raise self._fault(
                FAULT_INVALID_PARAMS, f"speed {s} % outside [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}] %"
            )
        self.gripper.command(w / 1000.0, f, self.max_speed * s / 100.0, external)
        return 0

    # --- XML-RPC methods -------------------------------------------------------------------
    def twofg_grip_external(self, t_index: int, width: float, force: float, speed: float) -> int:
        """Move to external ``width`` (mm) with ``force`` (N) at ``speed`` (%); returns 0."""
        return self._grip(t_index, width, force, speed, True)

    def twofg_grip_internal(self, t_index: int, width: float, force: float, speed: float) -> int:
        """Move to internal ``width`` (mm) with ``force`` (N) at ``speed`` (%); returns 0."""
        return self._grip(t_index, width, force, speed, False)

    def twofg_stop(self, t_index: int) -> int:
        """Halt the fingers; returns 0."""
        self._check_index(t_index)
        self.gripper.stop()
        return 0

    def twofg_get_external_width(self, t_index: int) -> float:
        """Current external width (mm)."""
        self._check_index(t_index)
        return round(self.gripper.width() * 1000.0, 3)

    def twofg_get_internal_width(self, t_index: int) -> float:
        """Current internal width (mm)."""
        self._check_index(t_index)
        return round((self.gripper.width() + self.gripper.internal_offset) * 1000.0, 3)

    def twofg_get_min_external_width(self, t_index: int) -> float:
        """Smallest external width (mm)."""
        self._check_index(t_index)
        return round(self.gripper.min_width * 1000.0, 3)

    def twofg_get_max_external_width(self, t_index: int) -> float:
        """Largest external width (mm)."""
        self._check_index(t_index)
        return round(self.gripper.max_width * 1000.0, 3)

    def twofg_get_min_internal_width(self, t_index: int) -> float:
        """Smallest internal width (mm)."""
        self._check_index(t_index)
        return round((self.gripper.min_width + self.gripper.internal_offset) * 1000.0, 3)

    def twofg_get_max_internal_width(self, t_index: int) -> float:
        """Largest internal width (mm)."""
        self._check_index(t_index)
        return round((self.gripper.max_width + self.gripper.internal_offset) * 1000.0, 3)

    def twofg_get_force(self, t_index: int) -> float:
        """Force on the object (N), 0.0 without a grip."""
        self._check_index(t_index)
        return float(self.gripper.force())

    def twofg_get_max_force(self, t_index: int) -> int:
        """Largest settable force (N)."""
        self._check_index(t_index)
        return FORCE_RANGE[1]

    def twofg_get_busy(self, t_index: int) -> bool:
        """True while the fingers move."""
        self._check_index(t_index)
        return self._busy_jammed or bool(self.gripper.is_busy())

    def twofg_get_grip_detected(self, t_index: int) -> bool:
        """True when the fingers hold an object."""
        self._check_index(t_index)
        return bool(self.gripper.grip_detected())

    def twofg_get_status(self, t_index: int) -> int:
        """0 no grip, 2 gripped."""
        self._check_index(t_index)
        return STATUS_GRIPPED if self.gripper.grip_detected() else STATUS_NO_GRIP

    def cb_is_device_connected(self, t_index: int, device_id: int) -> bool:
        """True only for index 0 and the 2FG device id."""
        if isinstance(t_index, bool) or not isinstance(t_index, int):
            raise self._fault(FAULT_INVALID_PARAMS, f"t_index must be an int, got {t_index!r}")
        return self._device_connected and t_index == 0 and device_id == TWOFG_DEVICE_ID
