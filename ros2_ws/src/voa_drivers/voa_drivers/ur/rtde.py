"""RTDE client (Real-Time Data Exchange, protocol version 2) for robot state.

Wire facts (UR RTDE guide; all integers and doubles big-endian):

* Every packet: ``uint16 size`` (whole packet, header included) + ``uint8 type`` + payload.
* Types: ``V`` 86 request protocol version, ``v`` 118 get URControl version, ``M`` 77 text
  message, ``U`` 85 data package, ``O`` 79 setup outputs, ``I`` 73 setup inputs, ``S`` 83 start,
  ``P`` 80 pause.
* ``V`` request: ``uint16 version``; reply ``uint8 accepted``.
* ``v`` request: empty; reply ``uint32 major, minor, bugfix, build``.
* ``O`` request (v2): ``double frequency`` (Hz) + comma-separated variable names; reply
  ``uint8 recipe id`` + comma-separated types (``NOT_FOUND`` for an unknown name).
* ``S`` / ``P`` request: empty; reply ``uint8 accepted``.
* ``U`` data package: ``uint8 recipe id`` + the fields in recipe order, packed by their types.
* ``M`` text message (v2): ``uint8 n`` + message, ``uint8 m`` + source, ``uint8 warning level``.

Types: BOOL (1 byte), UINT8, UINT32, UINT64, INT32, DOUBLE, VECTOR3D (3 doubles), VECTOR6D,
VECTOR6INT32, VECTOR6UINT32. The client parses data packages by the types the controller
*answered* in the setup reply, not by an assumed table.

Framing is strict: a packet shorter than its header, an unknown type, a payload whose length does
not match the recipe, a wrong recipe id, or a non-finite ``actual_q`` / ``actual_TCP_pose`` /
``target_q`` raises :class:`~voa_drivers.errors.ProtocolError` and
closes the socket (the stream cannot be trusted after it). :meth:`RTDEClient.reconnect` opens a
new session.

Age of a state is measured on the controller's clock (the ``timestamp`` output, seconds since the
controller started), not from when this client read the bytes: after an idle spell the kernel
holds seconds of packages that all look new when they are read. The controller clock is mapped to
the local ``time.monotonic()`` clock by the smallest ``receive time - timestamp`` offset seen in
the session (the package that travelled fastest), which may rise by at most ``clock_drift``
seconds per second (the two clocks' rate difference). A ``timestamp`` that runs backwards, or is
not finite, is a :class:`~voa_drivers.errors.ProtocolError`.
"""

from __future__ import annotations

import collections
import enum
import logging
import math
import re
import select
import socket
import struct
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConnectionFailed, ConnectionLost, DriverTimeout, ProtocolError

__all__ = [
    "RTDE_PORT",
    "PROTOCOL_VERSION",
    "DEFAULT_OUTPUTS",
    "RTDE_TYPE_FORMATS",
    "MessageType",
    "RobotMode",
    "SafetyMode",
    "RuntimeState",
    "SafetyStatusBit",
    "ControllerVersion",
    "RobotState",
    "RTDEClient",
    "encode_packet",
    "PacketReader",
]

_LOG = logging.getLogger(__name__)

#: RTDE TCP port.
RTDE_PORT = 30004
#: Protocol version requested.
PROTOCOL_VERSION = 2
#: Seconds for the TCP connect.
CONNECT_TIMEOUT_S = 2.0
#: Seconds to wait for each handshake reply.
REPLY_TIMEOUT_S = 2.0
#: Seconds a reconnect keeps trying by default.
RECONNECT_TIMEOUT_S = 5.0
#: First / largest pause between reconnect attempts (s).
RECONNECT_BACKOFF_S = (0.05, 0.5)
#: Largest packet accepted (size is a uint16; real packets stay far below).
MAX_PACKET_SIZE = 65535
#: Bytes per ``recv`` when draining a backlog, and drain rounds before giving the newest.
DRAIN_CHUNK = 1 << 20
MAX_DRAIN_ROUNDS = 20
#: Default bound on how fast the controller clock may fall behind the local monotonic clock
#: (s per s): crystal tolerances are ~1e-4 and NTP slews the local clock by at most 5e-4.
MAX_CLOCK_DRIFT = 1e-3
HEADER = struct.Struct(">HB")

