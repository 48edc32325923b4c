"""The ``player`` node over DDS (private netns): remapping, timing, sqlite3 and damaged bags."""

from __future__ import annotations

from pathlib import Path

import pytest
from ros_harness import python_node, wait_until

from voa_core import names

pytestmark = pytest.mark.ros

TIMEOUT_PLAY = 30.0  # s: player start, discovery, playback


def _episodes_bag(path: Path, storage: str, n: int, dt_ns: int) -> Path:
    from voa_core.bags import BagWriter, make_typestore

    ts = make_typestore()
    T = ts.types
    with BagWriter(path, storage, ts) as w:
        for i in range(n):
            msg = T["voa_interfaces/msg/Episode"](
                header=T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0),
                    frame_id=names.WORLD_FRAME,
                ),
                episode_id=f"ep-{i}",
                object_id="mug",
                drop_point=T["geometry_msgs/msg/Point"](x=0.5, y=0.0, z=0.0),
                drop_height=0.2,
                seed=i,
            )
            w.write(names.EPISODE_TOPIC, "voa_interfaces/msg/Episode", 10**9 + i * dt_ns, msg)
    return path


def _play(probe, launch_node, bag: Path, topic: str, **params):
    from voa_interfaces.msg import Episode

    stamps: list[tuple[str, float]] = []

    def on_episode(msg: Episode, info: dict) -> None:
        # The player's send time (DDS source timestamp, s): the timing under test, free of
        # this probe's own delivery and scheduling delays.
        stamps.append((msg.episode_id, info["source_timestamp"] * 1e-9))

    probe.node.create_subscription(Episode, topic, on_episode, 10)
    player = launch_node(
        "player",
        python_node(
            "voa_recording.player_node",
            params={"bag": str(bag), "wait_for_subscribers": [topic], "linger": 0.5, **params},
        ),
    )
    return player, stamps


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_remapped_playback_keeps_order_and_timing(probe, launch_node, tmp_path, storage):
    bag = _episodes_bag(tmp_path / "eps", storage, 5, 300_000_000)  # 0.3 s apart
    player, got = _play(
        probe,
        launch_node,
        bag,
        "/voa/test/replayed",
        remap=[f'"{names.EPISODE_TOPIC}:=/voa/test/replayed"'],  # YAML-quoted
    )
    probe.spin_until(lambda: len(got) == 5, TIMEOUT_PLAY, "5 replayed episodes", [player])
    assert [g[0] for g in got] == [f"ep-{i}" for i in range(5)]
    span = got[-1][1] - got[0][1]
    assert 1.2 * 0.9 < span < 1.2 + 1.5, f"original timing: 1.2 s expected, got {span:.2f} s"
    wait_until(lambda: not player.alive(), 10.0, "the player to exit")
    assert player.stop() == 0


def test_fast_playback_and_rate(probe, launch_node, tmp_path):
    bag = _episodes_bag(tmp_path / "eps", "mcap", 4, 2 * 10**9)  # 6 s of recording
    player, got = _play(probe, launch_node, bag, names.EPISODE_TOPIC, as_fast_as_possible=True)
    probe.spin_until(lambda: len(got) == 4, TIMEOUT_PLAY, "4 episodes played fast", [player])
    assert got[-1][1] - got[0][1] < 1.0


def test_truncated_bag_plays_its_readable_part(probe, launch_node, tmp_path):
    from voa_core.bags import BagReader, SegmentedBagWriter

    src = _episodes_bag(tmp_path / "eps", "mcap", 6, 10_000_000)
    raw = list(BagReader(src).raw_messages())
    bag = tmp_path / "split"
    w = SegmentedBagWriter(bag, segment_seconds=1e9)
    w.add_topic(names.EPISODE_TOPIC, "voa_interfaces/msg/Episode")
    for i, m in enumerate(raw):
        if i == 3:
            w.flush()
        w.write(m.topic, m.timestamp, m.data)
    w.close()
    seg = bag / "split_1.mcap"
    seg.write_bytes(seg.read_bytes()[:60])
    player, got = _play(probe, launch_node, bag, names.EPISODE_TOPIC)
    probe.spin_until(lambda: len(got) == 3, TIMEOUT_PLAY, "the 3 readable episodes", [player])
    wait_until(lambda: not player.alive(), 10.0, "the player to exit")
    assert player.stop() == 0
    log = player.log_text()
    assert "damaged bag" in log and "split_1.mcap" in log and "byte offset" in log
    assert [g[0] for g in got] == ["ep-0", "ep-1", "ep-2"]
