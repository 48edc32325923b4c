"""Simulated UR5e e-Series controller on loopback: URScript, RTDE and dashboard servers.

Typical use::

    from voa_sim_bridge.ur_controller import SimulatedURController

    with SimulatedURController(script_port=0, rtde_port=0, dashboard_port=0) as ctl:
        ...  # connect clients to ctl.script_port, ctl.rtde_port, ctl.dashboard_port

Modules: :mod:`.state` (mode enums, :class:`ControllerState`, log lines), :mod:`.controller`
(clock, programs, fault injection), :mod:`.ports` (the narrow :class:`ControllerPort` the
servers depend on), :mod:`.script_server`, :mod:`.rtde_server`, :mod:`.dashboard_server`,
:mod:`.faults` (RTDE fault state), :mod:`.urscript_interpreter`, :mod:`.trajectory`,
:mod:`.arm_backend`.
"""

from .arm_backend import ArmBackend, GripperBackend, KinematicArmBackend, KinematicGripperBackend
from .controller import SimulatedURController
from .ports import ControllerPort
from .state import (
    UNLOCK_REFUSED,
    ControllerState,
    LogEntry,
    RobotMode,
    RuntimeState,
    SafetyMode,
)
from .trajectory import JointTrajectory, plan_movej, plan_movel
from .urscript_interpreter import URScriptCompileError, URScriptRuntimeError, compile_program

__all__ = [
    "ArmBackend",
    "GripperBackend",
    "KinematicArmBackend",
    "KinematicGripperBackend",
    "ControllerPort",
    "ControllerState",
    "LogEntry",
    "UNLOCK_REFUSED",
    "RobotMode",
    "RuntimeState",
    "SafetyMode",
    "SimulatedURController",
    "JointTrajectory",
    "plan_movej",
    "plan_movel",
    "URScriptCompileError",
    "URScriptRuntimeError",
    "compile_program",
]
