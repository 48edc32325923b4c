"""The graph's names (voa_core.names): valid ROS names, unique, values as used today."""

from __future__ import annotations

import re

import pytest
from rclpy.exceptions import InvalidNodeNameException
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_node_name import validate_node_name
from rclpy.validate_topic_name import validate_topic_name

from voa_core import names

TOPICS = {n: getattr(names, n) for n in names.__all__ if n.endswith("_TOPIC")}
SERVICES = {n: getattr(names, n) for n in names.__all__ if n.endswith("_SERVICE")}
NODES = {n: getattr(names, n) for n in names.__all__ if n.endswith("_NODE")}
FRAMES = {n: getattr(names, n) for n in names.__all__ if n.endswith("_FRAME")}
NAMESPACES = {n: getattr(names, n) for n in names.__all__ if n.endswith("_NAMESPACE")}
#: tf2 frame ids: no leading slash (tf2 rejects it), ROS name tokens.
FRAME_ID = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def test_every_public_name_is_a_topic_service_node_frame_or_namespace() -> None:
    kinds = TOPICS | SERVICES | NODES | FRAMES | NAMESPACES
    assert set(kinds) | {"private_name", "recorded_namespaces", "resolve_name"} == set(
        names.__all__
    )


@pytest.mark.parametrize("attr", sorted(TOPICS))
def test_topics_are_valid_ros_topic_names(attr: str) -> None:
    name = TOPICS[attr]
    assert validate_topic_name(name)
    if name.startswith("/"):
        assert validate_full_topic_name(name)


@pytest.mark.parametrize("attr", sorted(SERVICES))
def test_services_are_valid_ros_service_names(attr: str) -> None:
    name = SERVICES[attr]
    assert validate_topic_name(name, is_service=True)
    full = (
        names.private_name(names.HELPER_NODE, name)
        if name.startswith("~")
        else names.resolve_name(name, "/cell_a")
    )
    assert validate_full_topic_name(full, is_service=True)


@pytest.mark.parametrize("attr", sorted(NODES))
def test_nodes_are_valid_ros_node_names(attr: str) -> None:
    assert validate_node_name(NODES[attr])


def test_the_node_name_check_rejects_a_bad_name() -> None:
    with pytest.raises(InvalidNodeNameException):
        validate_node_name("voa/actor")


@pytest.mark.parametrize("attr", sorted(FRAMES))
def test_frames_are_tf2_frame_ids(attr: str) -> None:
    assert FRAME_ID.fullmatch(FRAMES[attr])


def test_no_two_names_of_a_kind_are_equal() -> None:
    for kind in (TOPICS, SERVICES, NODES, FRAMES):
        assert len(set(kind.values())) == len(kind), kind


#: The wire contract: launch files, recorded bags and lab configurations use these strings.
VALUES = {
    "EPISODE_TOPIC": "voa/episode",
    "ACTOR_BELIEF_TOPIC": "voa/actor_belief",
    "SENSOR_CHOICE_TOPIC": "voa/sensor_choice",
    "SENSOR_GOAL_TOPIC": "voa/sensor_goal",
    "SENSOR_GOAL_MARKER_TOPIC": "voa/sensor_goal_marker",
    "SENSOR_ARRIVED_TOPIC": "voa/sensor_arrived",
    "ASSISTANCE_TOPIC": "voa/assistance",
    "DATASET_INFO_TOPIC": "voa/dataset/info",
    "DATASET_OBSERVATION_TOPIC": "voa/dataset/observation",
    "GRASP_OUTCOME_TOPIC": "voa/grasp_outcome",
    "MARKERS_TOPIC": "voa/markers",
    "TRUE_POSE_TOPIC": "voa/sim/true_pose",
    "SCAN_TOPIC": "scan",
    "DIAGNOSTICS_TOPIC": "/diagnostics",
    "DEPTH_IMAGE_TOPIC": "camera/depth/image_raw",
    "CAMERA_INFO_TOPIC": "camera/depth/camera_info",
    "DEPTH_CAMERA_INPUT_IMAGE_TOPIC": "camera/camera/depth/image_rect_raw",
    "DEPTH_CAMERA_INPUT_INFO_TOPIC": "camera/camera/depth/camera_info",
    "PLACE_SENSOR_SERVICE": "voa/sim/place_sensor",
    "COMPUTE_VOA_SERVICE": "~/compute_voa",
    "SENSOR_PLACED_SERVICE": "~/sensor_placed",
    "ACTOR_NODE": "voa_actor",
    "HELPER_NODE": "voa_helper",
    "SIM_WORLD_NODE": "voa_sim_world",
    "PREDICTED_SENSOR_NODE": "voa_predicted_sensor",
    "RECORDER_NODE": "voa_recorder",
    "PLAYER_NODE": "voa_player",
    "LDS01_NODE": "lds01_driver",
    "DEPTH_CAMERA_NODE": "depth_camera",
    "WORLD_FRAME": "world",
    "LASER_FRAME": "laser",
    "DEPTH_OPTICAL_FRAME": "camera_depth_optical_frame",
    "OBJECT_ML_FRAME": "object_ml",
    "ACTOR_BASE_FRAME": "base_link",
    "CAMERA_ARM_BASE_FRAME": "camera_arm_base_link",
    "TF_TOPIC": "tf",
    "TF_STATIC_TOPIC": "tf_static",
    "JOINT_STATES_TOPIC": "joint_states",
    "ACTOR_ARM_DESCRIPTION_TOPIC": "actor_arm/robot_description",
    "CAMERA_ARM_DESCRIPTION_TOPIC": "camera_arm/robot_description",
}


