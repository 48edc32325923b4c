"""Motion primitives of a UR5e arm: movej and movel (the grasp task is the actor's:
:mod:`voa_actor.grasp_execution`).

Every motion is one URScript program (``set_tcp`` + the move, optionally a completion token
written to an output integer register) sent on the script port, then watched over RTDE until

* the target is reached within :class:`MotionTolerances` -> :class:`MotionResult`;
* the safety mode changes or a protective stop shows -> :class:`ProtectiveStop` /
  :class:`SafetyStop`;
* the robot mode leaves RUNNING, or the program stops/pauses before the target ->
  :class:`MotionAborted`;
* the motion timeout passes -> :class:`MotionTimeout`. The motion's timeouts (the motion's own,
  ``start``, ``settle``) count the smaller of the controller's time (RTDE ``timestamp``, when
  the recipe has it) and the local time: a controller (a simulator on a loaded machine) whose
  clock runs slower than real time moves its arm slower too, and its motions are judged in its
  own time; none fires earlier than on the local clock. A wall-clock
  backstop of ``timeout / max(1 - clock_drift, MIN_CONTROLLER_CLOCK_RATE)`` still ends a motion
  whose controller clock crawls (a real controller's clock_drift is 1e-3: the backstop is the
  timeout); a stream that stops is the ``stale`` limit's, in wall time;
* the RTDE stream drops or turns to garbage -> :class:`ConnectionLost` / :class:`ProtocolError`.
  The client stops the program first, then reconnects RTDE (so the next call sees fresh state)
  but never resends the motion: its outcome is unknown, and the caller must decide.

After any fault the controller sends the dashboard ``stop`` (if a dashboard port is configured)
so a paused program cannot resume by itself after a protective stop is unlocked; no further
program is sent. Before sending, :class:`~voa_drivers.ur.safety.SafetyLimits` are checked and the
robot must be RUNNING, in NORMAL/REDUCED safety mode and not running another program.

In dry-run mode nothing is sent: the limits are checked and the script is returned (and passed to
``dry_run_output`` if given).
"""

from __future__ import annotations

import functools
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core.ur5e_kinematics import (
    IKError,
    forward_kinematics,
    inverse_kinematics,
    matrix_to_pose_vector,
    pose_vector_to_matrix,
)

from ..errors import (
    ConnectionFailed,
    ConnectionLost,
    DriverTimeout,
    LimitViolation,
    MotionAborted,
    MotionCancelled,
    MotionTimeout,
    ProtectiveStop,
    ProtocolError,
    RobotNotReady,
    SafetyStop,
    VoaDriverError,
)
from . import urscript
from .dashboard import DASHBOARD_PORT, DashboardClient
from .rtde import (
    DEFAULT_OUTPUTS,
    MAX_CLOCK_DRIFT,
    RTDE_PORT,
    RobotMode,
    RobotState,
    RTDEClient,
    RuntimeState,
    SafetyMode,
)
from .safety import LINEAR_PATH_STEP_M, SafetyLimits
from .script_sender import SECONDARY_PORT, ScriptSender
from .stops import ROBOT_MODE_STOPS, stop_condition

__all__ = [
    "URController",
    "MotionTolerances",
    "MotionTimeouts",
    "MotionResult",
    "estimate_duration",
]

_LOG = logging.getLogger(__name__)

_MOVABLE_SAFETY = (SafetyMode.NORMAL, SafetyMode.REDUCED)
_HALTED_RUNTIME = (
    RuntimeState.STOPPING,
    RuntimeState.STOPPED,
    RuntimeState.PAUSING,
    RuntimeState.PAUSED,
)
#: Largest number of IK samples of one movel path check (LINEAR_PATH_STEP_M apart).
LINEAR_PATH_MAX_SAMPLES = 1000
#: Default ``max_state_age``: this many RTDE periods, and never below MIN_STATE_AGE_S (s).
STATE_AGE_PERIODS = 6
MIN_STATE_AGE_S = 0.05
#: Warn when the controller's TCP position differs from the model's (nominal UR5e kinematics at
#: actual_q plus tcp_offset) by more than this (m). Every program sets the TCP to tcp_offset,
#: so both sides use the same TCP: the gap is the arm's kinematic calibration (the controller's
#: calibrated model against the nominal one), not a wrong tcp_offset (#26).
TCP_MISMATCH_WARN_M = 0.005
#: Dashboard ``stop`` attempts after a fault (each on a fresh connection) before the ``stopj``.
DASHBOARD_STOP_ATTEMPTS = 2
#: Longest wait of a motion's watch loop for one RTDE package (s): how soon it notices a
#: cancel, and the most a fault's stop may lag the moment the fault shows (the stale limit's
#: expiry is waited for exactly).
RTDE_WATCH_PERIOD_S = 0.05
#: The slowest controller clock (controller s per local s) a motion's wall-clock backstop
#: allows for: with ``clock_drift`` 1.0 (sim.yaml) a motion may take 4x its timeout in wall time.
MIN_CONTROLLER_CLOCK_RATE = 0.25
#: Nominal rotation speed used only for movel timeout estimates (rad/s, rad/s^2).
_NOMINAL_ROT_SPEED, _NOMINAL_ROT_ACC = 0.5, 0.5


