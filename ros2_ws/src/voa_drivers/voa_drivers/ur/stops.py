"""What stops the arm, as the controller reports it, and what the operator does about it.

The controller reports a stop three ways (UR's RTDE guide, "Controller outputs"): the
``safety_mode`` integer, the ``safety_status_bits`` bit field and the ``robot_mode`` integer;
the dashboard server says the same as text (``safetystatus`` -> ``Safetystatus:
ROBOT_EMERGENCY_STOP``, ``robotmode`` -> ``Robotmode: POWER_OFF``). :func:`stop_condition`
reads a state package and names the stop and the operator's step, for the driver's refusals
(:class:`~voa_drivers.errors.RobotNotReady`, :class:`~voa_drivers.errors.SafetyStop`) and the
actor's grasp outcome.

========================  ==============================  ===============================
stop                      reported                        operator step
========================  ==============================  ===============================
robot emergency stop      safety_mode 7, bits 6 + 7;      release the e-stop, then power on
(the pendant's button)    robot_mode 3 POWER_OFF          and brake release in PolyScope
system emergency stop     safety_mode 6, bits 5 + 7;      release the cell's e-stop, then
(an e-stop input)         robot_mode 3 POWER_OFF          power on and brake release
safeguard stop            safety_mode 5 (12 automatic     close / clear the safeguard and
(safeguard input open)    mode), bit 4; robot RUNNING     reset it, then start again
protective stop           safety_mode 3, bit 2            inspect the cause, unlock it
violation / fault         safety_mode 8 / 9, bits 8 / 9   read the log, restart safety,
                                                          power on and brake release
powered off               robot_mode 3 POWER_OFF          power on and brake release
brakes engaged            robot_mode 4 POWER_ON / 5 IDLE  brake release in PolyScope
========================  ==============================  ===============================

An emergency stop cuts the arm's power (stop category 1), so its robot mode reads POWER_OFF as
well: the e-stop is named, since powering on does nothing until the e-stop is released.
"""

from __future__ import annotations

from dataclasses import dataclass

from .rtde import RobotMode, RobotState, SafetyMode, SafetyStatusBit

__all__ = ["ROBOT_MODE_STOPS", "StopCondition", "stop_condition"]

#: Kinds that come from the robot mode alone (the safety system reports nothing).
ROBOT_MODE_STOPS = frozenset({"power_off", "brakes_engaged", "robot_mode"})


@dataclass(frozen=True)
class StopCondition:
    """A reason the arm cannot move.

    Attributes
    ----------
    kind : str
        Short identifier: ``robot_emergency_stop``, ``system_emergency_stop``,
        ``emergency_stop``, ``safeguard_stop``, ``protective_stop``, ``safety_fault``,
        ``recovery``, ``enabling_stop``, ``power_off``, ``brakes_engaged``, ``robot_mode``.
    state : str
        What the controller reports, in words (for messages and logs).
    operator_step : str
        What the operator does before the arm can move again.
    """

    kind: str
    state: str
    operator_step: str

    def message(self) -> str:
        """``"<state>: <operator step>"``."""
        return f"{self.state}: {self.operator_step}"


_POWER_UP = "then power on and brake release in PolyScope"


def _bit(st: RobotState, bit: SafetyStatusBit) -> bool:
    return bool(st.safety_status_bits >> int(bit) & 1)


def stop_condition(st: RobotState) -> StopCondition | None:
    """The stop ``st`` reports (safety first: an e-stop also reads POWER_OFF), or None when
    the robot is RUNNING in a NORMAL or REDUCED safety mode."""
    sm, bits = st.safety_mode, SafetyStatusBit
    if sm == SafetyMode.ROBOT_EMERGENCY_STOP or _bit(st, bits.ROBOT_EMERGENCY_STOPPED):
        return StopCondition(
            "robot_emergency_stop",
            "robot emergency stop (the teach pendant's e-stop button)",
            f"release the e-stop, {_POWER_UP}",
        )
    if sm == SafetyMode.SYSTEM_EMERGENCY_STOP or _bit(st, bits.SYSTEM_EMERGENCY_STOPPED):
        return StopCondition(
            "system_emergency_stop",
            "system emergency stop (an e-stop button of the cell, on the emergency-stop input)",
            f"release the e-stop, {_POWER_UP}",
        )
    if _bit(st, bits.EMERGENCY_STOPPED):
        return StopCondition("emergency_stop", "emergency stop", f"release the e-stop, {_POWER_UP}")
    if sm in (SafetyMode.SAFEGUARD_STOP, SafetyMode.AUTOMATIC_MODE_SAFEGUARD_STOP) or _bit(
        st, bits.SAFEGUARD_STOPPED
    ):
        return StopCondition(
            "safeguard_stop",
            "safeguard stop (a safeguard input is open: light curtain, door switch)",
            "clear and close the safeguard, reset it (the reset input or PolyScope), then "
            "start the grasp again",
        )
    if sm == SafetyMode.PROTECTIVE_STOP or _bit(st, bits.PROTECTIVE_STOPPED):
        return StopCondition(
            "protective_stop",
            "robot is in a protective stop",
            "inspect the cause and unlock it first (PolyScope, or the dashboard's `unlock "
            "protective stop` 5 s after it happened)",
        )
    if (
        sm in (SafetyMode.VIOLATION, SafetyMode.FAULT)
        or _bit(st, bits.VIOLATION)
        or _bit(st, bits.FAULT)
    ):
        return StopCondition(
            "safety_fault",
            "safety system violation or fault",
            f"read the cause in PolyScope's log, restart safety (dashboard `restart safety`), "
            f"{_POWER_UP}",
        )
    if sm == SafetyMode.RECOVERY or _bit(st, bits.RECOVERY_MODE):
        return StopCondition(
            "recovery",
            "safety recovery mode (a joint outside its safety limits)",
            "jog the arm back inside its limits in PolyScope",
        )
    if sm == SafetyMode.SYSTEM_THREE_POSITION_ENABLING_STOP:
        return StopCondition(
            "enabling_stop",
            "three-position enabling stop",
            "hold the enabling device in its middle position, or leave manual mode",
        )
    rm = st.robot_mode
    if rm == RobotMode.POWER_OFF:
        return StopCondition(
            "power_off",
            "robot not RUNNING (powered off)",
            "power on and brake release in PolyScope",
        )
    if rm in (RobotMode.POWER_ON, RobotMode.IDLE):
        return StopCondition(
            "brakes_engaged",
            "robot not RUNNING (powered on, brakes engaged)",
            "brake release in PolyScope",
        )
    if rm != RobotMode.RUNNING:
        name = RobotMode(rm).name if rm in RobotMode._value2member_map_ else f"UNKNOWN({rm})"
        return StopCondition(
            "robot_mode",
            f"robot not RUNNING ({name})",
            "bring the robot to RUNNING in PolyScope (power on and brake release)",
        )
    return None
