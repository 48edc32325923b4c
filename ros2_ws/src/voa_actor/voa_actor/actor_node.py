"""The ``actor`` node: belief, Bayes update on the helper's observation, grasp choice, execution.

Per ``/voa/episode``: start from the drop prior of the artifact and publish it (latched) on
``/voa/actor_belief``; wait for the helper's ``SensorChoice``. If it assists, wait for the
``Assistance`` (``assistance_timeout``), validate the observation, update the belief and
publish it. A sequential helper (``SensorChoice.sequential``) decides again after every
observation: the actor then waits for its next ``SensorChoice`` (``decision_timeout``) and
grasps after the final one (``assist = false``); an observation it rejects is answered with
its unchanged belief (``source: rejected_observation``) so the helper can go on. Then it
chooses the grasp of maximal expected score and executes it through the UR5e
URScript driver and the 2FG7 client (``execution: ur``), through ``ur_rtde``'s control
interface and the 2FG7 client (``execution: ur_rtde``:
:class:`~voa_drivers.ur.rtde_control_arm.RTDEControlArm`, the same limit and ready checks
before every command; ur_rtde uses the controller's fixed ports 30004, 29999 and 30003) or only
plan and check it (``execution: dry_run``), and publish ``GraspOutcome``. Without a decision
or an observation in time, the actor grasps on its current belief. A rejected observation
(wrong object, configuration, size, encoding, all beams invalid) is logged with its reason and
counted, and leaves the belief unchanged; a degenerate update keeps the prior and says so.

A SensorChoice or Assistance that arrives before its Episode (DDS orders messages per topic
only; a replay has no causality) is held until that episode starts (``EARLY_EPISODES_KEPT``);
an Assistance for an episode that has ended is rejected (``wrong_episode``) and counted.

Motions run at ``joint_speed`` (rad/s, movej) and ``tool_speed`` (m/s, movel), refused at start
when outside the arm's safety limits: the parameters ``safety.<name>`` (workspace box, joint
limits, speed and acceleration caps; :data:`voa_drivers.ur.safety.PARAMETER_NAMES`) with the
TCP ``tcp_offset``; the lab sets its box in ``lab.yaml``. A lidar scan is used when
``min_measured_fraction`` of the object's beams were measured (:mod:`voa_core.scan_coverage`).
Stopping the node (SIGINT / SIGTERM) mid-grasp cancels the motion: the driver stops the program
on the controller and no later step is commanded.

Parameters: the table :data:`PARAMETERS`, declared and checked by
:func:`voa_ros_common.parameters.declare_parameters` before the artifact loads (a key it does
not declare, e.g. ``joint_sped``, stops the start); docs/parameters.md is generated from it.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from voa_actor.belief_tracker import ActorBelief, ObservationRejected, RejectReason
from voa_actor.grasp_execution import GraspExecutor, GraspReport, grasp_report
from voa_actor.grasp_planning import GraspGeometry, plan_drop, plan_grasp
from voa_actor.ur_diagnostics import ur_driver_status
from voa_core import names
from voa_core.artifact import ObjectModel, load_artifact, pose_set_id
from voa_core.depth_image import DepthImageError, depth_to_metres, downsample_depth
from voa_core.scan_coverage import DEFAULT_MIN_MEASURED_FRACTION
from voa_core.transforms import yaw_matrix
from voa_core.update_function import resolve_update_function
from voa_core.ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD, UR5E_HOME_Q
from voa_drivers.twofg7 import TwoFG7Client
from voa_drivers.ur.dashboard import DASHBOARD_PORT
from voa_drivers.ur.motion import URController
from voa_drivers.ur.rtde import MAX_CLOCK_DRIFT, RTDE_PORT
from voa_drivers.ur.rtde_control_arm import RTDEControlArm
from voa_drivers.ur.safety import (
    PARAMETER_DESCRIPTIONS,
    PARAMETER_NAMES,
    PARAMETER_UNITS,
    SafetyLimits,
    finger_box,
)
from voa_interfaces.msg import Assistance, Episode, GraspOutcome, PoseBelief, SensorChoice
from voa_ros_common.diagnostics import DiagnosticsPublisher, Level, Status
from voa_ros_common.node_runner import run_node
from voa_ros_common.parameters import (
    ParameterSpec,
    above,
    at_least,
    between,
    declare_parameters,
    spec_group,
)
from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE
from voa_ros_common.tf import JointStatePublisher, TfPublisher, arm_base_transforms, ur_joint_reader

EXECUTION_MODES = ("dry_run", "ur", "ur_rtde")
#: Relative tolerance on a LaserScan's angle_min / angle_increment against the artifact's.
SCAN_ANGLE_TOL = 1e-4
#: Episodes not started yet whose early SensorChoice / Assistance are held (oldest dropped).
EARLY_EPISODES_KEPT = 16
#: Ended episodes remembered, so their late messages are rejected rather than held.
FINISHED_EPISODES_KEPT = 256


#: Prefix of the actor arm's safety limits (``safety.max_joint_speed``, ...).
SAFETY = "safety."
#: The driver's limits the actor takes as ``safety.<name>`` (its TCP is ``tcp_offset``).
_LIMIT_NAMES = tuple(name for name in PARAMETER_NAMES if name != "tcp_offset")
#: Limits whose default is the artifact's gripper (``[]`` in the table).
_GRIPPER_LIMITS = ("finger_box_min", "finger_box_max")
_LIMIT_DEFAULTS = SafetyLimits().as_parameters()
_PORT = between(1, 65535)

#: The actor's parameters (docs/parameters.md is generated from this table).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "artifact_dir", str, "", description="object-model artifact folder (voa prepare); required"
    ),
    ParameterSpec(
        "update_function",
        str,
        "auto",
        description="belief update: auto (the artifact's calibrated likelihood if it holds one, "
        "else the paper's tau2 / tau5), a stored name, or '' (the first stored)",
    ),
    ParameterSpec(
        "decision_timeout", float, 15.0, "s", above(0.0), "wait this long for the SensorChoice"
    ),
    ParameterSpec(
        "assistance_timeout", float, 30.0, "s", above(0.0), "wait this long for the observation"
    ),
    ParameterSpec(
        "execution",
        str,
        "dry_run",
        description="dry_run: plan and check, send nothing; ur: the URScript / RTDE driver; "
        "ur_rtde: ur_rtde's control interface",
        choices=EXECUTION_MODES,
    ),
    ParameterSpec("robot_host", str, "127.0.0.1", description="UR controller address"),
    ParameterSpec("script_port", int, 30002, "", _PORT, "URScript port"),
    ParameterSpec("rtde_port", int, RTDE_PORT, "", _PORT, "RTDE port"),
    ParameterSpec("dashboard_port", int, DASHBOARD_PORT, "", _PORT, "dashboard port"),
    ParameterSpec("gripper_host", str, "127.0.0.1", description="2FG7 Compute Box address"),
    ParameterSpec("gripper_port", int, 41414, "", _PORT, "2FG7 XML-RPC port"),
    ParameterSpec(
        "base_in_world",
        list[float],
        DEFAULT_ACTOR_BASE_IN_WORLD,
        "m, rad",
        description="the arm's base in world: x, y, z, yaw about world z",
        length=4,
    ),
    ParameterSpec(
        "tcp_offset",
        list[float],
        (0.0, 0.0, 0.175, 0.0, 0.0, 0.0),
        "m, rad",
        description="TCP in tool0 (UR pose vector x, y, z, rx, ry, rz); the grasp planning "
        "and the safety limits use it",
        length=6,
    ),
    ParameterSpec(
        "home_q", list[float], UR5E_HOME_Q, "rad", description="start / retreat joints", length=6
    ),
    ParameterSpec("approach_distance", float, 0.10, "m", at_least(0.0), "pre-grasp stand-off"),
    ParameterSpec("lift_height", float, 0.15, "m", at_least(0.0), "lift after closing"),
    ParameterSpec(
        "drop_area_radius",
        float,
        0.10,
        "m",
        at_least(0.0),
        "a held object is let go within this of the episode's drop point",
    ),
    ParameterSpec(
        "drop_release_height",
        float,
        0.30,
        "m",
        at_least(0.0),
        "TCP height above the table when letting a held object go over the drop area",
    ),
    ParameterSpec(
        "joint_speed",
        float,
        0.5,
        "rad/s",
        above(0.0),
        "movej speed (at most safety.max_joint_speed)",
    ),
    ParameterSpec(
        "tool_speed",
        float,
        0.1,
        "m/s",
        above(0.0),
        "movel TCP speed (at most safety.max_tool_speed)",
    ),
    ParameterSpec(
        "rtde_clock_drift",
        float,
        MAX_CLOCK_DRIFT,
        "s/s",
        at_least(0.0),
        "how fast the controller clock may fall behind this computer's (RTDE state age); 1.0 "
        "for a simulated controller that can run slower than real time",
    ),
    ParameterSpec(
        "min_measured_fraction",
        float,
        DEFAULT_MIN_MEASURED_FRACTION,
        "",
        between(0.0, 1.0),
        "a scan is used when this share of the object's beams is measured (not NaN)",
    ),
    *(
        ParameterSpec(
            spec.name,
            spec.type,
            (),
            spec.unit,
            description=f"{spec.description}; [] = the artifact's gripper",
        )
        if spec.name.removeprefix(SAFETY) in _GRIPPER_LIMITS
        else spec
        for spec in spec_group(
            SAFETY,
            {name: _LIMIT_DEFAULTS[name] for name in _LIMIT_NAMES},
            PARAMETER_DESCRIPTIONS,
            PARAMETER_UNITS,
            description_prefix="actor arm safety: ",
        )
    ),
)


@dataclass
class _EpisodeInbox:
    """Messages of the current episode, filled by callbacks, read by the worker."""

    episode_id: str = ""
    choice: SensorChoice | None = None
    assistance: Assistance | None = None
    event: threading.Event = field(default_factory=threading.Event)
    #: Messages received so far: a sequential helper sends several choices and observations.
    n_choices: int = 0
    n_assistance: int = 0


def scan_to_ranges(msg: Any, model: ObjectModel) -> np.ndarray:
    """LaserScan -> (B,) float32 ranges in the artifact's beam convention; raises
    :class:`ObservationRejected` if the scan geometry differs from the model's."""
    lidar = model.lidar
    ranges = np.asarray(msg.ranges, dtype=np.float32)
    if lidar is None:
        raise ObservationRejected(RejectReason.WRONG_SENSOR, "the artifact has no lidar model")
    if ranges.shape != (lidar.n_beams,):
        raise ObservationRejected(
            RejectReason.WRONG_SHAPE, f"{ranges.size} beams, the model has {lidar.n_beams}"
        )
    inc = float(msg.angle_increment)
    if not (math.isfinite(inc) and math.isfinite(float(msg.angle_min))):
        # NaN compares False with everything: the tolerance test below would let it through.
        raise ObservationRejected(
            RejectReason.WRONG_SHAPE,
            f"scan angles are not finite (min {msg.angle_min}, increment {msg.angle_increment})",
        )
    if (
        abs(inc - lidar.angle_increment) > SCAN_ANGLE_TOL * lidar.angle_increment
        or abs(float(msg.angle_min) - lidar.angle_min) > SCAN_ANGLE_TOL
    ):
        raise ObservationRejected(
            RejectReason.WRONG_SHAPE,
            f"scan angles (min {msg.angle_min}, increment {inc}) differ from the model's "
            f"(min {lidar.angle_min}, increment {lidar.angle_increment})",
        )
    return ranges


