"""Emergency stops and safeguard stops of the simulated controller, as a UR e-Series reports
them (UR's RTDE guide: ``safety_mode``, ``safety_status_bits``, ``robot_mode``; the dashboard's
``safetystatus`` and ``robotmode`` replies come from the same state).

* :meth:`emergency_stop` (``"robot"``: the pendant's button, safety mode 7
  ROBOT_EMERGENCY_STOP; ``"system"``: an e-stop input of the cell, 6 SYSTEM_EMERGENCY_STOP):
  stop category 1, the arm stops and its power is cut, so the robot mode turns POWER_OFF; the
  main program is paused (it stays loaded). Until :meth:`release_emergency_stop`, ``power on``
  and ``brake release`` do nothing. After the release the safety mode is NORMAL again and the
  robot stays POWER_OFF: power on and brake release (PolyScope or the dashboard) bring it back.
* :meth:`safeguard_stop`: a safeguard input opened (light curtain, door), stop category 2,
  safety mode 5 SAFEGUARD_STOP; the arm stops with its power on (robot mode stays RUNNING),
  the program is paused. :meth:`reset_safeguard` returns to NORMAL; the program stays paused
  until ``play`` (a real controller with automatic reset resumes it by itself; the lab driver
  stops the program after any fault, so nothing resumes either way).
* Power off without a stop: :meth:`SimulatedURController.power_off` (robot mode POWER_OFF,
  safety NORMAL).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .state import RobotMode, RuntimeState, SafetyMode

__all__ = ["EMERGENCY_STOP_MODES", "SafetyStopsMixin"]

#: The safety modes of a pressed emergency stop.
EMERGENCY_STOP_MODES = frozenset(
    {SafetyMode.ROBOT_EMERGENCY_STOP, SafetyMode.SYSTEM_EMERGENCY_STOP}
)


class SafetyStopsMixin:
    """Methods of :class:`~.controller.SimulatedURController` (its lock and state fields)."""

    _cond: Any
    _safety_mode: SafetyMode
    _robot_mode: RobotMode
    _runtime_state: RuntimeState
    _main: Any

    if TYPE_CHECKING:

        def log(self, level: str, text: str, source: str = "Controller") -> None: ...

        def _interrupt_locked(self) -> None: ...

    def _halt_for_stop_locked(self) -> None:
        self._interrupt_locked()
        if self._main is not None:
            self._runtime_state = RuntimeState.PAUSED

    def emergency_stop(self, source: str = "robot") -> None:
        """Press an emergency stop: ``"robot"`` (teach pendant) or ``"system"`` (cell input)."""
        modes = {
            "robot": SafetyMode.ROBOT_EMERGENCY_STOP,
            "system": SafetyMode.SYSTEM_EMERGENCY_STOP,
        }
        if source not in modes:
            raise ValueError(f"source must be 'robot' or 'system', got {source!r}")
        with self._cond:
            if self._safety_mode not in EMERGENCY_STOP_MODES:
                what = "Robot" if source == "robot" else "System"
                self.log("ERROR", f"{what} emergency stop", "Safety")
            self._safety_mode = modes[source]
            self._halt_for_stop_locked()
            self._robot_mode = RobotMode.POWER_OFF  # stop category 1: the arm's power is cut
            self._cond.notify_all()

    @property
    def emergency_stopped(self) -> bool:
        """True while an emergency stop is pressed."""
        with self._cond:
            return self._safety_mode in EMERGENCY_STOP_MODES

    def release_emergency_stop(self) -> None:
        """Release the e-stop: safety NORMAL, the arm stays powered off."""
        with self._cond:
            if self._safety_mode in EMERGENCY_STOP_MODES:
                self._safety_mode = SafetyMode.NORMAL
                self.log("INFO", "Emergency stop released", "Safety")
            self._cond.notify_all()

    def safeguard_stop(self) -> None:
        """Open the safeguard input: the arm stops, powered, the program pauses."""
        with self._cond:
            if self._safety_mode in EMERGENCY_STOP_MODES:
                return  # an e-stop outranks it
            if self._safety_mode != SafetyMode.SAFEGUARD_STOP:
                self.log("WARNING", "Safeguard stop", "Safety")
            self._safety_mode = SafetyMode.SAFEGUARD_STOP
            self._halt_for_stop_locked()
            self._cond.notify_all()

    def reset_safeguard(self) -> None:
        """Close and reset the safeguard: safety NORMAL; the program stays paused."""
        with self._cond:
            if self._safety_mode == SafetyMode.SAFEGUARD_STOP:
                self._safety_mode = SafetyMode.NORMAL
                self.log("INFO", "Safeguard stop reset", "Safety")
            self._cond.notify_all()
