"""The simulated controller as its TCP servers see it: a narrow interface, no back-import.

The script, RTDE and dashboard servers depend on :class:`ControllerPort` only;
:class:`~.controller.SimulatedURController` implements it and imports the servers, so the
package has no import cycle.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from .faults import RTDEFaults
from .state import ControllerState, RuntimeState
from .urscript_interpreter import Program
from .urscript_vm import VMProgram

__all__ = ["ControllerPort"]


class ControllerPort(Protocol):
    """What the servers read from and ask of the controller (every method is thread-safe).

    Attributes
    ----------
    controller_version : tuple of int
        ``(major, minor, bugfix, build)``.
    serial_number : str
        Answered to the dashboard's ``get serial number``.
    rtde_faults : RTDEFaults
        Faults the RTDE server must apply.
    realtime_factor : float
        Simulated seconds per wall-clock second.
    """

    controller_version: tuple[int, ...]
    serial_number: str
    rtde_faults: RTDEFaults
    realtime_factor: float

    # --- state ---------------------------------------------------------------------------
    def state(self) -> ControllerState:
        """The latest snapshot."""
        ...

    def wait_for_state(self, after: float, timeout: float) -> ControllerState | None:
        """A snapshot newer than ``after`` (simulated s), or ``None`` after ``timeout`` (wall s)
        or when woken by :meth:`notify_waiters` during shutdown."""
        ...

    def notify_waiters(self) -> None:
        """Wake every thread blocked in :meth:`wait_for_state` (a server is closing)."""
        ...

    def read_registers(self) -> dict[str, Any]:
        """A copy of the register table (RTDE inputs, program outputs)."""
        ...

    def update_registers(self, mutate: Callable[[dict[str, Any]], None]) -> None:
        """Run ``mutate(registers)`` under the controller lock (atomic read-modify-write)."""
        ...

    def set_speed_slider_fraction(self, fraction: float) -> None:
        """The speed slider reported as ``speed_scaling`` (0..1)."""
        ...

    def log(self, level: str, text: str, source: str = "Controller") -> None:
        """Append a line to the controller log."""
        ...

    # --- programs ------------------------------------------------------------------------
    def submit_script(self, text: str) -> Program | VMProgram:
        """Compile and start a program (raises ``URScriptCompileError``)."""
        ...

    def program_running(self) -> bool:
        """True while a main program plays."""
        ...

    def program_state(self) -> tuple[RuntimeState, str]:
        """(runtime state, program name or ``<unnamed>``)."""
        ...

    def play(self) -> bool:
        """Resume or restart a program; False if impossible."""
        ...

    def pause(self) -> bool:
        """Pause the playing program; False if nothing plays."""
        ...

    def stop_program(self) -> None:
        """Stop the main program."""
        ...

    # --- robot ---------------------------------------------------------------------------
    def unlock_protective_stop(self) -> bool:
        """Leave a protective stop; False if too early."""
        ...

    def power_on(self) -> None:
        """Power on (to IDLE)."""
        ...

    def power_off(self) -> None:
        """Stop the program and power off."""
        ...

    def brake_release(self) -> None:
        """Release the brakes (to RUNNING)."""
        ...
