"""The UR driver's state as a ``/diagnostics`` status (robot mode, safety mode, program, RTDE).

Read without blocking: only :attr:`voa_drivers.ur.URController.last_state` (the newest RTDE
state the driver has seen: kept fresh during a motion, refreshed by every state query), never
a query of its own, so the diagnostics timer never waits on the lock a motion holds.
"""

from __future__ import annotations

from typing import Any

from voa_drivers.ur import RobotMode, RuntimeState, SafetyMode
from voa_ros_common.diagnostics import Level, Status

__all__ = ["DEFAULT_MAX_RTDE_AGE_S", "ur_driver_status"]

#: s: an RTDE state older than this while connected and idle is reported (WARN); the driver
#: refreshes it at every state query and every 2 ms of a motion.
DEFAULT_MAX_RTDE_AGE_S = 5.0


def _name(enum_type: Any, value: int) -> str:
    try:
        return str(enum_type(value).name)
    except ValueError:
        return f"unknown ({value})"


def ur_driver_status(
    controller: Any, connected: bool, max_rtde_age_s: float = DEFAULT_MAX_RTDE_AGE_S
) -> Status:
    """Status of a ``URController`` for ``/diagnostics``.

    Parameters
    ----------
    controller : voa_drivers.ur.URController
    connected : bool
        Whether the node has connected it (the actor connects at its first grasp).
    max_rtde_age_s : float
        Age [s] of the newest RTDE state above which the status is WARN.

    Returns
    -------
    Status
        ERROR in any safety mode but NORMAL / REDUCED (protective stop, emergency stop, fault,
        ...); WARN when not connected, without a state yet, when the robot is not RUNNING or
        the state is old; OK otherwise. Values: ``robot_mode``, ``safety_mode``,
        ``program_state`` (RTDE runtime state), ``rtde_age_s``, ``host``.
    """
    host = str(getattr(controller, "host", ""))
    if not connected:
        return Status(
            Level.WARN, "not connected (the actor connects at its first grasp)", {"host": host}
        )
    st = controller.last_state
    if st is None:
        return Status(Level.WARN, "connected, no RTDE state yet", {"host": host})
    age = float(controller.rtde.age(st))
    values: dict[str, object] = {
        "host": host,
        "robot_mode": _name(RobotMode, st.robot_mode),
        "safety_mode": _name(SafetyMode, st.safety_mode),
        "program_state": _name(RuntimeState, st.runtime_state),
        "rtde_age_s": age,
    }
    if st.safety_mode not in (SafetyMode.NORMAL, SafetyMode.REDUCED):
        return Status(Level.ERROR, f"safety mode {values['safety_mode']}", values)
    if st.robot_mode != RobotMode.RUNNING:
        return Status(Level.WARN, f"robot mode {values['robot_mode']}", values)
    if age > max_rtde_age_s:
        return Status(Level.WARN, f"newest RTDE state is {age:.1f} s old", values)
    return Status(Level.OK, f"running, program {values['program_state']}", values)
