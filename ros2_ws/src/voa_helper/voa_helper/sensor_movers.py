"""Sensor movers: bring the helper's sensor to the chosen configuration.

One interface, four ways, selected by the helper node's ``mover`` parameter:

``simulated``
    Calls the simulator's ``PlaceSensor`` service (the sim bridge moves the MuJoCo sensor).
``camera_arm``
    Moves the helper UR5e to the configuration's joint angles through the same URScript
    socket driver as the actor (``voa_drivers.ur``), limits checked before sending.
``mobile_lidar``
    Publishes the goal pose (``/voa/sensor_goal``) and waits for an arrival message
    (``geometry_msgs/PoseStamped`` on ``arrival_topic``) within a position tolerance.
``manual``
    An operator places the sensor and confirms with ``std_srvs/Trigger`` on
    ``~/sensor_placed``.
``none``
    The sensor is already where it must be (fixed sensor, replay, dry runs).

Every mover accepts a configuration of the artifact (its index and pose) or a searched view
(issue #23: index -1 and the pose itself, for the camera arm optionally the joints the search
found). A searched pose passes the limit checks of :mod:`voa_core.view_limits` first --
:meth:`LidarArea.check_pose` for a laser, :meth:`ArmViewLimits.check_joints` (joints given,
with the camera pose they must give) or :meth:`ArmViewLimits.check_camera_pose` (IK from the
arm's current joints) for the camera arm -- the same checks the search applied to every
candidate (:attr:`SensorMover.limits`, the helper's ``view_limits_from_model``); a pose outside
them, or any searched pose when the mover has no limits, is refused with a
``MoveResult(False, "refused: <limit>: ...")`` and nothing moves. The artifact's
configurations are not checked again (the artifact's own, vetted when it was prepared).

Every mover waits with a named timeout and returns a :class:`MoveResult`; none raises on a
failed move (the helper then declines to assist and says why). Every mover reports where its
sensor is (:attr:`SensorMover.current_pose`, world, None until known): the pose it last
reached, or for the mobile base the last arrival it heard; the helper's travel cost starts
from it. The simulated mover can take time like a real one: ``distance / travel_speed +
rotation / turn_speed`` seconds from its current pose before it places the sensor.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core import names
from voa_core.ur5e_kinematics import matrix_to_pose_vector
from voa_core.view_limits import ArmViewLimits, LidarArea, ViewLimitError

__all__ = [
    "MOVER_NAMES",
    "camera_arm_tcp_offset",
    "CameraArmMover",
    "ManualMover",
    "MobileLidarMover",
    "MoveResult",
    "NoMover",
    "SensorMover",
    "SimulatedMover",
    "check_view",
]

MOVER_NAMES = ("simulated", "camera_arm", "mobile_lidar", "manual", "none")


@dataclass(frozen=True)
class MoveResult:
    """``success``; ``message`` says why not; ``reached`` is the (4, 4) pose in world if known."""

    success: bool
    message: str = ""
    reached: NDArray[np.float64] | None = None


def check_view(
    limits: LidarArea | ArmViewLimits | None,
    pose: ArrayLike,
    joints: ArrayLike | None = None,
    q_seed: ArrayLike | None = None,
) -> NDArray[np.float64] | None:
    """Refuse a searched view outside ``limits`` (raises :class:`ViewLimitError`).

    Lidar (:class:`LidarArea`): the laser pose. Camera arm (:class:`ArmViewLimits`): the
    ``joints`` (6,) with the camera ``pose`` they must give, or, without joints, IK from
    ``q_seed`` (the arm's current joints) on its branch. Returns the joints the arm must take
    (None for a laser). No limits: every searched pose is refused (``no_limits``)."""
    p = np.asarray(pose, dtype=np.float64)
    if limits is None:
        raise ViewLimitError("no_limits", "the mover has no view limits to check a searched pose")
    if isinstance(limits, LidarArea):
        limits.check_pose(p)
        return None
    if joints is not None and len(np.asarray(joints).reshape(-1)):
        q = np.asarray(joints, dtype=np.float64).reshape(-1)
        if q.shape != (6,):
            raise ViewLimitError("joint_limits", f"the camera arm needs 6 joints, got {q.size}")
        limits.check_joints(q, p)
        return q
    if q_seed is None:
        raise ViewLimitError("ik", "no joints and no current joints to solve IK from")
    return limits.check_camera_pose(p, q_seed)


class SensorMover(ABC):
    """Moves the sensor to a configuration and reports when it is there."""

    name: str = ""
    #: Where the sensor is now, (4, 4) sensor -> world, or None while unknown; every mover
    #: sets it to the pose it reached after a successful move.
    current_pose: NDArray[np.float64] | None = None
    #: Where a searched view may be (:func:`voa_core.view_search.view_limits_from_model`):
    #: a searched pose (index -1) outside them is refused; None refuses every searched pose.
    limits: LidarArea | ArmViewLimits | None = None

    @abstractmethod
    def move_to(
        self,
        config_index: int,
        pose: NDArray[np.float64],
        timeout: float,
        joints: ArrayLike | None = None,
    ) -> MoveResult:
        """Bring the sensor to ``pose`` ((4, 4) world, sensor frame) within ``timeout`` s:
        configuration ``config_index``, or a searched view (-1; ``joints``: the camera arm's
        joints for it, if the search gave them)."""

    def refusal(
        self, config_index: int, pose: ArrayLike, joints: ArrayLike | None = None
    ) -> MoveResult | None:
        """The refusal of a searched pose outside :attr:`limits`, or None (go ahead)."""
        if config_index >= 0:
            return None
        try:
            check_view(self.limits, pose, joints, self._q_seed())
        except ViewLimitError as exc:
            return MoveResult(False, f"refused: {exc.limit}: {exc}")
        return None

    def _q_seed(self) -> NDArray[np.float64] | None:
        """The camera arm's current joints for IK (None: the mover has no arm)."""
        return None

    def cancel(self) -> None:  # noqa: B027 (optional hook)
        """Stop a move in progress (any thread; before shutdown). Movers that command no
        motion themselves have nothing to stop."""

    def close(self) -> None:  # noqa: B027 (optional hook)
        """Release connections; safe to call twice."""


class NoMover(SensorMover):
    name = "none"

    def move_to(
        self,
        config_index: int,
        pose: NDArray[np.float64],
        timeout: float,
        joints: ArrayLike | None = None,
    ) -> MoveResult:
        refused = self.refusal(config_index, pose, joints)
        if refused is not None:
            return refused
        self.current_pose = np.array(pose, dtype=np.float64)
        return MoveResult(True, "sensor assumed in place", pose)


class SimulatedMover(SensorMover):
    """Calls ``voa_interfaces/srv/PlaceSensor`` on the simulator.

    Parameters
    ----------
    node : rclpy.node.Node
        The helper node; its executor must be spinning in another thread.
    service : str
        Service name, default :data:`voa_core.names.PLACE_SENSOR_SERVICE`.
    """

    name = "simulated"

    def __init__(
        self,
        node: Any,
        service: str = names.PLACE_SENSOR_SERVICE,
        travel_speed: float = 0.0,
        turn_speed: float = 0.0,
    ) -> None:
        from voa_interfaces.srv import PlaceSensor

        self._srv_type = PlaceSensor
        self._node = node
        self._client = node.create_client(PlaceSensor, service)
        self._service = service
        #: m/s and rad/s of the simulated travel (0: placed at once).
        self.travel_speed = float(travel_speed)
        self.turn_speed = float(turn_speed)
        self._cancelled = threading.Event()

    def travel_time(self, pose: NDArray[np.float64]) -> float:
        """Seconds the move from :attr:`current_pose` to ``pose`` takes (0 when unknown)."""
        from voa_core.sensing_cost import pose_distance

        if self.current_pose is None:
            return 0.0
        dist, angle = pose_distance(self.current_pose, pose)
        t = 0.0
        if self.travel_speed > 0:
            t += float(dist) / self.travel_speed
        if self.turn_speed > 0:
            t += float(angle) / self.turn_speed
        return t

    def move_to(
        self,
        config_index: int,
        pose: NDArray[np.float64],
        timeout: float,
        joints: ArrayLike | None = None,
    ) -> MoveResult:
        from voa_ros_common.conversions import matrix_to_pose_msg

        refused = self.refusal(config_index, pose, joints)
        if refused is not None:
            return refused
        deadline = time.monotonic() + timeout
        travel = self.travel_time(pose)
        if travel > timeout:
            return MoveResult(False, f"the move takes {travel:.2f} s, more than {timeout} s")
        if self._cancelled.wait(travel):  # the simulated drive, interruptible
            return MoveResult(False, "mover cancelled")
        if not self._client.wait_for_service(timeout_sec=max(0.0, timeout)):
            return MoveResult(False, f"service {self._service} not available after {timeout} s")
        req = self._srv_type.Request()
        req.target.header.frame_id = names.WORLD_FRAME
        req.target.pose = matrix_to_pose_msg(pose)
        req.config_index = int(config_index)
        req.timeout = float(timeout)
        if joints is not None:
            req.joints = [float(v) for v in np.asarray(joints, dtype=np.float64).reshape(-1)]
        future = self._client.call_async(req)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(max(0.0, deadline - time.monotonic())):
            future.cancel()
            return MoveResult(False, f"no answer from {self._service} within {timeout} s")
        res = future.result()
        if res is None or not res.success:
            return MoveResult(False, getattr(res, "message", "service call failed"))
        from voa_ros_common.conversions import pose_msg_to_matrix

        reached = pose_msg_to_matrix(res.reached.pose)
        self.current_pose = reached
        return MoveResult(True, res.message, reached)

    def cancel(self) -> None:
        """Stop a simulated drive in progress."""
        self._cancelled.set()


class MobileLidarMover(SensorMover):
    """Publishes the goal and waits for the base to report arrival near it.

    The goal goes out on ``goal_topic`` (``geometry_msgs/PoseStamped``, frame ``world``); the
    base answers on ``arrival_topic`` with the pose it reached. Arrival counts when it is within
    ``position_tolerance`` m of the goal.
    """

    name = "mobile_lidar"

    def __init__(
        self,
        node: Any,
        goal_topic: str = names.SENSOR_GOAL_TOPIC,
        arrival_topic: str = names.SENSOR_ARRIVED_TOPIC,
        position_tolerance: float = 0.02,
    ) -> None:
        from geometry_msgs.msg import PoseStamped

        from voa_ros_common.qos import QOS_RELIABLE

        self._node = node
        self._tol = float(position_tolerance)
        self._pub = node.create_publisher(PoseStamped, goal_topic, QOS_RELIABLE)
        self._arrived: NDArray[np.float64] | None = None
        self._event = threading.Event()
        self._cancelled = threading.Event()
        node.create_subscription(PoseStamped, arrival_topic, self._on_arrival, QOS_RELIABLE)
        self._arrival_topic = arrival_topic

    def _on_arrival(self, msg: Any) -> None:
        from voa_ros_common.conversions import pose_msg_to_matrix

        self._arrived = pose_msg_to_matrix(msg.pose)
        self.current_pose = self._arrived  # the base says where it is, goal or not
        self._event.set()

    def move_to(
        self,
        config_index: int,
        pose: NDArray[np.float64],
        timeout: float,
        joints: ArrayLike | None = None,
    ) -> MoveResult:
        from geometry_msgs.msg import PoseStamped

        from voa_ros_common.conversions import matrix_to_pose_msg

        if self._cancelled.is_set():
            return MoveResult(False, "mover cancelled")
        refused = self.refusal(config_index, pose, joints)
        if refused is not None:
            return refused
        self._event.clear()
        goal = PoseStamped()
        goal.header.frame_id = names.WORLD_FRAME
        goal.header.stamp = self._node.get_clock().now().to_msg()
        goal.pose = matrix_to_pose_msg(pose)
        self._pub.publish(goal)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self._event.wait(max(0.0, deadline - time.monotonic())):
                if self._cancelled.is_set():
                    return MoveResult(False, "cancelled while waiting for the base")
                self._event.clear()
                reached = self._arrived
                if (
                    reached is not None
                    and np.linalg.norm(reached[:3, 3] - pose[:3, 3]) <= self._tol
                ):
                    return MoveResult(True, "arrived", reached)
        return MoveResult(
            False, f"no arrival within {self._tol} m on {self._arrival_topic} after {timeout} s"
        )

    def cancel(self) -> None:
        """Stop waiting for the base (the base itself is driven by its own stack)."""
        self._cancelled.set()
        self._event.set()


class ManualMover(SensorMover):
    """An operator places the sensor, then calls ``~/sensor_placed`` (``std_srvs/Trigger``)."""

    name = "manual"

    def __init__(self, node: Any) -> None:
        from std_srvs.srv import Trigger
        from visualization_msgs.msg import MarkerArray

        from voa_ros_common.qos import QOS_LATCHED

        self._node = node
        # Where to put the sensor, in RViz (a latched topic of its own: the helper's marker
        # array is rebuilt as a whole and would drop it).
        self._pub_marker = node.create_publisher(
            MarkerArray, names.SENSOR_GOAL_MARKER_TOPIC, QOS_LATCHED
        )
        self._event = threading.Event()
        self._cancelled = threading.Event()
        self._waiting = False
        node.create_service(Trigger, names.SENSOR_PLACED_SERVICE, self._on_placed)

    def _on_placed(self, _req: Any, res: Any) -> Any:
        res.success = self._waiting
        res.message = "thanks" if self._waiting else "no placement requested"
        if self._waiting:
            self._event.set()
        return res

    def move_to(
        self,
        config_index: int,
        pose: NDArray[np.float64],
        timeout: float,
        joints: ArrayLike | None = None,
    ) -> MoveResult:
        if self._cancelled.is_set():
            return MoveResult(False, "mover cancelled")
        refused = self.refusal(config_index, pose, joints)
        if refused is not None:
            return refused
        self._event.clear()
        self._waiting = True  # before the request is shown: a prompt confirmation counts
        self._pub_marker.publish(goal_marker(pose, config_index, self._node.get_clock()))
        self._node.get_logger().info(placement_request(config_index, pose, timeout, self._node))
        try:
            if self._event.wait(timeout):
                if self._cancelled.is_set():
                    return MoveResult(False, "cancelled while waiting for the operator")
                self.current_pose = np.array(pose, dtype=np.float64)
                return MoveResult(True, "operator confirmed", pose)
            return MoveResult(False, f"operator did not confirm within {timeout} s")
        finally:
            self._waiting = False

    def cancel(self) -> None:
        """Stop waiting for the operator."""
        self._cancelled.set()
        self._event.set()


def goal_marker(pose: NDArray[np.float64], config_index: int, clock: Any) -> Any:
    """The placement goal in RViz: an arrow at ``pose`` along the sensor's +x (world), yellow
    for a searched view, cyan for a configuration, with the pose's text above it
    (``visualization_msgs/MarkerArray``, namespace ``sensor_goal``)."""
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    from voa_ros_common.conversions import matrix_to_pose_msg

    p = np.asarray(pose, dtype=np.float64)
    stamp = clock.now().to_msg()
    colour = (
        ColorRGBA(r=1.0, g=0.85, b=0.0, a=0.95)
        if config_index < 0
        else ColorRGBA(r=0.0, g=0.8, b=1.0, a=0.95)
    )
    arrow = Marker()
    arrow.header.frame_id, arrow.header.stamp = names.WORLD_FRAME, stamp
    arrow.ns, arrow.id, arrow.type, arrow.action = "sensor_goal", 0, Marker.ARROW, Marker.ADD
    arrow.pose = matrix_to_pose_msg(p)
    arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.1, 0.015, 0.015
    arrow.color = colour
    text = Marker()
    text.header.frame_id, text.header.stamp = names.WORLD_FRAME, stamp
    text.ns, text.id, text.type, text.action = "sensor_goal", 1, Marker.TEXT_VIEW_FACING, Marker.ADD
    text.pose.position.x, text.pose.position.y = float(p[0, 3]), float(p[1, 3])
    text.pose.position.z = float(p[2, 3]) + 0.08
    text.pose.orientation.w = 1.0
    text.scale.z = 0.03
    text.color = colour
    what = "searched view" if config_index < 0 else f"configuration {config_index}"
    text.text = f"place here: {what} ({p[0, 3]:.3f}, {p[1, 3]:.3f}, {p[2, 3]:.3f}) m"
    return MarkerArray(markers=[arrow, text])


def placement_request(
    config_index: int, pose: NDArray[np.float64], timeout: float, node: Any
) -> str:
    """What the operator reads when the helper waits for a hand placement (#26): the position,
    the height above the table, the yaw of the sensor's +x about world z, the service that
    confirms it (or ``voa lab placed``) and what happens after ``timeout``."""
    p = np.asarray(pose, dtype=np.float64)
    yaw = float(np.degrees(np.arctan2(p[1, 0], p[0, 0])))
    service = f"{node.get_fully_qualified_name()}/sensor_placed"
    what = (
        "the searched view (outside the fixed configurations; marker sensor_goal in RViz)"
        if config_index < 0
        else f"configuration {config_index}"
    )
    return (
        f"place the sensor at {what}: x {p[0, 3]:.3f} m, y {p[1, 3]:.3f} m "
        f"(world), height {p[2, 3]:.3f} m above the table, yaw {yaw:+.1f} deg (its +x about "
        f"world z); then `voa lab placed` (or `ros2 service call {service} "
        f"std_srvs/srv/Trigger`) within {timeout:g} s, else the helper declines and the actor "
        "grasps on its prior"
    )


def camera_arm_tcp_offset(camera_offset: ArrayLike | None) -> NDArray[np.float64]:
    """Default TCP of the camera arm, ``[x, y, z, rx, ry, rz]`` (m, axis-angle rad) in tool0.

    The camera arm carries the depth camera, not the actor's gripper: its TCP is the camera's
    optical frame (``camera_offset``, the (4, 4) tool0 -> camera transform the artifact's
    configurations were computed with), so the workspace box checks the camera body from the
    flange to the lens. None (no camera offset known): the flange itself (zeros).
    """
    if camera_offset is None:
        return np.zeros(6)
    t = np.asarray(camera_offset, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"camera_offset must be a finite (4, 4) transform, got shape {t.shape}")
    return matrix_to_pose_vector(t)


class CameraArmMover(SensorMover):
    """Moves the helper UR5e to the configuration's joint angles (URScript ``movej``).

    Parameters
    ----------
    joint_configs : ndarray, shape (X, 6)
        Joint angles (rad) of every depth-camera configuration in the artifact.
    controller : voa_drivers.ur.motion.URController
        Connected driver of the helper arm (limits are checked by the driver before sending):
        its :class:`~voa_drivers.ur.safety.SafetyLimits` are the camera arm's own (the helper
        node's ``camera_arm_safety.*`` parameters, TCP ``camera_arm_tcp_offset``, by default
        the camera, :func:`camera_arm_tcp_offset`), never the actor's.
    """

    name = "camera_arm"

    def __init__(
        self,
        joint_configs: NDArray[np.float64],
        controller: Any,
        limits: ArmViewLimits | None = None,
    ) -> None:
        self._q = np.asarray(joint_configs, dtype=np.float64)
        if self._q.ndim != 2 or self._q.shape[1] != 6:
            raise ValueError(f"joint_configs must be (X, 6), got {self._q.shape}")
        self._controller = controller
        self.limits = limits
        #: The joints of the last move (the IK seed of the next searched pose without joints).
        self.current_q: NDArray[np.float64] | None = None

    @property
    def controller(self) -> Any:
        """The arm's driver (the helper reads its joint states for ``/joint_states``)."""
        return self._controller

    def _q_seed(self) -> NDArray[np.float64] | None:
        if self.current_q is not None:
            return self.current_q
        try:  # the arm's joints now, from its driver
            st = self._controller.state(timeout=0.5)
            return np.asarray(st.actual_q, dtype=np.float64)
        except Exception:  # no state: the first configuration's branch
            return np.array(self._q[0])

    def move_to(
        self,
        config_index: int,
        pose: NDArray[np.float64],
        timeout: float,
        joints: ArrayLike | None = None,
    ) -> MoveResult:
        if config_index < 0:  # a searched view: the search's joints or IK, inside the limits
            try:
                q = check_view(self.limits, pose, joints, self._q_seed())
            except ViewLimitError as exc:
                return MoveResult(False, f"refused: {exc.limit}: {exc}")
            assert q is not None
        elif config_index < self._q.shape[0]:
            q = self._q[config_index]
        else:
            return MoveResult(False, f"configuration {config_index} has no joint angles")
        try:
            self._controller.movej(q, timeout=timeout)  # the driver checks its own limits
        except Exception as exc:  # the driver's error tree; report, never retry blindly
            self.current_pose = None  # stopped somewhere on the way
            self.current_q = None
            return MoveResult(False, f"camera arm: {exc}")
        self.current_pose = np.array(pose, dtype=np.float64)
        self.current_q = np.array(q, dtype=np.float64)
        return MoveResult(True, "camera arm in place", pose)

    def cancel(self) -> None:
        self._controller.cancel_motion("helper node shutting down")

    def close(self) -> None:
        self._controller.close()
