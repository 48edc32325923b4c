"""rosbag2 bags without ROS: the project's message types, reading with damage reports, writing.

Everything here uses `rosbags <https://gitlab.com/ternaris/rosbags>`_ (pure Python); CDR bytes
are identical to rclpy's ``serialize_message``, so bags written here play in ROS and bags
recorded by ``ros2 bag record`` (mcap or sqlite3) are read here.

Types
-----
:func:`make_typestore` returns a rosbags typestore with the ROS 2 Jazzy standard types plus
the ``voa_interfaces`` messages, registered from ``.msg`` text. Definitions are looked up in
this order: the bag's own stored definitions (mcap schemas / the sqlite3
``message_definitions`` table), else the installed ``share/voa_interfaces/msg`` (every prefix
of ``AMENT_PREFIX_PATH``, then ``sys.prefix``), else the repository's
``ros2_ws/src/voa_interfaces/msg``.

Reading and damage
------------------
:class:`BagReader` opens a bag directory (``metadata.yaml`` + storage files), a directory of
storage files without metadata (e.g. a recorder killed before writing it), or a single
``.mcap`` / ``.db3`` file. MCAP files are read record by record from the start (header,
schemas, channels, messages and chunks; the summary section is not needed), so a truncated or
corrupt file still yields every message before the damage, and a chunk whose length is intact
but whose content is corrupt is skipped and reading resumes at the next record. A compressed
chunk is inflated to at most its declared ``uncompressed_size`` (itself at most
:data:`MAX_CHUNK_BYTES`): records that would inflate further are damage, found after
``uncompressed_size + 1`` bytes, so a compression bomb costs no more memory than an honest
chunk. CRCs are
verified where the file has them (non-zero, as the MCAP specification allows 0 for "not
computed"): each chunk's ``uncompressed_crc`` (a chunk whose records do not match is skipped:
a flipped payload byte never reads back as a valid message), the data-end record's
``data_section_crc`` (reported when no chunk explained the mismatch: a corrupt record outside
the chunks) and the footer's ``summary_crc`` (the index a standard reader uses). Every problem
is recorded as a :class:`BagDamage` naming the file and the byte offset (sqlite3: the row id),
in :attr:`BagReader.damage`; :meth:`BagReader.check` raises :class:`BagCorruptError` listing
them. With ``strict=True`` the first damage raises at once (after the messages before it were
yielded).

Message order: files in the order of ``metadata.yaml`` (then any unlisted storage files of
the directory, in natural name order), records in file order within a file. Within one file
the rosbag2 writers write in arrival order.

Writing
-------
:class:`BagWriter` wraps rosbags' ``Writer`` (mcap by default, version 9 metadata as Jazzy
writes it) and serialises message objects with the typestore; :func:`write_bag` writes an
iterable of messages at once. rosbags leaves every MCAP CRC 0; both writers fill them in when
a file is finished (:func:`seal_mcap`: chunk, data-section and summary CRCs), so the standard
readers (rosbags, the mcap library) verify them too. A write that fails (a full disk, an I/O
error) raises :class:`BagWriteError` saying how many messages were lost; what was written
before stays readable and no temporary file is left behind.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import sqlite3
import sys
import time
import zlib
from collections.abc import Callable, Generator, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from voa_core.names import recorded_namespaces, resolve_name

__all__ = [
    "MCAP_MAGIC",
    "VOA_PACKAGE",
    "BagCorruptError",
    "BagDamage",
    "BagMessage",
    "BagReader",
    "BagWriteError",
    "BagWriter",
    "RawMessage",
    "SegmentedBagWriter",
    "find_msg_dir",
    "make_typestore",
    "read_bag",
    "seal_mcap",
    "voa_type_definitions",
    "write_bag",
]

#: The 8-byte magic at the start and the end of an MCAP file.
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: ROS package holding the project's messages.
VOA_PACKAGE = "voa_interfaces"

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_DATA_END = 0x0F
#: Footer record: opcode, length, summary_start, summary_offset_start, summary_crc.
_FOOTER_RECORD_LEN = 1 + 8 + 8 + 8 + 4
#: Largest uncompressed chunk accepted (bytes); rosbag2 writes chunks of about 1 MiB.
MAX_CHUNK_BYTES = 256 * 1024 * 1024
_STORAGE_SUFFIXES = (".mcap", ".db3")


# --------------------------------------------------------------------------------------------
# types
# --------------------------------------------------------------------------------------------
def _repo_msg_dir() -> Path:
    # voa_core/voa_core/bags.py -> ros2_ws/src
    return Path(__file__).resolve().parents[2] / VOA_PACKAGE / "msg"


def find_msg_dir() -> Path | None:
    """Directory of the ``voa_interfaces`` ``.msg`` files: installed share first, else the repo.

    Returns
    -------
    Path or None
        ``<prefix>/share/voa_interfaces/msg`` of the first ``AMENT_PREFIX_PATH`` entry (then
        ``sys.prefix``) that has one, else ``ros2_ws/src/voa_interfaces/msg`` of this checkout,
        else None.
    """
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        d = Path(prefix) / "share" / VOA_PACKAGE / "msg"
        if d.is_dir() and any(d.glob("*.msg")):
            return d
    repo = _repo_msg_dir()
    return repo if repo.is_dir() else None


def voa_type_definitions(msg_dir: str | Path | None = None) -> dict[str, str]:
    """``.msg`` texts of the project's messages, keyed ``voa_interfaces/msg/<Name>``.

    Parameters
    ----------
    msg_dir : path, optional
        Directory of ``.msg`` files; default :func:`find_msg_dir`.

    Raises
    ------
    FileNotFoundError
        No ``voa_interfaces`` message directory was found.
    """
    d = Path(msg_dir) if msg_dir is not None else find_msg_dir()
    if d is None or not d.is_dir():
        raise FileNotFoundError(
            "voa_interfaces .msg files not found (looked in AMENT_PREFIX_PATH, sys.prefix and "
            f"{_repo_msg_dir()})"
        )
    return {f"{VOA_PACKAGE}/msg/{f.stem}": f.read_text() for f in sorted(d.glob("*.msg"))}


def _types_from_definition(msgtype: str, text: str, encoding: str) -> dict[str, Any]:
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    if encoding in ("ros2idl", "omgidl"):
        sep = "=" * 80 + "\n"
        if text.startswith(f"{sep}IDL: "):
            out: dict[str, Any] = {}
            for part in text.split(sep)[1:]:
                _, idl = part.split("\n", 1)
                out.update(get_types_from_idl(idl))
            return out
        return dict(get_types_from_idl(text))
    return dict(get_types_from_msg(text, msgtype))


def make_typestore(
    bag_definitions: Mapping[str, tuple[str, str]] | None = None,
    msg_dir: str | Path | None = None,
) -> Any:
    """A rosbags typestore: Jazzy standard types, the bag's definitions, ``voa_interfaces``.

    Parameters
    ----------
    bag_definitions : mapping msgtype -> (encoding, text), optional
        Definitions stored in a bag (``ros2msg`` concatenated with its dependencies, or
        ``ros2idl``); they take precedence over the installed ones.
    msg_dir : path, optional
        Where the ``voa_interfaces`` ``.msg`` files are (default :func:`find_msg_dir`).

    Returns
    -------
    rosbags.typesys.store.Typestore
        Cached per (definitions, msg_dir): building one takes ~0.2 s. Treat it as read-only
        (register extra types into a store of your own).
    """
    key = (
        tuple(sorted((bag_definitions or {}).items())),
        str(msg_dir) if msg_dir is not None else None,
        os.environ.get("AMENT_PREFIX_PATH", ""),
    )
    if key not in _TYPESTORES:
        _TYPESTORES[key] = _build_typestore(bag_definitions, msg_dir)
    return _TYPESTORES[key]


_TYPESTORES: dict[Any, Any] = {}


def _build_typestore(
    bag_definitions: Mapping[str, tuple[str, str]] | None, msg_dir: str | Path | None
) -> Any:
    from rosbags.typesys import Stores, get_typestore

    bag_types: dict[str, Any] = {}
    for msgtype, (encoding, text) in (bag_definitions or {}).items():
        if text.strip():
            bag_types.update(_types_from_definition(msgtype, text, encoding))
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    store = get_typestore(Stores.EMPTY)
    store.register({k: v for k, v in jazzy.fielddefs.items() if k not in bag_types})
    try:
        defs = voa_type_definitions(msg_dir)
    except FileNotFoundError:
        defs = {}
    from rosbags.typesys import get_types_from_msg

    voa: dict[str, Any] = {}
    for name, text in defs.items():
        if name not in bag_types:
            voa.update(get_types_from_msg(text, name))
    store.register({k: v for k, v in voa.items() if k not in bag_types})
    store.register(bag_types)
    return store


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BagDamage:
    """One unreadable place of a bag.

    Attributes
    ----------
    path : Path
        The storage file (or ``metadata.yaml``).
    offset : int
        Byte offset of the record where reading failed (sqlite3: the message row id; -1 when
        the file could not be opened at all).
    reason : str
    """

    path: Path
    offset: int
    reason: str

    def __str__(self) -> str:
        where = "row id" if self.path.suffix == ".db3" else "byte offset"
        return f"{self.path}: {self.reason} (at {where} {self.offset})"


class BagCorruptError(ValueError):
    """A bag is truncated or corrupt; ``damage`` lists every place, ``messages_read`` counts
    the messages that were readable."""

    def __init__(self, damage: Sequence[BagDamage], messages_read: int) -> None:
        self.damage = list(damage)
        self.messages_read = messages_read
        lines = "; ".join(str(d) for d in self.damage)
        super().__init__(f"damaged bag: {lines}; {messages_read} messages were readable")


@dataclass(frozen=True)
class RawMessage:
    """A serialised message as stored.

    Attributes
    ----------
    topic, msgtype : str
        ``msgtype`` as ``pkg/msg/Name``.
    timestamp : int
        Receive (log) time, ns since the epoch.
    data : bytes
        CDR bytes.
    path : Path
        Storage file it came from.
    offset : int
        Byte offset of its record in that file (for a message in a chunk: the chunk's
        offset); sqlite3: the row id.
    """

    topic: str
    msgtype: str
    timestamp: int
    data: bytes
    path: Path
    offset: int


@dataclass(frozen=True)
class BagMessage:
    """A deserialised message: ``topic``, ``timestamp`` (ns), ``msg`` (rosbags dataclass)."""

    topic: str
    timestamp: int
    msg: Any
    msgtype: str

    def __iter__(self) -> Iterator[Any]:
        """Unpack as ``(topic, timestamp, msg)``."""
        return iter((self.topic, self.timestamp, self.msg))


@dataclass
class _Channel:
    topic: str
    msgtype: str
    encoding: str
    qos: str


class _Stop(Exception):
    """Internal: reading of a file cannot continue (damage recorded)."""


def _natural_key(p: Path) -> tuple[Any, ...]:
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", p.name))


class _Cursor:
    """Bounds-checked little-endian reads over a bytes buffer."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: bytes | memoryview, pos: int = 0, end: int | None = None) -> None:
        self.buf = buf
        self.pos = pos
        self.end = len(buf) if end is None else end

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise ValueError(f"field of {n} bytes runs past the record end")
        out = bytes(self.buf[self.pos : self.pos + n])
        self.pos += n
        return out

    def u16(self) -> int:
        return int.from_bytes(self.take(2), "little")

    def u32(self) -> int:
        return int.from_bytes(self.take(4), "little")

    def u64(self) -> int:
        return int.from_bytes(self.take(8), "little")

    def string(self) -> str:
        return self.take(self.u32()).decode("utf-8")

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        sub = _Cursor(self.take(n))
        out = {}
        while sub.pos < sub.end:
            k = sub.string()
            out[k] = sub.string()
        return out


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    """A chunk's records, inflated to at most ``size`` (its declared uncompressed size) bytes.

    Raises
    ------
    ValueError
        If ``size`` exceeds :data:`MAX_CHUNK_BYTES`, the records inflate past ``size`` (caught
        after ``size + 1`` bytes, never inflated in full), a frame is truncated, or the
        compression is unknown. The caller compares a shorter result with ``size``.
    """
    if size > MAX_CHUNK_BYTES:
        raise ValueError(
            f"declared uncompressed size {size} exceeds the {MAX_CHUNK_BYTES} bytes accepted"
        )
    if compression == "":
        return data
    new_decompressor: Any
    if compression == "zstd":
        if sys.version_info >= (3, 14):  # pragma: no cover
            from compression import zstd
        else:
            from backports import zstd
        new_decompressor = zstd.ZstdDecompressor
    elif compression == "lz4":
        import lz4.frame

        new_decompressor = lz4.frame.LZ4FrameDecompressor
    else:
        raise ValueError(f"unsupported chunk compression {compression!r}")
    out = bytearray()
    rest = bytes(data)
    while rest:  # one frame after the other (a writer may emit several)
        dec = new_decompressor()
        out += dec.decompress(rest, max_length=size + 1 - len(out))
        if len(out) > size:
            raise ValueError(f"records inflate past the declared uncompressed size {size}")
        if not dec.eof:
            raise ValueError(f"truncated {compression} frame after {len(out)} bytes")
        rest = dec.unused_data
    return bytes(out)


