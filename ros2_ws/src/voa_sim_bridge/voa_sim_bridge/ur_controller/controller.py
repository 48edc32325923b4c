"""The simulated UR5e controller: one clock, one arm, and the controller's TCP servers.

:class:`SimulatedURController` owns

* a simulation clock thread that steps the :class:`~.arm_backend.ArmBackend` every ``dt``
  seconds of simulated time (``realtime_factor`` simulated seconds per wall second), detects
  protective stops, publishes a :class:`ControllerState` snapshot per tick and wakes everyone
  waiting for one;
* the program machinery: a ``def`` program runs in its own thread and replaces (preempts) the
  running one; ``sec`` programs run beside it; pause / play / stop; protective stops pause the
  running program (``safety_mode`` 3, ``runtime_state`` 4 PAUSED) until ``unlock protective
  stop`` and ``play``;
* the servers, each on a configurable loopback port (0 = ephemeral, for tests):
  :class:`~.script_server.ScriptServer` (URScript, the real controller's 30002),
  :class:`~.rtde_server.RTDEServer` (30004) and :class:`~.dashboard_server.DashboardServer`
  (29999). Pass ``None`` as a port to leave that server out.

* fault injection for tests of clients (see the class's Notes).

Everything is guarded by one lock (``self._cond``); servers read snapshots and call the public
methods of :class:`~.ports.ControllerPort`, so they need no locking of their own and never
import this module. The enums and :class:`ControllerState` live in :mod:`.state` (re-exported
here).
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import threading
import time
import urllib.parse
import xmlrpc.client
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from voa_core.ur5e_kinematics import forward_kinematics, matrix_to_pose_vector

from ._tcp import JOIN_TIMEOUT, TcpServer
from .arm_backend import ArmBackend, KinematicArmBackend
from .dashboard_server import DashboardServer
from .faults import RTDE_GARBAGE, RTDEFaults
from .rtde_server import RTDEServer
from .safety_stops import EMERGENCY_STOP_MODES, SafetyStopsMixin
from .script_server import ScriptServer
from .state import (
    MOTION_SAFETY_MODES,
    UNLOCK_REFUSED,
    ControllerState,
    LogEntry,
    RobotMode,
    RuntimeState,
    SafetyMode,
)
from .trajectory import JointTrajectory
from .urscript_interpreter import (
    Program,
    ProgramCancelled,
    ProgramToken,
    URScriptCompileError,
    URScriptRuntimeError,
    compile_program,
)
from .urscript_vm import VMProgram, compile_vm_program

__all__ = [
    "RobotMode",
    "SafetyMode",
    "RuntimeState",
    "ControllerState",
    "LogEntry",
    "SimulatedURController",
    "UNLOCK_REFUSED",
]

_LOG = logging.getLogger("voa_sim_bridge.ur_controller")


class _TimeoutTransport(xmlrpc.client.Transport):
    def __init__(self, timeout: float) -> None:
        super().__init__()
        self._timeout = timeout

    def make_connection(self, host: Any) -> Any:
        conn = super().make_connection(host)
        conn.timeout = self._timeout
        return conn


@dataclass
class _Run:
    program: Program | VMProgram
    token: ProgramToken
    thread: threading.Thread = field(init=False)


def _rotvec(r: NDArray[np.float64]) -> NDArray[np.float64]:
    m = np.eye(4)
    m[:3, :3] = r
    return matrix_to_pose_vector(m)[3:]


class SimulatedURController(SafetyStopsMixin):
    """A UR5e e-Series controller stand-in on loopback.

    Parameters
    ----------
    arm : ArmBackend, optional
        The arm; a :class:`KinematicArmBackend` at its home pose by default.
    host : str
        Loopback address the servers bind.
    script_port, rtde_port, dashboard_port : int or None
        Ports (real controller: 30002, 30004, 29999); 0 = ephemeral; ``None`` = not served.
    dt : float
        Simulation step (s); 0.002 is the e-Series 500 Hz control cycle.
    realtime_factor : float
        Simulated seconds per wall-clock second (> 0).
    controller_version : (4,) int
        ``(major, minor, bugfix, build)`` answered to RTDE ``v`` and the dashboard ``version``.
    unlock_delay : float
        Seconds (wall) a protective stop must last before ``unlock protective stop`` works; 5 on
        the real controller.
    rpc_timeout : float
        Socket timeout (s) of XML-RPC calls made by programs.
    rpc_allowed_hosts : tuple of str
        Hosts programs may reach through ``rpc_factory`` (loopback only by default).
    steppers : list of callables, optional
        Extra ``f(dt)`` called every tick under the lock (e.g. a gripper backend's ``step``).
    serial_number : str
        Answered to the dashboard's ``get serial number``.
    program_end_delay : float
        Simulated seconds a main program stays PLAYING after its last statement (0: it ends at
        once). A real program still decelerates when its target is already within the client's
        tolerance; clients must wait for the end, not for the position.

    Attributes
    ----------
    programs_received : list of str
        Every program text submitted (script port or :meth:`submit_script`), in order,
        including those that failed to compile.
    registers : dict
        Register table: RTDE inputs written by clients and ``output_int_register_<n>`` written
        by programs (``write_output_integer_register``), read back by the RTDE outputs.

    Notes
    -----
    Fault injection (for tests of clients; one line each, details in each method):
    :meth:`when_motion_reaches` runs a fault when the next motion is part-way;
    :meth:`trigger_protective_stop`; :meth:`set_safety_mode` (REDUCED without a stop);
    :meth:`emergency_stop` / :meth:`release_emergency_stop`, :meth:`safeguard_stop` /
    :meth:`reset_safeguard`, :meth:`power_off` (``safety_stops``);
    :meth:`stall_motion` (the arm never reaches its target, the program keeps playing);
    :meth:`abort_program` (the program ends early, as after a runtime error);
    :meth:`drop_connections` (the servers close their client connections);
    :meth:`inject_rtde_garbage`, :meth:`silence_rtde` / :meth:`delay_rtde` / :meth:`resume_rtde`,
    :meth:`refuse_rtde_protocol`, :meth:`send_rtde_text_message` (RTDE stream faults);
    ``program_end_delay`` and a settable :attr:`realtime_factor` (slow or fast programs).
    Records for assertions: :attr:`programs_received`, ``dashboard_server.commands_received``,
    ``rtde_server.output_setups``, ``<server>.connections_accepted``.
    """

    def __init__(
        self,
        arm: ArmBackend | None = None,
        *,
        host: str = "127.0.0.1",
        script_port: int | None = 30002,
        rtde_port: int | None = 30004,
        dashboard_port: int | None = 29999,
        dt: float = 0.002,
        realtime_factor: float = 1.0,
        controller_version: tuple[int, int, int, int] = (5, 15, 2, 0),
        unlock_delay: float = 5.0,
        rpc_timeout: float = 5.0,
        rpc_allowed_hosts: tuple[str, ...] = ("127.0.0.1", "localhost"),
        steppers: list[Callable[[float], None]] | None = None,
        serial_number: str = "20205500001",
        program_end_delay: float = 0.0,
        extra_script_ports: tuple[int, ...] = (),
        vm_lockstep_timeout: float = 0.02,
    ) -> None:
        if dt <= 0 or realtime_factor <= 0:
            raise ValueError("dt and realtime_factor must be > 0")
        if program_end_delay < 0:
            raise ValueError("program_end_delay must be >= 0")
        self.arm: ArmBackend = KinematicArmBackend() if arm is None else arm
        self.host = host
        self.dt = float(dt)
        self._realtime_factor = float(realtime_factor)
        self.program_end_delay = float(program_end_delay)
        self.controller_version = tuple(int(v) for v in controller_version)
        self.unlock_delay = float(unlock_delay)
        self.rpc_timeout = float(rpc_timeout)
        self.rpc_allowed_hosts = tuple(rpc_allowed_hosts)
        self.serial_number = serial_number
        self._steppers = list(steppers or [])
        self._cond = threading.Condition(threading.RLock())
        self._sim_time = 0.0
        self._ticks = 0
        self._pose_key = b""
        self._robot_mode = RobotMode.RUNNING
        self._safety_mode = SafetyMode.NORMAL
        self._runtime_state = RuntimeState.STOPPED
        self._pstop_wall: float | None = None
        self._pstop_reason: str | None = None
        self._interrupts = 0
        self._main: _Run | None = None
        self._last_program: Program | VMProgram | None = None
        self._secondary: list[_Run] = []
        # Every program thread not yet seen finished: a run leaves _main / _secondary before its
        # thread has ended, and stop() must join it all the same.
        self._program_threads: list[threading.Thread] = []
        self._log: collections.deque[LogEntry] = collections.deque(maxlen=2000)
        self.registers: dict[str, Any] = {}
        self.speed_slider_fraction = 1.0
        self._tcp_prev: NDArray[np.float64] | None = None
        self.programs_received: list[str] = []
        self.rtde_faults = RTDEFaults()
        # The motion being followed, (simulated start time, duration s), and the faults
        # waiting for it to reach a fraction of its duration.
        self._motion: tuple[float, float] | None = None
        self._motion_faults: list[tuple[float, Callable[[], object]]] = []
        self._stalled = False
        self._state = self._make_state()
        self._clock: threading.Thread | None = None
        self._stop_evt = threading.Event()
        self._started = False
        self._ports = {"script": script_port, "rtde": rtde_port, "dashboard": dashboard_port}
        self._extra_script_ports = tuple(int(p) for p in extra_script_ports)
        self.extra_script_servers: list[ScriptServer] = []
        # Full-URScript programs (urscript_vm) run one frame per tick: the clock waits up to
        # this long (wall s) for the program's frame before the next tick (0: never waits).
        self.vm_lockstep_timeout = float(vm_lockstep_timeout)
        self._vm_frame_done = -1
        self._vm_running = 0
        self._frame_open = False
        self.script_server: ScriptServer | None = None
        self.rtde_server: RTDEServer | None = None
        self.dashboard_server: DashboardServer | None = None

    # --- lifecycle ---------------------------------------------------------------------
    def start(self) -> SimulatedURController:
        """Start the clock and the servers; returns ``self``."""
        if self._started:
            raise RuntimeError("controller already started")
        self._started = True
        self._clock = threading.Thread(target=self._clock_loop, name="ur-sim-clock", daemon=True)
        self._clock.start()
        try:
            if self._ports["script"] is not None:
                self.script_server = ScriptServer(self, self.host, self._ports["script"])
                self.script_server.start()
            for port in self._extra_script_ports:
                srv = ScriptServer(self, self.host, port)
                self.extra_script_servers.append(srv)
                srv.start()
            if self._ports["rtde"] is not None:
                self.rtde_server = RTDEServer(self, self.host, self._ports["rtde"])
                self.rtde_server.start()
            if self._ports["dashboard"] is not None:
                self.dashboard_server = DashboardServer(self, self.host, self._ports["dashboard"])
                self.dashboard_server.start()
        except Exception:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Stop programs, servers and the clock; joins every thread. Safe to call twice."""
        with self._cond:
            runs = ([self._main] if self._main else []) + list(self._secondary)
            for run in runs:
                run.token.cancelled.set()
            threads = list(self._program_threads)
            self._cond.notify_all()
        for srv in (
            self.script_server,
            *self.extra_script_servers,
            self.rtde_server,
            self.dashboard_server,
        ):
            if srv is not None:
                srv.stop()
        self._stop_evt.set()
        if self._clock is not None:
            self._clock.join(JOIN_TIMEOUT)
        for thread in threads:
            thread.join(JOIN_TIMEOUT)

    def __enter__(self) -> SimulatedURController:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _server(self, name: str) -> TcpServer:
        srv = {
            "script": self.script_server,
            "rtde": self.rtde_server,
            "dashboard": self.dashboard_server,
        }[name]
        if srv is None:
            raise RuntimeError(f"the {name} server is not running (not started, or port None)")
        return srv

    @property
    def script_port(self) -> int:
        """Bound URScript port."""
        return int(self._server("script").port)

    @property
    def rtde_port(self) -> int:
        """Bound RTDE port."""
        return int(self._server("rtde").port)

    @property
    def dashboard_port(self) -> int:
        """Bound dashboard port."""
        return int(self._server("dashboard").port)

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second; settable while running (> 0)."""
        return self._realtime_factor

    @realtime_factor.setter
    def realtime_factor(self, factor: float) -> None:
        if not factor > 0:
            raise ValueError(f"realtime_factor must be > 0, got {factor}")
        self._realtime_factor = float(factor)

    def threads(self) -> list[threading.Thread]:
        """Alive threads of the simulated controllers in this process (names ``ur-*``), for
        leak checks after :meth:`stop`."""
        return [t for t in threading.enumerate() if t.name.startswith("ur-") and t.is_alive()]

    # --- clock ---------------------------------------------------------------------------
    def _clock_loop(self) -> None:
        next_wall = time.monotonic()
        while not self._stop_evt.is_set():
            next_wall += self.dt / self._realtime_factor
            now = time.monotonic()
            if next_wall > now:
                if self._stop_evt.wait(next_wall - now):
                    break
            elif now - next_wall > 0.1:
                next_wall = now  # far behind (loaded machine): drop wall time, keep stepping
            with self._cond:
                lockstep = (
                    self._vm_running > 0
                    and self.vm_lockstep_timeout > 0
                    and self._runnable_locked()
                )
                # As on the controller, the cycle's outputs (RTDE) go out after the program's
                # frame of that cycle: readers of the new snapshot wait for the frame.
                self._frame_open = lockstep
                due = self._tick()
                if lockstep:
                    # One frame of a full-URScript program per control cycle (sync() = 2 ms).
                    deadline = time.monotonic() + self.vm_lockstep_timeout
                    while (
                        self._vm_running
                        and self._vm_frame_done < self._ticks
                        and not self._stop_evt.is_set()
                    ):
                        left = deadline - time.monotonic()
                        if left <= 0:
                            break
                        self._cond.wait(left)
                    self._frame_open = False
                    self._cond.notify_all()
            # Outside the lock: a fault may stop the program, which joins its thread.
            for fault in due:
                try:
                    fault()
                except Exception:
                    _LOG.exception("injected fault %r failed", fault)

    def _tick(self) -> list[Callable[[], object]]:
        """One control cycle; returns the motion faults now due (run after the lock)."""
        reason = None if self._stalled else self.arm.step(self.dt)
        for f in self._steppers:
            f(self.dt)
        self._ticks += 1
        self._sim_time = self._ticks * self.dt
        if reason is not None:
            self._protective_stop_locked(reason)
        due: list[Callable[[], object]] = []
        if self._motion is not None:
            t0, duration = self._motion
            progress = 1.0 if duration <= 0 else (self._sim_time - t0) / duration
            due = [f for frac, f in self._motion_faults if progress >= frac]
            self._motion_faults = [(frac, f) for frac, f in self._motion_faults if progress < frac]
            if not self.arm.is_moving():
                self._motion = None
        self._state = self._make_state()
        self._cond.notify_all()
        return due

    def _make_state(self) -> ControllerState:
        q = self.arm.joint_positions()
        q_ref = self.arm.target_joint_positions()
        tcp = np.asarray(self.arm.tcp, dtype=np.float64)
        key = q.tobytes() + q_ref.tobytes() + tcp.tobytes()
        prev = getattr(self, "_state", None)
        if prev is not None and key == self._pose_key:
            # Nothing moved: reuse the kinematics of the last tick (keeps an idle sim cheap).
            act_pose, ref_pose, speed = prev.actual_tcp_pose, prev.target_tcp_pose, np.zeros(6)
        else:
            t_act = self.arm.tool_pose()
            t_ref = forward_kinematics(q_ref) @ tcp
            speed = np.zeros(6)
            if self._tcp_prev is not None:
                speed[:3] = (t_act[:3, 3] - self._tcp_prev[:3, 3]) / self.dt
                speed[3:] = _rotvec(t_act[:3, :3] @ self._tcp_prev[:3, :3].T) / self.dt
            self._tcp_prev = t_act
            act_pose, ref_pose = matrix_to_pose_vector(t_act), matrix_to_pose_vector(t_ref)
        self._pose_key = key
        return ControllerState(
            timestamp=self._ticks * self.dt,
            actual_q=q,
            actual_qd=self.arm.joint_velocities(),
            target_q=q_ref,
            target_qd=self.arm.target_joint_velocities(),
            actual_tcp_pose=act_pose,
            target_tcp_pose=ref_pose,
            actual_tcp_speed=speed,
            robot_mode=int(self._robot_mode),
            safety_mode=int(self._safety_mode),
            runtime_state=int(self._runtime_state),
            speed_scaling=float(self.speed_slider_fraction),
            program_name=self._main.program.name if self._main else None,
        )

    def _current_locked(self) -> ControllerState:
        """The last tick's snapshot with the modes as they are now (they change between ticks)."""
        st = self._state
        name = self._main.program.name if self._main else None
        if (st.robot_mode, st.safety_mode, st.runtime_state, st.program_name) == (
            self._robot_mode,
            self._safety_mode,
            self._runtime_state,
            name,
        ):
            return st
        return dataclasses.replace(
            st,
            robot_mode=int(self._robot_mode),
            safety_mode=int(self._safety_mode),
            runtime_state=int(self._runtime_state),
            program_name=name,
        )

    def state(self) -> ControllerState:
        """The latest snapshot."""
        with self._cond:
            return self._current_locked()

    def wait_for_state(self, after: float, timeout: float) -> ControllerState | None:
        """Block until a snapshot newer than ``after`` (sim s) exists; ``None`` on timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._state.timestamp <= after or self._frame_open:
                left = deadline - time.monotonic()
                if left <= 0 or self._stop_evt.is_set():
                    return None
                self._cond.wait(left)
            return self._current_locked()

    def wait_until(
        self, predicate: Callable[[ControllerState], bool], timeout: float, what: str
    ) -> ControllerState:
        """Wait (wall ``timeout`` s) for a snapshot satisfying ``predicate``.

        Raises
        ------
        TimeoutError
            Naming ``what`` was awaited.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            while not predicate(self._current_locked()):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
                self._cond.wait(min(left, 0.05))
            return self._current_locked()

    def add_stepper(self, f: Callable[[float], None]) -> None:
        """Call ``f(dt)`` every tick (under the controller lock)."""
        with self._cond:
            self._steppers.append(f)

    # --- log -----------------------------------------------------------------------------
    def log(self, level: str, text: str, source: str = "Controller") -> None:
        """Append to the controller log (and the Python logger)."""
        with self._cond:
            self._log.append(LogEntry(self._sim_time, level, source, text))
        pylevel = {"ERROR": logging.ERROR, "WARNING": logging.WARNING}.get(level, logging.INFO)
        _LOG.log(pylevel, "[%s] %s", source, text)

    def log_messages(self) -> list[LogEntry]:
        """A copy of the log, oldest first."""
        with self._cond:
            return list(self._log)

    # --- programs --------------------------------------------------------------------------
    def submit_script(self, text: str) -> Program | VMProgram:
        """Compile and start a program, as the script port does.

        A ``def`` program stops the running main program and replaces it (also when it fails to
        compile); a ``sec`` program runs beside it.

        Raises
        ------
        URScriptCompileError
            If the program is outside the supported subset (nothing of it runs; logged).
        """
        with self._cond:
            self.programs_received.append(text)
        prog: Program | VMProgram
        try:
            prog = compile_program(text)
        except URScriptCompileError:
            # Outside the driver's subset: the full language (functions, threads, loops ...).
            try:
                prog = compile_vm_program(text)
            except URScriptCompileError as exc:
                self.log("ERROR", str(exc), "URControl")
                self.broadcast_text(str(exc), "URControl", 1)
                if not text.lstrip().startswith("sec"):
                    self.stop_program()
                raise
        if prog.kind == "sec":
            self._start_secondary(prog)
        else:
            self._start_main(prog)
        return prog

    def _start_main(self, prog: Program | VMProgram) -> None:
        run = _Run(prog, ProgramToken())
        run.thread = threading.Thread(
            target=self._program_thread, args=(run,), name=f"ur-program-{prog.name}", daemon=True
        )
        with self._cond:
            old = self._main
            if old is not None:
                old.token.cancelled.set()
            self._interrupt_locked()
            blocked = None
            if self._robot_mode != RobotMode.RUNNING:
                blocked = f"robot mode {RobotMode(self._robot_mode).name}"
            elif self._safety_mode not in MOTION_SAFETY_MODES:
                blocked = f"safety mode {SafetyMode(self._safety_mode).name}"
            if blocked is not None:
                # The old program is gone all the same: the new script replaced it.
                self._main = None
                self._runtime_state = RuntimeState.STOPPED
                self.log("ERROR", f"Cannot start program '{prog.name}': {blocked}", "URControl")
                self._cond.notify_all()
                return
            self._last_program = prog
            self._main = run
            self._runtime_state = RuntimeState.PLAYING
            # Started under the lock: a dashboard stop that sees the run joins a live thread.
            self._start_program_thread_locked(run)
            self._cond.notify_all()
        if old is not None and old.thread is not threading.current_thread():
            old.thread.join(1.0)

    def _start_secondary(self, prog: Program | VMProgram) -> None:
        run = _Run(prog, ProgramToken())
        run.thread = threading.Thread(
            target=self._program_thread, args=(run,), name=f"ur-sec-{prog.name}", daemon=True
        )
        with self._cond:
            self._secondary = [r for r in self._secondary if r.thread.is_alive()]
            self._secondary.append(run)
            self._start_program_thread_locked(run)

    def _start_program_thread_locked(self, run: _Run) -> None:
        self._program_threads = [t for t in self._program_threads if t.is_alive()]
        self._program_threads.append(run.thread)
        run.thread.start()

    def _program_thread(self, run: _Run) -> None:
        kind = "Secondary program" if run.program.kind == "sec" else "Program"
        vm = isinstance(run.program, VMProgram)
        if vm:
            with self._cond:
                self._vm_running += 1
        try:
            run.program.run(self, run.token)
            if run.program.kind == "def" and self.program_end_delay > 0:
                self.sim_sleep(self.program_end_delay, run.token)
        except ProgramCancelled:
            pass
        except URScriptRuntimeError as exc:
            text = f"Runtime exception in {kind.lower()} '{run.program.name}': {exc}"
            self.log("ERROR", text, "URControl")
            self.broadcast_text(text, "URControl", 0)
        finally:
            with self._cond:
                if vm:
                    self._vm_running -= 1
                if self._main is run:
                    self._main = None
                    self._runtime_state = RuntimeState.STOPPED
                    if run.token.cancelled.is_set() or self.arm.is_moving():
                        self._hold_locked()
                self._cond.notify_all()

    def _hold_locked(self) -> None:
        """Stop the arm where it is (a stall ends with the motion it froze)."""
        self.arm.hold()
        self._stalled = False
        self._motion = None

    def _interrupt_locked(self) -> None:
        """Stop the arm and make a running motion re-plan (pause, stop, replacement, p-stop)."""
        self._interrupts += 1
        self._hold_locked()

    def program_running(self) -> bool:
        """True while a main program is playing."""
        with self._cond:
            return self._runtime_state == RuntimeState.PLAYING

    def wait_program_finished(self, timeout: float) -> None:
        """Wait (wall s) until no main program is running or paused.

        Raises
        ------
        TimeoutError
            If a program is still there after ``timeout``.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._main is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"timed out after {timeout} s waiting for the program")
                self._cond.wait(min(left, 0.05))

    # --- ProgramHost ------------------------------------------------------------------------
    def _runnable_locked(self) -> bool:
        return (
            self._runtime_state == RuntimeState.PLAYING
            and self._safety_mode in MOTION_SAFETY_MODES
            and self._robot_mode == RobotMode.RUNNING
        )

    def _wait_runnable_locked(self, token: ProgramToken) -> None:
        while not self._runnable_locked():
            token.check()
            if self._stop_evt.is_set():
                raise ProgramCancelled()
            self._cond.wait(0.05)
        token.check()

    def run_motion(
        self, plan: Callable[[NDArray[np.float64]], JointTrajectory], token: ProgramToken
    ) -> None:
        """Plan from the reference joints and follow until done (see ProgramHost)."""
        while True:
            with self._cond:
                self._wait_runnable_locked(token)
                q_ref = self.arm.target_joint_positions()
                epoch = self._interrupts
            traj = plan(q_ref)  # IK can take a while: plan without holding the lock
            with self._cond:
                token.check()
                if self._interrupts != epoch or not self._runnable_locked():
                    continue
                self.arm.follow_trajectory(traj)
                self._motion = (self._sim_time, float(traj.duration))
                while True:
                    token.check()
                    if self._stop_evt.is_set():
                        raise ProgramCancelled()
                    if self._interrupts != epoch:
                        break  # paused or protective stop: re-plan from where the arm stopped
                    if not self.arm.is_moving():
                        return
                    self._cond.wait(0.05)

    # --- VMHost (full-URScript programs, urscript_vm) -------------------------------------------
    def vm_wait_frame(self, after: int, token: ProgramToken, secondary: bool = False) -> int:
        """The next control cycle (tick) after ``after`` in which the program may run (a
        secondary program runs whatever the main program does)."""
        with self._cond:
            self._vm_frame_done = max(self._vm_frame_done, after)
            self._cond.notify_all()
            while True:
                token.check()
                if self._stop_evt.is_set():
                    raise ProgramCancelled()
                if self._ticks > after and (secondary or self._runnable_locked()):
                    return self._ticks
                self._cond.wait(0.05)

    def vm_interrupts(self) -> int:
        """Pause / protective stop / stop counter (a motion re-plans after a change)."""
        with self._cond:
            return self._interrupts

    def vm_follow(self, traj: JointTrajectory) -> None:
        """Start following ``traj`` now."""
        with self._cond:
            if not self._runnable_locked():
                return
            self.arm.follow_trajectory(traj)
            self._stalled = False
            self._motion = (self._sim_time, float(traj.duration))

    def vm_moving(self) -> bool:
        """True while the arm follows a trajectory."""
        with self._cond:
            return bool(self.arm.is_moving())

    def vm_hold(self) -> None:
        """Stop the arm where it is (a killed motion thread, a program's end)."""
        with self._cond:
            self._hold_locked()
            self._cond.notify_all()

    def vm_state(self) -> dict[str, Any]:
        """Joint state, reference and TCP for the built-ins."""
        with self._cond:
            return {
                "q": self.arm.joint_positions(),
                "qd": self.arm.joint_velocities(),
                "q_ref": self.arm.target_joint_positions(),
                "qd_ref": self.arm.target_joint_velocities(),
                "tcp": np.array(self.arm.tcp, dtype=np.float64),
                "time": self._sim_time,
            }

    def vm_read_register(self, name: str, default: Any) -> Any:
        """An RTDE input (or output) register; ``default`` if never written."""
        with self._cond:
            return self.registers.get(name, default)

    def vm_protective_stop(self, reason: str) -> None:
        """``protective_stop()`` called by a program."""
        self.trigger_protective_stop(reason)

    def broadcast_text(self, message: str, source: str, level: int) -> None:
        """Send an RTDE text message to the clients connected now (runtime errors)."""
        srv = self.rtde_server
        if srv is not None:
            srv.broadcast_text(message, source, level)

    def sim_sleep(self, seconds: float, token: ProgramToken) -> None:
        """Sleep ``seconds`` of running (un-paused) simulated time."""
        with self._cond:
            remaining = float(seconds)
            last = self._sim_time
            while True:
                token.check()
                if self._stop_evt.is_set():
                    raise ProgramCancelled()
                now = self._sim_time
                if self._runnable_locked():
                    remaining -= now - last
                last = now
                if remaining <= 1e-9:
                    return
                self._cond.wait(0.05)

    def arm_tcp(self) -> NDArray[np.float64]:
        """Active TCP transform (4, 4)."""
        with self._cond:
            return np.array(self.arm.tcp, dtype=np.float64)

    def set_arm_tcp(self, tcp: NDArray[np.float64]) -> None:
        """``set_tcp``: the backend's active TCP (used by movel, pose targets, TCP outputs)."""
        with self._cond:
            self.arm.tcp = np.array(tcp, dtype=np.float64)

    def rpc_proxy(self, url: str) -> Any:
        """XML-RPC client for ``url`` if its host is allowed."""
        parsed = urllib.parse.urlparse(url)
        if parsed.scheme != "http" or parsed.hostname not in self.rpc_allowed_hosts:
            raise URScriptRuntimeError(
                f"rpc_factory: {url} is not reachable from the simulated controller "
                f"(allowed hosts: {', '.join(self.rpc_allowed_hosts)})"
            )
        return xmlrpc.client.ServerProxy(url, transport=_TimeoutTransport(self.rpc_timeout))

    def stop_arm(self) -> None:
        """``stopj`` / ``stopl``: bring the arm to a standstill (idealised as instantaneous)."""
        with self._cond:
            if self.arm.is_moving():
                self._interrupt_locked()
            self._cond.notify_all()

    def write_register(self, name: str, value: Any) -> None:
        """A program output register, e.g. ``output_int_register_24`` (read back over RTDE)."""
        with self._cond:
            self.registers[name] = value
            self._cond.notify_all()

    # --- what the servers use (ControllerPort) ------------------------------------------------
    def notify_waiters(self) -> None:
        """Wake every thread blocked in :meth:`wait_for_state` or :meth:`wait_until`."""
        with self._cond:
            self._cond.notify_all()

    def read_registers(self) -> dict[str, Any]:
        """A copy of :attr:`registers`."""
        with self._cond:
            return dict(self.registers)

    def update_registers(self, mutate: Callable[[dict[str, Any]], None]) -> None:
        """Run ``mutate(registers)`` under the lock (an atomic read-modify-write)."""
        with self._cond:
            mutate(self.registers)
            self._cond.notify_all()

    def set_speed_slider_fraction(self, fraction: float) -> None:
        """The speed slider (0..1) reported as ``speed_scaling``; motions are not slowed."""
        with self._cond:
            self.speed_slider_fraction = float(np.clip(fraction, 0.0, 1.0))

    # --- dashboard-level operations ---------------------------------------------------------
    def play(self) -> bool:
        """Resume the paused program, or restart the last one; False if impossible."""
        with self._cond:
            if (
                self._safety_mode not in MOTION_SAFETY_MODES
                or self._robot_mode != RobotMode.RUNNING
            ):
                return False
            if self._main is not None and self._runtime_state == RuntimeState.PAUSED:
                self._runtime_state = RuntimeState.PLAYING
                self._cond.notify_all()
                return True
            if self._main is not None:
                return self._runtime_state == RuntimeState.PLAYING
            prog = self._last_program
        if prog is None:
            return False
        self._start_main(prog)
        return True

    def pause(self) -> bool:
        """Pause the playing program (the arm stops); False if nothing plays."""
        with self._cond:
            if self._main is None or self._runtime_state != RuntimeState.PLAYING:
                return False
            self._runtime_state = RuntimeState.PAUSED
            self._interrupt_locked()
            self._cond.notify_all()
            return True

    def stop_program(self) -> None:
        """Stop the main program (the arm stops)."""
        with self._cond:
            run = self._stop_program_locked()
        self._join_stopped(run)

    def _stop_program_locked(self) -> _Run | None:
        run = self._main
        if run is not None:
            run.token.cancelled.set()
        self._main = None
        self._runtime_state = RuntimeState.STOPPED
        self._interrupt_locked()
        self._cond.notify_all()
        return run

    @staticmethod
    def _join_stopped(run: _Run | None) -> None:
        if run is not None and run.thread is not threading.current_thread():
            run.thread.join(1.0)

    def trigger_protective_stop(self, reason: str) -> None:
        """Enter a protective stop as if a safety check had failed."""
        with self._cond:
            self._protective_stop_locked(reason)

    def _protective_stop_locked(self, reason: str) -> None:
        if self._safety_mode != SafetyMode.PROTECTIVE_STOP:
            self.log("ERROR", f"C153: Protective Stop: {reason}", "Safety")
        self._safety_mode = SafetyMode.PROTECTIVE_STOP
        self._pstop_wall = time.monotonic()
        self._pstop_reason = reason
        self._interrupt_locked()
        if self._main is not None:
            self._runtime_state = RuntimeState.PAUSED
        self._cond.notify_all()

    @property
    def protective_stop_reason(self) -> str | None:
        """Why the last protective stop happened (kept after unlocking)."""
        return self._pstop_reason

    def unlock_protective_stop(self) -> bool:
        """Leave the protective stop (program stays paused); False if too early."""
        with self._cond:
            if self._safety_mode != SafetyMode.PROTECTIVE_STOP:
                return True
            assert self._pstop_wall is not None
            if time.monotonic() - self._pstop_wall < self.unlock_delay:
                return False
            self._safety_mode = SafetyMode.NORMAL
            self.log("INFO", "Protective stop released", "Safety")
            self._cond.notify_all()
            return True

    def power_off(self) -> None:
        """Stop the program and power the arm off, in one step: no state between shows the
        program stopped with the arm still RUNNING (a client would read a plain halt)."""
        with self._cond:
            run = self._stop_program_locked()
            self._robot_mode = RobotMode.POWER_OFF
        self._join_stopped(run)

    def power_on(self) -> None:
        """Power on (to IDLE, brakes engaged); nothing while an e-stop is pressed."""
        with self._cond:
            if self._safety_mode in EMERGENCY_STOP_MODES:
                self.log("ERROR", "Cannot power on: emergency stop pressed", "Safety")
            elif self._robot_mode in (RobotMode.POWER_OFF, RobotMode.POWER_ON):
                self._robot_mode = RobotMode.IDLE
            self._cond.notify_all()

    def brake_release(self) -> None:
        """Release the brakes (to RUNNING); powers on first if needed; nothing while an e-stop
        is pressed."""
        with self._cond:
            if self._safety_mode in EMERGENCY_STOP_MODES:
                self.log("ERROR", "Cannot release the brakes: emergency stop pressed", "Safety")
            else:
                self._robot_mode = RobotMode.RUNNING
            self._cond.notify_all()

    def program_state(self) -> tuple[RuntimeState, str]:
        """(runtime state, program name or ``<unnamed>``)."""
        with self._cond:
            prog = self._main.program if self._main else self._last_program
            return RuntimeState(self._runtime_state), prog.name if prog else "<unnamed>"

    # --- fault injection (tests of clients) ----------------------------------------------------
    def when_motion_reaches(self, fraction: float, fault: Callable[[], object]) -> None:
        """Call ``fault()`` once, when the next motion has run ``fraction`` of its duration.

        The fault runs on the clock thread right after the tick that got there, outside the
        controller lock, so it may call any method here (e.g. ``ctl.when_motion_reaches(0.4,
        ctl.stall_motion)``). Several faults may wait at once; each fires once. A zero-length
        motion counts as complete at its first tick.
        """
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"fraction must be in [0, 1], got {fraction}")
        with self._cond:
            self._motion_faults.append((float(fraction), fault))

    def set_safety_mode(self, mode: SafetyMode) -> None:
        """Enter NORMAL or REDUCED as the safety system would; motion goes on (REDUCED only
        tightens limits, which the simulation does not model). For a stop use
        :meth:`trigger_protective_stop`."""
        mode = SafetyMode(mode)
        if mode not in MOTION_SAFETY_MODES:
            raise ValueError(f"{mode.name} stops the robot: use trigger_protective_stop")
        with self._cond:
            if self._safety_mode == SafetyMode.PROTECTIVE_STOP:
                raise RuntimeError("in a protective stop: unlock it first")
            if mode != self._safety_mode:
                self.log("WARNING", f"Safety mode changed to {mode.name}", "Safety")
            self._safety_mode = mode
            self._cond.notify_all()

    def stall_motion(self) -> None:
        """Freeze the arm where it is while the program keeps waiting for its target: the
        motion never ends and the program stays PLAYING until it is paused, stopped, replaced
        or protectively stopped (the whole backend stands still, including a MuJoCo world).
        No effect while the arm is still."""
        with self._cond:
            if self.arm.is_moving():
                self._stalled = True
                self.log("WARNING", "Motion stalled (injected fault)", "Controller")

    def abort_program(self, reason: str = "injected fault") -> None:
        """End the main program at once, as a runtime exception would: the arm stops, runtime
        state STOPPED, the reason is logged."""
        with self._cond:
            name = self._main.program.name if self._main is not None else None
        if name is not None:
            self.log("ERROR", f"Runtime exception in program '{name}': {reason}", "URControl")
        self.stop_program()

    def drop_connections(self, *servers: str) -> int:
        """Close the open client connections of ``servers`` (``"script"``, ``"rtde"``,
        ``"dashboard"``; default script and RTDE), as a network fault would. Programs and
        motion go on; the servers keep listening. Returns how many connections were closed."""
        names = servers or ("script", "rtde")
        unknown = set(names) - {"script", "rtde", "dashboard"}
        if unknown:
            raise ValueError(f"unknown servers {sorted(unknown)}")
        return sum(self._server(n).drop_connections() for n in names)

    def inject_rtde_garbage(self, data: bytes = RTDE_GARBAGE) -> None:
        """Every RTDE client streaming now receives ``data`` (by default a package of an
        unknown type, 0x42) once, in place of its next data package."""
        self.rtde_faults.inject_garbage(data)

    def silence_rtde(self, seconds: float | None = None) -> None:
        """RTDE sends no data packages for ``seconds`` of wall time (``None``: until
        :meth:`resume_rtde`); connections stay open and requests are still answered."""
        self.rtde_faults.silence(seconds)

    def delay_rtde(self, seconds: float) -> None:
        """Every RTDE data package goes out ``seconds`` of wall time after it was due, in order
        and at the stream's pace (a stalled link delivering its backlog late); the packages'
        ``timestamp`` stays the time they were produced. ``0`` or :meth:`resume_rtde` ends it
        (the held packages then go out at once)."""
        self.rtde_faults.delay(seconds)

    def drip_rtde(self, bytes_per_s: float) -> None:
        """A slow-drip RTDE server: every byte it sends (data packages, answers, text
        messages) goes out at ``bytes_per_s``, a few bytes at a time, on open connections
        (no close, no silence: the stream is only too slow). ``0`` or :meth:`resume_rtde`
        ends it."""
        self.rtde_faults.drip(bytes_per_s)

    def resume_rtde(self) -> None:
        """End :meth:`silence_rtde`, :meth:`delay_rtde` and :meth:`drip_rtde`."""
        self.rtde_faults.resume()

    def refuse_rtde_protocol(self, refuse: bool = True) -> None:
        """Answer every RTDE ``REQUEST_PROTOCOL_VERSION`` with "not accepted" (or accept
        again with ``refuse=False``)."""
        self.rtde_faults.refuse_protocol = bool(refuse)

    def send_rtde_text_message(
        self, message: str, source: str = "Controller", level: int = 3
    ) -> None:
        """Every RTDE client, streaming now or starting later, receives this text message
        (level 0 exception, 1 error, 2 warning, 3 info) once, before its next data package."""
        self.rtde_faults.add_text_message(message, source, level)
