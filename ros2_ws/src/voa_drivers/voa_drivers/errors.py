"""The one exception tree of every lab driver (UR5e, 2FG7, LDS-01, RealSense).

Every driver error derives from :class:`VoaDriverError`, so a caller (a node) can catch the
whole family in one place and still tell the cases apart (modelled on python-can)::

    VoaDriverError
    ├── DriverInitError       could not open / initialise a device (nothing was sent)
    │   └── ConnectionFailed  could not open a socket
    ├── DriverOperationError  a failure while running, or use after close()
    │   ├── ConnectionLost    an open socket dropped (a motion in flight has an unknown outcome)
    │   ├── ProtocolError     the peer sent bytes that do not follow the protocol
    │   ├── CommandRejected   the dashboard server answered with a failure reply
    │   └── GripperError      the gripper reported a fault or an unusable state
    ├── DriverTimeout         a wait ran out; the message names what was awaited
    │   └── MotionTimeout     the target was not reached in time
    ├── MotionAborted         the program stopped or paused before the target was reached
    │   ├── MotionCancelled   the caller cancelled the motion
    │   └── SafetyStop        the safety mode left its value at motion start
    │       └── ProtectiveStop
    ├── RobotNotReady         preconditions for a motion do not hold (mode, safety, remote)
    └── LimitViolation        a command breaks the configured safety limits (also a ValueError)

Transport exceptions are always chained (``raise ... from exc``).
"""

from __future__ import annotations

__all__ = [
    "VoaDriverError",
    "DriverInitError",
    "DriverOperationError",
    "ConnectionFailed",
    "ConnectionLost",
    "ProtocolError",
    "CommandRejected",
    "GripperError",
    "DriverTimeout",
    "MotionTimeout",
    "MotionAborted",
    "MotionCancelled",
    "SafetyStop",
    "ProtectiveStop",
    "RobotNotReady",
    "LimitViolation",
]


class VoaDriverError(Exception):
    """Base class of every error raised by the lab drivers."""


class DriverInitError(VoaDriverError):
    """A device could not be opened or initialised (wrong port, missing library, no device)."""


class DriverOperationError(VoaDriverError):
    """An operation on an open driver failed, or the driver was used after ``close()``."""


class ConnectionFailed(DriverInitError):
    """A connection could not be opened; no command was sent over it."""


class ConnectionLost(DriverOperationError):
    """An open connection dropped. A motion in flight has an unknown outcome and is not resent."""


class ProtocolError(DriverOperationError):
    """The peer sent data that violates the protocol (framing, types, replies)."""


class CommandRejected(DriverOperationError):
    """The dashboard server (or another text interface) answered with a failure reply."""


class GripperError(DriverOperationError):
    """The gripper reported a fault (XML-RPC fault, device not connected, ...)."""


class DriverTimeout(VoaDriverError):
    """A wait exceeded its named timeout."""


class MotionTimeout(DriverTimeout):
    """The motion target was not reached within the motion timeout."""


class MotionAborted(VoaDriverError):
    """The robot program stopped or paused before the motion target was reached."""


class MotionCancelled(MotionAborted):
    """The caller cancelled the motion (:meth:`URController.cancel_motion`, e.g. a node shutting
    down); the running program was stopped and no further motion is sent until
    :meth:`URController.resume_motion`."""


class SafetyStop(MotionAborted):
    """The controller's safety mode changed during a motion (or is not NORMAL/REDUCED).

    Attributes
    ----------
    safety_mode : int
        The RTDE ``safety_mode`` value that triggered the error.
    operator_step : str
        What the operator does before the arm can move again ("" when unknown).
    stop : str
        The stop's kind (``voa_drivers.ur.stops.StopCondition.kind``; "" when unknown).
    """

    def __init__(
        self, message: str, safety_mode: int = -1, *, stop: str = "", operator_step: str = ""
    ) -> None:
        super().__init__(message)
        self.safety_mode = safety_mode
        self.stop = stop
        self.operator_step = operator_step


class ProtectiveStop(SafetyStop):
    """The controller entered a protective stop (safety_mode 3 or safety status bit 2)."""


class RobotNotReady(VoaDriverError):
    """Motion preconditions do not hold (robot mode not RUNNING, stopped by safety, ...).

    Attributes
    ----------
    stop : str
        The stop's kind when a stop is the reason (``voa_drivers.ur.stops``), else "".
    operator_step : str
        What the operator does before the arm can move again ("" when none is needed).
    """

    def __init__(self, message: str, *, stop: str = "", operator_step: str = "") -> None:
        super().__init__(message)
        self.stop = stop
        self.operator_step = operator_step


class LimitViolation(VoaDriverError, ValueError):
    """A command breaks the configured safety limits; nothing was sent."""
