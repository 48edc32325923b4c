"""RTDE server (the controller's port 30004), protocol versions 1 and 2.

Wire format (all big-endian): every package is ``uint16 size`` (including this 3-byte header),
``uint8 type``, payload. Types and payloads as served here:

=====  ====  ===================================  ==========================================
type   byte  request payload                      reply payload
=====  ====  ===================================  ==========================================
``V``  86    ``uint16 protocol_version``          ``uint8 accepted`` (1 for versions 1, 2)
``v``  118   --                                   ``uint32 major, minor, bugfix, build``
``O``  79    v2: ``double frequency, string``     v2: ``uint8 recipe_id, string types``
             v1: ``string names``                 v1: ``string types``
``I``  73    ``string names``                     ``uint8 recipe_id, string types``
``S``  83    --                                   ``uint8 accepted``
``P``  80    --                                   ``uint8 accepted``
``U``  85    ``uint8 recipe_id`` + input values   (to client) ``uint8 recipe_id`` + outputs
``M``  77    v2: ``uint8 n, message, uint8 m,     (to client, on errors) same layout
             source, uint8 warning_level``
=====  ====  ===================================  ==========================================

Names and types are comma-separated (empty names, e.g. from a trailing comma, are skipped;
``ur_rtde`` sends one). An unknown name is answered ``NOT_FOUND``, an input another
client already set up ``IN_USE``; either makes the recipe invalid (id 0), as does an output
frequency outside (0, 500] Hz. Output recipe ids count from 1 per connection (the latest valid
recipe is the one streamed); input recipe ids count from 1 per connection too (ur_rtde's
control interface relies on it). After ``S`` the
server sends one data package per ``1/frequency`` s of simulated time (the controller's 500 Hz
cycle is the finest grain; a slow client gets the most recent state, never a backlog); with a
``realtime_factor`` above 1 also no more than ``frequency`` packages per wall-clock second, each
with the newest state, so a client paced for the real controller keeps up. Types:
``BOOL`` and ``UINT8`` 1 byte, ``UINT32``/``INT32`` 4, ``UINT64``/``DOUBLE`` 8, ``VECTOR3D`` 24,
``VECTOR6D`` 48, ``VECTOR6INT32``/``VECTOR6UINT32`` 24.
"""

from __future__ import annotations

import collections
import logging
import socket
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

from ._tcp import JOIN_TIMEOUT, TcpServer, recv_exact
from .faults import RTDEFaults
from .ports import ControllerPort
from .state import ControllerState

__all__ = [
    "RTDEServer",
    "OUTPUT_TYPES",
    "INPUT_TYPES",
    "TYPE_FORMATS",
    "MAX_FREQUENCY",
    "Cmd",
]

_LOG = logging.getLogger("voa_sim_bridge.ur_controller")

#: Highest output frequency (Hz), the e-Series control cycle.
MAX_FREQUENCY = 500.0
#: Bytes per write of a slow-drip fault (:meth:`SimulatedURController.drip_rtde`).
DRIP_CHUNK = 4


class Cmd:
    """RTDE package type bytes."""

    REQUEST_PROTOCOL_VERSION = 86  # 'V'
    GET_URCONTROL_VERSION = 118  # 'v'
    TEXT_MESSAGE = 77  # 'M'
    DATA_PACKAGE = 85  # 'U'
    CONTROL_PACKAGE_SETUP_OUTPUTS = 79  # 'O'
    CONTROL_PACKAGE_SETUP_INPUTS = 73  # 'I'
    CONTROL_PACKAGE_START = 83  # 'S'
    CONTROL_PACKAGE_PAUSE = 80  # 'P'


