"""``player``: republish a rosbag2 bag's messages (mcap or sqlite3) with their original timing.

Reads the bag with :class:`voa_core.bags.BagReader` (so a truncated or corrupt bag plays its
readable part; every damaged place is logged with file and byte offset) and publishes the
stored CDR bytes unchanged (``publisher.publish(raw_bytes)``), in timestamp order, with the
recorded inter-message delays divided by ``rate``, or back to back with
``as_fast_as_possible``. QoS per topic: the recorded publishers' offered QoS when the bag has it
(transient local if any was), else the architecture's QoS for known topics, else reliable.

Parameters: ``bag`` (path, required), ``topics`` (string array of names or shell patterns;
default all), ``remap`` (string array ``"/from:=/to"``; quote the items on the command line, as
YAML needs: ``-p 'remap:=["/voa/episode:=/replay/episode"]'``), ``rate`` (> 0); relative
names in ``topics``, ``remap`` and ``wait_for_subscribers`` resolve in the player's namespace,
``as_fast_as_possible``
(bool), ``wait_for_subscribers`` (string array: topics that must have a subscriber before
playing starts), ``wait_timeout`` (s), ``start_delay`` (s after the wait), ``linger`` (s to stay
up after the last message so late joiners get latched topics). The node exits after ``linger``.
"""

from __future__ import annotations

import fnmatch
import sys
import time
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from voa_core import names
from voa_core.bags import BagReader, RawMessage
from voa_recording.recorder_node import known_qos, message_class
from voa_ros_common.node_runner import run_node
from voa_ros_common.parameters import ParameterSpec, above, at_least, declare_parameters

__all__ = ["PARAMETERS", "PlayerNode", "parse_remaps", "main"]


#: The player's parameters (docs/parameters.md is generated from this table).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("bag", str, "", description="bag directory or storage file; required"),
    ParameterSpec(
        "topics", list[str], ("",), description="topics to play (names or patterns); [''] = all"
    ),
    ParameterSpec("remap", list[str], ("",), description="remappings '/from:=/to'"),
    ParameterSpec("rate", float, 1.0, "", above(0.0), "playback speed factor"),
    ParameterSpec("as_fast_as_possible", bool, False, description="ignore the recorded timing"),
    ParameterSpec(
        "wait_for_subscribers",
        list[str],
        ("",),
        description="topics that must have a subscriber before playing starts",
    ),
    ParameterSpec(
        "wait_timeout", float, 30.0, "s", at_least(0.0), "wait this long for those subscribers"
    ),
    ParameterSpec(
        "start_delay", float, 0.0, "s", at_least(0.0), "after the wait, before the first message"
    ),
    ParameterSpec(
        "linger",
        float,
        1.0,
        "s",
        at_least(0.0),
        "stay up this long after the last message (late joiners get latched topics)",
    ),
)


def parse_remaps(items: list[str]) -> dict[str, str]:
    """``["/a:=/b", ...]`` -> ``{"/a": "/b"}``.

    Raises
    ------
    ValueError
        An item without ``:=`` or with an empty side.
    """
    out = {}
    for it in items:
        if not it:
            continue
        src, sep, dst = it.partition(":=")
        if not sep or not src.strip() or not dst.strip():
            raise ValueError(f"remap {it!r} is not of the form /from:=/to")
        out[src.strip()] = dst.strip()
    return out


def _qos_from_bag(profiles: list[Any]) -> QoSProfile | None:
    if not profiles:
        return None
    latched = any(p.durability.name == "TRANSIENT_LOCAL" for p in profiles)
    reliable = all(p.reliability.name == "RELIABLE" for p in profiles)
    return QoSProfile(
        depth=max(1, max(int(p.depth) for p in profiles)),
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class PlayerNode(Node):
    """Plays a bag (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__(names.PLAYER_NODE)
        v = declare_parameters(self, PARAMETERS)
        path = v["bag"]
        patterns = list(v["topics"])
        remap = parse_remaps(list(v["remap"]))
        self.rate = v["rate"]
        self.fast = v["as_fast_as_possible"]
        self.wait_topics = [t for t in v["wait_for_subscribers"] if t]
        self.wait_timeout = v["wait_timeout"]
        self.start_delay = v["start_delay"]
        self.linger = v["linger"]
        if not path:
            raise ValueError("parameter bag is required")
        # Relative names resolve in this node's namespace, as a remap rule's do; the bag holds
        # full names (a replay keeps them: remap to move a recording into another namespace).
        ns = self.get_namespace()
        patterns = [names.resolve_name(t, ns) for t in patterns if t]
        remap = {names.resolve_name(a, ns): names.resolve_name(b, ns) for a, b in remap.items()}
        self.wait_topics = [names.resolve_name(t, ns) for t in self.wait_topics]
        reader = BagReader(path)
        qos_bag = reader.offered_qos()
        self.messages: list[RawMessage] = sorted(
            (
                m
                for m in reader.raw_messages()
                if not patterns or any(fnmatch.fnmatchcase(m.topic, pt) for pt in patterns)
            ),
            key=lambda m: m.timestamp,
        )
        for d in reader.damage:
            self.get_logger().error(f"damaged bag: {d}; playing the readable part")
        self.damage = list(reader.damage)
        self.pubs: dict[str, Any] = {}
        self.out_topic: dict[str, str] = {}
        for m in self.messages:
            if m.topic in self.pubs:
                continue
            out = remap.get(m.topic, m.topic)
            qos = (
                _qos_from_bag(qos_bag.get(m.topic, []))
                or known_qos(out)
                or QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
            )
            self.pubs[m.topic] = self.create_publisher(message_class(m.msgtype), out, qos)
            self.out_topic[m.topic] = out
        self.get_logger().info(
            f"playing {len(self.messages)} messages on {sorted(self.out_topic.values())} from "
            f"{path}" + (" as fast as possible" if self.fast else f" at rate {self.rate}")
        )

    def play(self) -> int:
        """Wait for subscribers, publish every message on schedule; returns messages sent."""
        deadline = time.monotonic() + self.wait_timeout
        by_out = {out: self.pubs[src] for src, out in self.out_topic.items()}
        for topic in self.wait_topics:
            pub = by_out.get(topic)
            # matched to our publisher (not only visible in the graph) when we publish it
            while (pub.get_subscription_count() if pub else self.count_subscribers(topic)) == 0:
                if time.monotonic() > deadline:
                    raise TimeoutError(
                        f"no subscriber on {topic} within {self.wait_timeout} s (wait_timeout)"
                    )
                rclpy.spin_once(self, timeout_sec=0.05)
        end = time.monotonic() + self.start_delay
        while time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=min(0.05, max(0.0, end - time.monotonic())))
        if not self.messages:
            return 0
        t0_bag = self.messages[0].timestamp
        t0 = time.monotonic()
        sent = 0
        for m in self.messages:
            if not self.fast:
                due = t0 + (m.timestamp - t0_bag) * 1e-9 / self.rate
                while (left := due - time.monotonic()) > 0:
                    time.sleep(min(left, 0.01))
            self.pubs[m.topic].publish(m.data)
            sent += 1
        end = time.monotonic() + self.linger
        while time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.05)
        self.get_logger().info(f"played {sent} messages")
        return sent


def main(args: list[str] | None = None) -> int:
    """Console script ``player``: plays the bag, then exits 0 (errors propagate, e.g. a
    ``wait_timeout`` without subscribers)."""
    return run_node(PlayerNode, args=args, run=PlayerNode.play)


if __name__ == "__main__":
    sys.exit(main())
