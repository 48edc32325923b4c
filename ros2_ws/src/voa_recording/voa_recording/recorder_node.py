"""``recorder``: record topics into a crash-tolerant rosbag2 bag (mcap), without ``ros2 bag``.

Subscribes with ``raw=True`` (the CDR bytes are stored untouched) to every topic matching the
``topics`` parameter (shell patterns, ``*`` also crosses ``/``; relative ones resolve in the
node's namespace; default :data:`DEFAULT_TOPICS`: every ``voa/`` topic, ``scan``,
``camera/depth/*``, the cell's ``tf``, ``tf_static`` and ``joint_states``, and the absolute
``/diagnostics``, which carries every cell's statuses, each naming its node). The topics of the
architecture table (:data:`KNOWN_TOPICS`) are subscribed at start with their known type and QoS
(``tf_static`` transient local, so a recorder started late, or started again, still gets every
publisher's static frames); others when discovery first sees them (every ``discovery_period``
s), with a QoS compatible with their publishers (reliable / transient local only if every
publisher offers it), as ``ros2 bag record`` does.

A discovered type is imported only when it names a message of an interface package of
:data:`KNOWN_INTERFACE_PACKAGES` (``<package>/msg/<Name>``, identifiers only): the type
string comes from the graph (any process may announce any string), so the recorder never
imports a module it names otherwise. A topic of any other type (another package, a package
that is not installed, a name that is not a message) is not recorded: logged once and counted
(:attr:`RecorderNode.skipped_types`, summed up in the log at the stop). Every change of the
number of publishers matched to a subscription is logged (``<topic>: <n> publisher(s)
matched``), so a test or an operator can tell when recording of a topic is effective.

The bag (``output`` directory) is written by :class:`voa_core.bags.SegmentedBagWriter`: one
complete mcap file per ``segment_seconds`` (default 1 s) and ``metadata.yaml`` rewritten after
each, with the message definitions of every type, so any rosbag2 reader opens it at any time.
A recorder killed with SIGKILL loses at most the last ``segment_seconds`` of messages; SIGINT
(or SIGTERM) writes the rest and exits 0; the signal is taken between two callbacks (within
:data:`voa_ros_common.node_runner.STOP_POLL_SECONDS`), never inside a segment or metadata
write. The bag timestamp of a message is its middleware receive time (``received_timestamp`` of
the message info, system clock, ns), as in ``ros2 bag record``, so the recorded order is the
order of arrival even when the executor handles several pending messages at once.

Disk space and write errors: the recorder refuses to start (exit code 3) when the file
system of ``output`` has less than ``min_free_mb`` free, and checks it again at every poll
(each ``min(0.1, segment_seconds / 4)`` s). When the free space falls below it, the recorder
takes the stop time, keeps taking for :data:`LOW_SPACE_DRAIN_S` the messages received before
it (still in the subscriptions' queues), writes them and what it buffered (that margin is what
``min_free_mb`` keeps), counts the messages received after the stop and lists them (topic,
receive and source time, sequence number, SHA-1 of the bytes) in ``after_stop_log``
(default ``<output>.after_stop.jsonl``), keeps taking what reaches the readers' queues at the
close for :data:`CLOSE_SETTLE_S` more, closes the bag and exits
with :data:`EXIT_DISK_FULL` (3). When a write fails (a full disk,
a file-size limit, an I/O error) the bag is closed likewise: every finished segment stays
readable and listed in ``metadata.yaml``, no temporary file is left, the error log says how
many messages were lost, and the exit code is :data:`EXIT_DISK_FULL` (3) when the disk is
full (``ENOSPC``, ``EDQUOT``, ``EFBIG``, or less than ``min_free_mb`` left), else
:data:`voa_ros_common.node_runner.EXIT_NODE_FAILED` (2); the same holds when the final write
at a stop fails. Never a silent loss. The exit code tells a launch what to do:
``lab.launch.py`` (:mod:`voa_bringup.recorder_respawn`) starts the recorder again into a new
bag after any exit but a full disk (3), where a new bag would fail the same way.

Parameters: ``output`` (str, bag directory; default ``voa_<UTC time>``), ``topics`` (string
array), ``segment_seconds`` (s), ``discovery_period`` (s), ``storage`` (``mcap`` only),
``min_free_mb`` (MB = 10^6 bytes; default 100), ``lab_info`` (YAML text stored as the bag's
``custom_data`` ``voa_lab``: what ``voa evaluate`` needs to find the artifact of a lab bag).
"""