def depth_to_observation(msg: Any, model: ObjectModel) -> np.ndarray:
    """Image (32FC1 m or 16UC1 mm) -> the artifact's similarity resolution, float32 m."""
    try:
        depth = depth_to_metres(
            msg.encoding, msg.width, msg.height, msg.step, msg.is_bigendian, bytes(msg.data)
        )
    except DepthImageError as exc:
        raise ObservationRejected(RejectReason.WRONG_SHAPE, str(exc)) from exc
    intr = model.intrinsics
    if intr is not None and depth.shape != (intr.height, intr.width):
        raise ObservationRejected(
            RejectReason.WRONG_SHAPE,
            f"image {depth.shape[1]}x{depth.shape[0]}, the model's camera is "
            f"{intr.width}x{intr.height}",
        )
    return downsample_depth(depth, model.downsample) if model.downsample > 1 else depth


class ActorNode(Node):
    """Belief, grasp choice and execution (see the module docstring)."""

    def __init__(self, **node_options: Any) -> None:
        # node_options go to rclpy's Node (e.g. ``context=`` for a test's private context).
        super().__init__(names.ACTOR_NODE, **node_options)
        # Every parameter from the one table, checked before the artifact loads.
        v = declare_parameters(self, PARAMETERS)
        path = v["artifact_dir"]
        self.decision_timeout = v["decision_timeout"]
        self.assistance_timeout = v["assistance_timeout"]
        self.execution = v["execution"]
        robot_host = v["robot_host"]
        script_port, rtde_port, dashboard_port = (
            v["script_port"],
            v["rtde_port"],
            v["dashboard_port"],
        )
        gripper_host, gripper_port = v["gripper_host"], v["gripper_port"]
        self.drop_area_radius = v["drop_area_radius"]
        self.drop_release_height = v["drop_release_height"]
        joint_speed, tool_speed = v["joint_speed"], v["tool_speed"]
        clock_drift = v["rtde_clock_drift"]
        if not path:
            raise ValueError("parameter artifact_dir is required")

        self.model: ObjectModel = load_artifact(path)
        self.update_function = resolve_update_function(self.model, v["update_function"])
        self.belief = ActorBelief(
            self.model.pose_set.weights,
            self.model.grasp_scores,
            self.model.similarity_input(),
            self.model.similarity_function(self.update_function),
            min_measured_fraction=v["min_measured_fraction"],
        )
        bx, by, bz, byaw = v["base_in_world"]
        # Open as wide before the approach as the grasp generation assumed (both sides).
        margin = float(self.model.spec.get("grasps", {}).get("pre_grasp_margin", 0.0075))
        self.geometry = GraspGeometry(
            base_in_world=yaw_matrix(bx, by, bz, byaw),
            tcp_offset=np.asarray(v["tcp_offset"], dtype=np.float64),
            home_q=np.asarray(v["home_q"], dtype=np.float64),
            approach_distance=v["approach_distance"],
            lift_height=v["lift_height"],
            open_margin_mm=2000.0 * margin,
        )
        self._controller: URController | None = None
        self._gripper: TwoFG7Client | None = None
        self._executor: GraspExecutor | None = None
        self._connected = False
        self._may_hold = False  # the last grasp closed and nothing opened since
        # This arm's safety limits: ROS parameters ``safety.<name>`` (the lab sets its box in
        # lab.yaml); the TCP is ``tcp_offset``, one value for the grasp planning and the limits.
        self.limits = self._limits(v, self.geometry.tcp_offset)
        if self.execution in ("ur", "ur_rtde"):
            limits = self.limits
            # A speed the driver would refuse at the first motion is refused at start instead.
            for name, value, cap in (
                ("joint_speed", joint_speed, limits.max_joint_speed),
                ("tool_speed", tool_speed, limits.max_tool_speed),
            ):
                if not 0.0 < value <= cap:
                    raise ValueError(f"parameter {name} must be in (0, {cap}], got {value}")
            arm_class = URController
            if self.execution == "ur_rtde":
                # ur_rtde has no port arguments: its interfaces use the controller's defaults
                if (int(rtde_port), int(dashboard_port)) != (RTDE_PORT, DASHBOARD_PORT):
                    raise ValueError(
                        f"execution ur_rtde needs rtde_port {RTDE_PORT} and dashboard_port "
                        f"{DASHBOARD_PORT} (ur_rtde's fixed ports), got {rtde_port}, "
                        f"{dashboard_port}"
                    )
                arm_class = RTDEControlArm
            self._gripper = TwoFG7Client(gripper_host, int(gripper_port))
            self._controller = arm_class(
                robot_host,
                limits=limits,
                script_port=int(script_port),
                rtde_port=int(rtde_port),
                dashboard_port=int(dashboard_port),
                joint_speed=joint_speed,
                tool_speed=tool_speed,
                clock_drift=clock_drift,
            )
            self._executor = GraspExecutor(self._controller, self._gripper)

        self.rejections: dict[str, int] = {}
        self._cb = ReentrantCallbackGroup()
        self.pub_belief = self.create_publisher(PoseBelief, names.ACTOR_BELIEF_TOPIC, QOS_LATCHED)
        self.pub_outcome = self.create_publisher(
            GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE
        )
        self.create_subscription(
            Episode, names.EPISODE_TOPIC, self._on_episode, QOS_RELIABLE, callback_group=self._cb
        )
        self.create_subscription(
            SensorChoice,
            names.SENSOR_CHOICE_TOPIC,
            self._on_choice,
            QOS_LATCHED,
            callback_group=self._cb,
        )
        self.create_subscription(
            Assistance,
            names.ASSISTANCE_TOPIC,
            self._on_assistance,
            QOS_RELIABLE,
            callback_group=self._cb,
        )
        # /tf_static: world -> base_link -> base of this arm; /joint_states from RTDE once the
        # arm is connected (the node connects on the first grasp).
        self.tf = TfPublisher(self)
        self.tf.set_static(arm_base_transforms(self.geometry.base_in_world, "", self.tf.now()))
        self._joint_states: JointStatePublisher | None = None
        if self._controller is not None:
            self._joint_states = JointStatePublisher(
                self, ur_joint_reader(self._controller, lambda: self._connected)
            )
        # /diagnostics: rejected observations by reason; with a UR arm, its driver state
        # (robot and safety mode, program state, RTDE age; never blocks on a motion).
        self.diagnostics = DiagnosticsPublisher(self)

        def observations() -> Status:
            counts = dict(self.rejections)
            return Status(
                Level.OK,
                f"{sum(counts.values())} observations rejected",
                {f"rejected_{r.value}": counts.get(r.value, 0) for r in RejectReason},
            )

        self.diagnostics.add("observations", "", observations)
        if self._controller is not None:
            arm = self._controller
            self.diagnostics.add("UR arm", arm.host, lambda: ur_driver_status(arm, self._connected))
        self._inbox = _EpisodeInbox()
        self._inbox_lock = threading.Lock()
        self._early: OrderedDict[str, _EpisodeInbox] = OrderedDict()
        self._finished: deque[str] = deque(maxlen=FINISHED_EPISODES_KEPT)
        self._episodes: queue.Queue[Episode | None] = queue.Queue()
        self._worker = threading.Thread(target=self._run_episodes, name="actor-episodes")
        self._worker.start()
        self.get_logger().info(
            f"actor ready: {self.model.object_id} ({self.model.sensor_type}), update "
            f"{self.update_function}, execution {self.execution}"
        )

    def _limits(self, values: dict[str, Any], tcp_offset: np.ndarray) -> SafetyLimits:
        """The arm's limits from ``safety.<name>`` (the fingers' box ``[]``: the artifact's
        gripper) and the TCP ``tcp_offset``; invalid values fail at start."""
        g = self.model.gripper
        fingers = finger_box(g.max_width, g.finger_width, g.finger_thickness, g.finger_length,
                             g.pad_length)  # fmt: skip
        limits = {name: values[f"{SAFETY}{name}"] for name in _LIMIT_NAMES}
        for name in _GRIPPER_LIMITS:
            limits[name] = limits[name] or fingers[name]
        return SafetyLimits.from_parameters({**limits, "tcp_offset": tcp_offset})

    # -- callbacks ---------------------------------------------------------------------------
    def _on_episode(self, msg: Episode) -> None:
        if msg.object_id != self.model.object_id:
            self.get_logger().error(
                f"episode {msg.episode_id} is for {msg.object_id!r}, the artifact is "
                f"{self.model.object_id!r}: ignored"
            )
            return
        self._episodes.put(msg)

    def _inbox_for(self, episode_id: str) -> _EpisodeInbox | None:
        """The inbox a message of ``episode_id`` goes to (caller holds the inbox lock).

        The current episode's, or, for an episode that has not started yet, one held until it
        starts: DDS orders messages per topic only, so a SensorChoice or an Assistance may
        arrive before its Episode (always so when recorded topics are replayed). None for an
        episode that already ended.
        """
        if episode_id in self._finished:
            return None
        if episode_id == self._inbox.episode_id:
            return self._inbox
        box = self._early.get(episode_id)
        if box is None:
            box = self._early[episode_id] = _EpisodeInbox(episode_id=episode_id)
            while len(self._early) > EARLY_EPISODES_KEPT:
                dropped, _ = self._early.popitem(last=False)
                self.get_logger().warning(
                    f"dropped the messages held for episode {dropped!r}: it never started"
                )
        return box

    def _on_choice(self, msg: SensorChoice) -> None:
        with self._inbox_lock:
            box = self._inbox_for(msg.episode_id)
            if box is not None:
                box.choice = msg
                box.n_choices += 1
                box.event.set()

    def _on_assistance(self, msg: Assistance) -> None:
        with self._inbox_lock:
            box = self._inbox_for(msg.episode_id)
            if box is not None:
                box.assistance = msg
                box.n_assistance += 1
                box.event.set()
                return
            self._reject(
                RejectReason.WRONG_EPISODE,
                f"assistance for episode {msg.episode_id!r}, which has ended (current: "
                f"{self._inbox.episode_id!r})",
            )

    def _reject(self, reason: RejectReason, detail: str) -> None:
        self.rejections[reason.value] = self.rejections.get(reason.value, 0) + 1
        self.get_logger().warning(
            f"observation rejected ({reason.value}, {self.rejections[reason.value]} so far): "
            f"{detail}; belief unchanged"
        )

    # -- the episode flow (worker thread) -----------------------------------------------------
    def _wait_inbox(self, ready: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while True:
            with self._inbox_lock:
                if ready(self._inbox):
                    return True
                self._inbox.event.clear()
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._inbox.event.wait(min(left, 0.1))

    def _run_episodes(self) -> None:
        while True:
            ep = self._episodes.get()
            if ep is None:
                return
            try:
                self._episode(ep)
            except Exception as exc:  # keep serving later episodes
                self.get_logger().error(f"episode {ep.episode_id} failed: {exc!r}")
            finally:
                with self._inbox_lock:
                    self._finished.append(ep.episode_id)

    def _episode(self, ep: Episode) -> None:
        with self._inbox_lock:
            early = self._early.pop(ep.episode_id, None)
            self._inbox = early if early is not None else _EpisodeInbox(ep.episode_id)
        self.belief.reset()
        self._publish_belief(ep.episode_id, "prior")
        assisted, config = False, -1
        seen_choices = seen_obs = 0
        # One round per helper decision; a one-shot helper (sequential false) makes one. A
        # sequential helper decides again after every observation: the actor grasps after
        # its final word (assist false) or when a decision or an observation is late.
        while True:
            if not self._wait_inbox(
                lambda b, n=seen_choices: b.n_choices > n, self.decision_timeout
            ):
                self.get_logger().warning(
                    f"episode {ep.episode_id}: no SensorChoice within {self.decision_timeout} s; "
                    f"grasping on the {'prior' if seen_choices == 0 else 'current belief'}"
                )
                break
            with self._inbox_lock:
                choice, seen_choices = self._inbox.choice, self._inbox.n_choices
            assert choice is not None
            if not choice.assist:
                self.get_logger().info(
                    f"episode {ep.episode_id}: the helper declined to assist"
                    if seen_obs == 0
                    else f"episode {ep.episode_id}: the helper's final word after {seen_obs} "
                    f"observations ({choice.reason})"
                )
                break
            if not self._wait_inbox(
                lambda b, n=seen_obs: b.n_assistance > n, self.assistance_timeout
            ):
                self.get_logger().warning(
                    f"episode {ep.episode_id}: no observation within {self.assistance_timeout} "
                    "s; grasping on the current belief"
                )
                break
            with self._inbox_lock:
                msg, seen_obs = self._inbox.assistance, self._inbox.n_assistance
            assert msg is not None
            used, cfg = self._apply(msg)
            if used:
                assisted, config = True, cfg
            elif choice.sequential:
                # The helper waits for a belief after each observation: say it is unchanged.
                self._publish_belief(ep.episode_id, "rejected_observation")
            if not choice.sequential:
                break
        self._grasp(ep, assisted, config)

    def _predicted_at(self, pose_msg: Any) -> np.ndarray:
        """``O_hat(p, x)`` of every set pose at a searched view's pose (the similarity's form);
        a pose that is no rigid transform is rejected as an unknown configuration."""
        from voa_core.view_search import predicted_observations
        from voa_ros_common.conversions import pose_msg_to_matrix

        try:
            pose = pose_msg_to_matrix(pose_msg)
        except ValueError as exc:
            raise ObservationRejected(
                RejectReason.UNKNOWN_CONFIG, f"searched view with a bad sensor pose: {exc}"
            ) from exc
        return predicted_observations(self.model, pose)

    def _apply(self, msg: Assistance) -> tuple[bool, int]:
        try:
            if msg.object_id != self.model.object_id:
                raise ObservationRejected(
                    RejectReason.WRONG_SENSOR,
                    f"observation of {msg.object_id!r}, the actor grasps {self.model.object_id!r}",
                )
            if msg.sensor_type == "lidar":
                obs = scan_to_ranges(msg.scan, self.model)
            elif msg.sensor_type == "depth":
                obs = depth_to_observation(msg.depth, self.model)
            else:
                raise ObservationRejected(
                    RejectReason.WRONG_SENSOR, f"unknown sensor type {msg.sensor_type!r}"
                )
            if msg.config_index == -1:  # a searched view (#23): O_hat predicted at its pose
                outcome = self.belief.update_at_view(
                    obs, self._predicted_at(msg.sensor_pose), msg.sensor_type
                )
            else:
                outcome = self.belief.update(obs, msg.config_index, msg.sensor_type)
        except ObservationRejected as exc:
            self._reject(exc.reason, str(exc))
            return False, -1
        if outcome.degenerate:
            self.get_logger().warning(
                f"episode {msg.episode_id}: no pose explains the observation (degenerate "
                "update): keeping the prior"
            )
            self._publish_belief(msg.episode_id, "degenerate_update")
            return True, int(msg.config_index)
        self._publish_belief(msg.episode_id, "observation")
        return True, int(msg.config_index)

    def _grasp(self, ep: Episode, assisted: bool, config: int) -> None:
        g, expected = self.belief.choose_grasp()
        out = GraspOutcome()
        out.episode_id = ep.episode_id
        out.object_id = self.model.object_id
        out.grasp_index = int(g)
        out.expected_score = float(expected)
        out.assisted = assisted
        out.config_index = config
        out.belief = [float(w) for w in self.belief.belief]
        report = self._attempt(ep, int(g))
        out.executed, out.success = report.executed, report.success
        out.failed_step, out.reason = report.failed_step, report.reason
        out.steps_completed = list(report.steps_completed)
        out.commands_sent = int(report.commands_sent)
        out.header.stamp = self.get_clock().now().to_msg()
        out.header.frame_id = names.WORLD_FRAME
        self.pub_outcome.publish(out)
        self.get_logger().info(
            f"episode {ep.episode_id}: grasp {g} (expected {expected:.3f}), "
            f"success={out.success} executed={out.executed} ({out.commands_sent} commands) "
            f"{out.failed_step + ': ' if out.failed_step else ''}{out.reason}"
        )
        if report.operator_step:  # a stop ended it: the operator's step, on its own line
            self.get_logger().error(f"episode {ep.episode_id}: operator: {report.operator_step}")

    def _attempt(self, ep: Episode, g: int) -> GraspReport:
        """Plan and execute grasp ``g``; what happened, truthfully: ``executed`` once anything
        was sent (a failure after the gripper opened or the arm moved is executed, whatever
        the error type), the failing step and the reason. Never retries a motion."""
        try:
            plan = plan_grasp(
                self.model.grasps.poses[g], float(self.model.grasps.widths[g]), self.geometry
            )
        except ValueError as exc:  # no IK solution, target out of reach: nothing sent
            return GraspReport(False, False, "plan", f"plan_failed: {exc}")
        try:  # where a still-held object may be let go: over the episode's drop point
            area, drop_q = plan_drop(
                (ep.drop_point.x, ep.drop_point.y), self.drop_release_height,
                self.drop_area_radius, self.geometry,
            )  # fmt: skip
            plan = replace(plan, drop_area=area, drop_q=drop_q)
        except ValueError as exc:  # no drop pose: a held object is then not let go at all
            self.get_logger().warning(f"episode {ep.episode_id}: no drop pose ({exc})")
        if self._executor is None:
            return GraspReport(False, False, "", "dry_run")
        try:
            self._ensure_connected()
        except Exception as exc:  # the drivers' errors: nothing was sent
            return GraspReport(False, False, "connect", f"{type(exc).__name__}: {exc}")
        self.get_logger().info(
            f"episode {ep.episode_id}: executing grasp {g} (open, pre-grasp, approach, close, "
            "lift, retreat)"
        )
        try:
            report = grasp_report(result=self._executor.execute(plan, may_hold=self._may_hold))
        except Exception as exc:  # the driver's error tree, with what the executor had sent
            report = grasp_report(error=exc)
        # The gripper may hold the object from the close until it opens again.
        if "open" in report.steps_completed:
            self._may_hold = False
        if "close" in report.steps_completed or report.failed_step == "close":
            self._may_hold = True
        return report

    def _ensure_connected(self) -> None:
        """Connect the arm and gripper on first use, so the node starts before the robot."""
        if not self._connected:
            assert self._controller is not None and self._gripper is not None
            self._controller.connect()
            self._gripper.connect()
            self._connected = True

    def _publish_belief(self, episode_id: str, source: str) -> None:
        msg = PoseBelief()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = names.WORLD_FRAME
        msg.episode_id = episode_id
        msg.object_id = self.model.object_id
        msg.pose_set_id = pose_set_id(self.model)
        msg.weights = [float(w) for w in self.belief.belief]
        msg.source = source
        self.pub_belief.publish(msg)

    def destroy_node(self) -> None:
        self._episodes.put(None)
        if self._joint_states is not None:
            self._joint_states.close()
        if self._controller is not None:
            # Ctrl-C mid-grasp must stop the arm, not wait for the sequence to finish.
            self._controller.cancel_motion("actor node shutting down")
        if self._worker.is_alive():
            self._worker.join(timeout=10.0)
        if self._controller is not None:
            self._controller.close()
        if self._gripper is not None:
            self._gripper.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``actor``; returns the exit code (construction errors propagate)."""
    return run_node(ActorNode, args=args, executor_threads=4)


if __name__ == "__main__":
    sys.exit(main())