@dataclass(frozen=True)
class MotionTolerances:
    """When a target counts as reached.

    Attributes
    ----------
    joint_rad : float
        Largest joint error for movej (rad).
    position_m : float
        TCP position error for movel (m).
    rotation_rad : float
        TCP orientation error for movel (rad).
    """

    joint_rad: float = 0.005
    position_m: float = 0.002
    rotation_rad: float = 0.01


class _MotionClock:
    """Time since a motion was sent: the smaller of the controller's time (RTDE ``timestamp``,
    when both the motion's start state and the state at hand carry one) and the local time.

    The smaller, so no timeout fires earlier than on the local clock (a simulator faster than
    real time still gets the wall time to start its program), and a controller whose clock runs
    slower than real time is judged in its own time."""

    def __init__(self, start: RobotState, t0: float) -> None:
        self._ts0 = start.timestamp if math.isfinite(start.timestamp) else None
        self._t0 = t0

    def _controller(self, state: RobotState) -> float | None:
        """Controller s since the start up to ``state``; None without timestamps."""
        if self._ts0 is None or not math.isfinite(state.timestamp):
            return None
        return state.timestamp - self._ts0

    def elapsed(self, state: RobotState, now: float) -> float:
        """s since the start (controller time up to ``state``, local time up to ``now``)."""
        ctrl, wall = self._controller(state), now - self._t0
        return wall if ctrl is None else min(ctrl, wall)

    def describe(self, state: RobotState, now: float) -> str:
        ctrl, wall = self._controller(state), now - self._t0
        return (
            f"{wall:.2f} s wall"
            if ctrl is None
            else f"{ctrl:.2f} s controller time, {wall:.2f} s wall"
        )


@dataclass(frozen=True)
class MotionTimeouts:
    """Named timeouts (s).

    Attributes
    ----------
    state : float
        For a fresh RTDE state before a motion.
    stale : float
        Longest gap between RTDE packages during a motion before the stream counts as lost.
    start : float or None
        For the program to show ``runtime_state`` PLAYING (or reach the target); None disables.
    factor, margin : float
        Motion timeout = ``factor * estimated duration + margin`` unless given per call.
    reconnect : float
        RTDE reconnect attempts after a drop.
    settle : float
        After the target is within tolerance, how long to wait for the program to stop
        PLAYING before returning anyway ("target reached but program still running").
    own_program : float
        When the driver's own last motion returned that way, how long the next motion (or
        :meth:`URController.check_ready`) waits for that program to end before refusing
        (a simulator under load ends its programs late; a real controller at the target).
    """

    state: float = 1.0
    stale: float = 1.0
    start: float | None = 2.0
    factor: float = 3.0
    margin: float = 2.0
    reconnect: float = 3.0
    settle: float = 1.0
    own_program: float = 5.0


@dataclass(frozen=True)
class MotionResult:
    """A finished (or, in dry-run, unsent) motion.

    Attributes
    ----------
    kind : str
        ``"movej"`` or ``"movel"``.
    program_name : str
        Name of the URScript program.
    script : str
        The exact program text.
    sent : bool
        False in dry-run.
    duration_s : float
        From sending to target reached (s); 0 in dry-run.
    final_state : RobotState or None
        The RTDE state that satisfied the target (None in dry-run).
    """

    kind: str
    program_name: str
    script: str
    sent: bool
    duration_s: float = 0.0
    final_state: RobotState | None = None


_F = TypeVar("_F", bound=Callable[..., Any])


