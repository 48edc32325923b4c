"""A node's device reader thread whose death ends the node instead of leaving it mute.

A sensor node (LDS-01, RealSense) reads its device in a thread of its own. An exception in
that thread would otherwise only print a traceback: the node stays alive, its topics go
silent and nothing restarts it. :class:`ReaderThread` runs the reader loop, logs an error
when it ends while the node is running (an exception, or the loop returning), and a timer of
the node raises :class:`~voa_ros_common.node_runner.NodeFailed` in the executor, so
:func:`~voa_ros_common.node_runner.run_node` shuts the node down cleanly and the process exits
with :data:`~voa_ros_common.node_runner.EXIT_NODE_FAILED` (2): a launch ``respawn`` (or the
operator) can act on it.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable

from rclpy.node import Node

from .node_runner import NodeFailed

__all__ = ["CHECK_PERIOD_S", "ReaderThread"]

#: s: how often the node's executor checks that the reader is alive.
CHECK_PERIOD_S = 0.2


class ReaderThread:
    """Run ``loop(stop_event)`` in a daemon thread; its end while the node runs fails the node.

    Parameters
    ----------
    node : rclpy.node.Node
        The node: its logger reports the death, its timer raises ``NodeFailed``.
    name : str
        Thread name, also in the messages (e.g. ``"LDS-01 reader"``).
    loop : callable (threading.Event) -> None
        The reader body; it must return soon after the event is set (that is a normal end).
    check_period_s : float
        Period [s] of the liveness check in the node's executor.

    Attributes
    ----------
    stop_event : threading.Event
        Set by :meth:`stop`.
    failure : BaseException or None
        Why the reader ended while the node was running (None while it runs or was stopped).
    """

    def __init__(
        self,
        node: Node,
        name: str,
        loop: Callable[[threading.Event], None],
        *,
        check_period_s: float = CHECK_PERIOD_S,
    ) -> None:
        self.name = name
        self.stop_event = threading.Event()
        self.failure: BaseException | None = None
        self._node = node
        self._loop = loop
        self._thread = threading.Thread(target=self._main, name=name, daemon=True)
        self._timer = node.create_timer(check_period_s, self.check)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def is_alive(self) -> bool:
        """True while the thread runs."""
        return self._thread.is_alive()

    def _main(self) -> None:
        try:
            self._loop(self.stop_event)
        except Exception as exc:  # any bug or device error: the node must not go on mute
            if self.stop_event.is_set():
                return  # an error while shutting down (publisher gone): the stop was asked
            self.failure = exc
            self._node.get_logger().error(
                f"{self.name} died: {exc!r}; no more data will be published, the node exits\n"
                + "".join(traceback.format_exception(exc))
            )
            return
        if not self.stop_event.is_set():
            self.failure = RuntimeError(f"{self.name} ended while the node was running")
            self._node.get_logger().error(f"{self.failure}; the node exits")

    def check(self) -> None:
        """Raise ``NodeFailed`` if the reader ended while the node runs (the node's timer).

        Raises
        ------
        NodeFailed
            The reader died; the message names it and its error.
        """
        if self.failure is not None:
            raise NodeFailed(f"{self.name} died ({self.failure!r})")

    def stop(self, timeout: float) -> None:
        """Ask the loop to end and wait up to ``timeout`` s for the thread."""
        self.stop_event.set()
        self._timer.cancel()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout)