from __future__ import annotations

import errno
import fnmatch
import hashlib
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from voa_core import names
from voa_core.bags import BagWriteError, SegmentedBagWriter, make_typestore
from voa_ros_common.node_runner import EXIT_NODE_FAILED, EXIT_OK, NodeFailed, run_node
from voa_ros_common.parameters import ParameterSpec, above, at_least, declare_parameters
from voa_ros_common.qos import QOS_LATCHED

__all__ = [
    "DEFAULT_TOPICS",
    "DISK_FULL_ERRNOS",
    "EXIT_DISK_FULL",
    "KNOWN_INTERFACE_PACKAGES",
    "KNOWN_TOPICS",
    "RecorderNode",
    "free_mb",
    "known_qos",
    "main",
    "message_class",
    "rosbags_qos",
    "UnknownMessageType",
]

DEFAULT_TOPICS = [
    f"{names.VOA_NAMESPACE}/*",
    names.SCAN_TOPIC,
    f"{names.CAMERA_DEPTH_NAMESPACE}/*",
    names.TF_TOPIC,
    names.TF_STATIC_TOPIC,
    names.JOINT_STATES_TOPIC,
    names.DIAGNOSTICS_TOPIC,
]
#: Interface packages whose message types the recorder (and the player) import: the packages
#: of the graph's topics and of the standard ROS 2 message sets a lab may add. Anything else a
#: discovered topic (or a bag) names is not imported.
KNOWN_INTERFACE_PACKAGES = frozenset(
    {
        "builtin_interfaces",
        "diagnostic_msgs",
        "geometry_msgs",
        "nav_msgs",
        "sensor_msgs",
        "shape_msgs",
        "std_msgs",
        "tf2_msgs",
        "trajectory_msgs",
        "visualization_msgs",
        "voa_interfaces",
    }
)
#: Exit code of a recorder stopped by a full disk (low space, ENOSPC / EDQUOT / EFBIG at a
#: write, or too little space at the start): a launch must not record again (any other exit:
#: it may, into a new bag). Neither 1 (cannot start) nor 2 (failed) of the node runner.
EXIT_DISK_FULL = 3
#: errno values of a write failing for want of space (EFBIG: a file-size limit).
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
#: s the recorder keeps taking queued messages after free space fell below min_free_mb.
LOW_SPACE_DRAIN_S = 0.5
#: s the recorder keeps taking at the close of a low-space stop (a message's delivery time).
CLOSE_SETTLE_S = 0.25
#: Smallest reader queue of a recorded topic (messages).
MIN_READER_DEPTH = 50