#: Default output recipe: what the motion layer needs.
DEFAULT_OUTPUTS: tuple[str, ...] = (
    "timestamp",
    "actual_q",
    "actual_TCP_pose",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "robot_status_bits",
    "safety_status_bits",
)

#: RTDE type name -> big-endian struct format (without the byte-order prefix).
RTDE_TYPE_FORMATS: dict[str, str] = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}
_VECTOR_TYPES = frozenset({"VECTOR3D", "VECTOR6D", "VECTOR6INT32", "VECTOR6UINT32"})
#: Outputs that must be finite in every package (a ProtocolError otherwise).
_FINITE_VECTORS = ("actual_q", "actual_TCP_pose", "target_q")
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")


class MessageType(enum.IntEnum):
    """RTDE packet type byte."""

    REQUEST_PROTOCOL_VERSION = 86  # 'V'
    GET_URCONTROL_VERSION = 118  # 'v'
    TEXT_MESSAGE = 77  # 'M'
    DATA_PACKAGE = 85  # 'U'
    CONTROL_PACKAGE_SETUP_OUTPUTS = 79  # 'O'
    CONTROL_PACKAGE_SETUP_INPUTS = 73  # 'I'
    CONTROL_PACKAGE_START = 83  # 'S'
    CONTROL_PACKAGE_PAUSE = 80  # 'P'


class RobotMode(enum.IntEnum):
    """RTDE ``robot_mode``."""

    NO_CONTROLLER = -1
    DISCONNECTED = 0
    CONFIRM_SAFETY = 1
    BOOTING = 2
    POWER_OFF = 3
    POWER_ON = 4
    IDLE = 5
    BACKDRIVE = 6
    RUNNING = 7
    UPDATING_FIRMWARE = 8


class SafetyMode(enum.IntEnum):
    """RTDE ``safety_mode``."""

    NORMAL = 1
    REDUCED = 2
    PROTECTIVE_STOP = 3
    RECOVERY = 4
    SAFEGUARD_STOP = 5
    SYSTEM_EMERGENCY_STOP = 6
    ROBOT_EMERGENCY_STOP = 7
    VIOLATION = 8
    FAULT = 9
    VALIDATE_JOINT_ID = 10
    UNDEFINED_SAFETY_MODE = 11
    AUTOMATIC_MODE_SAFEGUARD_STOP = 12
    SYSTEM_THREE_POSITION_ENABLING_STOP = 13


class RuntimeState(enum.IntEnum):
    """RTDE ``runtime_state`` (a protective stop shows as PAUSED; community-reported)."""

    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4
    RESUMING = 5


class SafetyStatusBit(enum.IntEnum):
    """Bit numbers of RTDE ``safety_status_bits``."""

    NORMAL_MODE = 0
    REDUCED_MODE = 1
    PROTECTIVE_STOPPED = 2
    RECOVERY_MODE = 3
    SAFEGUARD_STOPPED = 4
    SYSTEM_EMERGENCY_STOPPED = 5
    ROBOT_EMERGENCY_STOPPED = 6
    EMERGENCY_STOPPED = 7
    VIOLATION = 8
    FAULT = 9
    STOPPED_DUE_TO_SAFETY = 10


def _enum_name(enum_cls: type[enum.IntEnum], value: int) -> str:
    try:
        return enum_cls(value).name
    except ValueError:
        return f"UNKNOWN({value})"


@dataclass(frozen=True)
class ControllerVersion:
    """URControl version reported by ``v``."""

    major: int
    minor: int
    bugfix: int
    build: int

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.bugfix}.{self.build}"


