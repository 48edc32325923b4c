"""Bag I/O without ROS: types, round trips, segmented bags, truncated and corrupt bags."""

from __future__ import annotations

from pathlib import Path

import pytest

from voa_core.bags import (
    BagCorruptError,
    BagReader,
    BagWriteError,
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
    # the bag stores the full name; asked by its relative name, a message comes back under it
    got = [(t, s, m.episode_id) for t, s, m in r.messages()]
    assert got == [("/voa/episode", 100 + i, f"ep-{i}") for i in range(5)]
    assert [m.topic for m in r.messages([EPISODE_TOPIC])] == [EPISODE_TOPIC] * 5
    assert not r.damage and r.custom_data() == {"k": "v"}
    assert r.topics() == {f"/{EPISODE_TOPIC}": "voa_interfaces/msg/Episode"}
    # rosbags' own reader opens it too
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as ar:
        assert ar.message_count == 5


def test_a_namespaced_recording_reads_by_the_graph_names(tmp_path: Path) -> None:
    """Two cells (namespace:=cell_a / cell_b) in one bag: each is read on its own; a reader
    that does not say which cell is refused rather than mixing the two."""
    ts = make_typestore()
    path = tmp_path / "cells"
    with BagWriter(path, "mcap", ts) as w:
        for i in range(4):
            cell = "cell_a" if i % 2 == 0 else "cell_b"
            w.write(
                f"/{cell}/{EPISODE_TOPIC}", "voa_interfaces/msg/Episode", 100 + i, _episode(ts, i)
            )
    a = BagReader(path, namespace="cell_a")
    assert [(t, m.episode_id) for t, _, m in a.messages([EPISODE_TOPIC])] == [
        (EPISODE_TOPIC, "ep-0"),
        (EPISODE_TOPIC, "ep-2"),
    ]
    assert a.has_topic(EPISODE_TOPIC)
    assert not BagReader(path, namespace="/").has_topic(EPISODE_TOPIC)
    with pytest.raises(ValueError, match="several namespaces.*/cell_a, /cell_b"):
        list(BagReader(path).messages([EPISODE_TOPIC]))
    single = tmp_path / "one_cell"
    with BagWriter(single, "mcap", ts) as w:
        w.write(f"/lab/cell_b/{EPISODE_TOPIC}", "voa_interfaces/msg/Episode", 5, _episode(ts, 7))
    # one cell only: found without being told
    assert [m.episode_id for _, _, m in BagReader(single).messages([EPISODE_TOPIC])] == ["ep-7"]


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
        assert [c.topic for c in rr.connections] == [f"/{EPISODE_TOPIC}"]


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


# --- CRCs ----------------------------------------------------------------------------------
def _mcap_crcs(f: Path) -> tuple[list[tuple[int, int, int]], tuple[int, int], tuple[int, int]]:
    """(chunk offset, declared crc, crc32 of its records) per chunk, (declared, actual) of the
    data section and of the summary, parsed here independently of voa_core.bags."""
    import zlib

    data = f.read_bytes()
    pos, chunks = 8, []
    while data[pos] != 0x0F:
        length = int.from_bytes(data[pos + 1 : pos + 9], "little")
        if data[pos] == 0x06:
            b = pos + 9
            crc = int.from_bytes(data[b + 24 : b + 28], "little")
            clen = int.from_bytes(data[b + 28 : b + 32], "little")
            assert data[b + 32 : b + 32 + clen] == b""  # uncompressed: records as they are
            rlen = int.from_bytes(data[b + 32 : b + 40], "little")
            chunks.append((pos, crc, zlib.crc32(data[b + 40 : b + 40 + rlen])))
        pos += 9 + length
    data_end = (int.from_bytes(data[pos + 9 : pos + 13], "little"), zlib.crc32(data[:pos]))
    footer = len(data) - 8 - 29
    assert data[footer] == 0x02
    start = int.from_bytes(data[footer + 9 : footer + 17], "little")
    summary = (
        int.from_bytes(data[footer + 25 : footer + 29], "little"),
        zlib.crc32(data[start : footer + 25]),
    )
    return chunks, data_end, summary


def _three_episodes(tmp_path: Path, segmented: bool) -> Path:
    ts = make_typestore()
    path = tmp_path / "b"
    if segmented:
        with SegmentedBagWriter(path, segment_seconds=100.0) as sw:
            sw.add_topic(EPISODE_TOPIC, "voa_interfaces/msg/Episode")
            for i in range(3):
                sw.write(
                    EPISODE_TOPIC,
                    10 + i,
                    ts.serialize_cdr(_episode(ts, i), "voa_interfaces/msg/Episode"),
                )
        return path / "b_0.mcap"
    with BagWriter(path, "mcap", ts) as w:
        for i in range(3):
            w.write(EPISODE_TOPIC, "voa_interfaces/msg/Episode", 10 + i, _episode(ts, i))
    return path / "b.mcap"


@pytest.mark.parametrize("segmented", [False, True])
def test_written_mcap_files_carry_every_crc_and_rosbags_reads_them(
    tmp_path: Path, segmented: bool
) -> None:
    f = _three_episodes(tmp_path, segmented)
    chunks, data_end, summary = _mcap_crcs(f)
    assert chunks and all(crc != 0 and crc == actual for _, crc, actual in chunks)
    assert data_end[0] != 0 and data_end[0] == data_end[1]
    assert summary[0] != 0 and summary[0] == summary[1]
    r = BagReader(f.parent)
    assert [m.msg.episode_id for m in r.messages()] == ["ep-0", "ep-1", "ep-2"]
    assert not r.damage
    from rosbags.rosbag2 import Reader

    with Reader(f.parent) as rr:  # the standard reader verifies the chunk CRC and reads them
        assert len(list(rr.messages())) == 3


@pytest.mark.parametrize("segmented", [False, True])
def test_a_flipped_payload_byte_is_reported_with_file_and_offset(
    tmp_path: Path, segmented: bool
) -> None:
    f = _three_episodes(tmp_path, segmented)
    data = bytearray(f.read_bytes())
    at = data.index(b"ep-1")
    data[at + 3] ^= 0x01  # "ep-1" -> "ep-0": still a well-formed message
    f.write_bytes(bytes(data))
    ((chunk, _, _),) = _mcap_crcs(f)[0]
    r = BagReader(f.parent)
    assert list(r.messages()) == []  # the chunk is skipped, never read back altered
    (d,) = r.damage
    assert d.path == f and d.offset == chunk and "CRC mismatch" in d.reason
    assert f"{f.name}: corrupt chunk" in str(d) and f"byte offset {chunk}" in str(d)
    with pytest.raises(BagCorruptError, match="CRC mismatch"):
        list(read_bag(f.parent))
    from rosbags.rosbag2 import Reader

    with Reader(f.parent) as rr, pytest.raises(Exception, match="checksum mismatch"):
        list(rr.messages())


def test_corrupt_records_outside_the_chunks_and_summary_are_reported(tmp_path: Path) -> None:
    f = _three_episodes(tmp_path, segmented=False)
    data = bytearray(f.read_bytes())
    # the library string of the header record (before the chunk): outside every chunk
    at = data.index(b"rosbags-")
    data[at] ^= 0x20
    footer = len(data) - 8 - 29
    start = int.from_bytes(data[footer + 9 : footer + 17], "little")
    data[start + 20] ^= 0xFF  # a byte of the summary section
    f.write_bytes(bytes(data))
    r = BagReader(f)
    assert [m.msg.episode_id for m in r.messages()] == ["ep-0", "ep-1", "ep-2"]
    reasons = [d.reason for d in r.damage]
    assert len(reasons) == 2, reasons
    assert "data section CRC mismatch" in reasons[0]
    assert "summary section CRC mismatch" in reasons[1] and r.damage[1].offset == start


# --- write errors --------------------------------------------------------------------------
_FULL_DISK_SCRIPT = r"""
import json, resource, signal, sys
from voa_core.bags import BagWriteError, SegmentedBagWriter, make_typestore
ts = make_typestore()
clock = [0.0]
w = SegmentedBagWriter(sys.argv[1], segment_seconds=1.0, clock=lambda: clock[0])
w.add_topic("/voa/test/blob", "std_msgs/msg/String")
# Without SIGXFSZ ignored, the kernel kills the process; ignored, write() fails with EFBIG.
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), int(sys.argv[2])))
def payload(n):
    return ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="x" * n), "std_msgs/msg/String")
accepted = 0
try:
    for i in range(100):
        clock[0] = i / 10  # 10 messages per segment
        # RLIMIT_FSIZE limits each file: the third segment's messages are larger
        w.write("/voa/test/blob", 1000 + i, payload(1000 if i < 20 else 5000))
        accepted += 1
    w.close()
    print(json.dumps({"error": None}))
except BagWriteError as exc:
    w.close()
    print(json.dumps({"error": str(exc), "lost": exc.messages_lost,
                      "written": exc.messages_written, "accepted": accepted}))
"""


def test_segmented_writer_on_a_full_disk_keeps_what_was_written(tmp_path: Path) -> None:
    import json
    import subprocess
    import sys

    bag = tmp_path / "full"
    # segments 0 and 1 (10 x 1 kB, ~13 kB) fit under the per-file limit, segment 2 (50 kB) not
    limit = 30_000
    run = subprocess.run(
        [sys.executable, "-c", _FULL_DISK_SCRIPT, str(bag), str(limit)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["error"] is not None and "File too large" in out["error"], out
    assert out["written"] == 20 and out["lost"] == 10 and out["accepted"] == 30
    assert f"{out['lost']} messages lost" in out["error"]
    assert sorted(p.name for p in bag.iterdir()) == ["full_0.mcap", "full_1.mcap", "metadata.yaml"]
    r = BagReader(bag)
    assert len(list(r.messages())) == 20 and not r.damage
    from rosbags.rosbag2 import Reader

    with Reader(bag) as rr:
        assert rr.message_count == 20 and len(list(rr.messages())) == 20


def test_segmented_writer_raises_the_failure_again_and_close_keeps_the_bag(
    tmp_path: Path,
) -> None:
    w = _segmented(tmp_path / "seg", 6)  # one segment of 4 written, 2 buffered

    def no_space(tmp: Path, buf: list) -> None:
        (tmp).mkdir()
        (tmp / f"{tmp.name}.mcap").write_bytes(b"partial")
        raise OSError(28, "No space left on device")

    w._write_segment_file = no_space  # type: ignore[method-assign]
    with pytest.raises(BagWriteError, match="2 messages lost, 4 messages written") as info:
        w.flush()
    assert info.value.messages_lost == 2 and w.failure is info.value
    assert not (tmp_path / "seg" / ".segment_tmp").exists()
    with pytest.raises(BagWriteError):
        w.write(EPISODE_TOPIC, 1, b"")
    w.close()
    r = BagReader(tmp_path / "seg")
    assert [m.msg.episode_id for m in r.messages()] == [f"ep-{i}" for i in range(4)]
    assert not r.damage