class BagReader:
    """Read a rosbag2 bag (mcap or sqlite3) record by record, recording any damage.

    Parameters
    ----------
    path : path
        Bag directory, directory of storage files, or one ``.mcap`` / ``.db3`` file.
    strict : bool
        Raise :class:`BagCorruptError` at the first damage instead of recording it.
    msg_dir : path, optional
        ``voa_interfaces`` ``.msg`` directory for types the bag does not define.
    namespace : str, optional
        The namespace whose graph to read: relative topic names asked of
        :meth:`raw_messages` / :meth:`messages` / :meth:`has_topic` (``voa/episode``, as in
        :mod:`voa_core.names`) resolve in it, and messages come back under the relative name
        asked for. Default: the one namespace the bag holds those names in (``/`` for a root
        recording); a bag holding them in several namespaces needs it (ValueError otherwise).
        Absolute names are read as they are.

    Attributes
    ----------
    path : Path
    files : list of Path
        Storage files in reading order.
    metadata : dict or None
        ``rosbag2_bagfile_information`` of ``metadata.yaml`` if present.
    damage : list of BagDamage
        Filled while reading.
    messages_read : int
        Messages yielded so far.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist, or holds neither ``metadata.yaml`` nor a storage file (a
        bag whose metadata lists no file is an empty bag).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        strict: bool = False,
        msg_dir: str | Path | None = None,
        namespace: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.namespace = namespace
        self.strict = strict
        self.msg_dir = msg_dir
        self.damage: list[BagDamage] = []
        self.messages_read = 0
        self.metadata: dict[str, Any] | None = None
        self._definitions: dict[str, tuple[str, str]] = {}
        self._typestore: Any = None
        self._topics: dict[str, str] | None = None
        self.files = self._discover()

    # -- files ---------------------------------------------------------------------------------
    def _discover(self) -> list[Path]:
        p = self.path
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such bag")
        if p.is_file():
            if p.suffix not in _STORAGE_SUFFIXES:
                raise FileNotFoundError(f"{p}: not a rosbag2 storage file (.mcap or .db3)")
            return [p]
        listed: list[Path] = []
        meta_path = p / "metadata.yaml"
        if meta_path.is_file():
            try:
                meta = yaml.safe_load(meta_path.read_text())
                info = meta["rosbag2_bagfile_information"]
                self.metadata = info
                for rel in info.get("relative_file_paths") or []:
                    f = p / Path(rel).name
                    if f.is_file():
                        listed.append(f)
                    else:
                        self._damage(meta_path, -1, f"listed storage file {f.name} is missing")
            except (yaml.YAMLError, KeyError, TypeError) as exc:
                self._damage(meta_path, 0, f"unreadable metadata.yaml ({exc})")
        others = sorted(
            (f for f in p.iterdir() if f.is_file() and f.suffix in _STORAGE_SUFFIXES),
            key=_natural_key,
        )
        files = listed + [f for f in others if f not in listed]
        if not files and self.metadata is None:
            raise FileNotFoundError(f"{p}: no metadata.yaml nor .mcap / .db3 storage file here")
        return files

    def _damage(self, path: Path, offset: int, reason: str) -> None:
        d = BagDamage(path, offset, reason)
        self.damage.append(d)
        if self.strict:
            raise BagCorruptError([d], self.messages_read)

    # -- raw iteration -------------------------------------------------------------------------
    def raw_messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Every readable message, serialised.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics.
        """
        want = None if topics is None else self._resolve_topics(topics)
        for f in self.files:
            gen = self._mcap(f) if f.suffix == ".mcap" else self._sqlite(f)
            for m in gen:
                if want is None:
                    self.messages_read += 1
                    yield m
                elif m.topic in want:
                    self.messages_read += 1
                    asked = want[m.topic]
                    yield m if asked == m.topic else replace(m, topic=asked)

    def _resolve_topics(self, topics: Iterable[str]) -> dict[str, str]:
        """recorded (absolute) name -> the name asked for."""
        asked = list(topics)
        relative = [t for t in asked if not t.startswith("/")]
        out = {t: t for t in asked if t.startswith("/")}
        if relative:
            ns = self.namespace
            if ns is None:
                recorded = list(self.topics())
                found = sorted({n for t in relative for n in recorded_namespaces(recorded, t)})
                if len(found) > 1:
                    raise ValueError(
                        f"{self.path}: the bag holds the graph in several namespaces "
                        f"({', '.join(found)}); say which one to read (namespace=)"
                    )
                ns = found[0] if found else "/"
            # a bag written with relative names (not by rosbag2) holds them verbatim
            out.update({t: t for t in relative})
            out.update({resolve_name(t, ns): t for t in relative})
        return out

    def has_topic(self, topic: str) -> bool:
        """Whether the bag holds ``topic`` (relative names: in :attr:`namespace`, see above)."""
        return bool(set(self._resolve_topics([topic])) & set(self.topics()))

    def _mcap(self, path: Path) -> Iterator[RawMessage]:
        try:
            data = path.read_bytes()
        except OSError as exc:
            self._damage(path, -1, f"cannot read ({exc.strerror})")
            return
        if len(data) < len(MCAP_MAGIC) or data[: len(MCAP_MAGIC)] != MCAP_MAGIC:
            self._damage(path, 0, "not an MCAP file (bad or missing magic)")
            return
        schemas: dict[int, tuple[str, str, str]] = {}
        channels: dict[int, _Channel] = {}
        damage_before = len(self.damage)
        try:
            reached_end = yield from self._records(
                path, data, len(MCAP_MAGIC), len(data), schemas, channels, 0, damage_before
            )
        except _Stop:
            return
        if reached_end:
            self._check_summary_crc(path, data)

    def _check_summary_crc(self, path: Path, data: bytes) -> None:
        """Verify the footer's ``summary_crc`` (bytes from the summary start through the
        footer's ``summary_offset_start`` field), if the file has a footer and a CRC."""
        footer = len(data) - len(MCAP_MAGIC) - _FOOTER_RECORD_LEN
        if footer < len(MCAP_MAGIC) or data[footer] != _OP_FOOTER:
            return
        summary_start = int.from_bytes(data[footer + 9 : footer + 17], "little")
        crc = int.from_bytes(data[footer + 25 : footer + 29], "little")
        if not crc or not len(MCAP_MAGIC) <= summary_start <= footer:
            return
        actual = zlib.crc32(data[summary_start : footer + 25])
        if actual != crc:
            self._damage(
                path,
                summary_start,
                f"summary section CRC mismatch (crc32 0x{actual:08x}, footer declares "
                f"0x{crc:08x}): the index standard readers use is corrupt; the messages were "
                "read from the data section",
            )

    def _records(
        self,
        path: Path,
        buf: bytes,
        pos: int,
        end: int,
        schemas: dict[int, tuple[str, str, str]],
        channels: dict[int, _Channel],
        chunk_offset: int,
        damage_before: int = 0,
    ) -> Generator[RawMessage, None, bool]:
        """Records of ``buf[pos:end]``; ``chunk_offset`` > 0 inside a chunk (offsets reported
        are then that of the chunk plus the position inside its uncompressed records).

        Returns True when the data-end record (or the footer) was reached; ``damage_before``
        is the length of :attr:`damage` when the file's reading began (a data-section CRC
        mismatch is reported only if no damage of this file explained it)."""
        in_chunk = chunk_offset > 0
        while pos < end:
            where = chunk_offset if in_chunk else pos
            ctx = f"inside the chunk, {pos} bytes into its records: " if in_chunk else ""
            if end - pos < 9:
                self._damage(
                    path,
                    where,
                    f"{ctx}truncated: {end - pos} bytes left where a record header (9 bytes) "
                    "is expected",
                )
                raise _Stop
            op = buf[pos]
            length = int.from_bytes(buf[pos + 1 : pos + 9], "little")
            body_start = pos + 9
            if body_start + length > end:
                self._damage(
                    path,
                    where,
                    f"{ctx}truncated or corrupt: record opcode 0x{op:02x} of {length} bytes "
                    f"runs past the end ({end - body_start} bytes left)",
                )
                raise _Stop
            body = _Cursor(buf, body_start, body_start + length)
            next_pos = body_start + length
            try:
                if op == _OP_DATA_END and not in_chunk:
                    crc = body.u32()
                    actual = zlib.crc32(memoryview(buf)[:pos])  # no copy of a large file
                    if crc and actual != crc and len(self.damage) == damage_before:
                        self._damage(
                            path,
                            pos,
                            f"data section CRC mismatch (crc32 0x{actual:08x}, the data-end "
                            f"record declares 0x{crc:08x}): a record outside the chunks is "
                            "corrupt",
                        )
                    return True
                if op == _OP_FOOTER:
                    return True
                if op == _OP_SCHEMA:
                    sid = body.u16()
                    name, enc = body.string(), body.string()
                    text = body.take(body.u32()).decode("utf-8")
                    schemas[sid] = (name, enc, text)
                    if name not in self._definitions:
                        self._definitions[name] = (enc, text)
                        self._typestore = None
                elif op == _OP_CHANNEL:
                    cid, sid = body.u16(), body.u16()
                    topic, enc = body.string(), body.string()
                    meta = body.string_map()
                    msgtype = schemas[sid][0] if sid in schemas else ""
                    channels[cid] = _Channel(
                        topic, msgtype, enc, meta.get("offered_qos_profiles", "")
                    )
                elif op == _OP_MESSAGE:
                    cid = body.u16()
                    body.u32()
                    log_time = body.u64()
                    body.u64()
                    payload = body.take(body.end - body.pos)
                    ch = channels.get(cid)
                    if ch is None:
                        self._damage(path, where, f"{ctx}message for unknown channel {cid}")
                    else:
                        yield RawMessage(ch.topic, ch.msgtype, log_time, payload, path, where)
                elif op == _OP_CHUNK and not in_chunk:
                    body.u64()
                    body.u64()
                    size = body.u64()
                    crc = body.u32()
                    compression = body.string()
                    records = body.take(body.u64())
                    try:
                        raw = _decompress(records, compression, size)
                        if len(raw) != size:
                            raise ValueError(
                                f"uncompressed size {len(raw)} differs from the declared {size}"
                            )
                        actual = zlib.crc32(raw)
                        if crc and actual != crc:
                            raise ValueError(
                                f"CRC mismatch: its records have crc32 0x{actual:08x}, the "
                                f"chunk declares 0x{crc:08x}"
                            )
                    except Exception as exc:  # zstd/lz4 errors come in several types
                        self._damage(path, where, f"corrupt chunk, skipped ({exc})")
                    else:
                        try:
                            yield from self._records(path, raw, 0, len(raw), schemas, channels, pos)
                        except _Stop:
                            pass  # damage inside a chunk: resume after the chunk
            except (ValueError, UnicodeDecodeError) as exc:
                self._damage(path, where, f"{ctx}corrupt record opcode 0x{op:02x} ({exc})")
            pos = next_pos
        if not in_chunk:
            self._damage(
                path, end, "truncated: the file ends without the MCAP data-end record and footer"
            )
        return False

    def _sqlite(self, path: Path) -> Iterator[RawMessage]:
        last = 0
        try:
            con = sqlite3.connect(f"file:{path}?mode=ro&immutable=1", uri=True)
        except sqlite3.Error as exc:
            self._damage(path, -1, f"cannot open sqlite3 storage ({exc})")
            return
        try:
            cur = con.cursor()
            tables = {r[0] for r in cur.execute("SELECT name FROM sqlite_master")}
            if "message_definitions" in tables:
                for typ, enc, text in cur.execute(
                    "SELECT topic_type, encoding, encoded_message_definition "
                    "FROM message_definitions"
                ):
                    if typ not in self._definitions and text:
                        self._definitions[typ] = (enc, text)
                        self._typestore = None
            topics = {
                int(tid): (name, typ)
                for tid, name, typ in cur.execute("SELECT id, name, type FROM topics")
            }
            for rowid, tid, ts, blob in cur.execute(
                "SELECT id, topic_id, timestamp, data FROM messages ORDER BY id"
            ):
                last = int(rowid)
                if int(tid) not in topics:
                    self._damage(path, last, f"message row for unknown topic id {tid}")
                    continue
                name, typ = topics[int(tid)]
                yield RawMessage(name, typ, int(ts), bytes(blob), path, last)
        except sqlite3.Error as exc:
            self._damage(path, last, f"sqlite3 storage corrupt after row {last} ({exc})")
        finally:
            con.close()

    # -- deserialised --------------------------------------------------------------------------
    @property
    def typestore(self) -> Any:
        """Typestore built from the definitions read so far (see :func:`make_typestore`)."""
        if self._typestore is None:
            self._typestore = make_typestore(self._definitions, self.msg_dir)
        return self._typestore

    def deserialize(self, raw: RawMessage) -> Any:
        """CDR bytes -> rosbags message object (raises on failure)."""
        return self.typestore.deserialize_cdr(raw.data, raw.msgtype)

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Every readable message, deserialised; undecodable messages are recorded as damage.

        Yields
        ------
        BagMessage
            Unpacks as ``(topic, timestamp_ns, msg)``.
        """
        for raw in self.raw_messages(topics):
            try:
                msg = self.deserialize(raw)
            except Exception as exc:  # rosbags raises several types on bad CDR / unknown types
                self.messages_read -= 1
                self._damage(
                    raw.path,
                    raw.offset,
                    f"message on {raw.topic} ({raw.msgtype}) cannot be deserialised ({exc!r})",
                )
                continue
            yield BagMessage(raw.topic, raw.timestamp, msg, raw.msgtype)

    def topics(self) -> dict[str, str]:
        """topic -> msgtype, from ``metadata.yaml`` if present, else by scanning the bag."""
        if self._topics is None:
            out: dict[str, str] = {}
            if self.metadata:
                for t in self.metadata.get("topics_with_message_count") or []:
                    md = t["topic_metadata"]
                    out[md["name"]] = md["type"]
            if not out:
                probe = BagReader(self.path, msg_dir=self.msg_dir)
                for m in probe.raw_messages():
                    out.setdefault(m.topic, m.msgtype)
            self._topics = out
        return dict(self._topics)

    def offered_qos(self) -> dict[str, list[Any]]:
        """topic -> list of rosbags ``Qos`` offered by the recorded publishers (may be empty)."""
        from rosbags.rosbag2.metadata import parse_qos

        out: dict[str, list[Any]] = {}
        for t in (self.metadata or {}).get("topics_with_message_count") or []:
            md = t["topic_metadata"]
            q = md.get("offered_qos_profiles") or []
            try:
                out[md["name"]] = parse_qos(q) if q else []
            except Exception:  # older or foreign formats: no QoS information
                out[md["name"]] = []
        return out

    def custom_data(self) -> dict[str, str]:
        """``custom_data`` of ``metadata.yaml`` ({} if absent)."""
        return dict((self.metadata or {}).get("custom_data") or {})

    def check(self) -> None:
        """Raise :class:`BagCorruptError` if any damage was found so far."""
        if self.damage:
            raise BagCorruptError(self.damage, self.messages_read)


def read_bag(
    path: str | Path, topics: Iterable[str] | None = None, *, strict: bool = True
) -> Iterator[BagMessage]:
    """Iterate ``(topic, timestamp_ns, msg)`` of a bag.

    With ``strict=True`` (default) a damaged bag raises :class:`BagCorruptError` after the
    readable messages were yielded; with ``strict=False`` damage is silently skipped (use
    :class:`BagReader` to inspect it).
    """
    reader = BagReader(path)
    yield from reader.messages(topics)
    if strict:
        reader.check()


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
class BagWriteError(OSError):
    """Writing a bag failed (a full disk, an I/O error, too little free space).

    Everything written before stays readable (finished files and the ``metadata.yaml``
    listing them); the messages that were not written are counted.

    Attributes
    ----------
    path : Path
        The bag directory.
    messages_lost : int
        Messages accepted by the writer that are not in the bag.
    messages_written : int
        Messages in the bag's finished files.
    """

    def __init__(
        self, path: Path, reason: str, *, messages_lost: int, messages_written: int
    ) -> None:
        super().__init__(
            f"{path}: {reason}; {messages_lost} messages lost, {messages_written} messages "
            "written before stay readable"
        )
        self.path = path
        self.messages_lost = messages_lost
        self.messages_written = messages_written


def seal_mcap(path: str | Path) -> None:
    """Fill in the CRCs of a finished MCAP file in place (rosbags' writer leaves them 0).

    Writes each chunk's ``uncompressed_crc`` (crc32 of its uncompressed records), then the
    data-end record's ``data_section_crc`` (crc32 of every byte before that record, magic
    included, after the chunk CRCs were set) and the footer's ``summary_crc`` (from the
    summary start through the footer's ``summary_offset_start`` field), as the MCAP
    specification defines them. One chunk is held in memory at a time.

    Raises
    ------
    ValueError
        The file is not a complete MCAP file (no data-end record or footer).
    OSError
        Reading or writing the file failed.
    """
    path = Path(path)
    with path.open("r+b") as f:
        magic = f.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            raise ValueError(f"{path}: not an MCAP file")
        data_crc = zlib.crc32(magic)
        pos = len(MCAP_MAGIC)
        while True:
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                raise ValueError(f"{path}: no data-end record (the file is not finished)")
            op, length = head[0], int.from_bytes(head[1:9], "little")
            if op == _OP_DATA_END:
                f.seek(pos + 9)
                f.write(data_crc.to_bytes(4, "little"))
                break
            body = bytearray(f.read(length))
            if len(body) != length:
                raise ValueError(f"{path}: record at byte offset {pos} runs past the end")
            if op == _OP_CHUNK:
                c = _Cursor(bytes(body), 24)  # start, end, uncompressed size (u64 each)
                size = int.from_bytes(body[16:24], "little")
                c.u32()
                compression = c.string()
                records = c.take(c.u64())
                crc = zlib.crc32(_decompress(records, compression, size))
                body[24:28] = crc.to_bytes(4, "little")
                f.seek(pos + 9 + 24)
                f.write(body[24:28])
            data_crc = zlib.crc32(body, zlib.crc32(head, data_crc))
            pos += 9 + length
        f.seek(0, os.SEEK_END)
        footer = f.tell() - len(MCAP_MAGIC) - _FOOTER_RECORD_LEN
        f.seek(footer)
        rec = f.read(_FOOTER_RECORD_LEN)
        if footer <= pos or rec[0] != _OP_FOOTER:
            raise ValueError(f"{path}: no footer record before the closing magic")
        summary_start = int.from_bytes(rec[9:17], "little")
        if summary_start:  # 0: the file has no summary section (nothing to protect)
            f.seek(summary_start)
            summary_crc = zlib.crc32(f.read(footer + 25 - summary_start))
            f.seek(footer + 25)
            f.write(summary_crc.to_bytes(4, "little"))


@dataclass
class BagWriter:
    """Write a rosbag2 bag with rosbags' ``Writer`` (context manager).

    Parameters
    ----------
    path : path
        Bag directory to create (must not exist).
    storage : {"mcap", "sqlite3"}
    typestore : rosbags Typestore, optional
        Default :func:`make_typestore`.
    custom_data : mapping str -> str, optional
        Stored in ``metadata.yaml`` ``custom_data``.
    """

    path: str | Path
    storage: str = "mcap"
    typestore: Any = None
    custom_data: Mapping[str, str] | None = None
    _writer: Any = field(default=None, init=False, repr=False)
    _connections: dict[tuple[str, str], Any] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if self.storage not in plugins:
            raise ValueError(f"storage must be 'mcap' or 'sqlite3', got {self.storage!r}")
        if self.typestore is None:
            self.typestore = make_typestore()
        self._writer = Writer(
            Path(self.path), version=Writer.VERSION_LATEST, storage_plugin=plugins[self.storage]
        )
        for k, v in (self.custom_data or {}).items():
            self._writer.set_custom_data(str(k), str(v))
        self._writer.open()

    def connection(self, topic: str, msgtype: str, qos: Sequence[Any] = ()) -> Any:
        """The (created on first use) connection of ``topic`` with ``msgtype``.

        A bag stores full names: a relative ``topic`` (as :mod:`voa_core.names` gives them)
        is written resolved in the root namespace (``voa/episode`` -> ``/voa/episode``).
        """
        topic = resolve_name(topic)
        key = (topic, msgtype)
        if key not in self._connections:
            self._connections[key] = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore, offered_qos_profiles=list(qos)
            )
        return self._connections[key]

    def write(self, topic: str, msgtype: str, timestamp: int, msg: Any) -> None:
        """Write one message (a rosbags message object, or CDR ``bytes``) at ``timestamp`` ns."""
        if isinstance(timestamp, float) and not math.isfinite(timestamp):
            raise ValueError("timestamp must be finite")
        data = (
            msg
            if isinstance(msg, (bytes, bytearray, memoryview))
            else (self.typestore.serialize_cdr(msg, msgtype))
        )
        self._writer.write(self.connection(topic, msgtype), int(timestamp), data)

    def close(self) -> None:
        """Finish the storage file, fill in its CRCs (mcap) and write ``metadata.yaml``
        (idempotent)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            storage_file = Path(writer.storage.path)
            writer.close()
            if self.storage == "mcap":
                seal_mcap(storage_file)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_bag(
    path: str | Path,
    messages: Iterable[tuple[str, str, int, Any]],
    *,
    storage: str = "mcap",
    typestore: Any = None,
    custom_data: Mapping[str, str] | None = None,
) -> Path:
    """Write ``(topic, msgtype, timestamp_ns, msg_or_cdr_bytes)`` tuples into a new bag."""
    with BagWriter(path, storage, typestore, custom_data) as w:
        for topic, msgtype, ts, msg in messages:
            w.write(topic, msgtype, ts, msg)
    return Path(path)


