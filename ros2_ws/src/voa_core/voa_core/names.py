"""Names of the VOA graph, defined once: nodes, topics, services and TF frames.

The graph's topics and services are relative names (``voa/episode``, ``scan``,
``camera/depth/image_raw``, ``tf``), resolved by ROS in each node's namespace: in the root
namespace they are ``/voa/episode``, ``/scan``, ..., and a cell started with ``namespace:=cell_a``
has its own ``/cell_a/voa/episode``, ``/cell_a/tf``, ..., so two cells share one ROS domain
without crosstalk. Only :data:`DIAGNOSTICS_TOPIC` is absolute: one diagnostic aggregator serves
the whole lab (every status names its node's full name). Private services (``~/...``) resolve
under their node's name; their full name is :func:`private_name`. TF frame names follow tf2: no
leading slash.

Recordings store resolved (absolute) names: :func:`resolve_name` gives the name a topic has in a
namespace, :func:`recorded_namespaces` finds the namespaces a recording holds. Plain strings, in
``voa_core`` because the bag and dataset formats (:mod:`voa_core.evaluation`,
:mod:`voa_core.dataset`) read recordings by these topic names; the nodes take them from here
too, so a recording and its reader can never disagree.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "ACTOR_ARM_DESCRIPTION_TOPIC",
    "ACTOR_BELIEF_TOPIC",
    "ACTOR_NODE",
    "ASSISTANCE_TOPIC",
    "CAMERA_DEPTH_NAMESPACE",
    "CAMERA_INFO_TOPIC",
    "COMPUTE_VOA_SERVICE",
    "DEPTH_CAMERA_INPUT_INFO_TOPIC",
    "DEPTH_CAMERA_INPUT_IMAGE_TOPIC",
    "DEPTH_CAMERA_NODE",
    "DEPTH_IMAGE_TOPIC",
    "DATASET_INFO_TOPIC",
    "DATASET_OBSERVATION_TOPIC",
    "DEPTH_OPTICAL_FRAME",
    "DIAGNOSTICS_TOPIC",
    "EPISODE_TOPIC",
    "GRASP_OUTCOME_TOPIC",
    "ACTOR_BASE_FRAME",
    "CAMERA_ARM_BASE_FRAME",
    "CAMERA_ARM_DESCRIPTION_TOPIC",
    "JOINT_STATES_TOPIC",
    "OBJECT_ML_FRAME",
    "TF_STATIC_TOPIC",
    "TF_TOPIC",
    "HELPER_NODE",
    "LASER_FRAME",
    "LDS01_NODE",
    "MARKERS_TOPIC",
    "PLACE_SENSOR_SERVICE",
    "PLAYER_NODE",
    "PREDICTED_SENSOR_NODE",
    "RECORDER_NODE",
    "SCAN_TOPIC",
    "SENSOR_ARRIVED_TOPIC",
    "SENSOR_CHOICE_TOPIC",
    "SENSOR_GOAL_MARKER_TOPIC",
    "SENSOR_GOAL_TOPIC",
    "SENSOR_PLACED_SERVICE",
    "SIM_NAMESPACE",
    "SIM_WORLD_NODE",
    "TRUE_POSE_TOPIC",
    "VOA_NAMESPACE",
    "WORLD_FRAME",
    "private_name",
    "recorded_namespaces",
    "resolve_name",
]

# -- namespaces ---------------------------------------------------------------------------------
#: Namespace of the VOA decision topics (the recorder records ``voa/*`` by default).
VOA_NAMESPACE = "voa"
#: Topics and services only the simulator (or its stand-in) serves.
SIM_NAMESPACE = f"{VOA_NAMESPACE}/sim"
#: Namespace of the depth camera's image and CameraInfo (as ``realsense2_camera`` names them).
CAMERA_DEPTH_NAMESPACE = "camera/depth"

# -- nodes --------------------------------------------------------------------------------------
ACTOR_NODE = "voa_actor"
HELPER_NODE = "voa_helper"
SIM_WORLD_NODE = "voa_sim_world"
PREDICTED_SENSOR_NODE = "voa_predicted_sensor"
RECORDER_NODE = "voa_recorder"
PLAYER_NODE = "voa_player"
LDS01_NODE = "lds01_driver"
DEPTH_CAMERA_NODE = "depth_camera"

# -- topics of the episode flow (QoS: voa_ros_common.qos) ----------------------------------------
#: ``voa_interfaces/Episode``: starts an episode (actor, simulator).
EPISODE_TOPIC = f"{VOA_NAMESPACE}/episode"
#: ``voa_interfaces/PoseBelief`` (latched): the actor's belief, prior then posterior.
ACTOR_BELIEF_TOPIC = f"{VOA_NAMESPACE}/actor_belief"
#: ``voa_interfaces/SensorChoice`` (latched): the helper's VOA decision.
SENSOR_CHOICE_TOPIC = f"{VOA_NAMESPACE}/sensor_choice"
#: ``geometry_msgs/PoseStamped``: where the helper sends its sensor (frame :data:`WORLD_FRAME`).
SENSOR_GOAL_TOPIC = f"{VOA_NAMESPACE}/sensor_goal"
#: ``visualization_msgs/MarkerArray`` (latched): where the manual mover asks the operator to
#: put the sensor (the pose of a configuration or of a searched view, issue #23).
SENSOR_GOAL_MARKER_TOPIC = f"{VOA_NAMESPACE}/sensor_goal_marker"
#: ``geometry_msgs/PoseStamped``: the mobile base reports the pose it reached.
SENSOR_ARRIVED_TOPIC = f"{VOA_NAMESPACE}/sensor_arrived"
#: ``voa_interfaces/Assistance``: the helper's observation for the actor.
ASSISTANCE_TOPIC = f"{VOA_NAMESPACE}/assistance"
#: ``std_msgs/String`` (YAML): dataset bags' configuration (``voa collect``).
DATASET_INFO_TOPIC = f"{VOA_NAMESPACE}/dataset/info"
#: ``voa_interfaces/Assistance``: dataset bags' observation of every pose x configuration.
DATASET_OBSERVATION_TOPIC = f"{VOA_NAMESPACE}/dataset/observation"
#: ``voa_interfaces/GraspOutcome``: the actor's grasp result.
GRASP_OUTCOME_TOPIC = f"{VOA_NAMESPACE}/grasp_outcome"
#: ``visualization_msgs/MarkerArray`` (latched): the VOA of every configuration, for RViz.
MARKERS_TOPIC = f"{VOA_NAMESPACE}/markers"
#: ``voa_interfaces/TruePose``: the simulator's ground truth of a drop.
TRUE_POSE_TOPIC = f"{SIM_NAMESPACE}/true_pose"

# -- sensor topics (QoS: voa_ros_common.qos.QOS_SENSOR) ------------------------------------------
#: ``sensor_msgs/LaserScan`` (REP 117) the helper observes.
SCAN_TOPIC = "scan"
#: ``sensor_msgs/Image`` 32FC1 depth in m (REP 118) the helper observes.
DEPTH_IMAGE_TOPIC = f"{CAMERA_DEPTH_NAMESPACE}/image_raw"
#: ``sensor_msgs/CameraInfo`` of :data:`DEPTH_IMAGE_TOPIC`.
CAMERA_INFO_TOPIC = f"{CAMERA_DEPTH_NAMESPACE}/camera_info"

#: ``diagnostic_msgs/DiagnosticArray``: every node's health (absolute: the ROS convention's one
#: lab-wide topic, which ``diagnostic_aggregator`` reads).
DIAGNOSTICS_TOPIC = "/diagnostics"

# -- robot models (robot_state_publisher -> RViz RobotModel; std_msgs/String, latched) -----------
#: The actor arm's URDF (ur_description's UR5e, links without prefix), from its
#: robot_state_publisher (``voa_bringup.arm_models``).
ACTOR_ARM_DESCRIPTION_TOPIC = "actor_arm/robot_description"
#: The helper's camera arm's URDF (links and joints prefixed ``camera_arm_``).
CAMERA_ARM_DESCRIPTION_TOPIC = "camera_arm/robot_description"

# -- defaults of the lab driver nodes (relative: a namespace or a remap places them) -------------
#: ``depth_camera`` input: the upstream camera driver's depth image and CameraInfo, as
#: ``realsense2_camera`` names them (``camera_namespace`` and ``camera_name`` both ``camera``).
#: Its output is :data:`DEPTH_IMAGE_TOPIC` / :data:`CAMERA_INFO_TOPIC`.
DEPTH_CAMERA_INPUT_IMAGE_TOPIC = "camera/camera/depth/image_rect_raw"
DEPTH_CAMERA_INPUT_INFO_TOPIC = "camera/camera/depth/camera_info"

# -- services -----------------------------------------------------------------------------------
#: ``voa_interfaces/PlaceSensor``: the simulator moves the helper's sensor.
PLACE_SENSOR_SERVICE = f"{SIM_NAMESPACE}/place_sensor"
#: ``voa_interfaces/ComputeVoa``, private to :data:`HELPER_NODE`.
COMPUTE_VOA_SERVICE = "~/compute_voa"
#: ``std_srvs/Trigger``, private to :data:`HELPER_NODE`: the operator confirms a manual placement.
SENSOR_PLACED_SERVICE = "~/sensor_placed"

# -- TF frames ----------------------------------------------------------------------------------
#: The table surface, z up (REP 103); every pose of the graph is in it.
WORLD_FRAME = "world"
#: The lidar's frame (the LDS-01 driver's and the simulated lidar's scans).
LASER_FRAME = "laser"
#: The depth camera's optical frame (z forward, x right, y down; REP 103 optical convention).
DEPTH_OPTICAL_FRAME = "camera_depth_optical_frame"


#: The most likely object pose of the latest actor belief (the helper publishes it on ``/tf``).
OBJECT_ML_FRAME = "object_ml"
#: ``tf2_msgs/TFMessage``: moving frames (the placed sensor, ``object_ml``).
TF_TOPIC = "tf"
#: ``tf2_msgs/TFMessage`` (TRANSIENT_LOCAL): the arm bases and the fixed sensor mounts.
TF_STATIC_TOPIC = "tf_static"
#: ``sensor_msgs/JointState`` of the arms, from RTDE.
JOINT_STATES_TOPIC = "joint_states"
#: The actor arm's ``base_link`` (ur_description, no prefix); ``world -> base_link`` is static.
ACTOR_BASE_FRAME = "base_link"
#: The helper camera arm's ``base_link``: its frames and joints carry the prefix ``camera_arm_``
#: (ur_description's ``tf_prefix``), so both arms share ``/tf`` and ``/joint_states``.
CAMERA_ARM_BASE_FRAME = "camera_arm_base_link"


def _normalised_namespace(namespace: str) -> str:
    ns = "/" + namespace.strip("/")
    if "//" in ns or any(c.isspace() for c in ns):
        raise ValueError(f"{namespace!r} is not a ROS namespace")
    return ns


def resolve_name(name: str, namespace: str = "/") -> str:
    """The absolute name a topic or service has in a namespace (as rcl expands it).

    Parameters
    ----------
    name : str
        A relative (``voa/episode``) or absolute (``/diagnostics``) name; shell patterns
        (``voa/*``) resolve the same way.
    namespace : str
        The node's namespace, with or without the leading slash (``/``, ``cell_a``,
        ``/lab/cell_a``).

    Returns
    -------
    str
        ``/<namespace>/<name>`` for a relative name, ``name`` itself for an absolute one.

    Raises
    ------
    ValueError
        ``name`` is empty or private (``~/...``: use :func:`private_name`), or ``namespace``
        is malformed.
    """
    if not name or name.startswith("~"):
        raise ValueError(f"{name!r}: only relative or absolute names resolve here")
    if name.startswith("/"):
        return name
    ns = _normalised_namespace(namespace)
    return f"{ns.rstrip('/')}/{name}"


def recorded_namespaces(recorded_topics: Iterable[str], name: str) -> list[str]:
    """The namespaces in which a recording holds the relative topic ``name``.

    Parameters
    ----------
    recorded_topics : iterable of str
        Absolute topic names of a bag.
    name : str
        A relative name of this module, e.g. :data:`EPISODE_TOPIC`.

    Returns
    -------
    list of str
        Sorted namespaces (``/`` for the root), e.g. ``["/cell_a", "/cell_b"]``.
    """
    if name.startswith("/") or name.startswith("~"):
        raise ValueError(f"{name!r} is not a relative name")
    out = set()
    for t in recorded_topics:
        if t == f"/{name}":
            out.add("/")
        elif t.endswith(f"/{name}"):
            out.add(t[: -len(name) - 1])
    return sorted(out)


def private_name(node_name: str, name: str, namespace: str = "/") -> str:
    """Full name of a node's private topic or service.

    Parameters
    ----------
    node_name : str
        The node's name, e.g. :data:`HELPER_NODE`.
    name : str
        A private name (``~/compute_voa``).
    namespace : str
        The node's namespace (default: the root).

    Returns
    -------
    str
        ``/<namespace>/<node_name>/<rest>``, e.g. ``/voa_helper/compute_voa`` in the root.

    Raises
    ------
    ValueError
        ``name`` does not start with ``~/``.
    """
    if not name.startswith("~/"):
        raise ValueError(f"{name!r} is not a private name (~/...)")
    return resolve_name(f"{node_name}/{name[2:]}", namespace)