# Latched topics are recorded with the graph's own profile (a replay re-offers it); commands
# and sensor streams with deeper queues than their publishers', so bursts are not lost.
QOS_RELIABLE_RECORDING = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
QOS_SENSOR_RECORDING = QoSProfile(
    depth=20, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT
)
# tf_static: transient local, as tf2's static broadcasters offer it, so every publisher's
# latched frames reach a recorder that starts after them; depth 100 (not the broadcasters' 1),
# so a replay, which re-offers it from one publisher, keeps every publisher's frames.
QOS_STATIC_RECORDING = QoSProfile(
    depth=100,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: topic -> (type, QoS kind) of the architecture's topic table.
KNOWN_TOPICS: dict[str, tuple[str, str]] = {
    names.EPISODE_TOPIC: ("voa_interfaces/msg/Episode", "reliable"),
    names.ACTOR_BELIEF_TOPIC: ("voa_interfaces/msg/PoseBelief", "latched"),
    names.SENSOR_CHOICE_TOPIC: ("voa_interfaces/msg/SensorChoice", "latched"),
    names.ASSISTANCE_TOPIC: ("voa_interfaces/msg/Assistance", "reliable"),
    names.GRASP_OUTCOME_TOPIC: ("voa_interfaces/msg/GraspOutcome", "reliable"),
    names.TRUE_POSE_TOPIC: ("voa_interfaces/msg/TruePose", "reliable"),
    names.SENSOR_GOAL_TOPIC: ("geometry_msgs/msg/PoseStamped", "reliable"),
    names.MARKERS_TOPIC: ("visualization_msgs/msg/MarkerArray", "latched"),
    names.SCAN_TOPIC: ("sensor_msgs/msg/LaserScan", "sensor"),
    names.DEPTH_IMAGE_TOPIC: ("sensor_msgs/msg/Image", "sensor"),
    names.CAMERA_INFO_TOPIC: ("sensor_msgs/msg/CameraInfo", "sensor"),
    names.TF_TOPIC: ("tf2_msgs/msg/TFMessage", "reliable"),
    names.TF_STATIC_TOPIC: ("tf2_msgs/msg/TFMessage", "static"),
    names.JOINT_STATES_TOPIC: ("sensor_msgs/msg/JointState", "reliable"),
    names.DIAGNOSTICS_TOPIC: ("diagnostic_msgs/msg/DiagnosticArray", "reliable"),
}
_QOS = {
    "latched": QOS_LATCHED,
    "reliable": QOS_RELIABLE_RECORDING,
    "sensor": QOS_SENSOR_RECORDING,
    "static": QOS_STATIC_RECORDING,
}


def known_qos(topic: str) -> QoSProfile | None:
    """QoS of a topic of :data:`KNOWN_TOPICS`, relative or resolved in any namespace.

    ``/cell_a/voa/episode`` and ``voa/episode`` both give the QoS of
    :data:`voa_core.names.EPISODE_TOPIC`; None for topics outside the table. An absolute
    name of the table (``/diagnostics``) matches only itself.
    """
    k = KNOWN_TOPICS.get(topic)
    if k is None and topic.startswith("/"):
        k = next(
            (
                v
                for rel, v in KNOWN_TOPICS.items()
                if not rel.startswith("/") and names.recorded_namespaces([topic], rel)
            ),
            None,
        )
    return None if k is None else _QOS[k[1]]


def rosbags_qos(profile: QoSProfile) -> Any:
    """rclpy QoSProfile -> rosbags ``Qos`` (for ``offered_qos_profiles`` in the metadata)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def dur(d: Any) -> Any:
        ns = int(getattr(d, "nanoseconds", 0))
        if ns <= 0:
            return QosTime(0, 0)  # the default ("unspecified")
        return QosTime(ns // 10**9, ns % 10**9)

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=dur(profile.deadline),
        lifespan=dur(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=dur(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


class UnknownMessageType(ValueError):
    """A type string the recorder does not import (see :func:`message_class`)."""


def message_class(msgtype: str) -> Any:
    """``pkg/msg/Name`` (or ``pkg/Name``) -> the rclpy message class.

    Only a message (``msg``) of a package of :data:`KNOWN_INTERFACE_PACKAGES` is imported:
    the package and name must be identifiers not starting with ``_``, and the attribute found
    must be a rosidl message class. Nothing is imported for any other string.

    Raises
    ------
    UnknownMessageType
        Malformed name, not a message, or a package outside the known ones.
    ValueError
        A known package or its type is not installed.
    """
    import importlib

    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(p.isidentifier() and not p.startswith("_") for p in parts):
        raise UnknownMessageType(f"malformed message type {msgtype!r}")
    pkg, kind, name = parts
    if kind != "msg":
        raise UnknownMessageType(f"{msgtype!r} is not a message type (pkg/msg/Name)")
    if pkg not in KNOWN_INTERFACE_PACKAGES:
        raise UnknownMessageType(
            f"{msgtype!r} is not of an interface package the recorder knows "
            f"({', '.join(sorted(KNOWN_INTERFACE_PACKAGES))})"
        )
    try:
        cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"message type {msgtype} not installed ({exc})") from exc
    if not isinstance(cls, type) or not hasattr(cls, "_TYPE_SUPPORT"):
        raise UnknownMessageType(f"{msgtype!r} names no message class")
    return cls


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` or an error it was raised from is an OSError of
    :data:`DISK_FULL_ERRNOS`."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in DISK_FULL_ERRNOS:
            return True
        e = e.__cause__ or e.__context__
    return False


def free_mb(path: str | Path) -> float:
    """Free space (MB = 10^6 bytes, for unprivileged writers) of the file system holding
    ``path``, or its nearest existing ancestor (the bag directory may not exist yet)."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return shutil.disk_usage(p).free / 1e6


#: The recorder's parameters (docs/parameters.md is generated from this table).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "output", str, "", description="bag directory to create; '' = voa_<UTC time> here"
    ),
    ParameterSpec(
        "topics",
        list[str],
        tuple(DEFAULT_TOPICS),
        description="topic names or shell patterns (relative ones resolve in the namespace)",
    ),
    ParameterSpec(
        "segment_seconds", float, 1.0, "s", above(0.0), "per bag file (the most lost on a kill)"
    ),
    ParameterSpec("discovery_period", float, 0.5, "s", above(0.0), "between topic discoveries"),
    ParameterSpec("storage", str, "mcap", description="storage plugin", choices=("mcap",)),
    ParameterSpec(
        "min_free_mb", float, 100.0, "MB", at_least(0.0), "free space below which recording stops"
    ),
    ParameterSpec(
        "after_stop_log",
        str,
        "",
        description="JSON lines of the messages taken after a stop; '' = <output>.after_stop.jsonl",
    ),
    ParameterSpec("lab_info", str, "", description="YAML stored as metadata custom_data voa_lab"),
)


