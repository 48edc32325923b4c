"""The ``helper`` node: decides by VOA where to sense, moves the sensor, shares the observation.

Flow per episode (triggered by the actor's belief, ``source == "prior"``, on
``/voa/actor_belief``): compute the VOA of every configuration with the actor's update
function (:class:`voa_helper.planner.VoaPlanner`), publish ``SensorChoice``, the goal pose and
RViz markers; if the best VOA exceeds the sensing cost, ask the sensor mover to go there, take
the next observation from the sensor topic that arrives after the sensor is in place (a scan
that lost too many of the object's beams, NaN, is counted and skipped:
:mod:`voa_core.scan_coverage`), and publish it as ``Assistance``. ``~/compute_voa`` answers
the same computation for any belief.

Helper model and sequential sensing (issue #15): ``helper_model`` ``shared`` (default: the
actor's belief, the noise-free prediction, the paper's VOA) or ``own`` (the helper's own belief,
starting from the artifact's drop prior and updated with its own observations, and its own
stochastic sensor model ``range_noise_std`` / ``beam_dropout`` / ``depth_noise_std``; the
general VOA estimated with ``n_samples`` samples per configuration, seeded by ``seed``, the
episode and the step). The cost of an observation is ``cost_base + cost_per_metre * distance +
cost_per_radian * rotation`` from the mover's current pose (``cost_base`` defaults to
``sensing_cost``). With ``max_observations > 1`` the helper is sequential: after each
``Assistance`` it waits (``belief_timeout``) for the actor's updated belief, decides again, and
ends with a ``SensorChoice`` with ``assist = false`` and the reason (``no_gain``,
``budget_spent``, ...); its ``SensorChoice`` messages say ``sequential = true`` so the actor
waits for that final word.

Views beyond the fixed set (issue #23): ``sensor_search: continuous`` searches, at every
decision (the prior, then each posterior when sequential), the sensor poses the mover can reach
for the best VOA (:class:`voa_helper.planner.ViewSearcher`, ``sensor_search_evaluations`` per
search, ``sensor_search_time_budget``), starting from the fixed configurations and within
:func:`voa_core.view_search.view_limits_from_model` (the camera arm's with its
``camera_arm_safety.workspace_*`` box). A searched view goes out as ``config_index = -1`` with
the pose itself (``SensorChoice.searched``, ``sensor_joints`` for the camera arm), to the mover
(which refuses a pose outside the same limits), on ``/tf`` and as ``Assistance`` from that
pose. ``helper_model: own`` and several actors keep the fixed set.

Parameters: the table :data:`PARAMETERS` (name, type, default, unit, range, description),
declared and checked by :func:`voa_ros_common.parameters.declare_parameters` before the
artifact loads; a key the table does not declare stops the start. docs/parameters.md is
generated from it.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from visualization_msgs.msg import MarkerArray

from voa_core import names
from voa_core.artifact import ObjectModel, load_artifact
from voa_core.depth_image import depth_to_metres, downsample_depth
from voa_core.helper_voa import OwnModelVoa
from voa_core.scan_coverage import DEFAULT_MIN_MEASURED_FRACTION, scan_coverage
from voa_core.sensing_cost import TravelCost
from voa_core.sensor_noise import StochasticSensorModel
from voa_core.sequential import SequentialScheduler
from voa_core.update_function import resolve_update_function
from voa_core.view_search import predicted_observations, view_limits_from_model
from voa_core.voa import max_voa_configuration
from voa_drivers.ur.safety import (
    PARAMETER_DESCRIPTIONS,
    PARAMETER_NAMES,
    PARAMETER_UNITS,
    SafetyLimits,
)
from voa_helper.markers import build_markers
from voa_helper.planner import (
    HELPER_MODELS,
    SENSOR_SEARCH_MODES,
    ViewSearcher,
    VoaDecision,
    VoaPlanner,
    decision_seed,
)
from voa_helper.sensor_movers import (
    MOVER_NAMES,
    CameraArmMover,
    ManualMover,
    MobileLidarMover,
    NoMover,
    SensorMover,
    SimulatedMover,
    camera_arm_tcp_offset,
)
from voa_interfaces.msg import Assistance, PoseBelief, SensorChoice
from voa_interfaces.srv import ComputeVoa
from voa_ros_common.conversions import matrix_to_pose_msg
from voa_ros_common.diagnostics import DiagnosticsPublisher, Level, Status
from voa_ros_common.node_runner import run_node
from voa_ros_common.parameters import (
    ParameterSpec,
    Range,
    above,
    at_least,
    between,
    declare_parameters,
    spec_group,
)
from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE, QOS_SENSOR
from voa_ros_common.reader_gate import (
    DEFAULT_DISCOVERY_TIME,
    DEFAULT_MATCH_TIMEOUT,
    ReaderGate,
)
from voa_ros_common.tf import (
    CAMERA_ARM_PREFIX,
    JointStatePublisher,
    TfPublisher,
    arm_base_transforms,
    placement_matrix,
    transform_msg,
    ur_joint_reader,
)

#: Publishers every node has; their readers are no part of an episode.
_UNGATED_TOPICS = frozenset({"/rosout", "/parameter_events"})


#: Prefix of the camera arm's safety limits (``camera_arm_safety.max_joint_speed``, ...).
CAMERA_ARM_SAFETY = "camera_arm_safety."
#: The driver's limits the camera arm takes as parameters (its TCP is camera_arm_tcp_offset).
_ARM_LIMIT_NAMES = tuple(name for name in PARAMETER_NAMES if name != "tcp_offset")
_ARM_LIMIT_DEFAULTS = SafetyLimits().as_parameters()
_PORT = between(1, 65535)

#: The helper's parameters (docs/parameters.md is generated from this table).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "artifact_dir", str, "", description="object-model artifact folder (voa prepare); required"
    ),
    ParameterSpec(
        "update_function",
        str,
        "auto",
        description="the actor's belief update: auto (the artifact's calibrated likelihood if "
        "it holds one, else the paper's tau2 / tau5), a stored name, or '' (the first)",
    ),
    ParameterSpec(
        "sensing_cost",
        float,
        0.0,
        "success prob.",
        Range(),
        "the best VOA must exceed this to assist",
    ),
    ParameterSpec(
        "helper_model",
        str,
        "shared",
        description="VOA model: shared (the actor's belief, the noise-free prediction) or own "
        "(the helper's own belief and noise model)",
        choices=HELPER_MODELS,
    ),
    ParameterSpec(
        "range_noise_std", float, 0.0, "m", at_least(0.0), "own model: lidar range noise std"
    ),
    ParameterSpec(
        "beam_dropout",
        float,
        0.0,
        "",
        between(0.0, 1.0),
        "own model: probability that a lidar beam is not measured (NaN)",
    ),
    ParameterSpec("depth_noise_std", float, 0.0, "m", at_least(0.0), "own model: depth noise std"),
    ParameterSpec(
        "n_samples", int, 32, "", at_least(1), "own model: Monte Carlo samples per configuration"
    ),
    ParameterSpec(
        "seed", int, 0, "", description="own model: seed (with the episode id and the step)"
    ),
    ParameterSpec(
        "cost_base",
        float,
        0.0,
        "success prob.",
        Range(),
        "fixed cost of an observation (default: sensing_cost)",
        default_from="sensing_cost",
    ),
    ParameterSpec(
        "cost_per_metre",
        float,
        0.0,
        "success prob./m",
        at_least(0.0),
        "cost per metre of sensor travel",
    ),
    ParameterSpec(
        "cost_per_radian",
        float,
        0.0,
        "success prob./rad",
        at_least(0.0),
        "cost per radian of sensor rotation",
    ),
    ParameterSpec(
        "max_observations", int, 1, "", at_least(1), "observations per episode; > 1: sequential"
    ),
    ParameterSpec(
        "belief_timeout",
        float,
        10.0,
        "s",
        above(0.0),
        "sequential: wait this long for the actor's updated belief",
    ),
    ParameterSpec(
        "travel_speed",
        float,
        0.0,
        "m/s",
        at_least(0.0),
        "simulated mover speed (0: placed at once)",
    ),
    ParameterSpec(
        "turn_speed",
        float,
        0.0,
        "rad/s",
        at_least(0.0),
        "simulated mover turn rate (0: turned at once)",
    ),
    ParameterSpec(
        "sensor_search",
        str,
        "fixed",
        description="fixed (the artifact's configurations) or continuous (search the poses the "
        "mover can reach for the best VOA, from the fixed ones; issue #23)",
        choices=SENSOR_SEARCH_MODES,
    ),
    ParameterSpec(
        "sensor_search_evaluations",
        int,
        32,
        "",
        at_least(1),
        "continuous: predicted candidates per view search (its budget)",
    ),
    ParameterSpec(
        "sensor_search_time_budget",
        float,
        0.0,
        "s",
        at_least(0.0),
        "continuous: seconds per view search, checked between batches (0: none)",
    ),
    ParameterSpec(
        "sensor_start_config",
        int,
        -1,
        "",
        at_least(-1),
        "configuration the sensor starts at; -1 unknown",
    ),
    ParameterSpec(
        "actor_namespaces",
        list[str],
        ("",),
        description="namespaces of the actors served (relative to the helper's); [''] = its own",
    ),
    ParameterSpec(
        "actor_update_functions",
        list[str],
        ("",),
        description="each actor's update function ('' = update_function), in the order of "
        "actor_namespaces",
    ),
    ParameterSpec(
        "actor_gather_time",
        float,
        1.0,
        "s",
        at_least(0.0),
        "priors arriving within this time are served together (several actors)",
    ),
    ParameterSpec("mover", str, "simulated", description="sensor mover", choices=MOVER_NAMES),
    ParameterSpec(
        "move_timeout",
        float,
        30.0,
        "s",
        above(0.0),
        "time allowed to move (or for the operator to confirm)",
    ),
    ParameterSpec(
        "observation_timeout", float, 10.0, "s", above(0.0), "wait this long for an observation"
    ),
    ParameterSpec(
        "settle_time",
        float,
        0.25,
        "s",
        at_least(0.0),
        "after arrival, before an observation counts",
    ),
    ParameterSpec(
        "min_measured_fraction",
        float,
        DEFAULT_MIN_MEASURED_FRACTION,
        "",
        between(0.0, 1.0),
        "send a scan only if this share of the object's beams is measured",
    ),
    ParameterSpec("scan_topic", str, names.SCAN_TOPIC, description="LaserScan topic (REP 117)"),
    ParameterSpec(
        "depth_topic", str, names.DEPTH_IMAGE_TOPIC, description="depth image topic (32FC1 m)"
    ),
    ParameterSpec(
        "camera_info_topic", str, names.CAMERA_INFO_TOPIC, description="CameraInfo topic"
    ),
    ParameterSpec(
        "place_service",
        str,
        names.PLACE_SENSOR_SERVICE,
        description="simulated mover: the simulator's PlaceSensor service",
    ),
    ParameterSpec(
        "arrival_topic",
        str,
        names.SENSOR_ARRIVED_TOPIC,
        description="mobile_lidar mover: the base's arrival topic",
    ),
    ParameterSpec(
        "camera_arm_host",
        str,
        "127.0.0.1",
        description="camera_arm mover: the helper UR5e controller's address",
    ),
    ParameterSpec("camera_arm_script_port", int, 30002, "", _PORT, "camera arm URScript port"),
    ParameterSpec("camera_arm_rtde_port", int, 30004, "", _PORT, "camera arm RTDE port"),
    ParameterSpec("camera_arm_dashboard_port", int, 29999, "", _PORT, "camera arm dashboard port"),
    ParameterSpec(
        "reader_discovery_time",
        float,
        DEFAULT_DISCOVERY_TIME,
        "s",
        at_least(0.0),
        "after start, a discovered reader gets every message (the first messages are held "
        "that long)",
    ),
    ParameterSpec(
        "reader_match_timeout",
        float,
        DEFAULT_MATCH_TIMEOUT,
        "s",
        at_least(0.0),
        "after start, the first messages wait at most this long for readers to match",
    ),
    ParameterSpec(
        "camera_arm_tcp_offset",
        list[float],
        (),
        "m, rad",
        description=f"camera arm {PARAMETER_DESCRIPTIONS['tcp_offset']}; [] = the artifact's "
        "camera frame (depth), else the flange",
    ),
    *spec_group(
        CAMERA_ARM_SAFETY,
        {name: _ARM_LIMIT_DEFAULTS[name] for name in _ARM_LIMIT_NAMES},
        PARAMETER_DESCRIPTIONS,
        PARAMETER_UNITS,
        description_prefix="camera arm safety: ",
    ),
)


def _in(namespace: str, name: str) -> str:
    """``name`` in an actor's ``namespace`` ('' = the helper's own; relative unless absolute)."""
    ns = namespace.rstrip("/")
    return f"{ns}/{name}" if ns else name


@dataclass
class _ActorLink:
    """One actor the helper serves: its namespace, update function, planner and publishers."""

    index: int
    namespace: str
    update_function: str
    planner: VoaPlanner
    similarity: Any
    pub_choice: Any
    pub_assist: Any


class HelperNode(Node):
    """VOA planner and assistance (see the module docstring)."""

    def __init__(self, **node_options: Any) -> None:
        # node_options go to rclpy's Node (e.g. ``context=`` for a test's private context).
        super().__init__(names.HELPER_NODE, **node_options)
        # Every parameter from the one table, checked before the artifact loads.
        v = declare_parameters(self, PARAMETERS)
        self.sensing_cost = v["sensing_cost"]
        helper_model = v["helper_model"]
        noise = StochasticSensorModel(
            range_noise_std=v["range_noise_std"],
            beam_dropout=v["beam_dropout"],
            depth_noise_std=v["depth_noise_std"],
        )
        n_samples = v["n_samples"]
        self.seed = v["seed"]
        travel = TravelCost(
            base=v["cost_base"], per_metre=v["cost_per_metre"], per_radian=v["cost_per_radian"]
        )
        max_observations = v["max_observations"]
        self.belief_timeout = v["belief_timeout"]
        travel_speed, turn_speed = v["travel_speed"], v["turn_speed"]
        start_config = v["sensor_start_config"]
        actor_namespaces = list(v["actor_namespaces"])
        actor_functions = list(v["actor_update_functions"])
        self.gather_time = v["actor_gather_time"]
        self.move_timeout = v["move_timeout"]
        self.observation_timeout = v["observation_timeout"]
        self.settle_time = v["settle_time"]
        self.min_measured_fraction = v["min_measured_fraction"]

        path = v["artifact_dir"]
        if not path:
            raise ValueError("parameter artifact_dir is required")
        self.model: ObjectModel = load_artifact(path)
        self.update_function = resolve_update_function(self.model, v["update_function"])
        # The actor's update function: its range limits decide which beams see the object.
        self._similarity = self.model.similarity_function(self.update_function)
        # The camera arm's own safety limits (never the actor's gripper TCP): parameters
        # camera_arm_safety.<name> and camera_arm_tcp_offset (default: the artifact's camera).
        self.camera_arm_limits = self._camera_arm_limits(v)
        # Where a searched view may be (issue #23); the movers refuse a pose outside it.
        self.sensor_search = v["sensor_search"]
        self.view_limits = self._view_limits(v)
        self._search_args = {
            "max_evaluations": v["sensor_search_evaluations"],
            "time_budget": v["sensor_search_time_budget"] or None,
        }
        self._searchers: dict[str, ViewSearcher] = {}
        if self.sensor_search == "continuous" and helper_model == "own":
            raise ValueError("sensor_search continuous needs helper_model shared")
        if not actor_namespaces:
            actor_namespaces = [""]
        if actor_functions == [""]:
            actor_functions = [""] * len(actor_namespaces)
        if len(actor_functions) != len(actor_namespaces):
            raise ValueError(
                f"actor_update_functions has {len(actor_functions)} entries for "
                f"{len(actor_namespaces)} actor_namespaces"
            )
        if len(set(actor_namespaces)) != len(actor_namespaces):
            raise ValueError(f"actor_namespaces repeats a namespace: {actor_namespaces}")
        self._planner_args = dict(
            helper_model=helper_model,
            noise=noise,
            n_samples=n_samples,
            travel=travel,
            max_observations=max_observations,
        )
        planners: dict[str, VoaPlanner] = {}
        for fn in actor_functions:
            name = resolve_update_function(self.model, fn) if fn else self.update_function
            if name not in planners:
                planners[name] = self._make_planner(name)
        self.planner = (
            planners[self.update_function]
            if (self.update_function in planners)
            else self._make_planner(self.update_function)
        )
        self.get_logger().info(
            f"loaded {self.model.object_id} ({self.model.sensor_type}): |P|={self.model.n_poses} "
            f"|G|={self.model.n_grasps} |X|={self.model.n_configs}, update "
            f"{self.update_function}, helper model {helper_model} ({noise}, {n_samples} "
            f"samples), cost {travel}, max_observations {max_observations}, actors "
            f"{actor_namespaces}"
        )
        self._cb = ReentrantCallbackGroup()
        self.pub_goal = self.create_publisher(PoseStamped, names.SENSOR_GOAL_TOPIC, QOS_RELIABLE)
        self.pub_markers = self.create_publisher(MarkerArray, names.MARKERS_TOPIC, QOS_LATCHED)
        self._setup_tf()
        # One link per actor served: its topics (in its namespace), update function, planner.
        self.actors: list[_ActorLink] = []
        for i, (ns, fn) in enumerate(zip(actor_namespaces, actor_functions, strict=True)):
            name = fn or self.update_function
            link = _ActorLink(
                index=i,
                namespace=ns,
                update_function=name,
                planner=planners[name],
                similarity=self.model.similarity_function(name),
                pub_choice=self.create_publisher(
                    SensorChoice, _in(ns, names.SENSOR_CHOICE_TOPIC), QOS_LATCHED
                ),
                pub_assist=self.create_publisher(
                    Assistance, _in(ns, names.ASSISTANCE_TOPIC), QOS_RELIABLE
                ),
            )
            self.actors.append(link)
            self.create_subscription(
                PoseBelief,
                _in(ns, names.ACTOR_BELIEF_TOPIC),
                lambda msg, link=link: self._on_belief(msg, link),
                QOS_LATCHED,
                callback_group=self._cb,
            )
        # Compatibility: the first actor's publishers under their former names.
        self.pub_choice = self.actors[0].pub_choice
        self.pub_assist = self.actors[0].pub_assist
        if self.sensor_search == "continuous" and len(self.actors) > 1:
            self.get_logger().warning(
                "sensor_search continuous: several actors are scheduled over the fixed set"
            )
        self.create_service(
            ComputeVoa, names.COMPUTE_VOA_SERVICE, self._on_compute_voa, callback_group=self._cb
        )
        self._obs_lock = threading.Lock()
        self._latest: tuple[float, Any, Any] | None = None  # (receive time, msg, camera info)
        self._camera_info: CameraInfo | None = None
        if self.model.sensor_type == "lidar":
            self.create_subscription(
                LaserScan,
                v["scan_topic"],
                self._on_scan,
                QOS_SENSOR,
                callback_group=self._cb,
            )
        else:
            self.create_subscription(
                Image, v["depth_topic"], self._on_depth, QOS_SENSOR, callback_group=self._cb
            )
            self.create_subscription(
                CameraInfo,
                v["camera_info_topic"],
                self._on_info,
                QOS_SENSOR,
                callback_group=self._cb,
            )
        self.mover = self._make_mover(
            v["mover"],
            v["place_service"],
            v["arrival_topic"],
            v["camera_arm_host"],
            v["camera_arm_script_port"],
            v["camera_arm_rtde_port"],
            v["camera_arm_dashboard_port"],
        )
        if isinstance(self.mover, SimulatedMover):
            self.mover.travel_speed, self.mover.turn_speed = travel_speed, turn_speed
        self.mover.limits = self.view_limits
        if start_config >= 0:
            if start_config >= self.model.n_configs:
                raise ValueError(
                    f"sensor_start_config {start_config} not in [0, {self.model.n_configs})"
                )
            self.mover.current_pose = np.array(self.model.sensor_poses[start_config])
        # The actor's beliefs per episode, counted, so a sequential episode can wait for the
        # one that follows its observation.
        self._belief_cv = threading.Condition()
        # set by destroy_node: a worker waiting for the actor's belief gives up at once
        self._stopping = threading.Event()
        self._beliefs: dict[tuple[int, str], tuple[int, PoseBelief]] = {}
        self._joint_states: JointStatePublisher | None = None
        if isinstance(self.mover, CameraArmMover):
            ctrl = self.mover.controller
            self._joint_states = JointStatePublisher(
                self,
                ur_joint_reader(ctrl, lambda: ctrl.rtde.connected),
                CAMERA_ARM_PREFIX,
                ready=self._reader_gate_is_open,
            )
        self.decisions = 0
        #: Scans not sent because too few object beams were measured (lost packets).
        self.scan_rejections = 0
        # /diagnostics: decisions made and observations not sent, by reason.
        self.diagnostics = DiagnosticsPublisher(self, ready=self._reader_gate_is_open)
        self.diagnostics.add(
            "decisions",
            "",
            lambda: Status(
                Level.OK,
                f"{self.decisions} decisions, {self.scan_rejections} scans rejected",
                {"decisions": self.decisions, "rejected_too_few_measured": self.scan_rejections},
            ),
        )
        # A restarted helper's first messages wait (bounded) for the readers to match its new
        # writers: a VOLATILE Assistance / goal is never resent to a reader that matches late.
        self._reader_gate = ReaderGate(
            self,
            [pub for pub in self.publishers if pub.topic_name not in _UNGATED_TOPICS],
            discovery_time=v["reader_discovery_time"],
            timeout=v["reader_match_timeout"],
        )
        self._episodes: queue.Queue[tuple[_ActorLink, PoseBelief] | None] = queue.Queue()
        self._handled: set[tuple[int, str]] = set()
        # The gate opens at start, not at the first episode: /tf, /diagnostics and the camera
        # arm's joint states are held until then too (their first messages after a restart
        # otherwise reach only the readers already matched).
        self._gate_thread = threading.Thread(
            target=self._open_reader_gate, name="helper-reader-gate", daemon=True
        )
        self._gate_thread.start()
        self._worker = threading.Thread(target=self._run_episodes, name="helper-episodes")
        self._worker.start()

    # -- construction helpers ---------------------------------------------------------------
    def _make_planner(self, update_function: str) -> VoaPlanner:
        """The planner for an actor whose update function is ``update_function``."""
        a = self._planner_args
        stack = self.model.similarity[update_function]
        own = None
        if a["helper_model"] == "own":
            own = OwnModelVoa(
                self.model.grasp_scores,
                self.model.similarity_input(),
                self.model.similarity_function(update_function),
                a["noise"],
                deterministic_likelihood=stack,
                min_measured_fraction=self.min_measured_fraction,
            )
        return VoaPlanner(
            self.model.grasp_scores,
            stack,
            self.sensing_cost,
            own_model=own,
            n_samples=a["n_samples"],
            travel=a["travel"],
            config_poses=self.model.sensor_poses,
            max_observations=a["max_observations"],
        )

    def _view_limits(self, values: dict[str, Any]) -> Any:
        """The limits of a searched view: the artifact's default area for a lidar; for the
        camera arm its default limits with this node's ``camera_arm_safety.workspace_*``."""
        limits = view_limits_from_model(self.model)
        if self.model.sensor_type == "depth":
            limits = replace(
                limits,
                workspace_min=np.asarray(values[f"{CAMERA_ARM_SAFETY}workspace_min"], float),
                workspace_max=np.asarray(values[f"{CAMERA_ARM_SAFETY}workspace_max"], float),
            )
        return limits

    def _searcher(self, link: _ActorLink) -> ViewSearcher:
        """The view search for an actor's update function (one per function)."""
        s = self._searchers.get(link.update_function)
        if s is None:
            s = self._searchers[link.update_function] = ViewSearcher(
                self.model, link.update_function, self.view_limits, **self._search_args
            )
        return s

    def _camera_arm_limits(self, values: dict[str, Any]) -> SafetyLimits:
        """The camera arm's limits from ``camera_arm_safety.<name>`` and
        ``camera_arm_tcp_offset`` (``[]``: the camera frame of a depth artifact, else the
        flange); invalid values fail at start."""
        tcp = values["camera_arm_tcp_offset"]
        if not tcp:
            arm_spec = self.model.spec.get("sensor", {}).get("arm") or {}
            tcp = camera_arm_tcp_offset(arm_spec.get("camera_offset"))
        limits = {name: values[f"{CAMERA_ARM_SAFETY}{name}"] for name in _ARM_LIMIT_NAMES}
        return SafetyLimits.from_parameters({**limits, "tcp_offset": tcp})

    def _make_mover(
        self,
        name: str,
        place_service: str,
        arrival_topic: str,
        host: str,
        script: int,
        rtde: int,
        dash: int,
    ) -> SensorMover:
        if name == "simulated":
            return SimulatedMover(self, place_service)
        if name == "mobile_lidar":
            return MobileLidarMover(self, arrival_topic=arrival_topic)
        if name == "manual":
            return ManualMover(self)
        if name == "none":
            return NoMover()
        if name == "camera_arm":
            if self.model.sensor_joints is None:
                raise ValueError("mover camera_arm needs a depth artifact with sensor_joints")
            from voa_drivers.ur.motion import URController

            ctrl = URController(
                host,
                limits=self.camera_arm_limits,
                script_port=script,
                rtde_port=rtde,
                dashboard_port=dash,
            )
            ctrl.connect()
            return CameraArmMover(self.model.sensor_joints, ctrl)
        raise ValueError(f"unknown mover {name!r} (valid: {', '.join(MOVER_NAMES)})")

    # -- callbacks -------------------------------------------------------------------------
    def _on_scan(self, msg: LaserScan) -> None:
        with self._obs_lock:
            self._latest = (time.monotonic(), msg, None)

    def _on_info(self, msg: CameraInfo) -> None:
        with self._obs_lock:
            self._camera_info = msg

    def _on_depth(self, msg: Image) -> None:
        with self._obs_lock:
            self._latest = (time.monotonic(), msg, self._camera_info)

    def _on_belief(self, msg: PoseBelief, link: _ActorLink) -> None:
        self._show_belief(msg)
        key = (link.index, msg.episode_id)
        with self._belief_cv:
            count = self._beliefs.get(key, (0, msg))[0] + 1
            self._beliefs[key] = (count, msg)
            while len(self._beliefs) > 64 * len(self.actors):  # the recent episodes only
                self._beliefs.pop(next(iter(self._beliefs)))
            self._belief_cv.notify_all()
        if msg.source != "prior" or key in self._handled:
            return
        self._handled.add(key)
        self._episodes.put((link, msg))

    def _on_compute_voa(self, req: ComputeVoa.Request, res: ComputeVoa.Response) -> Any:
        res.best_index = -1
        if req.object_id and req.object_id != self.model.object_id:
            res.success = False
            res.message = f"this helper has object {self.model.object_id!r}, not {req.object_id!r}"
            return res
        if req.update_function and req.update_function != self.update_function:
            res.success = False
            res.message = (
                f"this helper computes with {self.update_function!r}, not {req.update_function!r}"
            )
            return res
        weights = list(req.weights) or list(self.model.pose_set.weights)
        try:
            decision = self.planner.decide(weights, sensing_cost=req.sensing_cost)
        except ValueError as exc:
            res.success = False
            res.message = str(exc)
            return res
        res.success = True
        res.voa = [float(v) for v in decision.voa]
        res.best_index = -1 if decision.config_index is None else int(decision.config_index)
        res.best_voa = float(decision.voa.max()) if decision.voa.size else 0.0
        res.expected_score_without_help = decision.expected_without_help
        return res

    # -- the episode flow (worker thread) ----------------------------------------------------
    def _reader_gate_is_open(self) -> bool:
        """True once the reader gate has opened (False while it is being made)."""
        gate = getattr(self, "_reader_gate", None)
        return gate is not None and gate.is_open

    def _open_reader_gate(self) -> None:
        short = self._reader_gate.wait()
        if self._stopping.is_set() or not self.context.ok():
            return
        # what was held (the static set, the moving frames) goes out now
        try:
            self.tf.flush()
        except Exception:
            # destroyed while the gate waited (destroy_node does not wait for this thread)
            if self._stopping.is_set() or not self.context.ok():
                return
            raise
        waited = self._reader_gate.result[0] if self._reader_gate.result else 0.0
        if short:
            self.get_logger().warning(
                f"first messages sent after {waited:.2f} s with readers still unmatched: "
                + ", ".join(f"{t} {m}/{k}" for t, (m, k) in sorted(short.items()))
            )
        else:
            self.get_logger().info(
                f"first messages held {waited:.2f} s: every reader in the graph matched"
            )

    def _run_episodes(self) -> None:
        deferred: list[tuple[_ActorLink, PoseBelief]] = []
        while True:
            item = deferred.pop(0) if deferred else self._episodes.get()
            if item is None:
                return
            if not self._reader_gate.is_open:
                self._gate_thread.join()
            batch = [item]
            if len(self.actors) > 1:
                # Several actors: the priors that arrive within actor_gather_time are served
                # together (one per actor; a second episode of an actor waits for the next).
                deadline = time.monotonic() + self.gather_time
                while len(batch) < len(self.actors):
                    try:
                        more = self._episodes.get(timeout=max(0.0, deadline - time.monotonic()))
                    except queue.Empty:
                        break
                    if more is None:
                        self._episodes.put(None)
                        break
                    if any(link is more[0] for link, _ in batch):
                        deferred.append(more)
                    else:
                        batch.append(more)
            try:
                if len(batch) == 1 and len(self.actors) == 1:
                    self._assist(*batch[0])
                else:
                    self._assist_many(batch)
            except Exception as exc:  # one bad episode must not kill the helper
                eps = ", ".join(m.episode_id for _, m in batch)
                self.get_logger().error(f"episode {eps}: {exc!r}")

    def _assist(self, link: _ActorLink, belief_msg: PoseBelief) -> None:
        """One episode: decide, sense, send; with a sequential helper, again on the actor's
        updated belief until the stop rule or the budget ends it (final ``assist = false``)."""
        ep = belief_msg.episode_id
        planner = link.planner
        if belief_msg.object_id != self.model.object_id:
            self.get_logger().error(
                f"episode {ep}: belief for {belief_msg.object_id!r}, artifact is "
                f"{self.model.object_id!r}; not assisting"
            )
            self._publish_choice(link, belief_msg, None, decline_reason="wrong object")
            return
        actor_belief = np.asarray(belief_msg.weights, dtype=np.float64)
        # The helper's own belief starts from its own prior (the artifact's drop prior).
        helper_belief = np.asarray(self.model.pose_set.weights, dtype=np.float64)
        own = planner.own_model
        taken = 0
        while True:
            decision = planner.decide(
                actor_belief,
                helper_belief=helper_belief if own is not None else None,
                current_pose=self.mover.current_pose,
                observations_taken=taken,
                seed=decision_seed(self.seed, ep, taken),
            )
            if self.sensor_search == "continuous":  # search again on this belief (#23)
                decision = self._searcher(link).decide(
                    decision,
                    planner,
                    actor_belief,
                    current_pose=self.mover.current_pose,
                    seed=decision_seed(self.seed, ep, taken),
                )
            self.decisions += 1
            self._publish_choice(link, belief_msg, decision)
            self._publish_markers(decision=decision)
            if not decision.assist:
                self.get_logger().info(
                    f"episode {ep}: max VOA {decision.voa.max():.4f}, costs "
                    f"{decision.costs.min():.4f}..{decision.costs.max():.4f}, {taken} "
                    f"observations: no (further) assistance ({decision.reason})"
                )
                return
            x = int(decision.config_index)  # type: ignore[arg-type]
            seen = self._belief_count(link, ep)
            sent = self._observe(link, ep, x, decision.view if decision.searched else None)
            if not planner.sequential:
                return
            if sent is None:
                self._publish_choice(link, belief_msg, None, "no_observation", taken)
                return
            taken += 1
            if own is not None:
                obs = self._observation_array(sent)
                if obs is not None:
                    helper_belief = own.helper_update(helper_belief, obs, x).posterior
            updated = self._wait_actor_belief(link, ep, seen, self.belief_timeout)
            if updated is None:
                self.get_logger().error(
                    f"episode {ep}: no updated belief from the actor within "
                    f"{self.belief_timeout} s; stopping"
                )
                self._publish_choice(link, belief_msg, None, "no_actor_belief", taken)
                return
            actor_belief = np.asarray(updated.weights, dtype=np.float64)

    def _assist_many(self, batch: list[tuple[_ActorLink, PoseBelief]]) -> None:
        """Several actors' episodes at once: per decision the (actor, configuration) of largest
        net VOA (:class:`voa_core.sequential.SequentialScheduler`, ``max_observations`` per
        actor); an actor whose best net VOA is not positive gets its final ``assist = false``."""
        for link, msg in list(batch):
            if msg.object_id != self.model.object_id:
                self.get_logger().error(
                    f"episode {msg.episode_id} ({link.namespace!r}): belief for "
                    f"{msg.object_id!r}, artifact is {self.model.object_id!r}; not assisting"
                )
                self._publish_choice(link, msg, None, decline_reason="wrong object")
                batch.remove((link, msg))
        if not batch:
            return
        k = len(batch)
        actor_b = [np.asarray(m.weights, dtype=np.float64) for _, m in batch]
        prior = np.asarray(self.model.pose_set.weights, dtype=np.float64)
        helper_b = [prior.copy() for _ in batch]
        sched = SequentialScheduler(k, max_per_actor=batch[0][0].planner.max_observations)
        while not sched.done:
            decisions = []
            for i, (link, m) in enumerate(batch):
                own = link.planner.own_model
                decisions.append(
                    link.planner.decide(
                        actor_b[i],
                        helper_belief=helper_b[i] if own is not None else None,
                        current_pose=self.mover.current_pose,
                        observations_taken=0,  # the scheduler keeps each actor's budget
                        seed=decision_seed(self.seed, m.episode_id, sched.taken[i]),
                    )
                )
            self.decisions += 1
            choice = sched.decide([d.voa for d in decisions], [d.costs for d in decisions])
            for i in choice.declined:
                link, m = batch[i]
                spent = sched.taken[i] >= link.planner.max_observations
                final = replace(
                    decisions[i],
                    config_index=None,
                    expected_with_help=decisions[i].expected_without_help,
                    reason="budget_spent" if spent else "no_gain",
                    observations_taken=sched.taken[i],
                )
                self._publish_choice(link, m, final, sequential=True)
                self.get_logger().info(
                    f"episode {m.episode_id} ({link.namespace!r}): final word after "
                    f"{sched.taken[i]} observations ({final.reason})"
                )
            if not choice.assist:
                continue
            i = int(choice.actor)  # type: ignore[arg-type]
            x = int(choice.config_index)  # type: ignore[arg-type]
            link, m = batch[i]
            chosen = replace(
                decisions[i],
                config_index=x,
                expected_with_help=decisions[i].expected_without_help + float(decisions[i].voa[x]),
                reason="assist",
                observations_taken=sched.taken[i],
            )
            self._publish_choice(link, m, chosen, sequential=True)
            self._publish_markers(decision=chosen)
            seen = self._belief_count(link, m.episode_id)
            sent = self._observe(link, m.episode_id, x)
            sched.observed(i)
            if sent is None:
                self._publish_choice(link, m, None, "no_observation", sched.taken[i], True)
                sched.finished.add(i)
                continue
            own = link.planner.own_model
            if own is not None:
                obs = self._observation_array(sent)
                if obs is not None:
                    helper_b[i] = own.helper_update(helper_b[i], obs, x).posterior
            updated = self._wait_actor_belief(link, m.episode_id, seen, self.belief_timeout)
            if updated is None:
                self._publish_choice(link, m, None, "no_actor_belief", sched.taken[i], True)
                sched.finished.add(i)
                continue
            actor_b[i] = np.asarray(updated.weights, dtype=np.float64)

    def _belief_count(self, link: _ActorLink, ep: str) -> int:
        with self._belief_cv:
            return self._beliefs.get((link.index, ep), (0, None))[0]

    def _observe(self, link: _ActorLink, ep: str, x: int, view: Any = None) -> Any | None:
        """Move to configuration ``x`` (or to the searched ``view``, ``x`` -1), take a usable
        observation, publish ``Assistance``; the sensor message sent, or None (the reason is
        logged)."""
        pose = self.model.sensor_poses[x] if view is None else view.pose
        goal = PoseStamped()
        goal.header.frame_id = names.WORLD_FRAME
        goal.header.stamp = self.get_clock().now().to_msg()
        goal.pose = matrix_to_pose_msg(pose)
        self.pub_goal.publish(goal)
        if view is None:
            moved = self.mover.move_to(x, pose, self.move_timeout)
        else:  # the mover checks the pose against its limits (and takes the arm's joints)
            moved = self.mover.move_to(x, pose, self.move_timeout, joints=view.joints)
        if not moved.success:
            self.get_logger().error(f"episode {ep}: sensor mover failed: {moved.message}")
            return None
        arrived = time.monotonic()
        self._show_sensor(pose if moved.reached is None else moved.reached)
        predicted = None if view is None else predicted_observations(self.model, pose)
        obs = self._usable_observation(
            ep, x, arrived + self.settle_time, link.similarity, predicted
        )
        if obs is None:
            self.get_logger().error(
                f"episode {ep}: no usable observation within {self.observation_timeout} s after "
                "arrival"
            )
            return None
        _, sensor_msg, info = obs
        out = Assistance()
        out.header.stamp = self.get_clock().now().to_msg()
        out.header.frame_id = names.WORLD_FRAME
        out.episode_id = ep
        out.object_id = self.model.object_id
        out.sensor_type = self.model.sensor_type
        out.config_index = x
        out.sensor_pose = matrix_to_pose_msg(pose if moved.reached is None else moved.reached)
        if self.model.sensor_type == "lidar":
            out.scan = sensor_msg
        else:
            out.depth = sensor_msg
            if info is not None:
                out.camera_info = info
        link.pub_assist.publish(out)
        where = f" to {link.namespace!r}" if len(self.actors) > 1 else ""
        src = f"configuration {x}" if view is None else "the searched view"
        self.get_logger().info(f"episode {ep}: sent the observation from {src}{where}")
        return sensor_msg

    def _wait_actor_belief(
        self, link: _ActorLink, ep: str, seen: int, timeout: float
    ) -> PoseBelief | None:
        """The actor's next belief of episode ``ep`` (after ``seen`` of them), or None."""
        deadline = time.monotonic() + timeout
        with self._belief_cv:
            while True:
                count, msg = self._beliefs.get((link.index, ep), (0, None))
                if count > seen and msg is not None:
                    return msg
                if self._stopping.is_set():
                    return None
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._belief_cv.wait(left)

    def _observation_array(self, sensor_msg: Any) -> np.ndarray | None:
        """A sent observation in the form the similarity compares (lidar ranges (B,) float32
        m; depth downsampled (h, w) float32 m, 0 = invalid), or None if it cannot be read."""
        try:
            if self.model.sensor_type == "lidar":
                return np.asarray(sensor_msg.ranges, dtype=np.float32)
            depth = depth_to_metres(
                sensor_msg.encoding,
                sensor_msg.width,
                sensor_msg.height,
                sensor_msg.step,
                sensor_msg.is_bigendian,
                bytes(sensor_msg.data),
            )
            return (
                downsample_depth(depth, self.model.downsample)
                if self.model.downsample > 1
                else depth
            )
        except ValueError as exc:
            self.get_logger().warning(f"own belief not updated: {exc}")
            return None

    def _usable_observation(
        self,
        ep: str,
        x: int,
        not_before: float,
        similarity: Any = None,
        predicted: np.ndarray | None = None,
    ) -> tuple | None:
        """The first observation after ``not_before`` (monotonic s) that the actor can use,
        within ``observation_timeout``: a scan that lost too many of configuration ``x``'s
        object beams (NaN, :mod:`voa_core.scan_coverage`, the actor's rule) is counted and the
        next scan taken instead. Scan geometry is left to the actor's validation."""
        deadline = time.monotonic() + self.observation_timeout
        if predicted is None:  # a searched view passes its own O_hat (x = -1)
            predicted = self.model.similarity_input()[x]
        while True:
            obs = self._next_observation(not_before, max(0.0, deadline - time.monotonic()))
            if obs is None or self.model.sensor_type != "lidar":
                return obs
            ranges = np.asarray(obs[1].ranges, dtype=np.float32)
            if ranges.shape != predicted.shape[1:]:
                return obs
            coverage = scan_coverage(
                ranges,
                predicted,
                self._similarity if similarity is None else similarity,
                min_measured_fraction=self.min_measured_fraction,
            )
            if coverage.usable:
                return obs
            self.scan_rejections += 1
            self.get_logger().warning(
                f"episode {ep}: scan rejected (too_few_measured, {self.scan_rejections} so far): "
                f"{coverage.describe()}; taking the next scan"
            )
            not_before = float(np.nextafter(obs[0], np.inf))  # strictly newer than this one

    def _next_observation(self, not_before: float, timeout: float) -> tuple | None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._obs_lock:
                latest = self._latest
            if latest is not None and latest[0] >= not_before:
                return latest
            time.sleep(0.01)
        return None

    def _publish_choice(
        self,
        link: _ActorLink,
        belief_msg: PoseBelief,
        decision: VoaDecision | None,
        decline_reason: str = "",
        observations_taken: int = 0,
        sequential: bool | None = None,
    ) -> None:
        msg = SensorChoice()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = names.WORLD_FRAME
        msg.episode_id = belief_msg.episode_id
        msg.object_id = self.model.object_id
        msg.sensor_type = self.model.sensor_type
        msg.update_function = link.update_function
        msg.sensing_cost = self.sensing_cost
        msg.helper_model = link.planner.helper_model
        msg.sequential = link.planner.sequential if sequential is None else sequential
        msg.sensor_search = self.sensor_search
        msg.best_fixed_index = -1
        if decision is None:
            msg.config_index = -1
            msg.assist = False
            msg.reason = decline_reason
            msg.observations_taken = int(observations_taken)
        else:
            msg.voa_stderr = [float(v) for v in decision.stderr]
            msg.costs = [float(v) for v in decision.costs]
            msg.observations_taken = int(decision.observations_taken)
            msg.reason = decision.reason
            msg.voa = [float(v) for v in decision.voa]
            msg.expected_score_without_help = decision.expected_without_help
            msg.expected_score_with_help = decision.expected_with_help
            msg.assist = decision.assist
            msg.decision_time = decision.decision_time
            msg.config_index = -1 if decision.config_index is None else int(decision.config_index)
            view = decision.view
            if view is not None and view.best_fixed_index is not None:
                msg.best_fixed_index = int(view.best_fixed_index)
            elif decision.voa.size:
                msg.best_fixed_index = int(max_voa_configuration(decision.voa))
            if decision.searched and view is not None:  # a searched view (#23)
                msg.searched = True
                msg.sensor_pose = matrix_to_pose_msg(view.pose)
                if view.joints is not None:
                    msg.sensor_joints = [float(q) for q in view.joints]
                msg.sensing_cost = float(view.cost)
                msg.chosen_voa = float(view.voa)
            elif decision.config_index is not None:
                msg.sensor_pose = matrix_to_pose_msg(self.model.sensor_poses[decision.config_index])
                # The cost the chosen configuration's VOA had to exceed.
                msg.sensing_cost = float(decision.costs[decision.config_index])
                msg.chosen_voa = float(decision.voa[decision.config_index])
        link.pub_choice.publish(msg)

    # -- TF and markers ---------------------------------------------------------------------
    def _setup_tf(self) -> None:
        """``/tf_static`` (the camera arm's base for a depth artifact) and the marker state."""
        self.tf = TfPublisher(self, ready=self._reader_gate_is_open)
        self.sensor_frame = (
            names.LASER_FRAME if self.model.sensor_type == "lidar" else names.DEPTH_OPTICAL_FRAME
        )
        self._marker_lock = threading.Lock()
        self._marker_weights: np.ndarray | None = None
        self._marker_decision: VoaDecision | None = None
        arm = (self.model.spec.get("sensor") or {}).get("arm")
        if self.model.sensor_type == "depth" and arm is not None:
            x, y, z = (float(v) for v in arm["base_xyz"])
            base = placement_matrix(x, y, z, float(arm["base_yaw"]))
            self.tf.set_static(arm_base_transforms(base, CAMERA_ARM_PREFIX, self.tf.now()))

    def _show_sensor(self, pose: np.ndarray) -> None:
        """``world -> laser`` / ``camera_depth_optical_frame`` on ``/tf``: the placed sensor."""
        t = transform_msg(names.WORLD_FRAME, self.sensor_frame, pose, self.tf.now())
        self.tf.set_moving([t])

    def _show_belief(self, msg: PoseBelief) -> None:
        """``world -> object_ml`` and the belief markers of a belief over this artifact's poses."""
        if msg.object_id != self.model.object_id or len(msg.weights) != self.model.n_poses:
            return
        w = np.asarray(msg.weights, dtype=np.float64)
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            self.get_logger().warning(f"episode {msg.episode_id}: invalid belief weights")
            return
        ml = int(np.argmax(w))
        t = transform_msg(
            names.WORLD_FRAME, names.OBJECT_ML_FRAME, self.model.pose_transforms[ml], self.tf.now()
        )
        self.tf.set_moving([t])
        self._publish_markers(weights=w)

    def _publish_markers(
        self, weights: np.ndarray | None = None, decision: VoaDecision | None = None
    ) -> None:
        # One latched array holds the latest belief and decision (a late RViz gets both).
        with self._marker_lock:
            if weights is not None:
                self._marker_weights = weights
            if decision is not None:
                self._marker_decision = decision
            arr = build_markers(
                self.model, self._marker_weights, self._marker_decision, self.tf.now()
            )
        self.pub_markers.publish(arr)

    def destroy_node(self) -> None:
        self._stopping.set()
        # a gate still waiting would poll the publishers being destroyed
        self._reader_gate.cancel()
        self._gate_thread.join(timeout=1.0)
        with self._belief_cv:
            self._belief_cv.notify_all()
        self._episodes.put(None)
        self.mover.cancel()  # a sensor arm mid-move stops instead of finishing the move
        if self._worker.is_alive():
            self._worker.join(timeout=5.0)
        if self._joint_states is not None:
            self._joint_states.close()
        self.mover.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``helper``; returns the exit code (construction errors propagate)."""
    return run_node(HelperNode, args=args, executor_threads=4)


if __name__ == "__main__":
    sys.exit(main())
