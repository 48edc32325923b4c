"""Fault-injecting fake UR controller and 2FG7 Compute Box for the driver tests.

Servers bind 127.0.0.1 on ephemeral ports:

* RTDE (protocol 2): V, v, O (types from the RTDE guide, NOT_FOUND otherwise), S, P, streaming
  ``U`` data packages at the requested frequency. Framing is written here independently of the
  driver's code.
* Script port: records each ``def ... end`` program and runs its ``set_tcp``, ``movej``,
  ``movel`` and ``write_output_integer_register`` statements on a kinematic joint model.
* Dashboard: greeting and the replies of the UR dashboard server for the commands the driver
  uses; ``stop`` halts the running program.
* 2FG7 XML-RPC (``FakeTwoFG7``): grip / width / busy / grip-detected on a simulated object.

``end_delay`` keeps the program PLAYING that long after its last statement (as a real program
still decelerates when the target is already within tolerance).

Faults (``fault=`` and ``fault_at`` = fraction of the first motion's path):
``"protective_stop"``, ``"safety_change"`` (to REDUCED), ``"never_reach"`` (stalls, stays
PLAYING), ``"program_stops"`` (runtime STOPPED), ``"close_mid_program"`` (closes every RTDE and
script connection, motion continues), ``"garbage"`` (RTDE sends bytes that are no RTDE packet),
``"silence"`` (RTDE stops streaming but keeps the socket open).
"""

from __future__ import annotations

import re
import select
import socket
import struct
import threading
import time
from xmlrpc.server import SimpleXMLRPCRequestHandler, SimpleXMLRPCServer

import numpy as np

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_core.ur5e_kinematics import (
    forward_kinematics,
    inverse_kinematics,
    matrix_to_pose_vector,
    pose_vector_to_matrix,
)

HOME_Q = np.array(UR5E_HOME_Q)

_FIELD_TYPES = {
    "timestamp": "DOUBLE",
    "actual_q": "VECTOR6D",
    "target_q": "VECTOR6D",
    "actual_TCP_pose": "VECTOR6D",
    "robot_mode": "INT32",
    "safety_mode": "INT32",
    "runtime_state": "UINT32",
    "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32",
    "speed_scaling": "DOUBLE",
    **{f"output_int_register_{i}": "INT32" for i in range(48)},
}
_TYPE_FMT = {"DOUBLE": "d", "VECTOR6D": "6d", "INT32": "i", "UINT32": "I"}

_NUM = r"-?\d+(?:\.\d+)?"
_VEC = rf"({_NUM}(?:, {_NUM}){{5}})"
_MOVEJ = re.compile(rf"^movej\(\[{_VEC}\], a=({_NUM}), v=({_NUM}), t={_NUM}, r={_NUM}\)$")
_MOVEL = re.compile(rf"^movel\(p\[{_VEC}\], a=({_NUM}), v=({_NUM}), t={_NUM}, r={_NUM}\)$")
_SET_TCP = re.compile(rf"^set_tcp\(p\[{_VEC}\]\)$")
_WRITE_REG = re.compile(r"^write_output_integer_register\((\d+), (-?\d+)\)$")


def _vec(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.split(",")])


class _Aborted(Exception):
    pass


