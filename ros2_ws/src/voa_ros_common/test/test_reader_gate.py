"""ReaderGate's rule without DDS: at least discovery_time, until every reader in the graph has
matched, at most timeout; once open it never waits again."""

from __future__ import annotations

import pytest

from voa_ros_common.reader_gate import ReaderGate


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0
        self.hooks: list = []

    def __call__(self) -> float:
        self.t += 0.05  # each look at the clock is a poll later
        for at, fn in list(self.hooks):
            if self.t >= at:
                fn()
                self.hooks.remove((at, fn))
        return self.t


class _Pub:
    def __init__(self, topic: str) -> None:
        self.topic_name, self.matched = topic, 0

    def get_subscription_count(self) -> int:
        return self.matched


class _Node:
    def __init__(self) -> None:
        self.known: dict[str, int] = {}

    def count_subscribers(self, topic: str) -> int:
        return self.known.get(topic, 0)


def _gate(node, pubs, clock, **kw):
    return ReaderGate(node, pubs, poll=0.0, clock=clock, **kw)


def test_it_waits_for_the_discovery_time_and_for_the_readers_to_match():
    clock, node, pub = _Clock(), _Node(), _Pub("/voa/assistance")
    gate = _gate(node, [pub], clock, discovery_time=2.0, timeout=10.0)
    node.known["/voa/assistance"] = 2  # two readers in the graph, none matched yet

    def match() -> None:
        pub.matched = 2

    clock.hooks.append((3.0, match))
    assert gate.short() == {"/voa/assistance": (0, 2)}
    assert gate.wait() == {}
    assert 3.0 <= clock.t < 3.2  # not before the readers matched
    assert gate.is_open and gate.result is not None and gate.result[1] == {}
    t = clock.t
    assert gate.wait() == {} and clock.t == t  # open: no wait, no look at the clock


def test_with_every_reader_matched_it_still_grants_the_discovery_time():
    clock, node, pub = _Clock(), _Node(), _Pub("/voa/sensor_goal")
    gate = _gate(node, [pub], clock, discovery_time=2.0, timeout=10.0)
    assert gate.wait() == {}
    assert 2.0 <= clock.t < 2.2


def test_unmatched_readers_end_the_wait_at_the_timeout_and_are_named():
    clock, node = _Clock(), _Node()
    a, b = _Pub("/a"), _Pub("/b")
    node.known = {"/a": 1, "/b": 1}
    b.matched = 1
    gate = _gate(node, [a, b], clock, discovery_time=1.0, timeout=4.0)
    assert gate.wait() == {"/a": (0, 1)}
    assert 4.0 <= clock.t < 4.2


def test_the_times_are_checked():
    with pytest.raises(ValueError):
        ReaderGate(_Node(), [], discovery_time=5.0, timeout=1.0)


def test_cancel_ends_a_wait_in_progress_before_its_timeout():
    """A node destroyed while its gate waits (a short-lived helper): the wait ends at the next
    poll instead of polling the destroyed publishers until the timeout."""
    clock, node, pub = _Clock(), _Node(), _Pub("/voa/assistance")
    node.known["/voa/assistance"] = 1  # a reader that never matches
    gate = _gate(node, [pub], clock, discovery_time=2.0, timeout=10.0)
    clock.hooks.append((1.0, gate.cancel))
    assert gate.wait() == {"/voa/assistance": (0, 1)}
    assert clock.t < 1.2  # ended at the cancel, long before the 10 s timeout
    assert gate.is_open
