"""TF and joint states with plain rclpy publishers (tf2_ros is not needed).

``/tf_static`` carries the fixed frames (the arm bases, fixed sensor mounts) in one latched
``tf2_msgs/TFMessage`` per publisher, as tf2_ros's ``StaticTransformBroadcaster`` does: each
:meth:`TfPublisher.set_static` merges by child frame and republishes the whole set, because a
TRANSIENT_LOCAL depth-1 topic keeps only a publisher's last message. ``/tf`` carries moving
frames; :class:`TfPublisher` keeps the latest transform of each and republishes it with a fresh
stamp at a fixed rate, since tf2 listeners drop transforms older than their cache (10 s by
default) and a frame published once would vanish from RViz.

Frames (REP 105, names in :mod:`voa_core.names`): ``world`` (table surface, z up) is the root;
``world -> base_link`` (the actor arm) and ``world -> camera_arm_base_link`` are static; each
arm also gets the static ``base_link -> base`` (the UR controller's frame, ur_description's
yaw of pi). The helper publishes ``world -> laser`` / ``world -> camera_depth_optical_frame``
once the sensor is placed and ``world -> object_ml``.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from numpy.typing import NDArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage

from voa_core import names
from voa_core.transforms import matrix_to_position_quaternion

__all__ = [
    "ACTOR_PREFIX",
    "CAMERA_ARM_PREFIX",
    "UR_JOINT_NAMES",
    "QOS_JOINT_STATES",
    "QOS_TF",
    "JointStatePublisher",
    "QOS_TF_STATIC",
    "TfPublisher",
    "arm_base_transforms",
    "joint_state_msg",
    "placement_matrix",
    "transform_msg",
    "ur_joint_reader",
]

#: ``/tf``: as tf2_ros's ``TransformBroadcaster`` (reliable, volatile, depth 100).
QOS_TF = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
#: ``/tf_static``: as tf2_ros's ``StaticTransformBroadcaster`` (latched, depth 1).
QOS_TF_STATIC = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: Frame and joint-name prefixes of the two arms (ur_description's ``tf_prefix``): the actor's
#: ``base_link`` / ``shoulder_pan_joint``, the camera arm's ``camera_arm_base_link`` /
#: ``camera_arm_shoulder_pan_joint``.
ACTOR_PREFIX = ""
CAMERA_ARM_PREFIX = "camera_arm_"
#: The UR joint names (ur_description), in RTDE's ``actual_q`` order.
UR_JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

#: ``/joint_states``: robot_state_publisher's default subscription (reliable, depth 10).
QOS_JOINT_STATES = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

# ur_description: base_link -> base is a yaw of pi (``base`` is the controller's frame, the one
# RTDE poses and the placements in voa_core.ur5e_constants are expressed in).
_BASE_LINK_TO_BASE = np.diag([-1.0, -1.0, 1.0, 1.0])


def transform_msg(
    parent: str, child: str, matrix: NDArray[np.float64], stamp: Time
) -> TransformStamped:
    """``geometry_msgs/TransformStamped`` of ``child``'s pose in ``parent``.

    Parameters
    ----------
    parent, child : str
        Frame ids (no leading slash, tf2 style); they must differ.
    matrix : ndarray, shape (4, 4)
        Homogeneous transform parent <- child (m), a rigid motion.
    stamp : builtin_interfaces/Time

    Raises
    ------
    ValueError
        Empty or equal frame names, or a matrix that is not a finite (4, 4) transform.
    """
    if not parent or not child or parent == child:
        raise ValueError(f"frames must be two different names, got {parent!r} -> {child!r}")
    if parent.startswith("/") or child.startswith("/"):
        raise ValueError(f"tf2 frame names have no leading slash: {parent!r} -> {child!r}")
    t = np.asarray(matrix, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"transform must be a finite (4, 4) matrix, got shape {t.shape}")
    p, q = matrix_to_position_quaternion(t)
    msg = TransformStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = parent
    msg.child_frame_id = child
    tr, rot = msg.transform.translation, msg.transform.rotation
    tr.x, tr.y, tr.z = (float(v) for v in p)
    rot.x, rot.y, rot.z, rot.w = (float(v) for v in q)
    return msg


def placement_matrix(x: float, y: float, z: float, yaw: float) -> NDArray[np.float64]:
    """(4, 4) transform of a placement (x, y, z) m and yaw rad about the parent's z axis."""
    c, s = math.cos(yaw), math.sin(yaw)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = (x, y, z)
    return t


