"""A compressed MCAP chunk is inflated only up to its declared uncompressed size: a compression
bomb (a few KiB of zstd that inflate to tens of MiB) is reported as damage after size + 1 bytes,
not inflated in full first and compared afterwards."""

from __future__ import annotations

import sys
import tracemalloc
import zlib
from pathlib import Path

import lz4.frame
import pytest

from voa_core.bags import MAX_CHUNK_BYTES, BagReader, BagWriter, make_typestore
from voa_core.names import EPISODE_TOPIC

if sys.version_info >= (3, 14):  # pragma: no cover
    from compression import zstd
else:
    from backports import zstd

#: What the bomb inflates to (bytes): large enough that inflating it shows in the peak memory.
BOMB_BYTES = 64 * 1024 * 1024
#: Peak memory (bytes) the reader may use on that bomb: far below BOMB_BYTES.
PEAK_LIMIT = 8 * 1024 * 1024


def _bag(tmp_path: Path) -> Path:
    ts = make_typestore()
    T = ts.types
    path = tmp_path / "b"
    with BagWriter(path, "mcap", ts) as w:
        for i in range(3):
            ep = T["voa_interfaces/msg/Episode"](
                header=T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="world"
                ),
                episode_id=f"ep-{i}",
                object_id="mug",
                drop_point=T["geometry_msgs/msg/Point"](x=0.5, y=0.0, z=0.0),
                drop_height=0.2,
                seed=i,
            )
            w.write(EPISODE_TOPIC, "voa_interfaces/msg/Episode", 10 + i, ep)
    return path / "b.mcap"


def _rewrite_chunk(f: Path, compression: str, make_records, declared_size=None) -> None:
    """Replace the file's first chunk by one with ``compression`` and the records that
    ``make_records(records)`` returns (compressed bytes), declaring ``declared_size`` (default:
    the true size). The data-section CRC is set to 0 (not computed): the record lengths change."""
    data = bytearray(f.read_bytes())
    hdr_len = int.from_bytes(data[9:17], "little")
    chunk = 8 + 9 + hdr_len
    assert data[chunk] == 0x06
    length = int.from_bytes(data[chunk + 1 : chunk + 9], "little")
    body = bytes(data[chunk + 9 : chunk + 9 + length])
    clen = int.from_bytes(body[28:32], "little")
    assert body[32 : 32 + clen] == b""  # written uncompressed
    rlen = int.from_bytes(body[32 + clen : 40 + clen], "little")
    records = body[40 + clen : 40 + clen + rlen]
    packed = make_records(records)
    size = len(records) if declared_size is None else declared_size
    name = compression.encode()
    new_body = (
        body[:16]
        + size.to_bytes(8, "little")
        + zlib.crc32(records).to_bytes(4, "little")
        + len(name).to_bytes(4, "little")
        + name
        + len(packed).to_bytes(8, "little")
        + packed
    )
    record = bytes([0x06]) + len(new_body).to_bytes(8, "little") + new_body
    data[chunk : chunk + 9 + length] = record
    end = data.rindex(bytes([0x0F]) + (4).to_bytes(8, "little"))  # the data-end record
    data[end + 9 : end + 13] = (0).to_bytes(4, "little")
    f.write_bytes(bytes(data))


def _chunk_damage(r: BagReader) -> list[str]:
    return [d.reason for d in r.damage if "chunk" in d.reason]


@pytest.mark.parametrize(
    ("compression", "compress"),
    [("zstd", zstd.compress), ("lz4", lz4.frame.compress)],
)
def test_a_compressed_chunk_bomb_is_damage_without_inflating_it(tmp_path, compression, compress):
    f = _bag(tmp_path)
    _rewrite_chunk(f, compression, lambda rec: compress(rec + bytes(BOMB_BYTES)))
    assert f.stat().st_size < 1024 * 1024  # a small file
    tracemalloc.start()
    try:
        r = BagReader(f.parent)
        got = list(r.messages())
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < PEAK_LIMIT, f"peak {peak / 2**20:.1f} MiB while reading a bomb"
    assert got == []
    (reason,) = _chunk_damage(r)
    assert "inflate past the declared uncompressed size" in reason


@pytest.mark.parametrize(
    ("compression", "compress"),
    [
        ("zstd", zstd.compress),
        ("lz4", lz4.frame.compress),
        ("zstd", lambda rec: zstd.compress(rec[:50]) + zstd.compress(rec[50:])),  # two frames
    ],
    ids=["zstd", "lz4", "zstd-two-frames"],
)
def test_an_honest_compressed_chunk_still_reads(tmp_path, compression, compress):
    f = _bag(tmp_path)
    _rewrite_chunk(f, compression, compress)
    r = BagReader(f.parent)
    assert [m.msg.episode_id for m in r.messages()] == ["ep-0", "ep-1", "ep-2"]
    assert _chunk_damage(r) == []


def test_a_truncated_frame_and_an_oversized_declaration_are_damage(tmp_path):
    f = _bag(tmp_path)
    _rewrite_chunk(f, "zstd", lambda rec: zstd.compress(rec)[:-4])
    r = BagReader(f.parent)
    assert list(r.messages()) == []
    assert "truncated zstd frame" in _chunk_damage(r)[0]
    g = _bag(tmp_path / "big")
    _rewrite_chunk(g, "zstd", zstd.compress, declared_size=MAX_CHUNK_BYTES + 1)
    r = BagReader(g.parent)
    assert list(r.messages()) == []
    assert "exceeds the" in _chunk_damage(r)[0]
