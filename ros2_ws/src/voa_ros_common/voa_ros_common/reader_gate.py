"""Hold a fresh node's first messages until its writers have matched the readers.

A restarted node's first messages otherwise reach only the readers that already matched its new
writers: DDS discovery of a new participant takes 0.2-4 s on loopback (more on a loaded
machine), and a VOLATILE topic (``Assistance``, the sensor goal) is never sent again to a reader
that matches later, so a recorder or a monitor that matches late misses the episode's first
messages (docs/reliability.md, finding 2).

:class:`ReaderGate` closes that gap with a bound. :meth:`ReaderGate.wait` returns once

* at least ``discovery_time`` has passed since the gate was made (the node's writers exist by
  then), so every reader whose participant is discovered within that time is in the graph, and
* every gated publisher has matched as many subscriptions as the node's graph shows for its
  topic (a reader is in the graph before the writer has matched it: publishing in between loses
  the message for that reader),

or after ``timeout``, returning the topics still short of readers. After its first return it
never waits again. Statement: a reader that is discovered within ``discovery_time`` of a node's
start receives every message the node publishes after :meth:`wait`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["DEFAULT_DISCOVERY_TIME", "DEFAULT_MATCH_TIMEOUT", "ReaderGate"]

#: s: the discovery window a fresh node grants its readers (loopback discovery: 0.2-4 s).
DEFAULT_DISCOVERY_TIME = 4.0
#: s: the longest a fresh node holds its first messages for unmatched readers.
DEFAULT_MATCH_TIMEOUT = 10.0


class ReaderGate:
    """Bounded wait for a fresh node's writers to match the readers of their topics.

    Parameters
    ----------
    node : rclpy.node.Node
        Its graph (``count_subscribers``) is the reference.
    publishers : iterable of rclpy.publisher.Publisher
        The writers whose first messages are held.
    discovery_time, timeout : float
        s since the gate was made: the least and the most :meth:`wait` waits.
    clock : callable
        Monotonic seconds (tests).
    """

    def __init__(
        self,
        node: Any,
        publishers: Iterable[Any],
        *,
        discovery_time: float = DEFAULT_DISCOVERY_TIME,
        timeout: float = DEFAULT_MATCH_TIMEOUT,
        poll: float = 0.02,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (0.0 <= discovery_time <= timeout):
            raise ValueError("need 0 <= discovery_time <= timeout")
        self._node = node
        self._pubs = list(publishers)
        self.discovery_time = float(discovery_time)
        self.timeout = float(timeout)
        self._poll = float(poll)
        self._clock = clock
        self._t0 = clock()
        self._open = False
        self._cancelled = threading.Event()
        self._lock = threading.Lock()
        #: ``(waited_s, short)`` of the first :meth:`wait`, None before it.
        self.result: tuple[float, dict[str, tuple[int, int]]] | None = None

    @property
    def is_open(self) -> bool:
        """True once :meth:`wait` has returned (it never waits again)."""
        return self._open

    def short(self) -> dict[str, tuple[int, int]]:
        """Topics whose writer has matched fewer subscriptions than the graph shows:
        ``{topic: (matched, in_graph)}``."""
        out: dict[str, tuple[int, int]] = {}
        for pub in self._pubs:
            known = int(self._node.count_subscribers(pub.topic_name))
            matched = int(pub.get_subscription_count())
            if matched < known:
                out[pub.topic_name] = (matched, known)
        return out

    def cancel(self) -> None:
        """End a :meth:`wait` in progress at its next poll (the node is being destroyed: its
        publishers' handles go away); the gate counts as open afterwards."""
        self._cancelled.set()

    def wait(self) -> dict[str, tuple[int, int]]:
        """Block as the module docstring says; return the topics still short at the end ({}
        when every reader in the graph matched). Returns at once after the first call."""
        with self._lock:
            if self._open:
                return {}
            start = self._clock()
            short: dict[str, tuple[int, int]] = {}
            while not self._cancelled.is_set():
                now = self._clock()
                short = self.short()
                if now - self._t0 >= self.discovery_time and not short:
                    break
                if now - self._t0 >= self.timeout:
                    break
                time.sleep(self._poll)
            self._open = True
            self.result = (self._clock() - start, short)
            return short