class SegmentedBagWriter:
    """A crash-tolerant mcap bag: one complete mcap file per ``segment_seconds`` of recording.

    Messages are buffered in memory and written every ``segment_seconds`` (by :meth:`write`
    or :meth:`poll`, whichever comes first) as a *complete* mcap file ``<name>_<i>.mcap``
    (header, chunk, summary, footer; written with rosbags' ``Writer`` into a hidden temporary
    directory, then renamed into place), after which ``metadata.yaml`` is rewritten
    atomically to list every finished file. A process killed at any moment (SIGKILL
    included) therefore leaves a bag that every rosbag2 reader opens, missing only the
    messages of the unfinished segment: at most ``segment_seconds`` of recording. This is the
    layout of a split rosbag2 bag (``ros2 bag record --max-bag-duration``).

    Each file gets its CRCs (:func:`seal_mcap`) before the rename. When writing a segment or
    the metadata fails (a full disk: ``ENOSPC`` / ``EFBIG``, an I/O error), the temporary
    files are removed, the bag keeps every earlier segment and a ``metadata.yaml`` listing
    them, and :class:`BagWriteError` reports how many messages were lost; the writer is then
    failed (:attr:`failure`): further writes raise the same error, :meth:`close` only retries
    the metadata.

    Parameters
    ----------
    path : path
        Bag directory; created, must not exist or be empty.
    segment_seconds : float
        Maximum buffered time (s) before a segment is written, > 0.
    typestore : rosbags Typestore, optional
        Default :func:`make_typestore`.
    custom_data : mapping str -> str, optional
    clock : callable () -> float
        Monotonic seconds (injectable for tests).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        segment_seconds: float = 1.0,
        typestore: Any = None,
        custom_data: Mapping[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not segment_seconds > 0:
            raise ValueError(f"segment_seconds must be > 0, got {segment_seconds}")
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise FileExistsError(f"{self.path} exists and is not an empty directory")
        self.path.mkdir(parents=True, exist_ok=True)
        self.segment_seconds = float(segment_seconds)
        self.typestore = typestore if typestore is not None else make_typestore()
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._clock = clock
        self._buffer: list[tuple[str, str, int, bytes]] = []
        self._segment_start: float | None = None
        self._topics: dict[str, dict[str, Any]] = {}
        self._types: dict[str, tuple[str, str]] = {}
        self.files: list[dict[str, Any]] = []
        self._closed = False
        self.failure: BagWriteError | None = None
        self._write_metadata()

    @property
    def messages_written(self) -> int:
        """Messages in the finished segment files."""
        return sum(int(f["message_count"]) for f in self.files)

    @property
    def messages_buffered(self) -> int:
        """Messages accepted but not yet written (lost if the process dies now)."""
        return len(self._buffer)

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Any] = ()) -> None:
        """Declare a topic (its type must be known to the typestore); idempotent per topic.

        Raises
        ------
        ValueError
            Unknown message type, or the topic was declared with another type.
        """
        topic = resolve_name(topic)  # full names in the bag, as in BagWriter.connection
        have = self._topics.get(topic)
        if have is not None:
            if have["type"] != msgtype:
                raise ValueError(f"{topic} already recorded as {have['type']}, not {msgtype}")
            return
        if msgtype not in self._types:
            try:
                msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
                rihs = self.typestore.hash_rihs01(msgtype)
            except Exception as exc:  # rosbags raises TypesysError / KeyError
                raise ValueError(f"message type {msgtype} unknown to the typestore") from exc
            self._types[msgtype] = (msgdef, rihs)
        self._topics[topic] = {"type": msgtype, "qos": list(qos), "count": 0}

    def write(self, topic: str, timestamp: int, data: bytes) -> None:
        """Buffer one serialised message of a declared topic (receive time ``timestamp`` ns)."""
        if self.failure is not None:
            raise self.failure
        if self._closed:
            raise ValueError("writer is closed")
        topic = resolve_name(topic)
        if topic not in self._topics:
            raise ValueError(f"topic {topic} was not declared with add_topic")
        self.poll()  # a segment holds what arrived within segment_seconds of its first message
        if self._segment_start is None:
            self._segment_start = self._clock()
        self._buffer.append((topic, self._topics[topic]["type"], int(timestamp), bytes(data)))

    def poll(self) -> bool:
        """Write the buffered segment if it is ``segment_seconds`` old; True if one was written."""
        if self._segment_start is not None and (
            self._clock() - self._segment_start >= self.segment_seconds
        ):
            self.flush()
            return True
        return False

    def flush(self) -> bool:
        """Write the buffered messages as the next segment file now (no-op when empty).

        Returns True if a segment (and with it ``metadata.yaml``) was written.

        Raises
        ------
        BagWriteError
            The segment or the metadata could not be written (see the class docstring).
        """
        if self.failure is not None:
            raise self.failure
        buf, self._buffer = self._buffer, []
        self._segment_start = None
        if not buf:
            return False
        buf.sort(key=lambda m: m[2])
        tmp = self.path / ".segment_tmp"
        name = f"{self.path.name}_{len(self.files)}.mcap"
        try:
            self._write_segment_file(tmp, buf)
            os.replace(tmp / f"{tmp.name}.mcap", self.path / name)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)  # frees the space the partial file took
            raise self._fail(f"writing segment {name} failed ({exc})", len(buf)) from exc
        start = buf[0][2]
        record = {
            "path": name,
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": buf[-1][2] - start},
            "message_count": len(buf),
        }
        # Book the renamed file at once: if anything below is interrupted (an exception, a
        # KeyboardInterrupt), close() still lists it in the final metadata.yaml.
        self.files.append(record)
        for topic, _, _, _ in buf:
            self._topics[topic]["count"] += 1
        shutil.rmtree(tmp, ignore_errors=True)
        try:
            self._write_metadata()
        except OSError as exc:
            # The segment is on disk and complete; readers that scan the directory (BagReader)
            # find it, the previous metadata.yaml still lists every earlier one.
            raise self._fail(f"updating metadata.yaml failed ({exc})", 0) from exc
        return True

    def _write_segment_file(self, tmp: Path, buf: list[tuple[str, str, int, bytes]]) -> None:
        """Write ``buf`` as one complete, sealed mcap file ``tmp/<tmp.name>.mcap``."""
        from rosbags.rosbag2 import StoragePlugin, Writer

        if tmp.exists():
            shutil.rmtree(tmp)
        w = Writer(tmp, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        w.open()
        conns: dict[str, Any] = {}
        try:
            for topic, msgtype, ts, data in buf:
                if topic not in conns:
                    msgdef, rihs = self._types[msgtype]
                    conns[topic] = w.add_connection(
                        topic,
                        msgtype,
                        msgdef=msgdef,
                        rihs01=rihs,
                        offered_qos_profiles=self._topics[topic]["qos"],
                    )
                w.write(conns[topic], ts, data)
        except BaseException:
            if w.storage is not None:
                w.storage.abort()  # close the file without writing more into it
            raise
        w.close()
        seal_mcap(tmp / f"{tmp.name}.mcap")

    def _fail(self, reason: str, lost: int) -> BagWriteError:
        """Mark the writer failed; the error counts ``lost`` plus anything still buffered."""
        lost += len(self._buffer)
        self._buffer = []
        self._segment_start = None
        self.failure = BagWriteError(
            self.path, reason, messages_lost=lost, messages_written=self.messages_written
        )
        return self.failure

    def _write_metadata(self) -> None:
        from rosbags.rosbag2.metadata import dump_qos_v9

        starts = [f["starting_time"]["nanoseconds_since_epoch"] for f in self.files]
        ends = [
            f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"]
            for f in self.files
        ]
        start = min(starts) if starts else 0
        info = {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": [f["path"] for f in self.files],
            "duration": {"nanoseconds": (max(ends) - start) if ends else 0},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f["message_count"] for f in self.files),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic,
                        "type": t["type"],
                        "serialization_format": "cdr",
                        "offered_qos_profiles": dump_qos_v9(t["qos"]),
                        "type_description_hash": self._types[t["type"]][1],
                    },
                    "message_count": t["count"],
                }
                for topic, t in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": self.files,
            "custom_data": self.custom_data or None,
            "ros_distro": "jazzy",
        }
        tmp = self.path / "metadata.yaml.tmp"
        try:
            tmp.write_text(
                yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False), "utf8"
            )
            os.replace(tmp, self.path / "metadata.yaml")
        except BaseException:
            tmp.unlink(missing_ok=True)  # the previous metadata.yaml stays in place
            raise

    def close(self) -> None:
        """Write the last segment and the final ``metadata.yaml`` (idempotent).

        The metadata is rewritten even when there is nothing left to flush, so a bag whose
        previous metadata update was interrupted is complete after ``close``. After a failure
        only that metadata rewrite is tried (an error of it is not raised again: the failure
        was reported).

        Raises
        ------
        BagWriteError
            Writing the last segment or the metadata failed (the writer is closed anyway).
        """
        if self._closed:
            return
        self._closed = True
        if self.failure is not None:
            try:
                self._write_metadata()
            except OSError:
                pass  # still failing: the earlier metadata.yaml lists every earlier segment
            return
        if not self.flush():
            try:
                self._write_metadata()
            except OSError as exc:
                raise self._fail(f"updating metadata.yaml failed ({exc})", 0) from exc

    def __enter__(self) -> SegmentedBagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
