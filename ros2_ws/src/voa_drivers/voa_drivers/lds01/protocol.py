"""LDS-01 (ROBOTIS / Hitachi-LG HLS-LFCD2) wire protocol: packet encoding, parsing, assembly.

Wire format (``HARDWARE.md``; the official ``hls_lfcd_lds_driver`` reads the same layout)::

    byte  0      0xFA                          sync byte
    byte  1      0xA0 + n, n = 0..59           packet index, packet n covers beams 6n..6n+5
    bytes 2-3    uint16 LE                     motor speed, raw / 10 = rpm
    bytes 4-39   6 x (uint16 LE intensity, uint16 LE range [mm], 2 reserved bytes)
    bytes 40-41  uint16 LE                     checksum (algorithm not settled, see below)

One revolution is 60 packets (2520 bytes), 360 beams at 1 degree.

Checksum
--------
The official driver never checks the checksum and community libraries disagree, so
:class:`LdsPacketParser` validates structure only by default (sync byte, index range, length,
plausible rpm, and the look-ahead rule below). ``checksum=True`` enables :func:`lds_checksum`,
the algorithm commonly documented for this family of lidars (the Neato XV-11 scheme, which
community HLS-LFCD2 drivers reuse, marked experimental there): the first 40 bytes as 20
little-endian uint16 words, ``chk32 = (chk32 << 1) + word`` in 32-bit unsigned arithmetic, then
``((chk32 & 0x7FFF) + (chk32 >> 15)) & 0x7FFF``. **This is unverified against a real LDS-01**;
:func:`encode_packet` writes the same checksum, so the option is self-consistent with our own
simulator and tests, nothing more. Turn it on only after checking captured device bytes.

Resynchronisation
-----------------
The parser looks for ``0xFA`` followed by a valid index byte and accepts a 42-byte candidate
only if it passes the structural checks and, with the checksum off, one of

* the byte after it is again a sync byte (the device streams packets back to back; the index
  byte after that need not be valid, so a packet followed by a corrupted one is kept), or
* no other packet can start inside it: its bytes 1..41 hold no sync byte followed by a valid
  index byte (so a packet followed by garbage is kept too).

A truncated packet followed by a real packet fails both (the real packet's sync pair lies inside
the 42-byte window and the byte after the window is inside the real packet), so the parser
restarts one byte after the rejected sync byte and finds the real packet: it resynchronises
within one packet length. A truncated packet followed by garbage without a sync pair cannot be
told from a packet without the checksum and is accepted (as the official driver would). The
price of the look-ahead is that the newest packet is only emitted once the next byte arrived
(about one packet time later, ~3 ms at 300 rpm); :meth:`LdsPacketParser.flush` emits a pending
final packet at the end of a stream (the driver calls it when the stream pauses).
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BEAMS_PER_REVOLUTION",
    "DEFAULT_RPM_RANGE",
    "INDEX_BASE",
    "PACKETS_PER_REVOLUTION",
    "PACKET_LEN",
    "READINGS_PER_PACKET",
    "SYNC_BYTE",
    "LdsPacket",
    "LdsPacketParser",
    "RejectReason",
    "Revolution",
    "RevolutionAssembler",
    "encode_packet",
    "lds_checksum",
    "packets_for_revolution",
]

# --- packet constants -------------------------------------------------------------------------
SYNC_BYTE = 0xFA
INDEX_BASE = 0xA0
PACKETS_PER_REVOLUTION = 60
INDEX_LAST = INDEX_BASE + PACKETS_PER_REVOLUTION - 1  # 0xDB
READINGS_PER_PACKET = 6
BEAMS_PER_REVOLUTION = PACKETS_PER_REVOLUTION * READINGS_PER_PACKET  # 360
PACKET_LEN = 42
CHECKSUM_OFFSET = 40
RPM_SCALE = 10.0  # raw speed / 10 = rpm
DEFAULT_RPM_RANGE = (150.0, 450.0)  # nominal 300 rpm; 0 rpm is reported as MOTOR_STOPPED

# Explicit little-endian layouts.
HEADER_FORMAT = struct.Struct("<BBH")  # sync, index, raw speed
READING_FORMAT = struct.Struct("<HHH")  # intensity, range [mm], reserved
CHECKSUM_FORMAT = struct.Struct("<H")
PACKET_FORMAT = struct.Struct("<BBH" + "HHH" * READINGS_PER_PACKET + "H")
WORDS_FORMAT = struct.Struct("<" + "H" * (CHECKSUM_OFFSET // 2))
assert PACKET_FORMAT.size == PACKET_LEN
_READINGS_DTYPE = np.dtype([("intensity", "<u2"), ("range_mm", "<u2"), ("reserved", "<u2")])


class RejectReason(enum.Enum):
    """Why the parser discarded bytes (keys of :attr:`LdsPacketParser.rejects`)."""

    GARBAGE = "garbage"
    """Bytes skipped while hunting for a sync byte (counted per byte)."""
    BAD_INDEX = "bad_index"
    """A sync byte followed by an index byte outside 0xA0..0xDB."""
    MOTOR_STOPPED = "motor_stopped"
    """A structurally valid packet reporting 0 rpm."""
    RPM_OUT_OF_RANGE = "rpm_out_of_range"
    """A packet whose rpm is nonzero but outside the plausible range."""
    CHECKSUM = "checksum"
    """The optional checksum did not match."""
    NO_FOLLOWING_SYNC = "no_following_sync"
    """Not followed by a sync byte and another packet starts inside it (truncated packet)."""


@dataclass(frozen=True)
class LdsPacket:
    """One decoded 42-byte packet.

    Attributes
    ----------
    index : int
        Packet number n in 0..59 (the wire byte minus 0xA0); covers beams 6n..6n+5.
    raw_speed : int
        Speed field as sent (uint16); rpm = raw_speed / 10.
    ranges_mm : numpy.ndarray
        (6,) uint16, range in millimetres; 0 means the device had no valid return.
    intensities : numpy.ndarray
        (6,) uint16, return intensity (device units).
    checksum : int
        The checksum field as sent (not necessarily verified).
    t_end : float or None
        Estimated time [s, same clock as passed to :meth:`LdsPacketParser.feed`] at which the
        packet's last byte arrived, or None when no time was given.
    """

    index: int
    raw_speed: int
    ranges_mm: NDArray[np.uint16]
    intensities: NDArray[np.uint16]
    checksum: int
    t_end: float | None = None

    @property
    def rpm(self) -> float:
        """Motor speed [revolutions per minute]."""
        return self.raw_speed / RPM_SCALE


def lds_checksum(packet_head: bytes | bytearray | memoryview) -> int:
    """Compute the commonly documented (XV-11 style) checksum. **Unverified for the LDS-01.**

    Parameters
    ----------
    packet_head : bytes-like
        The first 40 bytes of a packet (everything before the checksum field).

    Returns
    -------
    int
        15-bit checksum in 0..0x7FFF.

    Raises
    ------
    ValueError
        If ``packet_head`` is not exactly 40 bytes.
    """
    if len(packet_head) != CHECKSUM_OFFSET:
        raise ValueError(f"checksum covers {CHECKSUM_OFFSET} bytes, got {len(packet_head)}")
    chk32 = 0
    for word in WORDS_FORMAT.unpack(bytes(packet_head)):
        chk32 = ((chk32 << 1) + word) & 0xFFFFFFFF  # uint32 arithmetic as in the C drivers
    return ((chk32 & 0x7FFF) + (chk32 >> 15)) & 0x7FFF


def encode_packet(
    index: int,
    rpm: float,
    ranges_mm: ArrayLike,
    intensities: ArrayLike | None = None,
    *,
    checksum: int | None = None,
) -> bytes:
    """Encode one LDS-01 packet (for tests, fakes and the simulator).

    Parameters
    ----------
    index : int
        Packet number 0..59 (written as 0xA0 + index).
    rpm : float
        Motor speed [rpm], 0 <= rpm <= 6553.5; written as round(rpm * 10).
    ranges_mm : array_like
        (6,) ranges in millimetres, integers in 0..65535 (0 = no return).
    intensities : array_like, optional
        (6,) intensities in 0..65535; zeros when omitted.
    checksum : int, optional
        Value for the checksum field; default :func:`lds_checksum` of the first 40 bytes.

    Returns
    -------
    bytes
        The 42-byte packet.

    Raises
    ------
    ValueError
        On an index, rpm, shape or value out of range.
    """
    if not 0 <= int(index) < PACKETS_PER_REVOLUTION or int(index) != index:
        raise ValueError(f"packet index must be an integer in 0..59, got {index!r}")
    if not (np.isfinite(rpm) and 0 <= round(float(rpm) * RPM_SCALE) <= 0xFFFF):
        raise ValueError(f"rpm must be finite and in 0..6553.5, got {rpm!r}")
    raw_speed = round(float(rpm) * RPM_SCALE)
    ranges = _as_u16_readings(ranges_mm, "ranges_mm")
    inten = (
        np.zeros(READINGS_PER_PACKET, dtype=np.uint16)
        if intensities is None
        else _as_u16_readings(intensities, "intensities")
    )
    fields: list[int] = [SYNC_BYTE, INDEX_BASE + int(index), raw_speed]
    for i in range(READINGS_PER_PACKET):
        fields.extend((int(inten[i]), int(ranges[i]), 0))
    fields.append(0)
    buf = bytearray(PACKET_FORMAT.pack(*fields))
    value = lds_checksum(buf[:CHECKSUM_OFFSET]) if checksum is None else int(checksum)
    if not 0 <= value <= 0xFFFF:
        raise ValueError(f"checksum must be in 0..65535, got {checksum!r}")
    CHECKSUM_FORMAT.pack_into(buf, CHECKSUM_OFFSET, value)
    return bytes(buf)


def _as_u16_readings(values: ArrayLike, name: str) -> NDArray[np.uint16]:
    arr = np.asarray(values)
    if arr.shape != (READINGS_PER_PACKET,):
        raise ValueError(f"{name} must have shape (6,), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > 0xFFFF):
        raise ValueError(f"{name} must be integers in 0..65535, got {arr.tolist()}")
    if np.any(np.asarray(arr, dtype=np.float64) != np.round(arr)):
        raise ValueError(f"{name} must be integers, got {arr.tolist()}")
    return arr.astype(np.uint16)


def _valid_index_byte(b: int) -> bool:
    return INDEX_BASE <= b <= INDEX_LAST


class LdsPacketParser:
    """Incremental, resynchronising LDS-01 packet parser.

    Parameters
    ----------
    checksum : bool
        Verify :func:`lds_checksum` (unverified algorithm, off by default). When on, a packet that
        passes the checksum is accepted without waiting for the next packet's sync bytes.
    rpm_range : (float, float)
        Plausible motor speed [rpm], inclusive. 0 rpm is always rejected as
        :attr:`RejectReason.MOTOR_STOPPED`.
    byte_time_s : float
        Transmission time of one byte [s] (10 bits at 230400 baud by default), used to estimate
        :attr:`LdsPacket.t_end` from the arrival time of a chunk.

    Attributes
    ----------
    rejects : dict[RejectReason, int]
        Rejections by reason (GARBAGE counts bytes, the others count candidate packets).
    packets_ok : int
        Packets accepted so far.
    """

    def __init__(
        self,
        *,
        checksum: bool = False,
        rpm_range: tuple[float, float] = DEFAULT_RPM_RANGE,
        byte_time_s: float = 10.0 / 230400.0,
    ) -> None:
        lo, hi = (float(rpm_range[0]), float(rpm_range[1]))
        if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo <= hi):
            raise ValueError(f"rpm_range must satisfy 0 < min <= max, got {rpm_range!r}")
        if not byte_time_s >= 0.0:
            raise ValueError(f"byte_time_s must be >= 0, got {byte_time_s!r}")
        self.checksum = bool(checksum)
        self.rpm_range = (lo, hi)
        self.byte_time_s = float(byte_time_s)
        self._buf = bytearray()
        # (end offset in _buf, arrival time) of each chunk with bytes still buffered
        self._chunks: list[tuple[int, float | None]] = []
        self.rejects: dict[RejectReason, int] = {r: 0 for r in RejectReason}
        self.packets_ok = 0

    @property
    def buffered(self) -> int:
        """Number of bytes held back waiting for more input."""
        return len(self._buf)

    def reset(self) -> None:
        """Drop buffered bytes (e.g. after the port was reopened); counters are kept."""
        self._buf.clear()
        self._chunks.clear()

    def feed(
        self, data: bytes | bytearray | memoryview, t_rx: float | None = None
    ) -> list[LdsPacket]:
        """Consume a chunk of bytes and return the packets it completed.

        Parameters
        ----------
        data : bytes-like
            Bytes as read from the port (any length, any alignment).
        t_rx : float, optional
            Arrival time [s] of the last byte of ``data``; each packet's
            :attr:`LdsPacket.t_end` is estimated from the time of the chunk holding its last
            byte, assuming back-to-back bytes at ``byte_time_s`` within a chunk.

        Returns
        -------
        list of LdsPacket
            Accepted packets in stream order (possibly empty).
        """
        if len(data) == 0:
            return []
        self._buf.extend(data)
        self._chunks.append((len(self._buf), t_rx))
        return self._parse(final=False)

    def flush(self) -> list[LdsPacket]:
        """Emit a final packet that only waits for its successor's sync byte.

        Call at the end of a stream (or after a pause in the stream). Bytes that cannot form a
        packet stay buffered.
        """
        return self._parse(final=True)

    def _time_of(self, end: int) -> float | None:
        """Estimated arrival time of the byte just before buffer offset ``end``."""
        for off, t in self._chunks:
            if off >= end:
                return None if t is None else t - (off - end) * self.byte_time_s
        return None

    def _parse(self, *, final: bool) -> list[LdsPacket]:
        buf = self._buf
        out: list[LdsPacket] = []
        pos = 0
        n = len(buf)
        need = PACKET_LEN if self.checksum else PACKET_LEN + 1
        while True:
            sync = buf.find(SYNC_BYTE, pos)
            if sync < 0:
                self.rejects[RejectReason.GARBAGE] += n - pos
                pos = n
                break
            self.rejects[RejectReason.GARBAGE] += sync - pos
            pos = sync
            if n - pos < 2:
                break
            if not _valid_index_byte(buf[pos + 1]):
                self.rejects[RejectReason.BAD_INDEX] += 1
                pos += 1
                continue
            avail = n - pos
            if avail < PACKET_LEN or (avail < need and not final):
                break
            reason = self._check(buf, pos, lookahead=avail > PACKET_LEN)
            if reason is not None:
                self.rejects[reason] += 1
                pos += 1
                continue
            end = pos + PACKET_LEN
            out.append(self._decode(buf, pos, self._time_of(end)))
            self.packets_ok += 1
            pos = end
        del buf[:pos]
        self._chunks = [(off - pos, t) for off, t in self._chunks if off > pos]
        return out

    def _check(self, buf: bytearray, pos: int, *, lookahead: bool) -> RejectReason | None:
        _, _, raw_speed = HEADER_FORMAT.unpack_from(buf, pos)
        rpm = raw_speed / RPM_SCALE
        if raw_speed == 0:
            return RejectReason.MOTOR_STOPPED
        if not self.rpm_range[0] <= rpm <= self.rpm_range[1]:
            return RejectReason.RPM_OUT_OF_RANGE
        if self.checksum:
            (sent,) = CHECKSUM_FORMAT.unpack_from(buf, pos + CHECKSUM_OFFSET)
            if lds_checksum(buf[pos : pos + CHECKSUM_OFFSET]) != sent:
                return RejectReason.CHECKSUM
            return None
        if lookahead and buf[pos + PACKET_LEN] != SYNC_BYTE:
            # Not followed by a packet: accept only if no packet can start inside this one.
            end = pos + PACKET_LEN
            inner = buf.find(SYNC_BYTE, pos + 1, end)
            while inner >= 0:
                if _valid_index_byte(buf[inner + 1]):
                    return RejectReason.NO_FOLLOWING_SYNC
                inner = buf.find(SYNC_BYTE, inner + 1, end)
        return None

    @staticmethod
    def _decode(buf: bytearray, pos: int, t_end: float | None) -> LdsPacket:
        _, index_byte, raw_speed = HEADER_FORMAT.unpack_from(buf, pos)
        readings = np.frombuffer(bytes(buf[pos + 4 : pos + CHECKSUM_OFFSET]), dtype=_READINGS_DTYPE)
        (checksum,) = CHECKSUM_FORMAT.unpack_from(buf, pos + CHECKSUM_OFFSET)
        return LdsPacket(
            index=index_byte - INDEX_BASE,
            raw_speed=raw_speed,
            ranges_mm=readings["range_mm"].astype(np.uint16),
            intensities=readings["intensity"].astype(np.uint16),
            checksum=checksum,
            t_end=t_end,
        )


@dataclass(frozen=True)
class Revolution:
    """One assembled revolution in device beam order (beam i = packet i // 6, reading i % 6).

    Attributes
    ----------
    ranges_mm : numpy.ndarray
        (360,) uint16, range [mm] per device beam; 0 where the device had no return or the
        packet is missing (see ``received``).
    intensities : numpy.ndarray
        (360,) uint16 per device beam.
    received : numpy.ndarray
        (360,) bool, True where the beam's packet was received.
    rpm : float
        Mean motor speed over the received packets [rpm].
    packets_received : int
        Number of distinct packets (0..60) in this revolution.
    first_beam_time : float or None
        Estimated time [s] at which device beam 0 was measured, or None without timestamps.
    """

    ranges_mm: NDArray[np.uint16]
    intensities: NDArray[np.uint16]
    received: NDArray[np.bool_]
    rpm: float
    packets_received: int
    first_beam_time: float | None

    @property
    def complete(self) -> bool:
        """True when all 60 packets were received."""
        return self.packets_received == PACKETS_PER_REVOLUTION


@dataclass
class AssemblerCounts:
    """Counters of :class:`RevolutionAssembler` (plain integers)."""

    complete: int = 0
    """Revolutions emitted with all 60 packets."""
    incomplete_emitted: int = 0
    """Revolutions emitted with some packets missing (at most ``max_missing_packets``)."""
    dropped: int = 0
    """Revolutions discarded because too many packets were missing."""
    duplicate_packets: int = 0
    """Packets whose index repeated the previous one (ignored)."""


class RevolutionAssembler:
    """Collects packets 0..59 into revolutions.

    A revolution ends when packet 59 arrives or when the index goes backwards (a wrap with the
    last packets missing). Revolutions missing more than ``max_missing_packets`` packets are
    dropped and counted; otherwise they are emitted with ``received`` false for missing beams.

    Parameters
    ----------
    max_missing_packets : int
        Largest number of missing packets (0..58) for which a revolution is still emitted.
    byte_time_s : float
        Transmission time of one byte [s]; used for the first-beam time estimate.
    """

    def __init__(self, *, max_missing_packets: int = 6, byte_time_s: float = 10.0 / 230400.0):
        if not 0 <= int(max_missing_packets) <= PACKETS_PER_REVOLUTION - 2:
            raise ValueError(f"max_missing_packets must be in 0..58, got {max_missing_packets!r}")
        self.max_missing_packets = int(max_missing_packets)
        self.byte_time_s = float(byte_time_s)
        self.counts = AssemblerCounts()
        self._reset_buffers()

    def _reset_buffers(self) -> None:
        self._ranges = np.zeros(BEAMS_PER_REVOLUTION, dtype=np.uint16)
        self._inten = np.zeros(BEAMS_PER_REVOLUTION, dtype=np.uint16)
        self._have = np.zeros(PACKETS_PER_REVOLUTION, dtype=bool)
        self._speed_sum = 0
        self._last_index = -1
        self._first_beam_time: float | None = None

    def reset(self) -> None:
        """Discard a partial revolution (counted as dropped if it held any packet)."""
        if self._have.any():
            self.counts.dropped += 1
        self._reset_buffers()

    def add(self, packet: LdsPacket) -> Revolution | None:
        """Add a packet; return the revolution it completed, if any.

        Parameters
        ----------
        packet : LdsPacket
            The next packet from the parser, in stream order.

        Returns
        -------
        Revolution or None
            A finished revolution (complete, or incomplete within the tolerance), else None.
            A revolution dropped for missing packets also returns None.
        """
        out: Revolution | None = None
        if packet.index == self._last_index:
            self.counts.duplicate_packets += 1
            return None
        if packet.index < self._last_index:
            out = self._finish()
        self._store(packet)
        if packet.index == PACKETS_PER_REVOLUTION - 1:
            # If the wrap above already finished a revolution, this one holds only packet 59
            # and is dropped (max_missing_packets <= 58), so at most one revolution is returned.
            done = self._finish()
            out = done if out is None else out
        return out

    def _store(self, packet: LdsPacket) -> None:
        k = packet.index
        sl = slice(k * READINGS_PER_PACKET, (k + 1) * READINGS_PER_PACKET)
        self._ranges[sl] = packet.ranges_mm
        self._inten[sl] = packet.intensities
        self._have[k] = True
        self._speed_sum += packet.raw_speed
        self._last_index = k
        if self._first_beam_time is None and packet.t_end is not None and packet.rpm > 0:
            # The packet's last beam (6k+5) was measured before its 42 bytes were sent.
            beam_dt = 60.0 / (packet.rpm * BEAMS_PER_REVOLUTION)
            t_last_beam = packet.t_end - PACKET_LEN * self.byte_time_s
            self._first_beam_time = t_last_beam - (k * READINGS_PER_PACKET + 5) * beam_dt

    def _finish(self) -> Revolution | None:
        n = int(self._have.sum())
        if n == 0:
            self._reset_buffers()
            return None
        missing = PACKETS_PER_REVOLUTION - n
        if missing > self.max_missing_packets:
            self.counts.dropped += 1
            self._reset_buffers()
            return None
        rev = Revolution(
            ranges_mm=self._ranges.copy(),
            intensities=self._inten.copy(),
            received=np.repeat(self._have, READINGS_PER_PACKET),
            rpm=self._speed_sum / n / RPM_SCALE,
            packets_received=n,
            first_beam_time=self._first_beam_time,
        )
        if missing == 0:
            self.counts.complete += 1
        else:
            self.counts.incomplete_emitted += 1
        self._reset_buffers()
        return rev


def packets_for_revolution(
    rpm: float,
    ranges_mm: Sequence[int] | ArrayLike,
    intensities: Sequence[int] | ArrayLike | None = None,
) -> bytes:
    """Encode a whole revolution (60 packets) from 360 device-order beams (tests, simulator).

    Parameters
    ----------
    rpm : float
        Motor speed [rpm] written in every packet.
    ranges_mm : array_like
        (360,) ranges [mm] in device beam order (beam i -> packet i // 6).
    intensities : array_like, optional
        (360,) intensities; zeros when omitted.

    Returns
    -------
    bytes
        2520 bytes.
    """
    r = np.asarray(ranges_mm)
    if r.shape != (BEAMS_PER_REVOLUTION,):
        raise ValueError(f"ranges_mm must have shape (360,), got {r.shape}")
    inten = np.zeros(BEAMS_PER_REVOLUTION) if intensities is None else np.asarray(intensities)
    if inten.shape != (BEAMS_PER_REVOLUTION,):
        raise ValueError(f"intensities must have shape (360,), got {inten.shape}")
    r6 = r.reshape(PACKETS_PER_REVOLUTION, READINGS_PER_PACKET)
    i6 = inten.reshape(PACKETS_PER_REVOLUTION, READINGS_PER_PACKET)
    return b"".join(encode_packet(k, rpm, r6[k], i6[k]) for k in range(PACKETS_PER_REVOLUTION))