def _locked(fn: _F) -> _F:
    """Serialise public calls: one motion (or state read) at a time per controller."""

    @functools.wraps(fn)
    def wrapper(self: URController, *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            return fn(self, *args, **kwargs)

    return cast(_F, wrapper)


def _trapezoid_time(distance: float, v: float, a: float) -> float:
    if distance <= 0:
        return 0.0
    if distance > v * v / a:
        return distance / v + v / a
    return 2.0 * float(np.sqrt(distance / a))


def estimate_duration(distance: float, speed: float, acc: float) -> float:
    """Duration (s) of a trapezoidal profile over ``distance`` with ``speed`` and ``acc`` caps."""
    return _trapezoid_time(float(distance), float(speed), float(acc))


def _rotation_error(pose_a: NDArray[np.float64], pose_b: NDArray[np.float64]) -> float:
    ra = pose_vector_to_matrix(pose_a)[:3, :3]
    rb = pose_vector_to_matrix(pose_b)[:3, :3]
    cos = (np.trace(ra.T @ rb) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


class URController:
    """UR5e motion driver: URScript over the script port, completion over RTDE.

    Parameters
    ----------
    host : str
        Controller address (a parameter, never a constant).
    limits : SafetyLimits, optional
        Safety limits; the defaults of :class:`SafetyLimits` if omitted.
    script_port, rtde_port : int
        30002 and 30004 by default.
    dashboard_port : int or None
        29999 to send ``stop`` after faults; None = no dashboard.
    rtde_frequency : float
        RTDE output rate (Hz).
    dry_run : bool
        Check limits and return scripts without connecting or sending.
    dry_run_output : callable, optional
        Receives each dry-run script (e.g. ``print`` in a CLI).
    done_register : int or None
        If set (0..47), each program ends with ``write_output_integer_register(n, token)`` and
        completion also requires ``output_int_register_<n> == token``.
    joint_speed, joint_acc : float
        Default movej speed (rad/s) and acceleration (rad/s^2).
    tool_speed, tool_acc : float
        Default movel speed (m/s) and acceleration (m/s^2).
    allow_replace_running : bool
        Allow sending while another program runs (it would be replaced). Off by default.
    set_tcp_in_program : bool
        Start every program with ``set_tcp(limits.tcp_offset)`` (default). Turn off only when
        the same TCP is active in the robot installation; movel targets and completion use the
        controller's TCP.
    max_state_age : float, optional
        Oldest RTDE state (s since the controller produced it, by its ``timestamp``; see
        :meth:`RTDEClient.age`) that a decision may use: the ready and protective-stop checks
        and the start point of a motion. Default
        ``max(MIN_STATE_AGE_S, STATE_AGE_PERIODS / rtde_frequency)``. The state must also have
        arrived after the buffered ones were drained. A motion whose newest state is older,
        after waiting ``timeouts.state`` for a fresh one, is refused.
    clock_drift : float
        Passed to :class:`RTDEClient` (s per s the controller clock may fall behind the local
        one; raise it only for a simulated controller slower than real time).

    Notes
    -----
    Public calls are serialised by a lock (one motion or state read at a time). During a
    motion, :attr:`last_state` holds the newest RTDE state for monitoring without blocking.
    Between calls nobody reads RTDE; :meth:`state` drains the buffered packages and returns the
    newest.
    """

    def __init__(
        self,
        host: str,
        *,
        limits: SafetyLimits | None = None,
        script_port: int = SECONDARY_PORT,
        rtde_port: int = RTDE_PORT,
        dashboard_port: int | None = DASHBOARD_PORT,
        rtde_frequency: float = 125.0,
        dry_run: bool = False,
        dry_run_output: Callable[[str], None] | None = None,
        done_register: int | None = None,
        tolerances: MotionTolerances = MotionTolerances(),
        timeouts: MotionTimeouts = MotionTimeouts(),
        joint_speed: float = 0.5,
        joint_acc: float = 1.0,
        tool_speed: float = 0.1,
        tool_acc: float = 0.5,
        allow_replace_running: bool = False,
        set_tcp_in_program: bool = True,
        max_state_age: float | None = None,
        clock_drift: float = MAX_CLOCK_DRIFT,
    ) -> None:
        self.host = host
        self.limits = limits if limits is not None else SafetyLimits()
        self.dry_run = bool(dry_run)
        self.dry_run_output = dry_run_output
        self.tolerances = tolerances
        self.timeouts = timeouts
        self.allow_replace_running = allow_replace_running
        self.set_tcp_in_program = bool(set_tcp_in_program)
        self.max_state_age = (
            max(MIN_STATE_AGE_S, STATE_AGE_PERIODS / float(rtde_frequency))
            if max_state_age is None
            else float(max_state_age)
        )
        if not self.max_state_age > 0.0:
            raise ValueError(f"max_state_age must be > 0 s, got {max_state_age}")
        if done_register is not None:
            urscript.write_output_integer_register(done_register, 0)  # validates the index
        self.done_register = done_register
        self.defaults = {
            "joint_speed": joint_speed,
            "joint_acc": joint_acc,
            "tool_speed": tool_speed,
            "tool_acc": tool_acc,
        }
        variables = list(DEFAULT_OUTPUTS)
        if done_register is not None:
            variables.append(f"output_int_register_{done_register}")
        self._rtde = RTDEClient(
            host, rtde_port, frequency=rtde_frequency, variables=variables, clock_drift=clock_drift
        )
        self._sender = ScriptSender(host, script_port)
        self._dashboard = (
            DashboardClient(host, dashboard_port) if dashboard_port is not None else None
        )
        self._counter = 0
        self._lock = threading.RLock()
        self._cancel = threading.Event()
        self._cancel_reason = ""
        self.programs_sent = 0
        self.last_state: RobotState | None = None
        # The driver's own last program when it outlived its target (name, monotonic time of
        # the return), until a state shows it ended or a new program is sent.
        self._own_running: tuple[str, float] | None = None

    # -- lifecycle ---------------------------------------------------------------------------
    def __enter__(self) -> URController:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def connect(self) -> None:
        """Open RTDE (and the dashboard). No-op in dry-run."""
        if self.dry_run:
            return
        self._rtde.connect()
        if self.done_register is not None:
            # Continue counting from the register's current value, so a token left by an
            # earlier session can never be mistaken for the end of the next program.
            st = self._rtde.read_latest(self.timeouts.state)
            if st is not None:
                current = int(st.fields.get(f"output_int_register_{self.done_register}", 0))
                self._counter = max(self._counter, current) % (2**31 - 2)
        if self._dashboard is not None:
            try:
                self._dashboard.connect()
            except VoaDriverError:
                self._rtde.close()
                raise

    def close(self) -> None:
        """Close every connection (idempotent)."""
        self._rtde.close()
        if self._dashboard is not None:
            self._dashboard.close()

    # -- cancellation (any thread) -----------------------------------------------------------
    def cancel_motion(self, reason: str = "cancelled") -> None:
        """Abort the motion in progress and refuse new ones until :meth:`resume_motion`.

        Safe to call from any thread while another one waits in a motion (it takes no lock):
        within one RTDE period the waiting call stops the program (dashboard ``stop``, or a
        ``stopj`` program replacing it when no dashboard is configured) and raises
        :class:`MotionCancelled`. Idempotent.
        """
        self._cancel_reason = str(reason)
        self._cancel.set()

    def resume_motion(self) -> None:
        """Accept motions again after :meth:`cancel_motion`."""
        self._cancel.clear()

    @property
    def motion_cancelled(self) -> bool:
        """True between :meth:`cancel_motion` and :meth:`resume_motion`."""
        return self._cancel.is_set()

    def _halt_cancelled(self, label: str) -> None:
        self._stop_after_fault(f"{label}: {self._cancel_reason}")

    def _send_stopj(self, reason: str) -> bool:
        """Replace the running program by one ``stopj`` (a new program on the script port ends
        the one running); whether it was sent."""
        prog, _ = self._new_program("stop")
        prog.add(urscript.stopj(self.limits.max_joint_acc))
        try:
            self._send(prog)
        except VoaDriverError as exc:
            _LOG.error("%s; stopj program failed: %s", reason, exc)
            return False
        _LOG.error("%s; stopj program sent", reason)
        return True

    @property
    def rtde(self) -> RTDEClient:
        """The RTDE client (read-only use)."""
        return self._rtde

    @property
    def dashboard(self) -> DashboardClient | None:
        """The dashboard client, if a dashboard port was configured."""
        return self._dashboard

    # -- state -------------------------------------------------------------------------------
    def state(self, timeout: float | None = None) -> RobotState:
        """The newest RTDE state; reconnects once if the stream had dropped (nothing in flight).

        Raises
        ------
        DriverTimeout
            If no package arrives within ``timeout`` (default ``timeouts.state``).
        """
        if self.dry_run:
            raise RobotNotReady("no robot state in dry-run mode")
        with self._lock:
            return self._state(timeout)

    def _state(self, timeout: float | None) -> RobotState:
        """:meth:`state` without the lock."""
        wait = self.timeouts.state if timeout is None else timeout
        try:
            st = self._fresh_state(wait)
        except (ConnectionLost, ProtocolError) as exc:
            _LOG.warning("RTDE unusable before a motion (%s); reconnecting", exc)
            self._rtde.reconnect(self.timeouts.reconnect)
            st = self._fresh_state(wait)
        self.last_state = st
        return st

    def _fresh_state(self, wait: float) -> RobotState:
        """A state that arrived after the buffered ones were drained and is no older than
        :attr:`max_state_age` by the controller's clock."""
        deadline = time.monotonic() + wait
        st = self._rtde.read_latest(wait)
        while st is None or (age := self._rtde.age(st)) > self.max_state_age:
            left = deadline - time.monotonic()
            nxt = self._rtde.read_latest(left) if left > 0 else None
            if nxt is None:
                newest = st if st is not None else self._rtde.last_state
                if newest is None:
                    raise DriverTimeout(f"no RTDE state from {self.host} within {wait} s")
                age = self._rtde.age(newest)
                raise DriverTimeout(
                    f"newest RTDE state from {self.host} is {age:.3f} s old by the controller "
                    f"clock (max_state_age {self.max_state_age} s) and no newer one came within "
                    f"{wait} s: the stream stalled; nothing was sent"
                )
            st = nxt
        return st

    @_locked
    def check_ready(self) -> RobotState | None:
        """Read a fresh state and refuse, as a motion would, when the arm cannot move now:
        :class:`RobotNotReady` naming the stop (e-stop, safeguard stop, protective stop, power
        off, ...) and the operator's step (``exc.stop``, ``exc.operator_step``). Nothing is
        sent. Callers that command other devices first (the gripper) check here. None in
        dry-run (no state)."""
        if self.dry_run:
            return None
        st = self._start_state()
        self._check_ready(st)
        return st

    def raise_if_cancelled(self) -> None:
        """Raise :class:`MotionCancelled` between :meth:`cancel_motion` and :meth:`resume_motion`
        (callers that command other devices between motions check it too)."""
        if self._cancel.is_set():
            raise MotionCancelled(f"motion refused: {self._cancel_reason} (resume_motion())")

    def _check_ready(self, st: RobotState) -> None:
        self.raise_if_cancelled()
        stop = stop_condition(st)  # e-stop, safeguard stop, protective stop, power off, ...
        if stop is not None:
            raise RobotNotReady(
                f"{stop.state}: {stop.operator_step}; nothing was sent ({st.describe()})",
                stop=stop.kind,
                operator_step=stop.operator_step,
            )
        if st.safety_mode not in _MOVABLE_SAFETY:
            raise RobotNotReady(f"safety mode does not allow motion: {st.describe()}")
        if st.runtime_state == RuntimeState.PLAYING and not self.allow_replace_running:
            raise RobotNotReady(
                f"another program is running (it would be replaced): {st.describe()}"
            )

    # -- programs ----------------------------------------------------------------------------
    def _new_program(self, kind: str) -> tuple[urscript.URScriptProgram, int]:
        self._counter += 1
        prog = urscript.URScriptProgram(f"voa_{kind}_{self._counter}")
        if self.set_tcp_in_program:
            prog.add(urscript.set_tcp(self.limits.tcp_offset))
        return prog, self._counter

    def _finish_program(self, prog: urscript.URScriptProgram, token: int) -> None:
        if self.done_register is not None:
            prog.add(urscript.write_output_integer_register(self.done_register, token))

    def _dry(self, kind: str, prog: urscript.URScriptProgram) -> MotionResult:
        text = prog.build()
        _LOG.info("dry-run %s program:\n%s", kind, text)
        if self.dry_run_output is not None:
            self.dry_run_output(text)
        return MotionResult(kind, prog.name, text, sent=False)

    def _token_ok(self, st: RobotState, token: int) -> bool:
        if self.done_register is None:
            return True
        return st.fields.get(f"output_int_register_{self.done_register}") == token

    def _stop_after_fault(self, reason: str) -> None:
        """Stop the program after a fault, whatever else failed: the dashboard ``stop``, once
        more on a fresh connection if the socket had dropped (a fault often drops every
        socket), then a ``stopj`` program over the script port; with no dashboard, the
        ``stopj`` at once."""
        if self._dashboard is not None:
            errors: list[str] = []
            for _ in range(DASHBOARD_STOP_ATTEMPTS):
                try:
                    self._dashboard.stop()
                except VoaDriverError as exc:
                    errors.append(str(exc))
                    self._dashboard.close()  # the next attempt connects again
                    continue
                _LOG.error("%s; dashboard stop sent", reason)
                return
            reason = f"{reason}; dashboard stop failed ({'; '.join(errors)})"
        self._send_stopj(reason)

    def _reconnect_note(self) -> str:
        try:
            self._rtde.reconnect(self.timeouts.reconnect)
            return "RTDE reconnected"
        except ConnectionFailed as exc:
            return f"RTDE reconnect failed: {exc}"

    def _wait(
        self,
        kind: str,
        prog: urscript.URScriptProgram,
        text: str,
        start: RobotState,
        token: int,
        reached: Callable[[RobotState], tuple[bool, str]],
        timeout: float,
    ) -> MotionResult:
        t0 = time.monotonic()
        rate = max(1.0 - self._rtde.clock_drift, MIN_CONTROLLER_CLOCK_RATE)
        deadline = t0 + timeout / rate  # wall-clock backstop (module docstring)
        last_rx = t0
        seen_playing = False
        reached_at: float | None = None
        last = start
        label = f"{kind} {prog.name}"
        clock = _MotionClock(start, t0)
        while True:
            if self._cancel.is_set():
                self._halt_cancelled(label)
                raise MotionCancelled(
                    f"{label}: {self._cancel_reason}; program stopped: {last.describe()}"
                )
            now = time.monotonic()
            if now > deadline or clock.elapsed(last, now) > timeout:
                _, err = reached(last)
                self._stop_after_fault(f"{label} timed out")
                raise MotionTimeout(
                    f"{label}: target not reached within {timeout:.2f} s "
                    f"({clock.describe(last, now)}; {err}); last state: {last.describe()}"
                )
            # Wake exactly when the stream turns stale, not up to a watch period later.
            wait = min(RTDE_WATCH_PERIOD_S, deadline - now, last_rx + self.timeouts.stale - now)
            try:
                st = self._rtde.read(max(0.0, wait))
            except (ConnectionLost, ProtocolError) as exc:
                # Stop first: the reconnect may take timeouts.reconnect, and the arm moves on.
                self._stop_after_fault(f"{label}: RTDE failed")
                note = self._reconnect_note()
                raise type(exc)(
                    f"{label}: RTDE failed mid-motion ({exc}); motion outcome unknown, not "
                    f"resent; {note}"
                ) from exc
            if st is None:
                if time.monotonic() - last_rx >= self.timeouts.stale:
                    self._rtde.close()
                    self._stop_after_fault(f"{label}: RTDE stale")
                    note = self._reconnect_note()
                    raise ConnectionLost(
                        f"{label}: no RTDE package for {self.timeouts.stale} s; motion outcome "
                        f"unknown, not resent; {note}"
                    )
                continue
            last_rx = time.monotonic()
            last = st
            self.last_state = st
            stop = stop_condition(st)
            if st.protective_stopped:
                self._stop_after_fault(f"{label}: protective stop")
                raise ProtectiveStop(
                    f"{label}: protective stop during motion: {st.describe()}",
                    st.safety_mode,
                    stop="protective_stop",
                    operator_step=stop.operator_step if stop else "",
                )
            if st.safety_mode != start.safety_mode or (stop and stop.kind not in ROBOT_MODE_STOPS):
                self._stop_after_fault(f"{label}: safety mode changed")
                step = f"{stop.state}: {stop.operator_step}; " if stop else ""
                raise SafetyStop(
                    f"{label}: {step}safety mode changed from {start.safety_mode} during motion "
                    f"(not resent): {st.describe()}",
                    st.safety_mode,
                    stop=stop.kind if stop else "",
                    operator_step=stop.operator_step if stop else "",
                )
            if st.robot_mode != RobotMode.RUNNING:
                self._stop_after_fault(f"{label}: robot mode changed")
                step = f"{stop.state}: {stop.operator_step}; " if stop else ""
                aborted = MotionAborted(f"{label}: {step}robot left RUNNING: {st.describe()}")
                aborted.stop = stop.kind if stop else ""  # type: ignore[attr-defined]
                aborted.operator_step = stop.operator_step if stop else ""  # type: ignore[attr-defined]
                raise aborted
            ok, err = reached(st)
            playing = st.runtime_state == RuntimeState.PLAYING
            seen_playing = seen_playing or playing
            if ok and self._token_ok(st, token):
                # Within tolerance: wait (up to ``settle``) for the program to end as well, so
                # the next command does not find it still running its last millimetres. The
                # end is certain once it was seen PLAYING (or wrote its token) and is not now.
                now = time.monotonic()
                at = clock.elapsed(st, now)
                reached_at = at if reached_at is None else reached_at
                ended = self._motion_ended(st, playing, seen_playing)
                if ended or at - reached_at >= self.timeouts.settle:
                    if playing and not ended:
                        _LOG.warning("%s: target reached but program still running", label)
                        self._own_running = (prog.name, now)
                    return MotionResult(kind, prog.name, text, True, now - t0, st)
                continue
            reached_at = None
            if seen_playing and st.runtime_state in _HALTED_RUNTIME:
                self._stop_after_fault(f"{label}: program halted")
                raise MotionAborted(
                    f"{label}: program halted before the target ({err}): {st.describe()}"
                )
            start_to = self.timeouts.start
            if (
                not seen_playing
                and start_to is not None
                and clock.elapsed(st, time.monotonic()) > start_to
            ):
                self._stop_after_fault(f"{label}: program did not start")
                raise MotionAborted(
                    f"{label}: program did not start within {start_to} s (runtime_state never "
                    f"PLAYING; remote control on? script error?): {st.describe()}"
                )

    def _motion_ended(self, st: RobotState, playing: bool, seen_playing: bool) -> bool:
        """Whether the motion's program has ended (its target already reached): certain once it
        was seen PLAYING (or wrote its token) and is not now. Transports whose program keeps
        running (``RTDEControlArm``) say when their motion is done instead."""
        return not playing and (seen_playing or self.done_register is not None)

    def _start_state(self) -> RobotState:
        """The fresh state a motion starts from. When the driver's own last program outlived
        its target, wait up to ``timeouts.own_program`` for it to end first (states are read
        all the while, nothing is sent); still running then: :class:`RobotNotReady`."""
        st = self._state(None)
        own, self._own_running = self._own_running, None
        if own is None or st.runtime_state != RuntimeState.PLAYING:
            return st
        name, since = own
        t0 = time.monotonic()
        deadline = t0 + self.timeouts.own_program
        while st.runtime_state == RuntimeState.PLAYING and time.monotonic() < deadline:
            st = self._state(None)
        waited = time.monotonic() - t0
        if st.runtime_state == RuntimeState.PLAYING:
            raise RobotNotReady(
                f"the driver's own last program {name} is still running "
                f"{time.monotonic() - since:.2f} s after reaching its target (waited "
                f"{waited:.2f} s, timeouts.own_program {self.timeouts.own_program} s; it would "
                f"be replaced); nothing was sent: {st.describe()}"
            )
        _LOG.info("waited %.3f s for own program %s to end before the next motion", waited, name)
        return st

    def _send(self, prog: urscript.URScriptProgram) -> str:
        self._own_running = None
        text = self._sender.send(prog)
        self.programs_sent += 1
        return text

    # -- primitives --------------------------------------------------------------------------
    @_locked
    def movej(
        self,
        q: ArrayLike,
        *,
        speed: float | None = None,
        acc: float | None = None,
        timeout: float | None = None,
    ) -> MotionResult:
        """Joint move to ``q`` (6,) rad; waits until ``|q_actual - q| < tolerances.joint_rad``.

        Parameters
        ----------
        speed, acc : float, optional
            rad/s and rad/s^2 (defaults from the constructor; capped by the limits).
        timeout : float, optional
            Motion timeout (s); default from :class:`MotionTimeouts`.
        """
        v = self.defaults["joint_speed"] if speed is None else speed
        a = self.defaults["joint_acc"] if acc is None else acc
        start = None if self.dry_run else self._start_state()
        q_start = None if start is None else start.actual_q
        self.limits.check_movej(q, v, a, q_start=q_start)
        target = np.asarray(q, dtype=np.float64)
        prog, token = self._new_program("movej")
        prog.add(urscript.movej(target, a=a, v=v))
        self._finish_program(prog, token)
        if start is None:
            return self._dry("movej", prog)
        self._check_ready(start)
        if timeout is None:
            dist = float(np.max(np.abs(target - start.actual_q)))
            timeout = self.timeouts.factor * estimate_duration(dist, v, a) + self.timeouts.margin
        tol = self.tolerances.joint_rad

        def reached(st: RobotState) -> tuple[bool, str]:
            err = float(np.max(np.abs(st.actual_q - target)))
            return err < tol, f"max joint error {err:.4f} rad"

        text = self._send(prog)
        return self._wait("movej", prog, text, start, token, reached, timeout)

    def _check_linear_path(self, q_start: NDArray[np.float64], t_goal: NDArray[np.float64]) -> None:
        """Follow the straight flange path (slerp orientation) by IK from ``q_start``.

        Each sample is solved from the previous solution, so the check stays on the branch the
        controller follows; unreachable samples and joint-limit violations raise
        :class:`LimitViolation`.
        """
        t_start = forward_kinematics(q_start)
        dist = float(np.linalg.norm(t_goal[:3, 3] - t_start[:3, 3]))
        rel = np.eye(4)
        rel[:3, :3] = t_start[:3, :3].T @ t_goal[:3, :3]
        rotvec = matrix_to_pose_vector(rel)[3:]
        n = max(1, int(np.ceil(dist / LINEAR_PATH_STEP_M)))
        if n > LINEAR_PATH_MAX_SAMPLES:
            raise LimitViolation(
                f"movel of {dist:.2f} m is longer than the path check covers "
                f"({LINEAR_PATH_MAX_SAMPLES} steps of {LINEAR_PATH_STEP_M} m)"
            )
        q = np.asarray(q_start, dtype=np.float64)
        path = np.empty((n, 6))
        for i, s in enumerate(np.linspace(0.0, 1.0, n + 1)[1:]):
            t = np.eye(4)
            t[:3, 3] = t_start[:3, 3] + s * (t_goal[:3, 3] - t_start[:3, 3])
            step_rot = pose_vector_to_matrix(np.r_[0.0, 0.0, 0.0, s * rotvec])[:3, :3]
            t[:3, :3] = t_start[:3, :3] @ step_rot
            try:
                q = inverse_kinematics(t, q)
            except IKError as exc:
                raise LimitViolation(
                    f"movel path unreachable at {s:.0%} of the way: {exc}"
                ) from exc
            self.limits.check_joints(q)
            path[i] = q
        self.limits.check_arm_path(path, "movel")

    @_locked
    def movel(
        self,
        pose: ArrayLike,
        *,
        speed: float | None = None,
        acc: float | None = None,
        timeout: float | None = None,
    ) -> MotionResult:
        """Linear TCP move to ``pose`` (6,) (m, axis-angle rad, base frame).

        The target is checked against the limits, and the straight path for reachability (IK
        every :data:`LINEAR_PATH_STEP_M` along it from the current joints, within the joint
        limits). Completion compares the
        controller's ``actual_TCP_pose`` with the target.
        """
        v = self.defaults["tool_speed"] if speed is None else speed
        a = self.defaults["tool_acc"] if acc is None else acc
        t_flange = self.limits.check_movel(pose, v, a)
        target = np.asarray(pose, dtype=np.float64)
        start = None if self.dry_run else self._start_state()
        if start is not None:
            self._check_linear_path(start.actual_q, t_flange)
        prog, token = self._new_program("movel")
        prog.add(urscript.movel(target, a=a, v=v))
        self._finish_program(prog, token)
        if start is None:
            return self._dry("movel", prog)
        self._check_ready(start)
        if timeout is None:
            dist = float(np.linalg.norm(target[:3] - start.actual_tcp_pose[:3]))
            rot = _rotation_error(start.actual_tcp_pose, target)
            est = estimate_duration(dist, v, a) + estimate_duration(
                rot, _NOMINAL_ROT_SPEED, _NOMINAL_ROT_ACC
            )
            timeout = self.timeouts.factor * est + self.timeouts.margin
        tol_p, tol_r = self.tolerances.position_m, self.tolerances.rotation_rad

        def reached(st: RobotState) -> tuple[bool, str]:
            dp = float(np.linalg.norm(st.actual_tcp_pose[:3] - target[:3]))
            dr = _rotation_error(st.actual_tcp_pose, target)
            return dp < tol_p and dr < tol_r, f"TCP error {dp * 1000:.1f} mm, {dr:.4f} rad"

        text = self._send(prog)
        result = self._wait("movel", prog, text, start, token, reached, timeout)
        if result.final_state is not None:
            mismatch = self.limits.tcp_mismatch(
                result.final_state.actual_q, result.final_state.actual_tcp_pose
            )
            if mismatch > TCP_MISMATCH_WARN_M:
                _LOG.warning(
                    "controller TCP position differs from the nominal-kinematics model by %.1f "
                    "mm (same tcp_offset on both sides: the arm's kinematic calibration, "
                    "not the TCP; docs/lab.md)",
                    mismatch * 1000,
                )
        return result
