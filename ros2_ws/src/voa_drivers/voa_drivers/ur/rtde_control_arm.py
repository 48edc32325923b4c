"""The UR5e arm through ``ur_rtde``'s control interface instead of our URScript programs.

:class:`RTDEControlArm` is a :class:`~voa_drivers.ur.motion.URController` whose motions are
``RTDEControlInterface.moveJ`` / ``moveL`` (asynchronous, so no call holds the GIL for a whole
motion) instead of one URScript program per motion. Everything else is the URScript driver's:

* the same checks before every command: the safety limits (joint limits, workspace box, speed
  and acceleration caps, the linear path of a movel by IK from the current joints), the robot
  ready check (e-stop, safeguard / protective stop, power, safety mode) on a fresh RTDE state;
* the same watch of the motion over our own RTDE client until the target is reached within the
  tolerances, with the same errors (:class:`ProtectiveStop`, :class:`SafetyStop`,
  :class:`MotionAborted`, :class:`MotionTimeout`, :class:`ConnectionLost` ...);
* the same reaction to a fault: the dashboard ``stop`` (ur_rtde's ``rtde_control`` program
  ends, so a paused motion cannot resume after an unlock); the next motion uploads the program
  again (``reuploadScript``).

Differences: ``rtde_control`` keeps running between motions, so "another program is running"
is not a refusal here (``allow_replace_running`` is always on), and a motion is done when
ur_rtde's asynchronous-operation progress says so and the target is within tolerance.
``ur_rtde`` connects to the controller's fixed ports (RTDE 30004, dashboard 29999, URScript
30003); the ``script_port`` / ``rtde_port`` given here are those of our own RTDE client and
must be the same controller. ``dry_run`` is not offered (use :class:`URController`).

The ``ur_rtde`` module is imported on :meth:`connect` (a missing wheel is a
:class:`~voa_drivers.errors.ConnectionFailed` there, not an import error of this module).
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConnectionFailed, VoaDriverError
from .motion import MotionResult, URController, _locked
from .rtde import RobotState
from .urscript import URScriptProgram

__all__ = ["RTDEControlArm"]

_LOG = logging.getLogger(__name__)

#: Seconds to wait for ``rtde_control`` to run again after a reupload.
REUPLOAD_TIMEOUT_S = 5.0


class RTDEControlArm(URController):
    """UR5e motions through ``rtde_control.RTDEControlInterface`` (see the module docstring).

    Parameters are those of :class:`URController` (``dry_run`` and ``allow_replace_running``
    excepted), plus ``control_factory``: builds the control interface from the host name
    (default ``rtde_control.RTDEControlInterface``; tests may inject one).

    Attributes
    ----------
    commands : list of str
        Every ur_rtde command sent, in order (``"moveJ [...] v a"``, ``"stopJ a"``, ...).
    """

    def __init__(self, host: str, *, control_factory: Any = None, **kw: Any) -> None:
        if kw.pop("dry_run", False):
            raise ValueError("RTDEControlArm has no dry run: use URController(dry_run=True)")
        kw.pop("allow_replace_running", None)
        super().__init__(host, allow_replace_running=True, **kw)
        self._control_factory = control_factory
        self._c: Any = None
        self._pending: tuple[str, list[float], float, float] | None = None
        self.commands: list[str] = []

    # -- lifecycle ---------------------------------------------------------------------------
    def connect(self) -> None:
        """Our RTDE client and dashboard, then ur_rtde's control interface (uploads and
        starts its ``rtde_control`` program; the TCP is set to ``limits.tcp_offset``)."""
        super().connect()
        try:
            factory = self._control_factory
            if factory is None:
                import rtde_control  # the pinned ur_rtde wheel

                factory = rtde_control.RTDEControlInterface
            self._c = factory(self.host)
        except Exception as exc:  # ImportError, RuntimeError from the C++ constructor
            super().close()
            raise ConnectionFailed(f"ur_rtde control interface to {self.host}: {exc}") from exc
        self._set_tcp()

    def close(self) -> None:
        """Disconnect ur_rtde (its program keeps running on the controller) and our clients."""
        c, self._c = self._c, None
        if c is not None:
            try:
                c.disconnect()
            except Exception as exc:  # already gone
                _LOG.warning("ur_rtde disconnect: %s", exc)
        super().close()

    def _control(self) -> Any:
        if self._c is None:
            raise ConnectionFailed("RTDEControlArm is not connected (connect() first)")
        return self._c

    def _set_tcp(self) -> None:
        if self.set_tcp_in_program:
            tcp = [float(x) for x in self.limits.tcp_offset]
            self.commands.append(f"setTcp {tcp}")
            if not self._control().setTcp(tcp):
                raise VoaDriverError("ur_rtde setTcp failed")

    def _ensure_program(self) -> None:
        """Upload ``rtde_control`` again if it is not running (after a fault's stop)."""
        c = self._control()
        if c.isProgramRunning():
            return
        _LOG.warning("rtde_control is not running on %s: uploading it again", self.host)
        self.commands.append("reuploadScript")
        c.reuploadScript()
        deadline = time.monotonic() + REUPLOAD_TIMEOUT_S
        while not c.isProgramRunning():
            if time.monotonic() > deadline:
                raise ConnectionFailed(f"rtde_control did not start again on {self.host}")
            time.sleep(0.02)
        self._set_tcp()

    # -- motions: URController's checks and watch, ur_rtde's transport -------------------------
    @_locked
    def movej(
        self,
        q: ArrayLike,
        *,
        speed: float | None = None,
        acc: float | None = None,
        timeout: float | None = None,
    ) -> MotionResult:
        """As :meth:`URController.movej`, commanded with ``moveJ(q, speed, acc, True)``."""
        v = self.defaults["joint_speed"] if speed is None else speed
        a = self.defaults["joint_acc"] if acc is None else acc
        self._pending = ("moveJ", [float(x) for x in np.asarray(q).reshape(-1)], v, a)
        try:
            return super().movej(q, speed=speed, acc=acc, timeout=timeout)
        finally:
            self._pending = None

    @_locked
    def movel(
        self,
        pose: ArrayLike,
        *,
        speed: float | None = None,
        acc: float | None = None,
        timeout: float | None = None,
    ) -> MotionResult:
        """As :meth:`URController.movel`, commanded with ``moveL(pose, speed, acc, True)``."""
        v = self.defaults["tool_speed"] if speed is None else speed
        a = self.defaults["tool_acc"] if acc is None else acc
        self._pending = ("moveL", [float(x) for x in np.asarray(pose).reshape(-1)], v, a)
        try:
            return super().movel(pose, speed=speed, acc=acc, timeout=timeout)
        finally:
            self._pending = None

    def _send(self, prog: URScriptProgram) -> str:
        # Called by URController after every check passed: the motion, or a stop program.
        c = self._control()
        pending = self._pending
        if pending is None:  # _send_stopj: stop the arm (no dashboard configured)
            a = float(self.limits.max_joint_acc)
            self.commands.append(f"stopJ {a}")
            c.stopJ(a)
            self.programs_sent += 1
            return f"stopJ({a})"
        self._pending = None  # one command per motion
        self._ensure_program()
        kind, target, v, a = pending
        text = f"{kind} {target} {v} {a}"
        self.commands.append(text)
        ok = (c.moveJ if kind == "moveJ" else c.moveL)(target, v, a, True)
        self.programs_sent += 1
        if not ok:
            raise VoaDriverError(f"ur_rtde {kind} was refused by the controller: {text}")
        return text

    def _start_state(self) -> RobotState:
        # rtde_control runs between motions by design: no wait for "the driver's own last
        # program" to end (URController waits for a URScript program that outlived its target)
        self._own_running = None
        return super()._start_state()

    def _motion_ended(self, st: RobotState, playing: bool, seen_playing: bool) -> bool:
        c = self._c
        if c is None:
            return super()._motion_ended(st, playing, seen_playing)
        # ur_rtde's asynchronous progress: >= 0 while the move thread runs, < 0 when done
        return bool(c.getAsyncOperationProgress() < 0)