class FakeURController:
    """A UR5e controller stand-in with fault injection (see the module docstring)."""

    def __init__(
        self,
        *,
        q0: np.ndarray = HOME_Q,
        fault: str | None = None,
        fault_at: float = 0.4,
        speed_scale: float = 4.0,
        refuse_protocol: bool = False,
        text_message_after_start: bool = False,
        rtde_port: int = 0,
        end_delay: float = 0.0,
    ) -> None:
        self.lock = threading.RLock()
        self.q = np.array(q0, dtype=float)
        self.tcp = np.zeros(6)
        self.robot_mode = 7
        self.safety_mode = 1
        self.safety_status_bits = 1
        self.runtime_state = 1
        self.robot_status_bits = 1
        self.registers = [0] * 48
        self.fault = fault
        self.fault_at = fault_at
        self.fault_fired = False
        self.speed_scale = speed_scale
        self.end_delay = end_delay
        self.refuse_protocol = refuse_protocol
        self.text_message_after_start = text_message_after_start
        self.programs: list[str] = []
        self.dashboard_commands: list[str] = []
        self.rtde_connections = 0
        self.rtde_setups: list[tuple[float, list[str]]] = []
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._clients: list[socket.socket] = []
        self._program_thread: threading.Thread | None = None
        self._abort_program = threading.Event()
        self._silent = False
        self._listeners: dict[str, socket.socket] = {}
        for name in ("rtde", "script", "dashboard"):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(("127.0.0.1", rtde_port if name == "rtde" else 0))
            s.listen(8)
            self._listeners[name] = s

    # -- ports / lifecycle -------------------------------------------------------------------
    @property
    def rtde_port(self) -> int:
        return self._listeners["rtde"].getsockname()[1]

    @property
    def script_port(self) -> int:
        return self._listeners["script"].getsockname()[1]

    @property
    def dashboard_port(self) -> int:
        return self._listeners["dashboard"].getsockname()[1]

    def start(self) -> FakeURController:
        for name, handler in (
            ("rtde", self._rtde_client),
            ("script", self._script_client),
            ("dashboard", self._dashboard_client),
        ):
            t = threading.Thread(target=self._accept_loop, args=(name, handler), daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self) -> None:
        self._stop.set()
        self._abort_program.set()
        for s in self._listeners.values():
            s.close()
        with self.lock:
            for c in self._clients:
                try:
                    c.close()
                except OSError:
                    pass
        for t in list(self._threads):
            t.join(timeout=2.0)
        if self._program_thread is not None:
            self._program_thread.join(timeout=2.0)

    def __enter__(self) -> FakeURController:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _accept_loop(self, name: str, handler) -> None:
        lst = self._listeners[name]
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([lst], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                conn, _ = lst.accept()
            except OSError:
                return
            with self.lock:
                self._clients.append(conn)
            t = threading.Thread(target=self._run_client, args=(handler, conn), daemon=True)
            t.start()
            self._threads.append(t)

    def _run_client(self, handler, conn: socket.socket) -> None:
        try:
            handler(conn)
        except OSError:
            pass
        finally:
            try:
                conn.close()
            except OSError:
                pass
            with self.lock:
                if conn in self._clients:
                    self._clients.remove(conn)

    def _close_clients(self, kinds: tuple[str, ...]) -> None:
        with self.lock:
            for c in list(self._clients):
                try:
                    port = c.getsockname()[1]
                except OSError:
                    continue
                if (port == self.rtde_port and "rtde" in kinds) or (
                    port == self.script_port and "script" in kinds
                ):
                    try:
                        c.shutdown(socket.SHUT_RDWR)
                    except OSError:
                        pass

    # -- state -------------------------------------------------------------------------------
    def tcp_pose(self) -> np.ndarray:
        with self.lock:
            t = forward_kinematics(self.q) @ pose_vector_to_matrix(self.tcp)
        return matrix_to_pose_vector(t)

    def _field(self, name: str):
        if name == "timestamp":
            return (time.monotonic() - self._t0,)
        if name in ("actual_q", "target_q"):
            return tuple(self.q)
        if name == "actual_TCP_pose":
            return tuple(self.tcp_pose())
        if name == "speed_scaling":
            return (1.0,)
        if name.startswith("output_int_register_"):
            return (self.registers[int(name.rsplit("_", 1)[1])],)
        return (int(getattr(self, name)),)

    # -- RTDE --------------------------------------------------------------------------------
    @staticmethod
    def _packet(ptype: bytes, payload: bytes = b"") -> bytes:
        return struct.pack(">HB", 3 + len(payload), ptype[0]) + payload

    def _rtde_client(self, conn: socket.socket) -> None:
        with self.lock:
            self.rtde_connections += 1
        buf = b""
        names: list[str] = []
        fmt = ""
        period = 0.0
        streaming = False
        next_send = 0.0
        sent_text = False
        while not self._stop.is_set():
            timeout = max(0.0, next_send - time.monotonic()) if streaming else 0.05
            ready, _, _ = select.select([conn], [], [], timeout)
            if ready:
                data = conn.recv(4096)
                if not data:
                    return
                buf += data
                while len(buf) >= 3:
                    size, ptype = struct.unpack(">HB", buf[:3])
                    if len(buf) < size:
                        break
                    payload, buf = buf[3:size], buf[size:]
                    if ptype == ord("V"):
                        (version,) = struct.unpack(">H", payload)
                        ok = version == 2 and not self.refuse_protocol
                        conn.sendall(self._packet(b"V", struct.pack(">B", int(ok))))
                    elif ptype == ord("v"):
                        conn.sendall(self._packet(b"v", struct.pack(">IIII", 5, 15, 0, 4242)))
                    elif ptype == ord("O"):
                        (freq,) = struct.unpack(">d", payload[:8])
                        names = [n for n in payload[8:].decode().split(",") if n]
                        types = [_FIELD_TYPES.get(n, "NOT_FOUND") for n in names]
                        self.rtde_setups.append((freq, names))
                        fmt = ">B" + "".join(_TYPE_FMT.get(t, "") for t in types)
                        period = 1.0 / freq
                        conn.sendall(self._packet(b"O", b"\x01" + ",".join(types).encode()))
                    elif ptype == ord("S"):
                        streaming = True
                        next_send = time.monotonic()
                        conn.sendall(self._packet(b"S", b"\x01"))
                    elif ptype == ord("P"):
                        streaming = False
                        conn.sendall(self._packet(b"P", b"\x01"))
                    else:
                        return  # unknown request: drop the client like a strict server
            if streaming and time.monotonic() >= next_send:
                next_send += period
                if self._silent:
                    continue
                if self.fault == "garbage" and self.fault_fired:
                    conn.sendall(b"\x00\x09\x42garbage!")
                    self.fault = None
                    continue
                if self.text_message_after_start and not sent_text:
                    msg, src = b"hello from fake", b"fake"
                    payload = bytes([len(msg)]) + msg + bytes([len(src)]) + src + b"\x03"
                    conn.sendall(self._packet(b"M", payload))
                    sent_text = True
                with self.lock:
                    values = [1]
                    for n in names:
                        values.extend(self._field(n))
                conn.sendall(self._packet(b"U", struct.pack(fmt, *values)))

    # -- script port -------------------------------------------------------------------------
    def _script_client(self, conn: socket.socket) -> None:
        buf = b""
        while not self._stop.is_set():
            ready, _, _ = select.select([conn], [], [], 0.05)
            if not ready:
                continue
            data = conn.recv(65536)
            if not data:
                break
            buf += data
            if re.search(rb"^end\n", buf, re.M):
                break
        text = buf.decode()
        if not (text.startswith("def ") and re.search(r"^end$", text, re.M)):
            return
        with self.lock:
            self.programs.append(text)
        self._start_program(text)

    def _start_program(self, text: str) -> None:
        if self._program_thread is not None and self._program_thread.is_alive():
            self._abort_program.set()
            self._program_thread.join(timeout=2.0)
        self._abort_program = threading.Event()
        with self.lock:
            self.runtime_state = 2
        t = threading.Thread(
            target=self._run_program, args=(text, self._abort_program), daemon=True
        )
        self._program_thread = t
        t.start()

    def _run_program(self, text: str, abort: threading.Event) -> None:
        try:
            for raw in text.splitlines()[1:-1]:
                line = raw.strip()
                if m := _SET_TCP.match(line):
                    with self.lock:
                        self.tcp = _vec(m.group(1))
                elif m := _MOVEJ.match(line):
                    self._move_joints(_vec(m.group(1)), float(m.group(3)), abort)
                elif m := _MOVEL.match(line):
                    pose = _vec(m.group(1))
                    t_flange = pose_vector_to_matrix(pose) @ np.linalg.inv(
                        pose_vector_to_matrix(self.tcp)
                    )
                    q_goal = inverse_kinematics(t_flange, self.q)
                    dist = np.linalg.norm(pose[:3] - self.tcp_pose()[:3])
                    duration = max(dist / float(m.group(3)), 0.2)
                    jspeed = max(np.max(np.abs(q_goal - self.q)) / duration, 1e-3)
                    self._move_joints(q_goal, jspeed, abort)
                elif m := _WRITE_REG.match(line):
                    with self.lock:
                        self.registers[int(m.group(1))] = int(m.group(2))
            if abort.wait(self.end_delay):
                return
        except _Aborted:
            return
        with self.lock:
            if not abort.is_set():
                self.runtime_state = 1

    def _inject(self, abort: threading.Event) -> bool:
        """Fire the configured fault; True if the motion must stop moving."""
        self.fault_fired = True
        f = self.fault
        with self.lock:
            if f == "protective_stop":
                self.safety_mode, self.safety_status_bits, self.runtime_state = 3, 1 << 2, 4
                return True
            if f == "safety_change":
                self.safety_mode, self.safety_status_bits = 2, 1 << 1
                return False
            if f == "never_reach":
                return True
            if f == "program_stops":
                self.runtime_state = 1
                raise _Aborted
            if f == "silence":
                self._silent = True
                return False
        if f == "close_mid_program":
            self._close_clients(("rtde", "script"))
        return False

    def _move_joints(self, target: np.ndarray, speed: float, abort: threading.Event) -> None:
        dt = 0.004
        with self.lock:
            start = self.q.copy()
        dist = float(np.max(np.abs(target - start)))
        duration = max(dist / (speed * self.speed_scale), dt)
        t = 0.0
        stalled = False
        while t < duration:
            if abort.is_set() or self._stop.is_set():
                raise _Aborted
            time.sleep(dt)
            if stalled:
                continue
            t += dt
            s = min(1.0, t / duration)
            if self.fault is not None and not self.fault_fired and s >= self.fault_at:
                stalled = self._inject(abort)
            with self.lock:
                self.q = start + s * (target - start)
        with self.lock:
            self.q = target.copy()

    # -- dashboard ---------------------------------------------------------------------------
    def _dashboard_reply(self, cmd: str) -> str:
        with self.lock:
            running = self._program_thread is not None and self._program_thread.is_alive()
            state = {1: "STOPPED", 2: "PLAYING", 4: "PAUSED"}.get(self.runtime_state, "STOPPED")
            if cmd == "stop":
                self._abort_program.set()
                self.runtime_state = 1
                return "Stopped"
            if cmd == "robotmode":
                return "Robotmode: RUNNING"
            if cmd == "safetystatus":
                return (
                    "Safetystatus: "
                    + {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP"}[self.safety_mode]
                )
            if cmd == "programState":
                return f"{state} voa_program"
            if cmd == "play":
                return "Failed to execute: play"
            if cmd == "pause":
                return "Pausing program"
            if cmd == "unlock protective stop":
                self.safety_mode, self.safety_status_bits = 1, 1
                return "Protective stop releasing"
            if cmd == "close safety popup":
                return "closing safety popup"
            if cmd == "is in remote control":
                return "true"
            if cmd == "running":
                return f"Program running: {'true' if running else 'false'}"
        return f"could not understand: '{cmd}'"

    def _dashboard_client(self, conn: socket.socket) -> None:
        conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
        buf = b""
        while not self._stop.is_set():
            ready, _, _ = select.select([conn], [], [], 0.05)
            if not ready:
                continue
            data = conn.recv(4096)
            if not data:
                return
            buf += data
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                cmd = line.decode().strip()
                with self.lock:
                    self.dashboard_commands.append(cmd)
                conn.sendall(self._dashboard_reply(cmd).encode() + b"\n")


class _QuietHandler(SimpleXMLRPCRequestHandler):
    def log_message(self, format: str, *args: object) -> None:
        pass


class FakeTwoFG7:
    """2FG7 on a Compute Box: XML-RPC on 127.0.0.1, ephemeral port.

    ``object_width_mm`` is the object between the fingers (None = nothing); ``busy_s`` how long
    a command keeps the busy flag; ``report_range=False`` makes the width-range calls fault.
    """

    def __init__(
        self,
        *,
        object_width_mm: float | None = 30.0,
        busy_s: float = 0.1,
        report_range: bool = True,
        stuck_busy: bool = False,
        connected: bool = True,
    ) -> None:
        self.object_width_mm = object_width_mm
        self.busy_s = busy_s
        self.report_range = report_range
        self.stuck_busy = stuck_busy
        self.connected = connected
        self.width = 39.0
        self.detected = False
        self.busy_until = 0.0
        self.calls: list[tuple] = []
        self.server = SimpleXMLRPCServer(
            ("127.0.0.1", 0), requestHandler=_QuietHandler, allow_none=False, logRequests=False
        )
        for name in (
            "cb_is_device_connected",
            "twofg_grip_external",
            "twofg_stop",
            "twofg_get_external_width",
            "twofg_get_min_external_width",
            "twofg_get_max_external_width",
            "twofg_get_busy",
            "twofg_get_grip_detected",
            "twofg_get_force",
        ):
            self.server.register_function(self._wrap(name, getattr(self, "_" + name)), name)
        self._thread = threading.Thread(
            target=self.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
        )

    @property
    def port(self) -> int:
        return self.server.server_address[1]

    def _wrap(self, name, fn):
        def call(*args):
            self.calls.append((name, *args))
            return fn(*args)

        return call

    def __enter__(self) -> FakeTwoFG7:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.shutdown()
        self.server.server_close()
        self._thread.join(timeout=2.0)

    def _cb_is_device_connected(self, t, dev_id):
        return bool(self.connected and dev_id == 0xC0 and t == 0)

    def _twofg_grip_external(self, t, width, force, speed):
        if not isinstance(width, float) or not isinstance(force, int) or not isinstance(speed, int):
            raise TypeError("twofg_grip_external(int, float, int, int)")
        obj = self.object_width_mm
        if obj is not None and width < obj:
            self.width, self.detected = float(obj), True
        else:
            self.width, self.detected = float(width), False
        self.busy_until = time.monotonic() + self.busy_s
        return 0

    def _twofg_stop(self, t):
        self.busy_until = 0.0
        return 0

    def _twofg_get_external_width(self, t):
        return self.width

    def _twofg_get_min_external_width(self, t):
        if not self.report_range:
            raise RuntimeError("not supported")
        return 1.0

    def _twofg_get_max_external_width(self, t):
        if not self.report_range:
            raise RuntimeError("not supported")
        return 39.0

    def _twofg_get_busy(self, t):
        return self.stuck_busy or time.monotonic() < self.busy_until

    def _twofg_get_grip_detected(self, t):
        return self.detected

    def _twofg_get_force(self, t):
        return 40.0 if self.detected else 0.0
