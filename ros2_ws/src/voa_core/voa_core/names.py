"""Names of the VOA graph, defined once: nodes, topics, services and TF frames.

The graph's own topics and services are absolute names (``/voa/...``, ``/scan``,
``/camera/depth/...``), so every node finds them whatever namespace it runs in. The lab driver
nodes (``lds01_driver``, ``depth_camera``) default to relative names, as ROS drivers do, so a
namespace or a remap places them; in the root namespace ``lds01_driver`` publishes
:data:`SCAN_TOPIC`. Private services (``~/...``) resolve under their node's name; their full
name is :func:`private_name`. TF frame names follow tf2: no leading slash.

Plain strings, in ``voa_core`` because the bag and dataset formats (:mod:`voa_core.evaluation`,
:mod:`voa_core.dataset`) read recordings by these topic names; the nodes take them from here
too, so a recording and its reader can never disagree.
"""

from __future__ import annotations

__all__ = [
    "ACTOR_BELIEF_TOPIC",
    "ACTOR_NODE",
    "ASSISTANCE_TOPIC",
    "CAMERA_DEPTH_NAMESPACE",
    "CAMERA_INFO_TOPIC",
    "COMPUTE_VOA_SERVICE",
    "DEPTH_CAMERA_INPUT_INFO_TOPIC",
    "DEPTH_CAMERA_INPUT_IMAGE_TOPIC",
    "DEPTH_CAMERA_NODE",
    "DEPTH_CAMERA_OUTPUT_INFO_TOPIC",
    "DEPTH_CAMERA_OUTPUT_IMAGE_TOPIC",
    "DEPTH_IMAGE_TOPIC",
    "DATASET_INFO_TOPIC",
    "DATASET_OBSERVATION_TOPIC",
    "DEPTH_OPTICAL_FRAME",
    "DIAGNOSTICS_TOPIC",
    "EPISODE_TOPIC",
    "GRASP_OUTCOME_TOPIC",
    "ACTOR_BASE_FRAME",
    "CAMERA_ARM_BASE_FRAME",
    "JOINT_STATES_TOPIC",
    "OBJECT_ML_FRAME",
    "TF_STATIC_TOPIC",
    "TF_TOPIC",
    "HELPER_NODE",
    "LASER_FRAME",
    "LDS01_NODE",
    "LDS01_SCAN_TOPIC",
    "MARKERS_TOPIC",
    "PLACE_SENSOR_SERVICE",
    "PLAYER_NODE",
    "PREDICTED_SENSOR_NODE",
    "RECORDER_NODE",
    "SCAN_TOPIC",
    "SENSOR_ARRIVED_TOPIC",
    "SENSOR_CHOICE_TOPIC",
    "SENSOR_GOAL_TOPIC",
    "SENSOR_PLACED_SERVICE",
    "SIM_NAMESPACE",
    "SIM_WORLD_NODE",
    "TRUE_POSE_TOPIC",
    "VOA_NAMESPACE",
    "WORLD_FRAME",
    "private_name",
]

# -- namespaces ---------------------------------------------------------------------------------
#: Namespace of the VOA decision topics (the recorder records ``/voa/*`` by default).
VOA_NAMESPACE = "/voa"
#: Topics and services only the simulator (or its stand-in) serves.
SIM_NAMESPACE = f"{VOA_NAMESPACE}/sim"
#: Namespace of the depth camera's image and CameraInfo (as ``realsense2_camera`` names them).
CAMERA_DEPTH_NAMESPACE = "/camera/depth"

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
SCAN_TOPIC = "/scan"
#: ``sensor_msgs/Image`` 32FC1 depth in m (REP 118) the helper observes.
DEPTH_IMAGE_TOPIC = f"{CAMERA_DEPTH_NAMESPACE}/image_raw"
#: ``sensor_msgs/CameraInfo`` of :data:`DEPTH_IMAGE_TOPIC`.
CAMERA_INFO_TOPIC = f"{CAMERA_DEPTH_NAMESPACE}/camera_info"

#: ``diagnostic_msgs/DiagnosticArray``: every node's health (the ROS convention's topic).
DIAGNOSTICS_TOPIC = "/diagnostics"

# -- defaults of the lab driver nodes (relative: a namespace or a remap places them) -------------
#: ``lds01_driver`` output; :data:`SCAN_TOPIC` in the root namespace.
LDS01_SCAN_TOPIC = "scan"
#: ``depth_camera`` input: the upstream camera driver's depth image and CameraInfo.
DEPTH_CAMERA_INPUT_IMAGE_TOPIC = "camera/depth/image_rect_raw"
DEPTH_CAMERA_INPUT_INFO_TOPIC = "camera/depth/camera_info"
#: ``depth_camera`` output: validated 32FC1 metres and the matching CameraInfo.
DEPTH_CAMERA_OUTPUT_IMAGE_TOPIC = "depth/image"
DEPTH_CAMERA_OUTPUT_INFO_TOPIC = "depth/camera_info"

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
TF_TOPIC = "/tf"
#: ``tf2_msgs/TFMessage`` (TRANSIENT_LOCAL): the arm bases and the fixed sensor mounts.
TF_STATIC_TOPIC = "/tf_static"
#: ``sensor_msgs/JointState`` of the arms, from RTDE.
JOINT_STATES_TOPIC = "/joint_states"
#: The actor arm's ``base_link`` (ur_description, no prefix); ``world -> base_link`` is static.
ACTOR_BASE_FRAME = "base_link"
#: The helper camera arm's ``base_link``: its frames and joints carry the prefix ``camera_arm_``
#: (ur_description's ``tf_prefix``), so both arms share ``/tf`` and ``/joint_states``.
CAMERA_ARM_BASE_FRAME = "camera_arm_base_link"


def private_name(node_name: str, name: str) -> str:
    """Full name of a node's private topic or service in the root namespace.

    Parameters
    ----------
    node_name : str
        The node's name, e.g. :data:`HELPER_NODE`.
    name : str
        A private name (``~/compute_voa``).

    Returns
    -------
    str
        ``/<node_name>/<rest>``, e.g. ``/voa_helper/compute_voa``.

    Raises
    ------
    ValueError
        ``name`` does not start with ``~/``.
    """
    if not name.startswith("~/"):
        raise ValueError(f"{name!r} is not a private name (~/...)")
    return f"/{node_name}/{name[2:]}"
