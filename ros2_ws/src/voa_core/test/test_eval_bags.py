"""Bag I/O without ROS: types, round trips, segmented bags, truncated and corrupt bags."""

from __future__ import annotations

from pathlib import Path

import pytest

from voa_core.bags import (
    BagCorruptError,
    BagReader,
    BagWriter,
    SegmentedBagWriter,
    find_msg_dir,
    make_typestore,
    read_bag,
    voa_type_definitions,
)
from voa_core.cli import main as voa_main
from voa_core.names import EPISODE_TOPIC


def _sibling(name: str):
    """Load a sibling test module (pytest's importlib mode does not put test/ on sys.path)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        f"_voa_{name}", Path(__file__).with_name(f"{name}.py")
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_hand = _sibling("test_eval_table_two")
hand_model, write_hand_bag = _hand.hand_model, _hand.write_hand_bag

VOA_TYPES = {"Assistance", "Episode", "GraspOutcome", "PoseBelief", "SensorChoice", "TruePose"}


def _episode(ts, i: int):
    T = ts.types
    return T["voa_interfaces/msg/Episode"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="world"
        ),
        episode_id=f"ep-{i}",
        object_id="mug",
        drop_point=T["geometry_msgs/msg/Point"](x=0.5, y=0.0, z=0.0),
        drop_height=0.2,
        seed=i,
    )


def test_voa_types_are_found_and_registered() -> None:
    defs = voa_type_definitions()
    assert {k.rsplit("/", 1)[1] for k in defs} >= VOA_TYPES
    assert find_msg_dir() is not None
    ts = make_typestore()
    for t in VOA_TYPES:
        assert f"voa_interfaces/msg/{t}" in ts.types
    assert "sensor_msgs/msg/LaserScan" in ts.types


def test_the_repo_msg_dir_works_without_an_installed_share(tmp_path: Path) -> None:
    repo = Path(__file__).resolve().parents[2] / "voa_interfaces" / "msg"
    assert set(voa_type_definitions(repo)) == set(voa_type_definitions())


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip(tmp_path: Path, storage: str) -> None:
    ts = make_typestore()
    path = tmp_path / "b"
    with BagWriter(path, storage, ts, {"k": "v"}) as w:
        for i in range(5):
            w.write(EPISODE_TOPIC, "voa_interfaces/msg/Episode", 100 + i, _episode(ts, i))
    r = BagReader(path)
    got = [(t, s, m.episode_id) for t, s, m in r.messages()]
    assert got == [(EPISODE_TOPIC, 100 + i, f"ep-{i}") for i in range(5)]
    assert not r.damage and r.custom_data() == {"k": "v"}
    assert r.topics() == {EPISODE_TOPIC: "voa_interfaces/msg/Episode"}
    # rosbags' own reader opens it too
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as ar:
        assert ar.message_count == 5


def test_bag_definitions_are_used_without_installed_types(tmp_path: Path) -> None:
    ts = make_typestore()
    path = tmp_path / "b"
    with BagWriter(path, "mcap", ts) as w:
        w.write(EPISODE_TOPIC, "voa_interfaces/msg/Episode", 1, _episode(ts, 1))
    r = BagReader(path, msg_dir=tmp_path / "nowhere")  # no .msg files there
    (m,) = list(r.messages())
    assert m.msg.episode_id == "ep-1"


def _segmented(path: Path, n: int, per_segment: int = 4) -> SegmentedBagWriter:
    clock = [0.0]
    ts = make_typestore()
    w = SegmentedBagWriter(path, segment_seconds=1.0, clock=lambda: clock[0])
    w.add_topic(EPISODE_TOPIC, "voa_interfaces/msg/Episode")
    for i in range(n):
        clock[0] = i / per_segment + 1e-9
        w.write(
            EPISODE_TOPIC,
            1000 + i,
            ts.serialize_cdr(_episode(ts, i), "voa_interfaces/msg/Episode"),
        )
    return w


def test_segmented_writer_loses_only_the_open_segment(tmp_path: Path) -> None:
    w = _segmented(tmp_path / "seg", 10)
    # "killed" now: never closed. Segments of 1 s = 4 messages were written completely.
    assert [f["message_count"] for f in w.files] == [4, 4]
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "seg") as rr:  # every rosbag2 reader accepts it
        assert rr.message_count == 8
    r = BagReader(tmp_path / "seg")
    assert [m.msg.episode_id for m in r.messages()] == [f"ep-{i}" for i in range(8)]
    assert not r.damage
    w.close()
    assert len(list(read_bag(tmp_path / "seg"))) == 10


def test_close_lists_a_segment_whose_metadata_update_was_interrupted(tmp_path: Path) -> None:
    # A stop signal (KeyboardInterrupt) may strike between the rename of a finished segment
    # and the metadata rewrite; close() must still leave a bag the standard reader reads whole.
    w = _segmented(tmp_path / "seg", 3)  # 3 messages buffered, no segment written yet
    real = w._write_metadata

    def interrupted() -> None:
        raise KeyboardInterrupt

    w._write_metadata = interrupted  # type: ignore[method-assign]
    with pytest.raises(KeyboardInterrupt):
        w.flush()
    assert (tmp_path / "seg" / "seg_0.mcap").is_file()
    w._write_metadata = real  # type: ignore[method-assign]
    w.close()
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "seg") as rr:
        assert rr.message_count == 3
        assert [c.topic for c in rr.connections] == [EPISODE_TOPIC]


def test_truncated_mcap_names_file_and_offset_and_keeps_the_prefix(tmp_path: Path) -> None:
    w = _segmented(tmp_path / "seg", 12)
    w.close()
    f = tmp_path / "seg" / "seg_1.mcap"
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 3])
    r = BagReader(tmp_path / "seg")
    ids = [m.msg.episode_id for m in r.messages()]
    assert ids[:4] == [f"ep-{i}" for i in range(4)] and ids[-4:] == [
        f"ep-{i}" for i in range(8, 12)
    ]
    assert len(r.damage) == 1 and r.damage[0].path == f and r.damage[0].offset > 0
    assert "seg_1.mcap" in str(r.damage[0]) and "byte offset" in str(r.damage[0])
    with pytest.raises(BagCorruptError, match=r"seg_1\.mcap.*byte offset \d+"):
        r.check()
    with pytest.raises(BagCorruptError):
        list(read_bag(tmp_path / "seg"))


def test_corrupt_chunk_is_skipped_and_reading_resumes(tmp_path: Path) -> None:
    ts = make_typestore()
    path = tmp_path / "b"
    with BagWriter(path, "mcap", ts) as w:
        for i in range(3):
            w.write(EPISODE_TOPIC, "voa_interfaces/msg/Episode", 10 + i, _episode(ts, i))
    f = path / "b.mcap"
    data = bytearray(f.read_bytes())
    # the chunk record (opcode 0x06) follows the 8-byte magic and the header record
    hdr_len = int.from_bytes(data[9:17], "little")
    chunk = 8 + 9 + hdr_len
    assert data[chunk] == 0x06
    # corrupt the chunk's compression string length: the record length stays intact
    body = chunk + 9
    data[body + 28 : body + 32] = (2**31).to_bytes(4, "little")
    f.write_bytes(bytes(data))
    r = BagReader(path)
    assert list(r.messages()) == []
    assert any(d.offset == chunk and "corrupt" in d.reason for d in r.damage)


def test_garbage_file_and_missing_listed_file(tmp_path: Path) -> None:
    w = _segmented(tmp_path / "seg", 9)
    w.close()
    (tmp_path / "seg" / "seg_0.mcap").write_bytes(b"not an mcap file at all")
    (tmp_path / "seg" / "seg_2.mcap").unlink()
    r = BagReader(tmp_path / "seg")
    assert [m.msg.episode_id for m in r.messages()] == [f"ep-{i}" for i in range(4, 8)]
    reasons = " | ".join(str(d) for d in r.damage)
    assert "seg_0.mcap: not an MCAP file" in reasons and "seg_2.mcap is missing" in reasons
    with pytest.raises(FileNotFoundError):
        BagReader(tmp_path / "does-not-exist")


def test_corrupt_sqlite_reports_the_file(tmp_path: Path) -> None:
    bag = write_hand_bag(tmp_path / "sq", "sqlite3")
    (db,) = bag.glob("*.db3")
    data = bytearray(db.read_bytes())
    db.write_bytes(bytes(data[: len(data) // 2]))
    r = BagReader(bag)
    list(r.messages())
    assert r.damage and r.damage[0].path == db


def test_voa_evaluate_on_a_truncated_bag_reports_and_evaluates_the_rest(
    tmp_path: Path, capsys
) -> None:
    from voa_core.artifact import save_artifact

    art = save_artifact(tmp_path / "art", hand_model())
    # The dataset as a two-file (split) bag, the second file truncated after its first bytes.
    raw = list(BagReader(write_hand_bag(tmp_path / "hand", "mcap")).raw_messages())
    bag = tmp_path / "split"
    w = SegmentedBagWriter(bag, segment_seconds=1e9)
    for m in raw:
        w.add_topic(m.topic, m.msgtype)
    for i, m in enumerate(raw):
        if i == 8:
            w.flush()
        w.write(m.topic, m.timestamp, m.data)
    w.close()
    seg1 = bag / "split_1.mcap"
    seg1.write_bytes(seg1.read_bytes()[:40])
    out = tmp_path / "eval"
    code = voa_main(["evaluate", str(bag), "--out", str(out), "--artifact", str(art), "--quiet"])
    err = capsys.readouterr().err
    assert code == 3
    assert f"{seg1}" in err and "byte offset" in err
    md = (out / "report.md").read_text()
    assert "Damaged bags" in md and str(seg1) in md
    # 8 messages = TruePose k0, 3 obs, TruePose k1, 3 obs: poses 0 and 1 were evaluated
    assert "| I | 2 |" in md