def test_the_graph_names_keep_their_values() -> None:
    assert {n: getattr(names, n) for n in VALUES} == VALUES
    assert set(VALUES) == set(TOPICS) | set(SERVICES) | set(NODES) | set(FRAMES)


def test_private_name_resolves_under_the_node() -> None:
    assert names.private_name(names.HELPER_NODE, names.COMPUTE_VOA_SERVICE) == (
        "/voa_helper/compute_voa"
    )
    assert names.private_name(names.HELPER_NODE, names.SENSOR_PLACED_SERVICE) == (
        "/voa_helper/sensor_placed"
    )
    assert names.private_name(names.HELPER_NODE, names.COMPUTE_VOA_SERVICE, "cell_a") == (
        "/cell_a/voa_helper/compute_voa"
    )
    with pytest.raises(ValueError, match="private"):
        names.private_name(names.HELPER_NODE, names.PLACE_SENSOR_SERVICE)


def test_graph_names_are_relative_so_a_namespace_separates_cells() -> None:
    absolute = {k: v for k, v in (TOPICS | SERVICES).items() if v.startswith("/")}
    assert absolute == {"DIAGNOSTICS_TOPIC": "/diagnostics"}
    assert names.resolve_name(names.EPISODE_TOPIC) == "/voa/episode"
    assert names.resolve_name(names.EPISODE_TOPIC, "cell_a") == "/cell_a/voa/episode"
    assert names.resolve_name(names.TF_TOPIC, "/lab/cell_b/") == "/lab/cell_b/tf"
    assert names.resolve_name(names.DIAGNOSTICS_TOPIC, "cell_a") == "/diagnostics"
    for bad in ("", "~/x"):
        with pytest.raises(ValueError):
            names.resolve_name(bad)
    with pytest.raises(ValueError, match="namespace"):
        names.resolve_name("scan", "a//b")


def test_resolve_name_agrees_with_rcl() -> None:
    """Our expansion is the one rcl applies to a node's relative names."""
    from rclpy.expand_topic_name import expand_topic_name

    for ns in ("/", "/cell_a", "/lab/cell_b"):
        for name in (names.EPISODE_TOPIC, names.TF_STATIC_TOPIC, names.DIAGNOSTICS_TOPIC):
            assert names.resolve_name(name, ns) == expand_topic_name(name, "n", ns)


def test_recorded_namespaces_finds_each_cell_of_a_recording() -> None:
    topics = ["/cell_a/voa/episode", "/cell_b/voa/episode", "/voa/episode", "/diagnostics"]
    assert names.recorded_namespaces(topics, names.EPISODE_TOPIC) == ["/", "/cell_a", "/cell_b"]
    assert names.recorded_namespaces(["/voa/episodes"], names.EPISODE_TOPIC) == []
