"""The ``recorder`` node over DDS (private netns): clean stop, SIGKILL losing <= 1 s, a full
disk (a real file-size limit) and too little free space."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from ros_harness import python_node, wait_until

from voa_recording.recorder_node import EXIT_DISK_FULL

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


# The recorder under a real file-size limit: RLIMIT_FSIZE bounds every file the process
# writes (as root too); SIGXFSZ ignored, so write() fails with EFBIG instead of killing it.
_LIMITED_RECORDER = (
    "import resource, signal, sys\n"
    "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
    "limit = int(sys.argv.pop(1))\n"
    "resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))\n"
    "from voa_recording.recorder_node import main\n"
    "sys.exit(main())\n"
)
FILE_SIZE_LIMIT = 200_000  # bytes: 1-s segments of small messages fit, of large ones not
TIMEOUT_EXIT = 30.0  # s: the recorder exiting after the failed write


def test_full_disk_closes_the_bag_logs_the_loss_and_exits_nonzero(
    probe, launch_node, tmp_path: Path
) -> None:
    bag = tmp_path / "full"
    argv = python_node(
        "voa_recording.recorder_node",
        params={"output": str(bag), "topics": [TOPIC], "discovery_period": 0.2},
    )
    argv[1:3] = ["-c", _LIMITED_RECORDER, str(FILE_SIZE_LIMIT)]  # instead of "-m module"
    rec = launch_node("recorder", argv)
    pub, String = _publisher(probe, rec)
    i = 0
    # small messages until two segments are on disk, then 20 kB ones: a segment over the limit
    wait_until_two = time.monotonic() + TIMEOUT_ON_DISK
    while len(list(bag.glob("*.mcap"))) < 2:
        assert time.monotonic() < wait_until_two, "two segments were expected on disk"
        pub.publish(String(data=f"{i}:" + "s" * 100))
        i += 1
        probe.spin(PUBLISH_PERIOD)
    end = time.monotonic() + TIMEOUT_EXIT
    while rec.alive():
        assert time.monotonic() < end, "the recorder did not exit after the failed write"
        pub.publish(String(data=f"{i}:" + "L" * 20_000))
        i += 1
        probe.spin(PUBLISH_PERIOD)
    code = rec.popen.wait(10.0)
    launch_node.processes.remove(rec)  # failed on purpose: not a crash
    log = rec.log_text()
    assert code == EXIT_DISK_FULL, log[-3000:]  # a full disk (3), not another failure (2)
    m = re.search(
        r"recording failed, the bag is closed: .*File too large.*; (\d+) messages lost, "
        r"(\d+) messages written before stay readable",
        log,
    )
    assert m, log[-3000:]
    lost, written = int(m.group(1)), int(m.group(2))
    assert lost > 0
    assert not (bag / ".segment_tmp").exists() and not (bag / "metadata.yaml.tmp").exists()
    from voa_core.bags import BagReader

    r = BagReader(bag)
    got = [int(msg.msg.data.split(":")[0]) for msg in r.messages([TOPIC])]
    assert not r.damage, r.damage
    assert len(got) == written >= 2 and got == list(range(len(got)))
    from rosbags.rosbag2 import Reader

    with Reader(bag) as rr:  # metadata.yaml lists every segment written
        assert rr.message_count == written


def test_too_little_free_space_refuses_to_start(tmp_path: Path) -> None:
    from voa_recording.recorder_node import free_mb

    bag = tmp_path / "nospace"
    need = free_mb(tmp_path) * 10 + 1e6
    argv = python_node(
        "voa_recording.recorder_node",
        params={"output": str(bag), "topics": [TOPIC], "min_free_mb": need},
    )
    run = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    out = run.stdout + run.stderr
    assert run.returncode == EXIT_DISK_FULL, out  # not 1: a launch must not retry
    assert "recorder cannot start" in out and "min_free_mb is" in out, out
    assert not bag.exists()


# The recorder with the free space it sees falling below min_free_mb once two segments are on
# disk: a real disk cannot be filled here, so shutil.disk_usage is replaced in that process.
_SHRINKING_DISK_RECORDER = (
    "import pathlib, shutil, sys\n"
    "real, bag = shutil.disk_usage, pathlib.Path(sys.argv.pop(1))\n"
    "def usage(path):\n"
    "    full = bag.is_dir() and len(list(bag.glob('*.mcap'))) >= 2\n"
    "    return real(path)._replace(free=10**6) if full else real(path)\n"
    "shutil.disk_usage = usage\n"
    "from voa_recording.recorder_node import main\n"
    "sys.exit(main())\n"
)


def test_free_space_below_min_free_mb_stops_with_every_message_written(
    probe, launch_node, tmp_path: Path
) -> None:
    bag = tmp_path / "shrinking"
    argv = python_node(
        "voa_recording.recorder_node",
        params={
            "output": str(bag),
            "topics": [TOPIC],
            "discovery_period": 0.2,
            "min_free_mb": 50.0,
        },
    )
    argv[1:3] = ["-c", _SHRINKING_DISK_RECORDER, str(bag)]
    rec = launch_node("recorder", argv)
    pub, String = _publisher(probe, rec)
    i = 0
    sent_at: list[int] = []  # system clock [ns] of each publish
    done_at: list[int] = []  # ... once publish() returned (the source time is before it)
    end = time.monotonic() + TIMEOUT_EXIT
    while rec.alive():
        assert time.monotonic() < end, "the recorder did not stop on low free space"
        sent_at.append(time.time_ns())
        pub.publish(String(data=str(i)))
        done_at.append(time.time_ns())
        i += 1
        probe.spin(PUBLISH_PERIOD)
    code = rec.popen.wait(10.0)
    launch_node.processes.remove(rec)  # stopped on purpose: not a crash
    log = rec.log_text()
    assert code == EXIT_DISK_FULL, log[-3000:]  # a full disk (3), not another failure (2)
    m = re.search(
        r"recording stopped: 1\.0 MB free .* below min_free_mb 50; the bag is "
        r"closed with (\d+) messages .*every message received before the stop at (\d+) ns "
        r".*; (\d+) messages received after the stop are not recorded",
        log,
    )
    assert m, log[-3000:]
    from voa_core.bags import BagReader

    r = BagReader(bag)
    got = [int(msg.msg.data) for msg in r.messages([TOPIC])]
    assert not r.damage and got and got == list(range(len(got))) and len(got) == int(m.group(1))
    # Nothing received before the stop is lost: every message published well before it (the
    # loopback delivers in well under 0.1 s) is in the bag; the rest are counted.
    stop_ns = int(m.group(2))
    before = sum(1 for t in sent_at if t < stop_ns - 100_000_000)
    assert len(got) >= before, (len(got), before)
    assert len(got) + int(m.group(3)) <= i
    # What it took after the stop is listed (sequence number, SHA-1 of the bytes), and every
    # message published before the list's taken_until_ns is in the bag or in the list: no
    # margin (one publisher: its sequence numbers are 1, 2, ...).
    import hashlib
    import json

    lines = [json.loads(x) for x in Path(f"{bag}.after_stop.jsonl").read_text().splitlines()]
    head, taken = lines[0], lines[1:]
    assert head["stop_ns"] == stop_ns and head["messages"] == len(taken) == int(m.group(3))
    assert f"after the stop: {len(taken)} messages taken and not recorded" in log
    assert all(t["received_ns"] > stop_ns and t["topic"] == TOPIC for t in taken), taken[:3]
    listed = [t["seq"] - 1 for t in taken]
    assert len(set(listed)) == len(listed) and not set(listed) & set(got), "listed twice"
    bag_sha = {hashlib.sha1(x.data).hexdigest() for x in r.raw_messages()}
    assert not bag_sha & {t["sha1"] for t in taken}, "a message both written and listed"
    required = [k for k in range(i) if done_at[k] < head["taken_until_ns"]]
    assert required and set(required) <= set(got) | set(listed), sorted(
        set(required) - set(got) - set(listed)
    )
