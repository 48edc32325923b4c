"""The ``recorder`` node over DDS (private netns): clean stop, and SIGKILL losing <= 1 s."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from ros_harness import python_node, wait_until

pytestmark = pytest.mark.ros

TOPIC = "/voa/test/counter"
TIMEOUT_ON_DISK = 10.0  # s: a received message reaching the bag (1-s segments)
PUBLISH_PERIOD = 0.02  # s
#: Allowed age (s) at the kill of the newest message on disk: one segment (1 s), the poll
#: timer period (0.1 s) and scheduling / delivery slack on a loaded 2-core machine.
MAX_LOSS = 1.0 + 0.1 + 0.4


def _recorder(launch_node, bag: Path):
    return launch_node(
        "recorder",
        python_node(
            "voa_recording.recorder_node",
            params={"output": str(bag), "topics": [TOPIC], "discovery_period": 0.2},
        ),
    )


def _bag_ints(bag: Path) -> tuple[list[int], list]:
    from voa_core.bags import BagReader

    if not (bag / "metadata.yaml").exists():
        return [], []
    r = BagReader(bag)
    return [int(m.msg.data) for m in r.messages([TOPIC])], r.damage


def _publisher(probe, proc):
    from std_msgs.msg import String

    pub = probe.node.create_publisher(String, TOPIC, 50)
    probe.spin_until(
        lambda: pub.get_subscription_count() > 0,
        30.0,
        f"the recorder subscribing to {TOPIC}",
        [proc],
    )
    return pub, String


def test_clean_stop_keeps_every_message(probe, launch_node, tmp_path: Path) -> None:
    bag = tmp_path / "clean"
    rec = _recorder(launch_node, bag)
    pub, String = _publisher(probe, rec)
    for i in range(20):
        pub.publish(String(data=str(i)))
        probe.spin(0.01)
    wait_until(
        lambda: _bag_ints(bag)[0] == list(range(20)),
        TIMEOUT_ON_DISK,
        "all 20 messages in the bag while recording",
        processes=[rec],
    )
    assert rec.stop() == 0
    got, damage = _bag_ints(bag)
    assert got == list(range(20)) and not damage
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:  # a standard rosbag2 reader opens it, definitions included
        assert r.message_count == 20, (bag / "metadata.yaml").read_text()
        (conn,) = r.connections
        assert conn.msgtype == "std_msgs/msg/String" and "string data" in conn.msgdef.data


def test_sigkill_loses_at_most_the_last_second(probe, launch_node, tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    rec = _recorder(launch_node, bag)
    pub, String = _publisher(probe, rec)
    sent: dict[int, float] = {}
    end = time.monotonic() + 3.3
    i = 0
    while time.monotonic() < end:
        pub.publish(String(data=str(i)))
        sent[i] = time.monotonic()
        i += 1
        probe.spin(PUBLISH_PERIOD)
    os.killpg(rec.pid, signal.SIGKILL)
    t_kill = time.monotonic()
    rec.popen.wait(10.0)
    rec.stop()
    launch_node.processes.remove(rec)  # killed on purpose: not a crash

    got, damage = _bag_ints(bag)
    assert not damage, damage
    assert got and got == list(range(len(got))), "messages before the loss must all be there"
    age = t_kill - sent[got[-1]]
    print(f"recorder SIGKILL: {len(got)} of {i} messages kept, newest {age:.2f} s before the kill")
    assert age <= MAX_LOSS, f"the newest message on disk is {age:.2f} s older than the kill"
    assert len(got) < i, "the open segment was expected to be lost (else the test is vacuous)"
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        assert r.message_count == len(got)
