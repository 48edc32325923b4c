"""UR5e driver (plain Python, no ROS): URScript builder and sender, RTDE, dashboard, safety, motion.

Modules: :mod:`.errors` (exception tree), :mod:`.urscript` (program builder),
:mod:`.script_sender` (port 30002), :mod:`.rtde` (RTDE protocol v2 client, port 30004),
:mod:`.dashboard` (port 29999), :mod:`.safety` (limits), :mod:`.motion` (movej / movel).
"""

from ..errors import (
    CommandRejected,
    ConnectionFailed,
    ConnectionLost,
    DriverTimeout,
    GripperError,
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
from .dashboard import DashboardClient, ProgramState
from .motion import (
    MotionResult,
    MotionTimeouts,
    MotionTolerances,
    URController,
)
from .rtde import RobotMode, RobotState, RTDEClient, RuntimeState, SafetyMode
from .safety import SafetyLimits
from .script_sender import ScriptSender
from .urscript import ScriptMessage, URScriptProgram

__all__ = [
    "CommandRejected",
    "ConnectionFailed",
    "ConnectionLost",
    "DashboardClient",
    "DriverTimeout",
    "GripperError",
    "LimitViolation",
    "MotionAborted",
    "MotionCancelled",
    "MotionResult",
    "MotionTimeout",
    "MotionTimeouts",
    "MotionTolerances",
    "ProgramState",
    "ProtectiveStop",
    "ProtocolError",
    "RobotMode",
    "RobotNotReady",
    "RobotState",
    "RTDEClient",
    "RuntimeState",
    "SafetyLimits",
    "SafetyMode",
    "SafetyStop",
    "ScriptMessage",
    "ScriptSender",
    "URController",
    "URScriptProgram",
    "VoaDriverError",
]