def arm_base_transforms(
    world_to_base: NDArray[np.float64], prefix: str, stamp: Time
) -> list[TransformStamped]:
    """Static frames of one UR arm: ``world -> <prefix>base_link -> <prefix>base``.

    Parameters
    ----------
    world_to_base : ndarray, shape (4, 4)
        The arm's controller ``base`` frame in ``world`` (m), as the placements of
        :mod:`voa_core.ur5e_constants` and the depth specs give it.
    prefix : str
        Frame prefix ("" (:data:`ACTOR_PREFIX`) for the actor arm, :data:`CAMERA_ARM_PREFIX`).
    stamp : builtin_interfaces/Time
    """
    base_link = f"{prefix}base_link"
    # base_link -> base is its own inverse (a yaw of pi), so world -> base_link = T @ Rz(pi).
    world_to_base_link = np.asarray(world_to_base, dtype=np.float64) @ _BASE_LINK_TO_BASE
    return [
        transform_msg(names.WORLD_FRAME, base_link, world_to_base_link, stamp),
        transform_msg(base_link, f"{prefix}base", _BASE_LINK_TO_BASE, stamp),
    ]


def joint_state_msg(positions: Sequence[float], prefix: str, stamp: Time) -> JointState:
    """``sensor_msgs/JointState`` of a UR arm's six joints (rad), names with ``prefix``.

    Raises
    ------
    ValueError
        Not six finite positions.
    """
    q = np.asarray(positions, dtype=np.float64)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ValueError(f"a UR arm has six finite joint positions, got {positions!r}")
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = [f"{prefix}{n}" for n in UR_JOINT_NAMES]
    msg.position = [float(v) for v in q]
    return msg