class RecorderNode(Node):
    """Records matching topics into a segmented mcap bag (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__(names.RECORDER_NODE)
        v = declare_parameters(self, PARAMETERS)
        output = v["output"] or time.strftime("voa_%Y%m%d_%H%M%S", time.gmtime())
        # Relative names and patterns resolve in this node's namespace, as the graph's do, so
        # the recorder of a namespaced cell records that cell only; the bag stores full names.
        ns = self.get_namespace()
        self.patterns = [names.resolve_name(pat, ns) for pat in v["topics"]]
        self.known_topics = {names.resolve_name(t, ns): k for t, k in KNOWN_TOPICS.items()}
        seg, period = v["segment_seconds"], v["discovery_period"]
        self.min_free_mb = v["min_free_mb"]
        #: (stop time ns since the epoch, free MB, monotonic end of the drain) once free space
        #: fell below min_free_mb; messages received after the stop are counted in after_stop.
        self._low_space: tuple[int, float, float] | None = None
        self.after_stop = 0
        #: The recording ended for want of space (see :data:`EXIT_DISK_FULL`).
        self.disk_full = False
        #: What the recorder took after the stop and did not write: one JSON line per message
        #: (topic, received_ns, source_ns, seq, sha1 of the CDR bytes), written at the close
        #: to ``after_stop_log`` (default ``<output>.after_stop.jsonl``, next to the bag).
        self.after_stop_taken: list[dict[str, Any]] = []
        self.after_stop_log = (
            v["after_stop_log"] or f"{Path(output).as_posix().rstrip('/')}.after_stop.jsonl"
        )
        free = free_mb(output)
        if free < self.min_free_mb:
            raise OSError(
                errno.ENOSPC,
                f"only {free:.1f} MB free for {output}, min_free_mb is {self.min_free_mb:g}",
            )
        # A YAML mapping stored as custom_data["voa_lab"] of metadata.yaml (lab.launch.py: the
        # object, sensor and artifact_dir, so `voa evaluate` finds the artifact from the bag).
        lab_info = v["lab_info"]
        self.typestore = make_typestore()
        self.writer = SegmentedBagWriter(
            output,
            segment_seconds=seg,
            typestore=self.typestore,
            custom_data={"voa_lab": lab_info} if lab_info else None,
        )
        self._subs: dict[str, Any] = {}
        self._matched: dict[str, int] = {}
        self.dropped_unknown: set[str] = set()
        #: topic -> its type, for every topic not recorded because of its type (unknown
        #: package, not installed, not a message, several types): each logged once.
        self.skipped_types: dict[str, str] = {}
        for topic, (typ, kind) in self.known_topics.items():
            if self._wanted(topic):
                self._subscribe(topic, typ, _QOS[kind])
        self.create_timer(period, self._discover)
        self.create_timer(min(0.1, seg / 4), self._poll)
        self.get_logger().info(
            f"recording {self.patterns} into {self.writer.path} ({seg} s segments)"
        )

    def _wanted(self, topic: str) -> bool:
        return any(fnmatch.fnmatchcase(topic, pat) for pat in self.patterns)

    def _subscribe(self, topic: str, typ: str, qos: QoSProfile | None) -> None:
        try:
            cls = message_class(typ)
        except ValueError as exc:  # UnknownMessageType included: nothing was imported
            self._skip_type(topic, typ, str(exc))
            return
        if qos is None:
            qos = self._adapted_qos(topic)
        try:
            self.writer.add_topic(topic, typ, [rosbags_qos(qos)])
        except ValueError as exc:  # a type the bag's typestore has no definition of
            self._skip_type(topic, typ, str(exc))
            return

        # The metadata keeps the offered QoS (a replay re-offers it: latched depth 1), but the
        # reader queue is deeper: depth is no part of QoS matching, and a recorder stalled by a
        # segment write must not coalesce two latched messages into one.
        reader_qos = QoSProfile(
            depth=max(qos.depth, MIN_READER_DEPTH),
            history=HistoryPolicy.KEEP_LAST,
            reliability=qos.reliability,
            durability=qos.durability,
        )
        self._subs[topic] = self.create_subscription(
            cls, topic, self._on_message(topic), reader_qos, raw=True
        )
        self.get_logger().info(f"recording {topic} ({typ})")

    def _skip_type(self, topic: str, typ: str, why: str) -> None:
        """Do not record ``topic`` because of its type: logged once, counted."""
        if topic in self.dropped_unknown:
            return
        self.dropped_unknown.add(topic)
        self.skipped_types[topic] = typ
        self.get_logger().warning(
            f"not recording {topic}: {why} ({len(self.skipped_types)} topic(s) skipped for "
            "their type)"
        )

    def _on_message(self, topic: str) -> Any:
        """Callback storing a message at its middleware receive time (as ``ros2 bag record``
        does; the node clock if the middleware gives none)."""

        def on_message(data: bytes, info: Any) -> None:
            ts = int(info.get("received_timestamp", 0)) if isinstance(info, dict) else 0
            if self._low_space is not None and (ts <= 0 or ts > self._low_space[0]):
                self._took_after_stop(topic, data, info)  # listed, not written
                return
            try:
                self.writer.write(topic, ts if ts > 0 else self.get_clock().now().nanoseconds, data)
            except BagWriteError as exc:
                self._fail(exc)

        return on_message

    def _poll(self) -> None:
        """Write a due segment; stop recording when free space falls below ``min_free_mb``.

        The stop has two phases. At the trip the stop time is taken; for
        :data:`LOW_SPACE_DRAIN_S` more the executor keeps taking the messages already in the
        subscriptions' queues (received before the stop, so they belong in the bag: the
        margin ``min_free_mb`` keeps is for them), and messages received after the stop are
        counted, not written. Then the bag is closed and the node ends (exit code 2)."""
        if self._low_space is not None:
            stop_ns, free, drain_end = self._low_space
            if time.monotonic() < drain_end:
                return
            taken_until_ns = self._take_queued()
            buffered = self.writer.messages_buffered
            try:
                self.writer.close()  # writes the buffered messages into the kept margin
            except BagWriteError as exc:
                self._fail(exc)
            self.get_logger().error(
                f"recording stopped: {free:.1f} MB free on the disk of {self.writer.path}, "
                f"below min_free_mb {self.min_free_mb:g}; the bag is closed with "
                f"{self.writer.messages_written} messages (the last {buffered} written now): "
                f"every message received before the stop at {stop_ns} ns (system clock) is in "
                f"it; {self.after_stop} messages received after the stop are not recorded"
            )
            self._write_after_stop_log(stop_ns, taken_until_ns)
            self.disk_full = True
            raise NodeFailed(f"free space below min_free_mb ({free:.1f} MB)")
        free = free_mb(self.writer.path)
        if free < self.min_free_mb:
            self._low_space = (time.time_ns(), free, time.monotonic() + LOW_SPACE_DRAIN_S)
            self.get_logger().warning(
                f"{free:.1f} MB free, below min_free_mb {self.min_free_mb:g}: stopping; "
                f"writing the messages received until now ({LOW_SPACE_DRAIN_S:g} s to take "
                "them), then closing the bag"
            )
            return
        try:
            self.writer.poll()
        except BagWriteError as exc:
            self._fail(exc)

    def _took_after_stop(self, topic: str, data: bytes, info: Any) -> None:
        """A message received after the low-space stop: counted and listed, not written."""
        info = info if isinstance(info, dict) else {}
        self.after_stop += 1
        self.after_stop_taken.append(
            {
                "topic": topic,
                "received_ns": int(info.get("received_timestamp", 0)),
                "source_ns": int(info.get("source_timestamp", 0)),
                "seq": int(info.get("publication_sequence_number", 0)),
                "sha1": hashlib.sha1(data).hexdigest(),
            }
        )

    def _take_queued(self) -> int:
        """At the close: keep taking every message in the readers' queues for
        :data:`CLOSE_SETTLE_S`, so every message published before the returned time (system
        clock ns) has had that long to arrive and is taken. Each goes through the callback:
        written if received before the stop, else listed."""
        taken_until_ns = time.time_ns()
        end = time.monotonic() + CLOSE_SETTLE_S
        while True:
            last = time.monotonic() >= end  # one more round after the settle time
            for topic, sub in list(self._subs.items()):
                while True:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    self._on_message(topic)(got[0], got[1])
            if last:
                return taken_until_ns
            time.sleep(0.01)

    def _write_after_stop_log(self, stop_ns: int, taken_until_ns: int) -> None:
        """Write the list of the messages taken after the stop (JSON lines; the first line
        the stop, the close and the count) and log where it is."""
        head = {
            "stop_ns": stop_ns,
            "taken_until_ns": taken_until_ns,
            "messages": len(self.after_stop_taken),
            "bag": str(self.writer.path),
        }
        try:
            with open(self.after_stop_log, "w") as f:
                for row in (head, *self.after_stop_taken):
                    f.write(json.dumps(row) + "\n")
        except OSError as exc:  # the disk is full: the log line still says what was taken
            self.get_logger().error(f"after-stop list not written ({exc})")
        self.get_logger().error(
            f"after the stop: {len(self.after_stop_taken)} messages taken and not recorded, "
            f"listed in {self.after_stop_log}; every message published before {taken_until_ns} "
            "ns (system clock) is in the bag or in that list"
        )

    def _fail(self, exc: BagWriteError) -> None:
        """Log the lost messages, close what can be closed and end the node (exit code 2)."""
        self._note_disk_full(exc)
        self.writer.close()  # after a failure: only retries metadata.yaml, never raises
        self.get_logger().error(f"recording failed, the bag is closed: {exc}")
        raise NodeFailed(str(exc)) from exc

    def _note_disk_full(self, exc: BaseException) -> None:
        """Whether a failed write means a full disk (its errno, or the free space now)."""
        self.disk_full = (
            self.disk_full or is_disk_full(exc) or (free_mb(self.writer.path) < self.min_free_mb)
        )

    def _adapted_qos(self, topic: str) -> QoSProfile:
        infos = self.get_publishers_info_by_topic(topic)
        reliable = bool(infos) and all(
            i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos
        )
        latched = bool(infos) and all(
            i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos
        )
        return QoSProfile(
            depth=100,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )

    def _discover(self) -> None:
        for topic, sub in self._subs.items():
            n = sub.get_publisher_count()
            if n != self._matched.get(topic, 0):
                self._matched[topic] = n
                self.get_logger().info(f"{topic}: {n} publisher(s) matched")
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self.dropped_unknown or not self._wanted(topic):
                continue
            if len(types) != 1:
                self._skip_type(topic, ", ".join(types), f"several types {types}")
                continue
            self._subscribe(topic, types[0], None)

    def destroy_node(self) -> None:
        try:
            self.writer.close()
        except BagWriteError as exc:  # the last segment at a stop: reported, exit code 2 / 3
            self._note_disk_full(exc)
            self.get_logger().error(f"recording failed at the stop, the bag is closed: {exc}")
        self.get_logger().info(
            f"wrote {self.writer.path}: {self.writer.messages_written} messages in "
            f"{len(self.writer.files)} files"
        )
        if self.skipped_types:
            skipped = ", ".join(f"{t} ({typ})" for t, typ in sorted(self.skipped_types.items()))
            self.get_logger().warning(
                f"{len(self.skipped_types)} topic(s) not recorded for their type: {skipped}"
            )
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``recorder``; returns the exit code (construction errors propagate)."""
    # SIGINT and SIGTERM only *request* the stop, which is taken between two callbacks: a
    # KeyboardInterrupt raised inside a callback could strike between the rename of a finished
    # segment and the metadata rewrite.
    nodes: list[RecorderNode] = []
    refused_for_space: list[BaseException] = []

    def make_node() -> RecorderNode:
        try:
            nodes.append(RecorderNode())
        except OSError as exc:  # too little free space (or none to create the bag)
            if is_disk_full(exc):
                refused_for_space.append(exc)
            raise
        return nodes[-1]

    code = run_node(
        make_node,
        args=args,
        stop_on_signal=True,
        startup_errors=(OSError, ValueError),
        logger_name=names.RECORDER_NODE,
    )
    if refused_for_space:
        return EXIT_DISK_FULL
    if code == EXIT_OK and nodes and nodes[0].writer.failure is not None:
        code = EXIT_NODE_FAILED  # the final write at the stop failed (logged by destroy_node)
    if code == EXIT_NODE_FAILED and nodes and nodes[0].disk_full:
        return EXIT_DISK_FULL
    return code


if __name__ == "__main__":
    sys.exit(main())