@dataclass(frozen=True)
class RobotState:
    """One RTDE data package of the default recipe.

    Attributes
    ----------
    timestamp : float
        Controller time since start (s).
    actual_q : (6,) float64
        Joint positions (rad).
    actual_tcp_pose : (6,) float64
        TCP pose ``[x, y, z, rx, ry, rz]`` in the base frame (m, axis-angle rad).
    robot_mode, safety_mode : int
        See :class:`RobotMode`, :class:`SafetyMode`.
    runtime_state : int
        See :class:`RuntimeState`.
    robot_status_bits, safety_status_bits : int
        Bit fields (see :class:`SafetyStatusBit`).
    fields : dict
        Every field of the package by recipe name (extra fields such as
        ``output_int_register_<n>`` included).
    received_at : float
        Local ``time.monotonic()`` when the package was parsed (s).
    """

    timestamp: float
    actual_q: NDArray[np.float64]
    actual_tcp_pose: NDArray[np.float64]
    robot_mode: int
    safety_mode: int
    runtime_state: int
    robot_status_bits: int
    safety_status_bits: int
    fields: Mapping[str, Any] = field(default_factory=dict)
    received_at: float = 0.0

    @property
    def protective_stopped(self) -> bool:
        """True when ``safety_mode`` is PROTECTIVE_STOP or the protective-stop bit is set."""
        return self.safety_mode == SafetyMode.PROTECTIVE_STOP or bool(
            self.safety_status_bits >> SafetyStatusBit.PROTECTIVE_STOPPED & 1
        )

    def describe(self) -> str:
        """Short human-readable summary for error messages."""
        return (
            f"robot_mode={_enum_name(RobotMode, self.robot_mode)}, "
            f"safety_mode={_enum_name(SafetyMode, self.safety_mode)}, "
            f"runtime_state={_enum_name(RuntimeState, self.runtime_state)}, "
            f"q={np.array2string(self.actual_q, precision=4)}"
        )

    @classmethod
    def from_fields(cls, values: Mapping[str, Any], received_at: float = 0.0) -> RobotState:
        """Build from a field-name mapping; missing optional fields default to -1 / 0."""

        def vec(name: str) -> NDArray[np.float64]:
            v = values.get(name)
            return np.asarray(v, dtype=np.float64) if v is not None else np.full(6, np.nan)

        return cls(
            timestamp=float(values.get("timestamp", float("nan"))),
            actual_q=vec("actual_q"),
            actual_tcp_pose=vec("actual_TCP_pose"),
            robot_mode=int(values.get("robot_mode", -1)),
            safety_mode=int(values.get("safety_mode", -1)),
            runtime_state=int(values.get("runtime_state", -1)),
            robot_status_bits=int(values.get("robot_status_bits", 0)),
            safety_status_bits=int(values.get("safety_status_bits", 0)),
            fields=dict(values),
            received_at=received_at,
        )


def encode_packet(ptype: int, payload: bytes = b"") -> bytes:
    """Frame ``payload`` as an RTDE packet of type ``ptype``."""
    size = HEADER.size + len(payload)
    if size > MAX_PACKET_SIZE:
        raise ValueError(f"RTDE packet of {size} bytes exceeds {MAX_PACKET_SIZE}")
    return HEADER.pack(size, ptype) + payload


class PacketReader:
    """Incremental RTDE deframer: feed bytes, pop ``(type, payload)`` packets.

    Raises :class:`ProtocolError` on a size below the header size or an unknown type byte.
    """

    _KNOWN = frozenset(int(t) for t in MessageType)

    def __init__(self) -> None:
        self._buf = bytearray()
        # (bytes fed in total when the chunk ended, monotonic time it was received)
        self._chunks: collections.deque[tuple[int, float]] = collections.deque()
        self._fed = 0
        self._popped = 0
        #: ``time.monotonic()`` when the last popped packet's final byte was received.
        self.last_received_at = 0.0

    def feed(self, data: bytes, received_at: float | None = None) -> None:
        """Append received bytes (``received_at``: when they came, default now)."""
        self._buf += data
        self._fed += len(data)
        self._chunks.append((self._fed, time.monotonic() if received_at is None else received_at))

    def pop(self) -> tuple[int, bytes] | None:
        """Next complete packet, or None if more bytes are needed."""
        if len(self._buf) < HEADER.size:
            return None
        size, ptype = HEADER.unpack_from(self._buf, 0)
        if size < HEADER.size:
            raise ProtocolError(f"RTDE packet size {size} is smaller than the 3-byte header")
        if ptype not in self._KNOWN:
            raise ProtocolError(f"unknown RTDE packet type 0x{ptype:02x} (size field {size})")
        if len(self._buf) < size:
            return None
        payload = bytes(self._buf[HEADER.size : size])
        del self._buf[:size]
        self._popped += size
        while self._chunks and self._chunks[0][0] < self._popped:
            self._chunks.popleft()
        if self._chunks:
            self.last_received_at = self._chunks[0][1]
        return ptype, payload


def _check_names(names: Sequence[str]) -> list[str]:
    out = list(names)
    if not out:
        raise ValueError("an RTDE output recipe needs at least one variable")
    for n in out:
        if not isinstance(n, str) or _NAME_RE.fullmatch(n) is None:
            raise ValueError(f"invalid RTDE variable name {n!r}")
    if len(set(out)) != len(out):
        raise ValueError("RTDE recipe variables must be unique")
    return out


