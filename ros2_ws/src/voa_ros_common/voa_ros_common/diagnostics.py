"""``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``) from the VOA nodes.

The ROS convention (what ``diagnostic_updater`` does in C++): each node publishes, about once
a second, one ``DiagnosticStatus`` per thing it watches, named ``"<node>: <thing>"``, with a
level (OK / WARN / ERROR / STALE), a one-line message and ``key: value`` pairs (counters,
rates, states) that ``rqt_robot_monitor`` or a ``diagnostic_aggregator`` shows.
:class:`DiagnosticsPublisher` is that updater for a rclpy node: the node registers functions
returning :class:`Status` and the publisher turns them into messages on a timer.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from voa_core import names

__all__ = [
    "DIAGNOSTICS_PERIOD_S",
    "DiagnosticsPublisher",
    "Level",
    "Status",
    "status_message",
]

#: s: period of the ``/diagnostics`` messages (diagnostic_updater's default).
DIAGNOSTICS_PERIOD_S = 1.0


class Level(enum.IntEnum):
    """``DiagnosticStatus`` levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class Status:
    """One watched thing's state, before it becomes a ``DiagnosticStatus``.

    Attributes
    ----------
    level : Level
    message : str
        One line saying what is wrong (or ``"ok"``).
    values : mapping str -> object
        Shown as ``key: str(value)`` (floats with 3 significant decimals).
    """

    level: Level
    message: str
    values: Mapping[str, object] = field(default_factory=dict)


def _text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)


def status_message(name: str, hardware_id: str, status: Status) -> DiagnosticStatus:
    """:class:`Status` -> ``diagnostic_msgs/DiagnosticStatus``.

    Parameters
    ----------
    name : str
        ``"<node>: <thing>"``.
    hardware_id : str
        The device (serial port, camera serial, controller address); ``""`` for software.
    status : Status
    """
    return DiagnosticStatus(
        level=bytes([int(status.level)]),
        name=name,
        message=status.message,
        hardware_id=hardware_id,
        values=[KeyValue(key=str(k), value=_text(v)) for k, v in status.values.items()],
    )


class DiagnosticsPublisher:
    """Publishes the registered statuses of a node on ``/diagnostics`` every ``period_s``.

    Parameters
    ----------
    node : rclpy.node.Node
    period_s : float
        Publishing period [s].
    topic : str
        Default :data:`voa_core.names.DIAGNOSTICS_TOPIC`.
    ready : callable () -> bool, optional
        Nothing is published while it returns False (a restarted node holds its first
        messages until its readers have matched, see
        :class:`voa_ros_common.reader_gate.ReaderGate`). Default: always ready.

    A status function that raises is reported as an ERROR status carrying the exception
    (diagnostics must not take the node down, and a silent gap would read as "no news").
    """

    def __init__(
        self,
        node: Node,
        *,
        period_s: float = DIAGNOSTICS_PERIOD_S,
        topic: str = names.DIAGNOSTICS_TOPIC,
        ready: Callable[[], bool] | None = None,
    ) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self._node = node
        self._ready = ready if ready is not None else (lambda: True)
        self._sources: list[tuple[str, str, Callable[[], Status]]] = []
        self.publisher = node.create_publisher(DiagnosticArray, topic, 10)
        self._timer = node.create_timer(period_s, self.publish)

    def add(self, thing: str, hardware_id: str, source: Callable[[], Status]) -> None:
        """Register ``source`` (called at every publication) as ``"<node>: <thing>"``."""
        self._sources.append((f"{self._node.get_name()}: {thing}", hardware_id, source))

    def statuses(self) -> list[DiagnosticStatus]:
        """The current ``DiagnosticStatus`` of every registered source."""
        out = []
        for name, hw, source in self._sources:
            try:
                status = source()
            except Exception as exc:  # reported, never raised: see the class docstring
                status = Status(Level.ERROR, f"diagnostics failed: {exc!r}")
            out.append(status_message(name, hw, status))
        return out

    def publish(self) -> None:
        """Publish one ``DiagnosticArray`` now (the timer's callback); nothing while not
        ready."""
        if not self._ready():
            return
        msg = DiagnosticArray(status=self.statuses())
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self.publisher.publish(msg)