class TfPublisher:
    """``/tf_static`` and ``/tf`` of one node (see the module docstring).

    Parameters
    ----------
    node : rclpy Node
    rate_hz : float
        Rate (Hz, > 0) at which the moving frames are republished with a fresh stamp.
    ready : callable () -> bool, optional
        While it returns False the transforms are kept but not sent (a restarted node holds
        its first messages until its readers have matched, see
        :class:`voa_ros_common.reader_gate.ReaderGate`); :meth:`flush` sends them once it is
        True. Default: always ready.
    """

    def __init__(
        self, node: Node, rate_hz: float = 10.0, ready: Callable[[], bool] | None = None
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self._node = node
        self._ready = ready if ready is not None else (lambda: True)
        self._lock = threading.Lock()
        self._static: dict[str, TransformStamped] = {}
        self._moving: dict[str, TransformStamped] = {}
        self.pub_static = node.create_publisher(TFMessage, names.TF_STATIC_TOPIC, QOS_TF_STATIC)
        self.pub_tf = node.create_publisher(TFMessage, names.TF_TOPIC, QOS_TF)
        self._timer = node.create_timer(1.0 / rate_hz, self._republish)

    def now(self) -> Time:
        """The node clock's current time as a stamp."""
        return self._node.get_clock().now().to_msg()

    def set_static(self, transforms: Iterable[TransformStamped]) -> None:
        """Add or replace static transforms (by child frame) and republish the whole set."""
        with self._lock:
            for t in transforms:
                self._static[t.child_frame_id] = t
        self._send_static()

    def set_moving(self, transforms: Iterable[TransformStamped]) -> None:
        """Publish moving transforms now and keep republishing them (latest per child frame)."""
        batch = list(transforms)
        with self._lock:
            for t in batch:
                self._moving[t.child_frame_id] = t
        if self._ready():
            self.pub_tf.publish(TFMessage(transforms=batch))

    def remove_moving(self, child_frame: str) -> None:
        """Stop republishing ``child_frame`` (listeners drop it once their cache expires)."""
        with self._lock:
            self._moving.pop(child_frame, None)

    def flush(self) -> None:
        """Send the static set and the moving frames now (once :attr:`ready` turned True)."""
        self._send_static()
        self._republish()

    def _send_static(self) -> None:
        """The whole static set in one message (latched: a late listener gets all of it)."""
        with self._lock:
            static = list(self._static.values())
        if static and self._ready():
            self.pub_static.publish(TFMessage(transforms=static))

    def _republish(self) -> None:
        if not self._ready():
            return
        stamp = self.now()
        with self._lock:
            batch = list(self._moving.values())
            for t in batch:
                t.header.stamp = stamp
        if batch:
            self.pub_tf.publish(TFMessage(transforms=batch))


class JointStatePublisher:
    """``/joint_states`` of one UR arm from a reader of its joint positions (RTDE ``actual_q``).

    A daemon thread calls ``read_q`` at ``rate_hz`` and publishes each new reading; ``read_q``
    returns None while the arm is not connected (nothing is published then) and may raise: a
    failed read is logged and counted (:attr:`read_errors`), never fatal.

    Parameters
    ----------
    node : rclpy Node
    read_q : callable () -> sequence of 6 float (rad) or None
    prefix : str
        Joint-name prefix ("" (:data:`ACTOR_PREFIX`) for the actor arm, :data:`CAMERA_ARM_PREFIX`).
    rate_hz : float
        Polling rate (Hz, > 0).
    ready : callable () -> bool, optional
        Nothing is published while it returns False (as :class:`TfPublisher`'s ``ready``).
    """

    def __init__(
        self,
        node: Node,
        read_q: Callable[[], Sequence[float] | None],
        prefix: str = "",
        rate_hz: float = 10.0,
        ready: Callable[[], bool] | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self._node = node
        self._read_q = read_q
        self._prefix = prefix
        self._ready = ready if ready is not None else (lambda: True)
        self._period = 1.0 / rate_hz
        self.read_errors = 0
        self.published = 0
        self.pub = node.create_publisher(JointState, names.JOINT_STATES_TOPIC, QOS_JOINT_STATES)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="joint-states", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self._period):
            try:
                q = self._read_q()
            except Exception as exc:  # a dropped RTDE stream must not end the node
                self.read_errors += 1
                if self.read_errors == 1 or self.read_errors % 100 == 0:
                    self._node.get_logger().warning(
                        f"joint states: read failed ({self.read_errors} so far): {exc!r}"
                    )
                continue
            if q is None or not self._ready():
                continue
            # A Ctrl-C shuts the context down before the node closes this thread: a publish
            # then would raise from a dead handle, so the thread ends quietly instead.
            if not self._node.context.ok():
                return
            try:
                stamp = self._node.get_clock().now().to_msg()
                self.pub.publish(joint_state_msg(q, self._prefix, stamp))
            except Exception as exc:
                if not self._node.context.ok():
                    return
                self.read_errors += 1
                self._node.get_logger().warning(f"joint states: publish failed: {exc!r}")
                continue
            self.published += 1

    def close(self) -> None:
        """Stop polling (returns after the thread's current read)."""
        self._stop.set()
        self._thread.join(timeout=2.0)


def ur_joint_reader(
    controller: Any, is_connected: Callable[[], bool], fresh_s: float = 0.2
) -> Callable[[], Sequence[float] | None]:
    """A ``read_q`` for :class:`JointStatePublisher` over a ``voa_drivers`` ``URController``.

    During a motion the controller holds its lock and keeps ``last_state`` fresh, so a state
    newer than ``fresh_s`` (s) is used as is; otherwise (idle) the reader asks for a state,
    which takes the lock only briefly. Returns None while ``is_connected()`` is false.
    """

    def read() -> Sequence[float] | None:
        if not is_connected():
            return None
        st = controller.last_state
        if st is None or controller.rtde.age(st) > fresh_s:
            st = controller.state(timeout=0.5)
        return [float(v) for v in st.actual_q]

    return read
