"""LDS-01 protocol: encoding, parsing, rejects, resynchronisation, assembly (no serial port)."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from voa_drivers.lds01.protocol import (
    PACKET_LEN,
    SYNC_BYTE,
    LdsPacketParser,
    RejectReason,
    RevolutionAssembler,
    encode_packet,
    lds_checksum,
    packets_for_revolution,
)

RNG_SEED = 20261213
BYTE_TIME = 10.0 / 230400.0


def _rev_ranges(seed: int = RNG_SEED) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 4000, 360).astype(np.uint16)


def _parse_all(data: bytes, **kw) -> tuple[list, LdsPacketParser]:
    parser = LdsPacketParser(**kw)
    return parser.feed(data) + parser.flush(), parser


# --- encoding -----------------------------------------------------------------------------------
def test_encode_layout_is_little_endian_and_42_bytes() -> None:
    pkt = encode_packet(7, 301.5, [1, 2, 3, 0x1234, 5, 6], [10, 20, 30, 40, 50, 0xABCD])
    assert len(pkt) == PACKET_LEN
    assert pkt[0] == 0xFA and pkt[1] == 0xA7
    assert struct.unpack_from("<H", pkt, 2)[0] == 3015
    # reading 3: intensity at 4 + 3*6, range at 6 + 3*6
    assert struct.unpack_from("<HHH", pkt, 4 + 3 * 6) == (40, 0x1234, 0)
    assert struct.unpack_from("<H", pkt, 4 + 5 * 6)[0] == 0xABCD
    assert struct.unpack_from("<H", pkt, 40)[0] == lds_checksum(pkt[:40])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"index": 60}, "index"),
        ({"index": -1}, "index"),
        ({"rpm": -1.0}, "rpm"),
        ({"rpm": float("nan")}, "rpm"),
        ({"ranges_mm": [1, 2, 3]}, "shape"),
        ({"ranges_mm": [1, 2, 3, 4, 5, 70000]}, "65535"),
        ({"ranges_mm": [1, 2, 3, 4, 5, 1.5]}, "integers"),
        ({"intensities": [-1, 0, 0, 0, 0, 0]}, "65535"),
        ({"checksum": 0x10000}, "checksum"),
    ],
)
def test_encode_rejects_bad_input(kwargs: dict, match: str) -> None:
    args = {"index": 0, "rpm": 300.0, "ranges_mm": [0] * 6} | kwargs
    with pytest.raises(ValueError, match=match):
        encode_packet(**args)


def test_checksum_known_value_and_length_check() -> None:
    # 20 words all 1: chk32 = 2**20 - 1 -> (0x7FFF + 0x1F) & 0x7FFF = 0x1E
    assert lds_checksum(b"\x01\x00" * 20) == 0x1E
    assert lds_checksum(bytes(40)) == 0
    with pytest.raises(ValueError, match="40 bytes"):
        lds_checksum(bytes(41))


# --- parsing ------------------------------------------------------------------------------------
def test_roundtrip_full_revolution_any_chunking() -> None:
    ranges = _rev_ranges()
    inten = np.arange(360, dtype=np.uint16) * 3
    data = packets_for_revolution(299.0, ranges, inten)
    rng = np.random.default_rng(RNG_SEED)
    cuts = np.sort(rng.choice(np.arange(1, len(data)), 40, replace=False))
    parser = LdsPacketParser()
    packets = []
    for chunk in np.split(np.frombuffer(data, np.uint8), cuts):
        packets += parser.feed(chunk.tobytes())
    assert len(packets) == 59  # the last waits for the next packet's sync byte
    packets += parser.flush()
    assert [p.index for p in packets] == list(range(60))
    got = np.concatenate([p.ranges_mm for p in packets])
    np.testing.assert_array_equal(got, ranges)
    np.testing.assert_array_equal(np.concatenate([p.intensities for p in packets]), inten)
    assert all(p.rpm == pytest.approx(299.0) for p in packets)
    assert parser.packets_ok == 60
    assert sum(parser.rejects.values()) == 0


def test_garbage_before_and_between_packets_is_skipped_and_counted() -> None:
    a = encode_packet(0, 300, [100] * 6)
    b = encode_packet(1, 300, [200] * 6)
    packets, parser = _parse_all(b"\x00\x11\x22" + a + b"\x33\x44" + b)
    assert [p.index for p in packets] == [0, 1]  # no packet can start inside a: kept
    assert parser.rejects[RejectReason.NO_FOLLOWING_SYNC] == 0
    assert parser.rejects[RejectReason.GARBAGE] == 5
    packets, parser = _parse_all(b"\x00\x11\x22" + a + b)
    assert [p.index for p in packets] == [0, 1]
    assert parser.rejects[RejectReason.GARBAGE] == 3


@pytest.mark.parametrize("cut", [2, 3, 10, 25, 40, 41])
def test_truncated_packet_loses_only_itself(cut: int) -> None:
    pk = [encode_packet(k, 300, [1000 + k] * 6) for k in range(5)]
    stream = pk[0] + pk[1][:cut] + pk[2] + pk[3] + pk[4]
    packets, parser = _parse_all(stream)
    assert [p.index for p in packets] == [0, 2, 3, 4]
    # one rejected candidate: no following sync, or (cut <= 3) an rpm read from packet 2's sync
    rejected = {r: n for r, n in parser.rejects.items() if n and r is not RejectReason.GARBAGE}
    assert sum(rejected.values()) == 1
    assert set(rejected) <= {RejectReason.NO_FOLLOWING_SYNC, RejectReason.RPM_OUT_OF_RANGE}


def test_truncated_packet_then_garbage_is_indistinguishable_without_checksum() -> None:
    pk = [encode_packet(k, 300, [1000 + k] * 6) for k in range(3)]
    stream = pk[0] + pk[1][:20] + bytes(range(30)) + pk[2]
    packets, _ = _parse_all(stream)
    assert [p.index for p in packets] == [0, 1, 2]  # packet 1 carries garbage ranges
    packets, parser = _parse_all(stream, checksum=True)
    assert [p.index for p in packets] == [0, 2]
    assert parser.rejects[RejectReason.CHECKSUM] == 1


def test_wrong_index_zero_rpm_and_implausible_rpm_are_rejected_by_reason() -> None:
    good = [encode_packet(k, 300, [500] * 6) for k in range(4)]
    bad_index = bytearray(encode_packet(2, 300, [500] * 6))
    bad_index[1] = 0xDC  # one past the last valid index 0xDB
    zero_rpm = encode_packet(2, 0.0, [500] * 6)
    fast = encode_packet(2, 900.0, [500] * 6)
    stream = good[0] + good[1] + bytes(bad_index) + zero_rpm + fast + good[2] + good[3]
    packets, parser = _parse_all(stream)
    assert [p.index for p in packets] == [0, 1, 2, 3]
    assert parser.rejects[RejectReason.BAD_INDEX] == 1
    assert parser.rejects[RejectReason.MOTOR_STOPPED] == 1
    assert parser.rejects[RejectReason.RPM_OUT_OF_RANGE] == 1


def test_rpm_range_is_configurable() -> None:
    slow = encode_packet(0, 60.0, [1] * 6)
    assert _parse_all(slow)[0] == []
    assert len(_parse_all(slow, rpm_range=(30.0, 100.0))[0]) == 1
    with pytest.raises(ValueError, match="rpm_range"):
        LdsPacketParser(rpm_range=(0.0, 10.0))
    with pytest.raises(ValueError, match="rpm_range"):
        LdsPacketParser(rpm_range=(200.0, 100.0))


def test_checksum_option_rejects_corrupted_data_that_structure_cannot_see() -> None:
    good = [encode_packet(k, 300, [700 + k] * 6) for k in range(3)]
    corrupted = bytearray(good[1])
    corrupted[10] ^= 0x01  # a flipped bit in a range: structurally still a packet
    stream = good[0] + bytes(corrupted) + good[2]
    off, parser_off = _parse_all(stream)
    assert [p.index for p in off] == [0, 1, 2]
    assert parser_off.rejects[RejectReason.CHECKSUM] == 0
    on, parser_on = _parse_all(stream, checksum=True)
    assert [p.index for p in on] == [0, 2]
    assert parser_on.rejects[RejectReason.CHECKSUM] == 1
    # With the checksum on, a packet is emitted without waiting for its successor.
    parser = LdsPacketParser(checksum=True)
    assert len(parser.feed(good[0])) == 1


def test_checksum_mode_rejects_device_bytes_with_another_checksum() -> None:
    pkt = encode_packet(0, 300, [1] * 6, checksum=0x1234)
    assert len(_parse_all(pkt)[0]) == 1
    assert _parse_all(pkt, checksum=True)[0] == []


def test_timestamps_estimate_from_chunk_arrival() -> None:
    a = encode_packet(0, 300, [1] * 6)
    b = encode_packet(1, 300, [1] * 6)
    parser = LdsPacketParser(byte_time_s=BYTE_TIME)
    (pa,) = parser.feed(a + b[:10], t_rx=50.0)
    assert pa.t_end == pytest.approx(50.0 - 10 * BYTE_TIME)
    assert parser.feed(b[10:], t_rx=60.0) == []
    (pb,) = parser.flush()
    assert pb.t_end == pytest.approx(60.0)  # its last byte came with the chunk at t = 60
    # a packet emitted only when its successor's sync arrives keeps its own chunk's time
    c = encode_packet(2, 300, [1] * 6)
    assert parser.feed(c, t_rx=70.0) == []
    (pc,) = parser.feed(b"\xfa", t_rx=75.0)
    assert pc.t_end == pytest.approx(70.0)
    assert parser.feed(b"", t_rx=80.0) == []


def test_reset_drops_partial_bytes() -> None:
    parser = LdsPacketParser()
    parser.feed(encode_packet(0, 300, [1] * 6)[:30])
    assert parser.buffered == 30
    parser.reset()
    assert parser.buffered == 0
    assert parser.flush() == []


# --- hypothesis fuzzing -------------------------------------------------------------------------
@settings(
    max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    data=st.binary(max_size=1500),
    cuts=st.lists(st.integers(0, 1500), max_size=10),
    checksum=st.booleans(),
)
def test_fuzz_parser_never_raises_and_accounts_for_every_byte(
    data: bytes, cuts: list[int], checksum: bool
) -> None:
    parser = LdsPacketParser(checksum=checksum)
    bounds = sorted({0, len(data), *[min(c, len(data)) for c in cuts]})
    packets = []
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        packets += parser.feed(data[lo:hi])
    packets += parser.flush()
    for p in packets:
        assert 0 <= p.index < 60
        assert p.ranges_mm.shape == (6,) and p.ranges_mm.dtype == np.uint16
    # every byte is either in an accepted packet, counted as rejected, or still buffered
    # (non-garbage rejects skip exactly one byte each)
    accounted = 42 * len(packets) + sum(parser.rejects.values()) + parser.buffered
    assert accounted == len(data)


def _no_fa(strategy: st.SearchStrategy[int]) -> st.SearchStrategy[int]:
    return strategy.filter(lambda v: SYNC_BYTE not in v.to_bytes(2, "little"))


_NO_FA_U16 = _no_fa(st.integers(0, 0xFFFF))


@st.composite
def _good_packet(draw: st.DrawFn) -> bytes:
    index = draw(st.integers(0, 59))
    raw_speed = draw(_no_fa(st.integers(1500, 4500)))
    ranges = draw(st.lists(_NO_FA_U16, min_size=6, max_size=6))
    inten = draw(st.lists(_NO_FA_U16, min_size=6, max_size=6))
    return encode_packet(index, raw_speed / 10.0, ranges, inten, checksum=0)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    garbage=st.binary(max_size=200),
    good=st.lists(_good_packet(), min_size=1, max_size=5),
    split=st.integers(0, 400),
)
def test_fuzz_resync_any_garbage_then_k_good_packets_yields_them(
    garbage: bytes, good: list[bytes], split: int
) -> None:
    """After any garbage prefix, k good packets (no 0xFA byte except their sync) all come out.

    With the look-ahead rule no candidate that starts in the garbage and overlaps the good
    packets can be accepted (its successor position would have to hold a sync byte, and inside
    the good packets only their own first bytes are 0xFA), so there is no "k - 1" case: all k
    packets are recovered, possibly preceded by garbage windows that look exactly like packets.
    """
    stream = garbage + b"".join(good)
    split = min(split, len(stream))
    parser = LdsPacketParser()
    packets = parser.feed(stream[:split]) + parser.feed(stream[split:]) + parser.flush()
    k = len(good)
    assert len(packets) >= k
    recovered = [
        encode_packet(p.index, p.rpm, p.ranges_mm, p.intensities, checksum=p.checksum)
        for p in packets[-k:]
    ]
    assert recovered == good
    assert len(packets) - k <= len(garbage) // PACKET_LEN


# --- revolution assembly ------------------------------------------------------------------------
def _packets(rpm: float = 300.0, ranges: np.ndarray | None = None, t_rx: float | None = None):
    data = packets_for_revolution(rpm, _rev_ranges() if ranges is None else ranges)
    parser = LdsPacketParser(byte_time_s=BYTE_TIME)
    return parser.feed(data, t_rx=t_rx) + parser.flush()


def test_assembler_complete_revolution_and_first_beam_time() -> None:
    asm = RevolutionAssembler(byte_time_s=BYTE_TIME)
    packets = _packets(rpm=300.0, t_rx=10.0)
    revs = [r for r in map(asm.add, packets) if r is not None]
    assert len(revs) == 1 and revs[0].complete and revs[0].received.all()
    np.testing.assert_array_equal(revs[0].ranges_mm, _rev_ranges())
    assert revs[0].rpm == pytest.approx(300.0)
    # packet 0 ends 59*42 bytes before the chunk end; its 6th beam precedes its bytes
    beam_dt = 60.0 / (300.0 * 360)
    expect = 10.0 - 59 * 42 * BYTE_TIME - 42 * BYTE_TIME - 5 * beam_dt
    assert revs[0].first_beam_time == pytest.approx(expect)
    assert asm.counts.complete == 1


def test_assembler_incomplete_within_tolerance_marks_missing_beams() -> None:
    asm = RevolutionAssembler(max_missing_packets=2)
    packets = [p for p in _packets() if p.index not in (10, 59)]
    packets2 = _packets()
    revs = [r for r in map(asm.add, packets + packets2) if r is not None]
    assert len(revs) == 2
    first = revs[0]
    assert first.packets_received == 58 and not first.complete
    missing = ~first.received
    assert missing.sum() == 12
    assert missing[60:66].all() and missing[354:360].all()
    assert asm.counts.incomplete_emitted == 1 and asm.counts.complete == 1


def test_assembler_drops_revolutions_missing_too_much_and_duplicates() -> None:
    asm = RevolutionAssembler(max_missing_packets=0)
    packets = _packets()
    short = [p for p in packets if p.index != 30]
    revs = [r for r in map(asm.add, short + [packets[0], packets[0]] + packets[1:]) if r]
    assert len(revs) == 1 and revs[0].complete
    assert asm.counts.dropped == 1
    assert asm.counts.duplicate_packets == 1
    asm.add(packets[0])
    asm.reset()
    assert asm.counts.dropped == 2
    with pytest.raises(ValueError, match="max_missing_packets"):
        RevolutionAssembler(max_missing_packets=59)


def test_assembler_packet_59_after_wrap_does_not_emit_twice() -> None:
    asm = RevolutionAssembler(max_missing_packets=58)
    packets = _packets()
    out = [asm.add(p) for p in packets[:30]]  # 0..29
    assert all(r is None for r in out)
    r = asm.add(packets[59])  # 59 after 29 is not a wrap: finishes 0..29 + 59
    assert r is not None and r.packets_received == 31
    r = asm.add(packets[5])
    assert r is None
