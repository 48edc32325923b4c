"""What the simulated controller reports: its mode enums, its per-tick state and its log lines.

These enums are defined here independently of the lab driver's (``voa_drivers.ur.rtde``), on
purpose: the simulator is a second, independent reading of the UR protocol documentation, so a
wrong value on either side shows up as a disagreement on the wire instead of being shared by
both. ``voa_sim_bridge`` never imports ``voa_drivers`` outside its tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "RobotMode",
    "SafetyMode",
    "RuntimeState",
    "ControllerState",
    "LogEntry",
    "UNLOCK_REFUSED",
    "MOTION_SAFETY_MODES",
]

#: Dashboard text when ``unlock protective stop`` comes too early.
UNLOCK_REFUSED = (
    "Cannot unlock protective stop until 5s after occurrence. Always inspect cause of "
    "protective stop before unlocking"
)


class RobotMode(IntEnum):
    """RTDE ``robot_mode`` values."""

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


class SafetyMode(IntEnum):
    """RTDE ``safety_mode`` values (the dashboard's ``safetystatus`` names)."""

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


#: Safety modes in which programs start and the arm moves (REDUCED only tightens the limits).
MOTION_SAFETY_MODES = frozenset({SafetyMode.NORMAL, SafetyMode.REDUCED})


class RuntimeState(IntEnum):
    """RTDE ``runtime_state`` values."""

    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4
    RESUMING = 5


@dataclass(frozen=True)
class ControllerState:
    """One tick's snapshot; arrays are (6,) float in controller units (rad, m, axis-angle).

    Attributes
    ----------
    timestamp : float
        Simulated seconds since the controller started (RTDE ``timestamp``).
    actual_q, actual_qd, target_q, target_qd : (6,) float
        Measured and reference joint angles (rad) and speeds (rad/s).
    actual_tcp_pose, target_tcp_pose : (6,) float
        TCP pose in the base frame, ``[x, y, z, rx, ry, rz]`` (m, rad).
    actual_tcp_speed : (6,) float
        TCP linear (m/s) and angular (rad/s) velocity in the base frame.
    robot_mode, safety_mode, runtime_state : int
        See :class:`RobotMode`, :class:`SafetyMode`, :class:`RuntimeState`.
    speed_scaling : float
        1.0 unless an RTDE client sets ``speed_slider_fraction``; reported only (motions are
        not slowed).
    program_name : str or None
        Name of the running / paused main program.
    """

    timestamp: float
    actual_q: NDArray[np.float64]
    actual_qd: NDArray[np.float64]
    target_q: NDArray[np.float64]
    target_qd: NDArray[np.float64]
    actual_tcp_pose: NDArray[np.float64]
    target_tcp_pose: NDArray[np.float64]
    actual_tcp_speed: NDArray[np.float64]
    robot_mode: int
    safety_mode: int
    runtime_state: int
    speed_scaling: float
    program_name: str | None

    @property
    def robot_status_bits(self) -> int:
        """Bit 0 power on, bit 1 program running (bits 2, 3: teach / power button, never)."""
        power = self.robot_mode >= RobotMode.POWER_ON
        running = self.runtime_state == RuntimeState.PLAYING
        return int(power) | (int(running) << 1)

    @property
    def safety_status_bits(self) -> int:
        """Bit 0 normal, 1 reduced, 2 protective stopped, 3 recovery, 4 safeguard stopped, 5
        system e-stop, 6 robot e-stop, 7 e-stopped, 8 violation, 9 fault, 10 stopped due to
        safety."""
        m = self.safety_mode
        bits = {1: 0, 2: 1, 3: 2, 4: 3, 5: 4, 6: 5, 7: 6, 8: 8, 9: 9}
        out = 1 << bits[m] if m in bits else 0
        if m in (6, 7):
            out |= 1 << 7
        if m in (3, 5, 6, 7, 8, 9):
            out |= 1 << 10
        return out


@dataclass(frozen=True)
class LogEntry:
    """A controller log line (what PolyScope's log tab would show)."""

    timestamp: float
    level: str
    source: str
    text: str