#: struct format (without the '>' prefix) of each RTDE type.
TYPE_FORMATS = {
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

_Getter = Callable[[ControllerState, dict[str, Any]], Any]
_ZERO6 = (0.0,) * 6
_ZERO3 = (0.0,) * 3

#: JOINT_MODE_RUNNING for every joint.
_JOINT_RUNNING = 253


def _const(v: Any) -> _Getter:
    return lambda s, r: v


def _vec(name: str) -> _Getter:
    return lambda s, r: tuple(float(x) for x in getattr(s, name))


def _reg(name: str, default: Any) -> _Getter:
    return lambda s, r: r.get(name, default)


def _bits(prefix: str, lo: int) -> _Getter:
    def get(s: ControllerState, r: dict[str, Any]) -> int:
        out = 0
        for i in range(32):
            if r.get(f"{prefix}{lo + i}", False):
                out |= 1 << i
        return out

    return get


def _build_outputs() -> dict[str, tuple[str, _Getter]]:
    out: dict[str, tuple[str, _Getter]] = {
        "timestamp": ("DOUBLE", lambda s, r: float(s.timestamp)),
        "target_q": ("VECTOR6D", _vec("target_q")),
        "target_qd": ("VECTOR6D", _vec("target_qd")),
        "target_qdd": ("VECTOR6D", _const(_ZERO6)),
        "target_current": ("VECTOR6D", _const(_ZERO6)),
        "target_moment": ("VECTOR6D", _const(_ZERO6)),
        "actual_q": ("VECTOR6D", _vec("actual_q")),
        "actual_qd": ("VECTOR6D", _vec("actual_qd")),
        "actual_current": ("VECTOR6D", _const(_ZERO6)),
        "actual_current_window": ("VECTOR6D", _const(_ZERO6)),
        "actual_current_as_torque": ("VECTOR6D", _const(_ZERO6)),
        "joint_control_output": ("VECTOR6D", _const(_ZERO6)),
        "actual_TCP_pose": ("VECTOR6D", _vec("actual_tcp_pose")),
        "actual_TCP_speed": ("VECTOR6D", _vec("actual_tcp_speed")),
        "actual_TCP_force": ("VECTOR6D", _const(_ZERO6)),
        "target_TCP_pose": ("VECTOR6D", _vec("target_tcp_pose")),
        "target_TCP_speed": ("VECTOR6D", _vec("actual_tcp_speed")),
        "actual_digital_input_bits": ("UINT64", _const(0)),
        "joint_temperatures": ("VECTOR6D", _const((30.0,) * 6)),
        "actual_execution_time": ("DOUBLE", _const(0.1)),
        "robot_mode": ("INT32", lambda s, r: int(s.robot_mode)),
        "joint_mode": ("VECTOR6INT32", _const((_JOINT_RUNNING,) * 6)),
        "safety_mode": ("INT32", lambda s, r: int(s.safety_mode)),
        "safety_status": ("INT32", lambda s, r: int(s.safety_mode)),
        "actual_tool_accelerometer": ("VECTOR3D", _const((0.0, 0.0, 9.81))),
        "speed_scaling": ("DOUBLE", lambda s, r: float(s.speed_scaling)),
        "target_speed_fraction": ("DOUBLE", lambda s, r: float(s.speed_scaling)),
        "actual_momentum": ("DOUBLE", _const(0.0)),
        "actual_main_voltage": ("DOUBLE", _const(48.0)),
        "actual_robot_voltage": ("DOUBLE", _const(48.0)),
        "actual_robot_current": ("DOUBLE", _const(0.5)),
        "actual_joint_voltage": ("VECTOR6D", _const((48.0,) * 6)),
        "actual_digital_output_bits": ("UINT64", _reg("_digital_output_bits", 0)),
        "runtime_state": ("UINT32", lambda s, r: int(s.runtime_state)),
        "elbow_position": ("VECTOR3D", _const(_ZERO3)),
        "elbow_velocity": ("VECTOR3D", _const(_ZERO3)),
        "robot_status_bits": ("UINT32", lambda s, r: s.robot_status_bits),
        "safety_status_bits": ("UINT32", lambda s, r: s.safety_status_bits),
        "analog_io_types": ("UINT32", _const(0)),
        "standard_analog_input0": ("DOUBLE", _const(0.0)),
        "standard_analog_input1": ("DOUBLE", _const(0.0)),
        "standard_analog_output0": ("DOUBLE", _reg("standard_analog_output_0", 0.0)),
        "standard_analog_output1": ("DOUBLE", _reg("standard_analog_output_1", 0.0)),
        "io_current": ("DOUBLE", _const(0.0)),
        "euromap67_input_bits": ("UINT32", _const(0)),
        "euromap67_output_bits": ("UINT32", _const(0)),
        "euromap67_24V_voltage": ("DOUBLE", _const(0.0)),
        "euromap67_24V_current": ("DOUBLE", _const(0.0)),
        "tool_mode": ("UINT32", _const(0)),
        "tool_analog_input_types": ("UINT32", _const(0)),
        "tool_analog_input0": ("DOUBLE", _const(0.0)),
        "tool_analog_input1": ("DOUBLE", _const(0.0)),
        "tool_output_voltage": ("INT32", _const(24)),
        "tool_output_current": ("DOUBLE", _const(0.0)),
        "tool_temperature": ("DOUBLE", _const(30.0)),
        "tcp_force_scalar": ("DOUBLE", _const(0.0)),
        "output_bit_registers0_to_31": ("UINT32", _bits("output_bit_register_", 0)),
        "output_bit_registers32_to_63": ("UINT32", _bits("output_bit_register_", 32)),
        "input_bit_registers0_to_31": ("UINT32", _bits("input_bit_register_", 0)),
        "input_bit_registers32_to_63": ("UINT32", _bits("input_bit_register_", 32)),
        "tool_output_mode": ("UINT8", _const(0)),
        "tool_digital_output0_mode": ("UINT8", _const(0)),
        "tool_digital_output1_mode": ("UINT8", _const(0)),
        "payload": ("DOUBLE", _const(0.0)),
        "payload_cog": ("VECTOR3D", _const(_ZERO3)),
        "payload_inertia": ("VECTOR6D", _const(_ZERO6)),
        "script_control_line": ("UINT32", _const(0)),
        "ft_raw_wrench": ("VECTOR6D", _const(_ZERO6)),
        "joint_position_deviation_ratio": ("DOUBLE", _const(0.0)),
        "collision_detection_ratio": ("DOUBLE", _const(0.0)),
        "time_scale_source": ("UINT32", _const(0)),
    }
    for i in range(64, 128):
        out[f"output_bit_register_{i}"] = ("BOOL", _reg(f"output_bit_register_{i}", False))
        out[f"input_bit_register_{i}"] = ("BOOL", _reg(f"input_bit_register_{i}", False))
    for i in range(48):
        out[f"output_int_register_{i}"] = ("INT32", _reg(f"output_int_register_{i}", 0))
        out[f"output_double_register_{i}"] = ("DOUBLE", _reg(f"output_double_register_{i}", 0.0))
        out[f"input_int_register_{i}"] = ("INT32", _reg(f"input_int_register_{i}", 0))
        out[f"input_double_register_{i}"] = ("DOUBLE", _reg(f"input_double_register_{i}", 0.0))
    return out


_OUTPUTS = _build_outputs()
#: Output field name -> RTDE type.
OUTPUT_TYPES = {k: v[0] for k, v in _OUTPUTS.items()}


def _build_inputs() -> dict[str, str]:
    out = {
        "speed_slider_mask": "UINT32",
        "speed_slider_fraction": "DOUBLE",
        "standard_digital_output_mask": "UINT8",
        "standard_digital_output": "UINT8",
        "configurable_digital_output_mask": "UINT8",
        "configurable_digital_output": "UINT8",
        "tool_digital_output_mask": "UINT8",
        "tool_digital_output": "UINT8",
        "standard_analog_output_mask": "UINT8",
        "standard_analog_output_type": "UINT8",
        "standard_analog_output_0": "DOUBLE",
        "standard_analog_output_1": "DOUBLE",
        "input_bit_registers0_to_31": "UINT32",
        "input_bit_registers32_to_63": "UINT32",
        "external_force_torque": "VECTOR6D",
    }
    for i in range(64, 128):
        out[f"input_bit_register_{i}"] = "BOOL"
    for i in range(48):
        out[f"input_int_register_{i}"] = "INT32"
        out[f"input_double_register_{i}"] = "DOUBLE"
    return out


#: Input field name -> RTDE type.
INPUT_TYPES = _build_inputs()


def pack(cmd: int, payload: bytes = b"") -> bytes:
    """One RTDE package: header (size, type) + payload."""
    return struct.pack(">HB", len(payload) + 3, cmd) + payload


def _split_names(text: bytes) -> list[str]:
    """Comma-separated names; empty items (ur_rtde sends a trailing comma) are ignored."""
    return [n.strip() for n in text.decode("utf-8", "replace").split(",") if n.strip()]


def _fmt(types: list[str]) -> str:
    return ">" + "".join(TYPE_FORMATS[t] for t in types)


class _Recipe:
    def __init__(self, rid: int, names: list[str], types: list[str], frequency: float) -> None:
        self.id = rid
        self.names = names
        self.types = types
        self.frequency = frequency
        self.struct = struct.Struct(_fmt(types))
        self.getters = [_OUTPUTS[n][1] for n in names] if all(n in _OUTPUTS for n in names) else []

    def pack(self, state: ControllerState, regs: dict[str, Any]) -> bytes:
        flat: list[Any] = []
        for g in self.getters:
            v = g(state, regs)
            if isinstance(v, tuple):
                flat.extend(v)
            else:
                flat.append(v)
        return bytes([self.id]) + self.struct.pack(*flat)


class _Connection:
    """State of one RTDE client."""

    def __init__(self, server: RTDEServer, conn: socket.socket) -> None:
        self.server = server
        self.conn = conn
        self.protocol = 1
        self.output: _Recipe | None = None
        self.n_output = 0
        self.n_input = 0
        self.inputs: dict[int, tuple[list[str], list[str], struct.Struct]] = {}
        self.started = threading.Event()
        self.closed = threading.Event()
        self.send_lock = threading.Lock()
        self.sender: threading.Thread | None = None
        # Fault cursors: injected garbage is for the connections open when it was injected,
        # queued text messages are for every connection.
        self.garbage_seen = server.controller.rtde_faults.garbage_count()
        self.texts_seen = 0
        # Data packages held by a delay fault: (wall time to send, bytes), oldest first.
        self.held: collections.deque[tuple[float, bytes]] = collections.deque()

    def flush_held(self, now: float | None) -> None:
        """Send the held packages due by ``now`` (wall), or all of them if ``now`` is None."""
        while self.held and (now is None or self.held[0][0] <= now):
            self.send(self.held.popleft()[1])

    def send(self, data: bytes) -> None:
        faults = self.server.controller.rtde_faults
        with self.send_lock:
            view = memoryview(data)
            # slow drip: DRIP_CHUNK bytes at a time at the fault's rate, until it is cleared
            while view and faults.drip_bps() > 0 and not self.closed.is_set():
                self.conn.sendall(view[:DRIP_CHUNK])
                view = view[DRIP_CHUNK:]
                time.sleep(DRIP_CHUNK / max(faults.drip_bps(), 1e-3))
            if view:
                self.conn.sendall(view)

    def send_text(self, message: str, source: str = "RTDE", level: int = 1) -> None:
        """Text message (v2 layout); level 0 exception, 1 error, 2 warning, 3 info."""
        m, s = message.encode()[:255], source.encode()[:255]
        self.send(
            pack(Cmd.TEXT_MESSAGE, bytes([len(m)]) + m + bytes([len(s)]) + s + bytes([level]))
        )


class RTDEServer(TcpServer):
    """RTDE on ``host:port`` for a controller (a :class:`~.ports.ControllerPort`).

    The faults in ``controller.rtde_faults`` (:class:`~.faults.RTDEFaults`) are applied to the
    stream: withheld data packages, delayed data packages, garbage instead of a package, queued
    text messages, refused protocol versions.

    Attributes
    ----------
    output_setups : list of (float, list of str)
        ``(frequency Hz, field names)`` of every ``CONTROL_PACKAGE_SETUP_OUTPUTS`` received, in
        order (protocol 1 requests record 125 Hz), valid or not.
    """

    def __init__(self, controller: ControllerPort, host: str, port: int) -> None:
        super().__init__(host, port, "ur-rtde")
        self.controller = controller
        self.output_setups: list[tuple[float, list[str]]] = []
        self._input_owner: dict[str, _Connection] = {}
        self._lock = threading.Lock()
        self._active: set[_Connection] = set()

    def broadcast_text(self, message: str, source: str = "URControl", level: int = 1) -> None:
        """Send a text message to every client connected now (program compile and runtime
        errors, as the controller reports them); send failures are ignored."""
        with self._lock:
            conns = list(self._active)
        for c in conns:
            try:
                if c.protocol >= 2:
                    c.send_text(message, source, level)
            except OSError:
                pass

    # --- per-connection ------------------------------------------------------------------
    def handle(self, conn: socket.socket, addr: tuple) -> None:
        c = _Connection(self, conn)
        with self._lock:
            self._active.add(c)
        try:
            while not self.stopping:
                head = recv_exact(conn, 3)
                if head is None:
                    break
                size, cmd = struct.unpack(">HB", head)
                if size < 3:
                    c.send_text(f"Invalid package size {size}")
                    break
                payload = recv_exact(conn, size - 3) if size > 3 else b""
                if payload is None:
                    break
                self._dispatch(c, cmd, payload)
        finally:
            c.closed.set()
            c.started.clear()
            self.controller.notify_waiters()
            if c.sender is not None:
                c.sender.join(JOIN_TIMEOUT)
            with self._lock:
                self._active.discard(c)
                for name in [n for n, o in self._input_owner.items() if o is c]:
                    del self._input_owner[name]

    def _dispatch(self, c: _Connection, cmd: int, payload: bytes) -> None:
        if cmd == Cmd.REQUEST_PROTOCOL_VERSION:
            ok = len(payload) == 2 and struct.unpack(">H", payload)[0] in (1, 2)
            ok = ok and not self.controller.rtde_faults.refuse_protocol
            if ok:
                c.protocol = struct.unpack(">H", payload)[0]
            c.send(pack(cmd, struct.pack(">B", int(ok))))
        elif cmd == Cmd.GET_URCONTROL_VERSION:
            c.send(pack(cmd, struct.pack(">IIII", *self.controller.controller_version)))
        elif cmd == Cmd.CONTROL_PACKAGE_SETUP_OUTPUTS:
            self._setup_outputs(c, payload)
        elif cmd == Cmd.CONTROL_PACKAGE_SETUP_INPUTS:
            self._setup_inputs(c, payload)
        elif cmd == Cmd.CONTROL_PACKAGE_START:
            ok = c.output is not None or bool(c.inputs)
            starting = ok and not c.started.is_set()
            if starting:
                c.started.set()
            # The reply precedes the first data package (or text message) of the stream.
            c.send(pack(cmd, struct.pack(">B", int(ok))))
            if starting and c.output is not None and (c.sender is None or not c.sender.is_alive()):
                c.sender = threading.Thread(
                    target=self._send_loop, args=(c,), name="ur-rtde-send", daemon=True
                )
                c.sender.start()
        elif cmd == Cmd.CONTROL_PACKAGE_PAUSE:
            c.started.clear()
            if c.sender is not None:
                self.controller.notify_waiters()
                c.sender.join(JOIN_TIMEOUT)
                c.sender = None
            c.send(pack(cmd, struct.pack(">B", 1)))
        elif cmd == Cmd.DATA_PACKAGE:
            self._data_in(c, payload)
        elif cmd == Cmd.TEXT_MESSAGE:
            self._text_in(c, payload)
        else:
            c.send_text(f"Unknown package type {cmd}")

    def _setup_outputs(self, c: _Connection, payload: bytes) -> None:
        if c.protocol >= 2:
            if len(payload) < 8:
                c.send(pack(Cmd.CONTROL_PACKAGE_SETUP_OUTPUTS, b"\x00"))
                return
            frequency = struct.unpack(">d", payload[:8])[0]
            text = payload[8:]
        else:
            frequency, text = 125.0, payload
        names = _split_names(text)
        with self._lock:
            self.output_setups.append((float(frequency), list(names)))
        types = [OUTPUT_TYPES.get(n, "NOT_FOUND") for n in names]
        valid = (
            bool(names)
            and "NOT_FOUND" not in types
            and 0.0 < frequency <= MAX_FREQUENCY
            and len(text) <= 2048
        )
        rid = 0
        if valid:
            if c.started.is_set():
                valid = False  # the real controller refuses set-up while synchronising
            else:
                c.n_output += 1
                rid = c.n_output
                c.output = _Recipe(rid, names, types, frequency)
        body = ",".join(types).encode()
        if c.protocol >= 2:
            c.send(pack(Cmd.CONTROL_PACKAGE_SETUP_OUTPUTS, bytes([rid]) + body))
        else:
            c.send(pack(Cmd.CONTROL_PACKAGE_SETUP_OUTPUTS, body))

    def _setup_inputs(self, c: _Connection, payload: bytes) -> None:
        names = _split_names(payload)
        with self._lock:
            types = []
            for n in names:
                if n not in INPUT_TYPES:
                    types.append("NOT_FOUND")
                elif self._input_owner.get(n, c) is not c:
                    types.append("IN_USE")
                else:
                    types.append(INPUT_TYPES[n])
            rid = 0
            if names and all(t in TYPE_FORMATS for t in types) and not c.started.is_set():
                # Per connection, from 1, as on the controller: ur_rtde's control interface
                # sends its commands with the ids 1..n it expects for its n input recipes.
                rid = c.n_input % 255 + 1
                c.n_input = rid
                for n in names:
                    self._input_owner[n] = c
                c.inputs[rid] = (names, types, struct.Struct(_fmt(types)))
        c.send(pack(Cmd.CONTROL_PACKAGE_SETUP_INPUTS, bytes([rid]) + ",".join(types).encode()))

    def _data_in(self, c: _Connection, payload: bytes) -> None:
        if not payload or payload[0] not in c.inputs:
            c.send_text(f"Unknown input recipe id {payload[0] if payload else -1}")
            return
        names, types, st = c.inputs[payload[0]]
        if len(payload) - 1 != st.size:
            c.send_text(f"Input package for recipe {payload[0]} has wrong size")
            return
        flat = list(st.unpack(payload[1:]))
        values: dict[str, Any] = {}
        for n, t in zip(names, types):
            k = {"VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}.get(t, 1)
            values[n] = tuple(flat[:k]) if k > 1 else flat[0]
            del flat[:k]
        self._apply_inputs(values)

    def _apply_inputs(self, values: dict[str, Any]) -> None:
        def write(regs: dict[str, Any]) -> None:
            for n, v in values.items():
                if n.startswith("input_bit_registers"):
                    lo = 0 if n.endswith("0_to_31") else 32
                    for i in range(32):
                        regs[f"input_bit_register_{lo + i}"] = bool((int(v) >> i) & 1)
                else:
                    regs[n] = v
            if "standard_digital_output" in values:
                mask = int(values.get("standard_digital_output_mask", 0xFF))
                bits = int(regs.get("_digital_output_bits", 0))
                bits = (bits & ~mask) | (int(values["standard_digital_output"]) & mask)
                regs["_digital_output_bits"] = bits

        self.controller.update_registers(write)
        if "speed_slider_fraction" in values and int(values.get("speed_slider_mask", 1)) & 1:
            self.controller.set_speed_slider_fraction(float(values["speed_slider_fraction"]))

    def _text_in(self, c: _Connection, payload: bytes) -> None:
        try:
            if c.protocol >= 2:
                n = payload[0]
                msg = payload[1 : 1 + n].decode("utf-8", "replace")
                m = payload[1 + n]
                src = payload[2 + n : 2 + n + m].decode("utf-8", "replace")
                level = payload[2 + n + m]
            else:
                level, msg, src = payload[0], payload[1:].decode("utf-8", "replace"), "RTDE"
        except IndexError:
            c.send_text("Malformed text message")
            return
        names = {0: "ERROR", 1: "ERROR", 2: "WARNING"}
        self.controller.log(names.get(level, "INFO"), msg, src or "RTDE client")

    def _send_loop(self, c: _Connection) -> None:
        recipe = c.output
        assert recipe is not None
        ctl = self.controller
        period = 1.0 / recipe.frequency
        state = ctl.state()
        next_t = state.timestamp
        next_wall = time.monotonic()
        faults = ctl.rtde_faults
        while c.started.is_set() and not c.closed.is_set() and not self.stopping:
            now = time.monotonic()
            try:
                c.flush_held(now if faults.delay_s() > 0 else None)
            except OSError:
                break
            # Faster than real time the rate is capped in wall time too: a client paced for
            # the real controller's stream is not flooded (each package has the newest state).
            wall_due = ctl.realtime_factor <= 1.0 or now >= next_wall
            if state.timestamp + 1e-9 >= next_t and wall_due:
                try:
                    self._send_due(c, recipe, state, faults)
                except OSError:
                    break
                next_t += period
                if next_t < state.timestamp:  # too slow: skip to the present, no backlog
                    next_t = state.timestamp + period
                next_wall = max(next_wall + period, now + 0.5 * period)
            new = ctl.wait_for_state(state.timestamp, 0.2)
            if new is not None:
                state = new

    def _send_due(
        self, c: _Connection, recipe: _Recipe, state: ControllerState, faults: RTDEFaults
    ) -> None:
        """The package due now: queued text messages first, then garbage or the data
        package, unless the stream is silenced."""
        if faults.silenced():
            return
        texts = faults.text_messages_since(c.texts_seen)
        for message, source, level in texts:
            c.send_text(message, source, level)
        c.texts_seen += len(texts)
        garbage = faults.garbage_since(c.garbage_seen)
        if garbage:
            c.garbage_seen += 1
            c.send(garbage[0])
            return
        data = pack(Cmd.DATA_PACKAGE, recipe.pack(state, self.controller.read_registers()))
        delay = faults.delay_s()
        if delay > 0:
            c.held.append((time.monotonic() + delay, data))
        else:
            c.flush_held(None)
            c.send(data)

    def _on_stop(self) -> None:
        self.controller.notify_waiters()