class RTDEClient:
    """RTDE output client: handshake, start, and :meth:`read` of data packages.

    Parameters
    ----------
    host : str
        Controller address.
    port : int
        RTDE port (30004).
    frequency : float
        Requested output frequency (Hz, 0 < f <= 500 on e-Series).
    variables : sequence of str
        Output recipe; must include the fields of :data:`DEFAULT_OUTPUTS` for
        :class:`RobotState` to be complete.
    connect_timeout, reply_timeout : float
        Seconds (see :data:`CONNECT_TIMEOUT_S`, :data:`REPLY_TIMEOUT_S`).
    clock_drift : float
        How fast (s per s, in [0, 1]) the controller clock may fall behind the local one
        before :meth:`age` overstates ages (default :data:`MAX_CLOCK_DRIFT`). A simulated
        controller running slower than real time needs ``1 - realtime_factor``; 1 trusts the
        controller clock only for order (ages are then measured from the newest timestamp seen).

    Use as a context manager, or call :meth:`connect` and :meth:`close` (idempotent).
    """

    def __init__(
        self,
        host: str,
        port: int = RTDE_PORT,
        *,
        frequency: float = 125.0,
        variables: Sequence[str] = DEFAULT_OUTPUTS,
        connect_timeout: float = CONNECT_TIMEOUT_S,
        reply_timeout: float = REPLY_TIMEOUT_S,
        clock_drift: float = MAX_CLOCK_DRIFT,
    ) -> None:
        if not (0.0 < float(frequency) <= 500.0):
            raise ValueError(f"RTDE frequency must be in (0, 500] Hz, got {frequency}")
        if not (0.0 <= float(clock_drift) <= 1.0):
            raise ValueError(f"clock_drift must be in [0, 1] s/s, got {clock_drift}")
        self.host = host
        self.port = int(port)
        self.frequency = float(frequency)
        self.variables = _check_names(variables)
        self.connect_timeout = float(connect_timeout)
        self.reply_timeout = float(reply_timeout)
        self.controller_version: ControllerVersion | None = None
        self.recipe_id: int | None = None
        self.types: list[str] = []
        self.text_messages: list[tuple[int, str, str]] = []
        self.packets_received = 0
        self.clock_drift = float(clock_drift)
        #: Newest data package parsed (None before the first).
        self.last_state: RobotState | None = None
        # min over packages of (receive time - timestamp - clock_drift * receive time): the
        # offset estimate at local time t is this + clock_drift * t (see the module docstring).
        self._offset_base: float | None = None
        self._last_timestamp: float | None = None
        self._sock: socket.socket | None = None
        self._reader = PacketReader()
        self._unpacker: struct.Struct | None = None
        self._started = False

    # -- lifecycle ---------------------------------------------------------------------------
    def __enter__(self) -> RTDEClient:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def connected(self) -> bool:
        """True while a started session is open."""
        return self._sock is not None and self._started

    def connect(self) -> None:
        """Open the socket and run the handshake: version 2, controller version, recipe, start.

        Raises
        ------
        ConnectionFailed
            If the TCP connection cannot be opened.
        ProtocolError
            If the controller refuses protocol 2, a recipe variable is NOT_FOUND, a type is
            unknown, or a reply is malformed.
        DriverTimeout
            If a handshake reply does not arrive within ``reply_timeout``.
        """
        self.close()
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout)
        except OSError as exc:
            raise ConnectionFailed(
                f"could not connect to RTDE at {self.host}:{self.port} within "
                f"{self.connect_timeout} s"
            ) from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        self._reader = PacketReader()
        # A new session may face a restarted controller (its clock starts again at 0).
        self._offset_base = None
        self._last_timestamp = None
        try:
            self._handshake()
        except BaseException:
            self.close()
            raise

    def _handshake(self) -> None:
        reply = self._request(
            MessageType.REQUEST_PROTOCOL_VERSION, struct.pack(">H", PROTOCOL_VERSION)
        )
        if len(reply) != 1:
            raise ProtocolError(f"protocol-version reply has {len(reply)} bytes, expected 1")
        if reply[0] != 1:
            raise ProtocolError(f"controller refused RTDE protocol version {PROTOCOL_VERSION}")
        reply = self._request(MessageType.GET_URCONTROL_VERSION)
        if len(reply) != 16:
            raise ProtocolError(f"URControl-version reply has {len(reply)} bytes, expected 16")
        self.controller_version = ControllerVersion(*struct.unpack(">IIII", reply))
        payload = struct.pack(">d", self.frequency) + ",".join(self.variables).encode("ascii")
        reply = self._request(MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS, payload)
        if len(reply) < 1:
            raise ProtocolError("setup-outputs reply is empty")
        recipe_id = reply[0]
        try:
            types = reply[1:].decode("ascii").split(",")
        except UnicodeDecodeError as exc:
            raise ProtocolError("setup-outputs reply types are not ASCII") from exc
        missing = [n for n, t in zip(self.variables, types) if t == "NOT_FOUND"]
        if missing:
            raise ProtocolError(f"controller does not know RTDE outputs: {', '.join(missing)}")
        if len(types) != len(self.variables):
            raise ProtocolError(
                f"setup-outputs reply has {len(types)} types for {len(self.variables)} variables"
            )
        unknown = [t for t in types if t not in RTDE_TYPE_FORMATS]
        if unknown:
            raise ProtocolError(f"setup-outputs reply has unknown types {unknown} ({types})")
        self.recipe_id = recipe_id
        self.types = types
        self._unpacker = struct.Struct(">B" + "".join(RTDE_TYPE_FORMATS[t] for t in types))
        reply = self._request(MessageType.CONTROL_PACKAGE_START)
        if len(reply) != 1 or reply[0] != 1:
            raise ProtocolError("controller did not accept RTDE start")
        self._started = True
        _LOG.info(
            "RTDE connected to %s:%d (URControl %s), recipe %d at %.0f Hz",
            self.host, self.port, self.controller_version, recipe_id, self.frequency,
        )  # fmt: skip

    def close(self) -> None:
        """Close the socket (safe to call any number of times)."""
        sock, self._sock = self._sock, None
        self._started = False
        if sock is not None:
            try:
                sock.close()
            except OSError:
                pass

    def reconnect(self, timeout: float = RECONNECT_TIMEOUT_S) -> None:
        """Close and reconnect with backoff until ``timeout`` seconds have passed.

        Raises
        ------
        ConnectionFailed
            If no attempt succeeded in time (chained from the last failure).
        """
        deadline = time.monotonic() + timeout
        pause, max_pause = RECONNECT_BACKOFF_S
        last: Exception | None = None
        while True:
            try:
                self.connect()
                return
            except (ConnectionFailed, ProtocolError, DriverTimeout, ConnectionLost) as exc:
                last = exc
            if time.monotonic() + pause > deadline:
                break
            time.sleep(pause)
            pause = min(pause * 2.0, max_pause)
        raise ConnectionFailed(
            f"RTDE reconnect to {self.host}:{self.port} failed for {timeout} s: {last}"
        ) from last

    # -- packets -----------------------------------------------------------------------------
    def _send(self, ptype: int, payload: bytes = b"") -> None:
        if self._sock is None:
            raise ConnectionLost(f"RTDE socket to {self.host}:{self.port} is closed")
        try:
            self._sock.sendall(encode_packet(ptype, payload))
        except OSError as exc:
            self.close()
            raise ConnectionLost(f"RTDE connection to {self.host}:{self.port} dropped") from exc

    def _next_packet(self, deadline: float) -> tuple[int, bytes] | None:
        """Next packet before ``deadline`` (monotonic), or None on timeout."""
        while True:
            try:
                pkt = self._reader.pop()
            except ProtocolError:
                self.close()
                raise
            if pkt is not None:
                return pkt
            if self._sock is None:
                raise ConnectionLost(f"RTDE socket to {self.host}:{self.port} is closed")
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not self._receive(remaining, 65536):
                return None

    def _receive(self, wait: float, size: int) -> int:
        """Feed what arrives within ``wait`` seconds (at most ``size`` bytes) to the packet
        reader; returns the number of bytes (0: nothing came). Raises :class:`ConnectionLost`
        (socket closed) when the connection drops or the peer closes it."""
        assert self._sock is not None
        try:
            ready, _, _ = select.select([self._sock], [], [], wait)
            data = self._sock.recv(size) if ready else None
        except OSError as exc:
            self.close()
            raise ConnectionLost(f"RTDE connection to {self.host}:{self.port} dropped") from exc
        if data is None:
            return 0
        if not data:
            self.close()
            raise ConnectionLost(f"RTDE peer {self.host}:{self.port} closed the connection")
        self._reader.feed(data)
        return len(data)

    def _handle_text(self, payload: bytes) -> None:
        try:
            n = payload[0]
            msg = payload[1 : 1 + n].decode("utf-8", "replace")
            m = payload[1 + n]
            src = payload[2 + n : 2 + n + m].decode("utf-8", "replace")
            level = payload[2 + n + m]
            if len(payload) != 3 + n + m:
                raise IndexError
        except IndexError as exc:
            self.close()
            raise ProtocolError(f"malformed RTDE text message ({len(payload)} bytes)") from exc
        self.text_messages.append((level, src, msg))
        del self.text_messages[:-100]
        _LOG.warning("RTDE text message (level %d) from %s: %s", level, src, msg)

    def _request(self, ptype: MessageType, payload: bytes = b"") -> bytes:
        """Send a control request and return the payload of the reply of the same type."""
        self._send(ptype, payload)
        deadline = time.monotonic() + self.reply_timeout
        while True:
            pkt = self._next_packet(deadline)
            if pkt is None:
                self.close()
                raise DriverTimeout(
                    f"no RTDE reply to {ptype.name} from {self.host}:{self.port} within "
                    f"{self.reply_timeout} s"
                )
            rtype, rpayload = pkt
            if rtype == ptype:
                return rpayload
            if rtype == MessageType.TEXT_MESSAGE:
                self._handle_text(rpayload)
            elif rtype == MessageType.DATA_PACKAGE and (
                self._started or ptype == MessageType.CONTROL_PACKAGE_START
            ):
                continue  # streaming may begin before the start reply, or precede a pause reply
            else:
                self.close()
                raise ProtocolError(
                    f"expected RTDE reply {ptype.name}, got packet type 0x{rtype:02x}"
                )

    def _parse_data(self, payload: bytes) -> RobotState:
        assert self._unpacker is not None
        if len(payload) != self._unpacker.size:
            self.close()
            raise ProtocolError(
                f"RTDE data package has {len(payload)} bytes, recipe needs {self._unpacker.size}"
            )
        flat = self._unpacker.unpack(payload)
        if flat[0] != self.recipe_id:
            self.close()
            raise ProtocolError(
                f"RTDE data package for recipe {flat[0]}, expected {self.recipe_id}"
            )
        values: dict[str, Any] = {}
        i = 1
        for name, typ in zip(self.variables, self.types):
            if typ in _VECTOR_TYPES:
                n = 3 if typ == "VECTOR3D" else 6
                values[name] = np.asarray(flat[i : i + n])
                i += n
            else:
                values[name] = flat[i]
                i += 1
        for name in _FINITE_VECTORS:
            vec = values.get(name)
            if vec is not None and not np.all(np.isfinite(vec)):
                # A controller never reports a non-finite joint or pose: the package is corrupt,
                # and a decision (IK start point, limit check) must not see it.
                self.close()
                raise ProtocolError(
                    f"RTDE {name} has non-finite values {np.array2string(vec, precision=4)}"
                )
        received_at = self._reader.last_received_at
        ts = values.get("timestamp")
        if ts is not None:
            self._observe_timestamp(float(ts), received_at)
        self.packets_received += 1
        st = RobotState.from_fields(values, received_at=received_at)
        self.last_state = st
        return st

    def _observe_timestamp(self, ts: float, received_at: float) -> None:
        """Check that the controller clock runs forwards and update the clock offset."""
        if not math.isfinite(ts):
            self.close()
            raise ProtocolError(f"RTDE timestamp {ts} is not a finite number of seconds")
        if self._last_timestamp is not None and ts < self._last_timestamp:
            self.close()
            raise ProtocolError(
                f"RTDE timestamp ran backwards from {self._last_timestamp:.4f} s to {ts:.4f} s "
                "(controller restarted, or a corrupted stream); the stream is not trusted"
            )
        self._last_timestamp = ts
        base = received_at - ts - self.clock_drift * received_at
        if self._offset_base is None or base < self._offset_base:
            self._offset_base = base

    def clock_offset(self, now: float | None = None) -> float | None:
        """Local ``time.monotonic()`` minus controller time (s), as estimated at ``now``: the
        smallest ``receive time - timestamp`` seen this session, each allowed to have grown by
        ``clock_drift`` per second since; None before the first timestamped package."""
        if self._offset_base is None:
            return None
        t = time.monotonic() if now is None else now
        return self._offset_base + self.clock_drift * t

    def read(self, timeout: float | None = 0.1) -> RobotState | None:
        """The next data package, or None if none arrived within ``timeout`` seconds.

        Text messages arriving meanwhile are logged and kept in :attr:`text_messages`.

        Raises
        ------
        ConnectionLost
            If the socket dropped (or was never opened).
        ProtocolError
            On malformed or unexpected packets (the socket is closed).
        RuntimeError
            If streaming is paused.
        """
        if self._sock is None:
            raise ConnectionLost(f"RTDE client for {self.host}:{self.port} is not connected")
        if not self._started:
            raise RuntimeError("RTDE streaming is paused; call start() first")
        deadline = time.monotonic() + (1e9 if timeout is None else max(0.0, timeout))
        while True:
            pkt = self._next_packet(deadline)
            if pkt is None:
                return None
            ptype, payload = pkt
            if ptype == MessageType.DATA_PACKAGE:
                return self._parse_data(payload)
            if ptype == MessageType.TEXT_MESSAGE:
                self._handle_text(payload)
                continue
            self.close()
            raise ProtocolError(f"unexpected RTDE packet type 0x{ptype:02x} while streaming")

    def _drain_socket(self) -> int:
        """Move every byte the kernel holds for this socket into the packet reader, without
        blocking; returns the number of bytes moved.

        After an idle spell the kernel buffers seconds of packages (and one ``recv`` returns at
        most a part of them), so reading only what is buffered here would return old state.
        """
        moved = 0
        while self._sock is not None and (n := self._receive(0.0, DRAIN_CHUNK)):
            moved += n
        return moved

    def read_latest(self, timeout: float = 0.5) -> RobotState | None:
        """The first data package that arrives after every buffered one was read, or None if
        none arrived within ``timeout`` s (the stream stalled; :attr:`last_state` then holds
        the newest buffered package).

        Drains the socket, not only this client's buffer: every package the kernel holds is
        parsed. When a backlog was drained, the peer's send buffer may still hold older packages
        in flight, so it waits one RTDE period and drains again, until a round brings at most
        one package (the steady stream) or :data:`MAX_DRAIN_ROUNDS` pass. Then it waits for a
        package that arrives after the socket was found empty: a buffered package looks new
        when it is read, however long it waited (costs at most one RTDE period). Check
        :meth:`age` as well: a package can also arrive late.
        """
        deadline = time.monotonic() + max(0.0, timeout)
        for _ in range(MAX_DRAIN_ROUNDS):
            self._drain_socket()
            drained = 0
            while self.read(0.0) is not None:
                drained += 1
            if drained <= 1:
                break
            time.sleep(1.0 / self.frequency)
        fresh = self.read(max(0.0, deadline - time.monotonic()))
        if fresh is None:
            return None
        # Packages that came in the same chunk as the fresh one are newer still.
        while (st := self.read(0.0)) is not None:
            fresh = st
        return fresh

    def age(self, state: RobotState, now: float | None = None) -> float:
        """Seconds (local ``time.monotonic()`` clock) since the controller produced ``state``.

        The controller ``timestamp`` mapped to the local clock by :meth:`clock_offset`; never
        less than the time since the package was received. Without a ``timestamp`` in the
        recipe, only the time since it was received.
        """
        t = time.monotonic() if now is None else now
        received_age = t - state.received_at
        offset = self.clock_offset(t)
        if offset is None or not math.isfinite(state.timestamp):
            return received_age
        return max(received_age, t - (state.timestamp + offset))

    def pause(self) -> None:
        """Send RTDE pause and wait for its acceptance (data packages in between are dropped)."""
        reply = self._request(MessageType.CONTROL_PACKAGE_PAUSE)
        if len(reply) != 1 or reply[0] != 1:
            raise ProtocolError("controller did not accept RTDE pause")
        self._started = False

    def start(self) -> None:
        """Resume streaming after :meth:`pause`."""
        reply = self._request(MessageType.CONTROL_PACKAGE_START)
        if len(reply) != 1 or reply[0] != 1:
            raise ProtocolError("controller did not accept RTDE start")
        self._started = True
