"""TF of the node graph over DDS (private netns): tf2_msgs type hash, /tf_static, /tf, markers.

The tf2_msgs/TFMessage the bootstrap builds with rosidl must be the type real TF tools speak:
its RIHS01 hash, as rclpy reports it for a publisher, must equal the hash of Jazzy's definition
(the rosbags Jazzy typestore). The helper must put the chosen sensor pose on /tf as
``world -> laser`` and the most likely object pose as ``world -> object_ml``; the actor's
``world -> base_link`` must be latched on /tf_static (a subscriber created late still gets it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ros_harness import python_node
from rosbags.typesys import Stores, get_typestore

from voa_core import names
from voa_core.transforms import position_quaternion_to_matrix, yaw_matrix
from voa_core.ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD

pytestmark = pytest.mark.ros

TIMEOUT_EPISODE = 60.0  # s: decision, placement, observation


def _matrix(tf) -> np.ndarray:
    t, r = tf.transform.translation, tf.transform.rotation
    return position_quaternion_to_matrix([t.x, t.y, t.z], [r.x, r.y, r.z, r.w])


def _pose_matrix(pose) -> np.ndarray:
    p, o = pose.position, pose.orientation
    return position_quaternion_to_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])


def test_tf2_msgs_type_hash_is_jazzy(probe) -> None:
    from tf2_msgs.msg import TFMessage

    jazzy = get_typestore(Stores.ROS2_JAZZY).hash_rihs01("tf2_msgs/msg/TFMessage")
    probe.node.create_publisher(TFMessage, "/voa_test/tf_hash", 1)
    infos = probe.node.get_publishers_info_by_topic("/voa_test/tf_hash")
    assert len(infos) == 1
    assert infos[0].topic_type == "tf2_msgs/msg/TFMessage"
    assert str(infos[0].topic_type_hash) == jazzy
    assert jazzy.startswith("RIHS01_")


def _graph(launch_node, artifact: Path, true_pose: int) -> list:
    common = {"artifact_dir": str(artifact), "update_function": "lidar_exp_norm"}
    return [
        launch_node(
            "predicted_sensor",
            python_node(
                "voa_sim_bridge.predicted_sensor_node",
                params={"artifact_dir": str(artifact), "true_pose_index": true_pose},
            ),
        ),
        launch_node(
            "helper",
            python_node(
                "voa_helper.helper_node",
                params={
                    **common,
                    "sensing_cost": 0.0,
                    "mover": "simulated",
                    "observation_timeout": 15.0,
                    "move_timeout": 15.0,
                },
            ),
        ),
        launch_node(
            "actor",
            python_node(
                "voa_actor.actor_node",
                params={**common, "execution": "dry_run", "decision_timeout": 15.0},
            ),
        ),
    ]


def test_helper_tf_frames_and_latched_static_frames(probe, launch_node, mug_artifact) -> None:
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray

    from voa_core.artifact import load_artifact
    from voa_helper.markers import NS_BELIEF, NS_CHOSEN, NS_CONFIGS
    from voa_interfaces.msg import Episode, GraspOutcome, SensorChoice
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE
    from voa_ros_common.tf import QOS_TF, QOS_TF_STATIC

    model = load_artifact(mug_artifact)
    procs = _graph(launch_node, mug_artifact, true_pose=3)
    tf_msgs = probe.collect(TFMessage, names.TF_TOPIC, QOS_TF)
    choices = probe.collect(SensorChoice, names.SENSOR_CHOICE_TOPIC, QOS_LATCHED)
    outcomes = probe.collect(GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE)
    markers = probe.collect(MarkerArray, names.MARKERS_TOPIC, QOS_LATCHED)
    probe.spin_until(
        lambda: probe.node.count_publishers(names.TF_TOPIC) >= 2,
        30.0,
        "the helper's and the actor's /tf publishers",
        procs,
    )
    pub = probe.episode_publisher(episode_readers=1, belief_readers=1, processes=procs)
    pub.publish(Episode(episode_id="tf-1", object_id="mug", drop_height=0.2))
    probe.wait_for_messages(outcomes, 1, "a GraspOutcome", TIMEOUT_EPISODE, procs)
    probe.spin_until(lambda: len(choices) >= 1, 10.0, "the SensorChoice", procs)
    choice = choices[-1]
    assert choice.assist, "the test model must make assistance worthwhile"

    def frames(child: str) -> list:
        return [t for m in tf_msgs for t in m.transforms if t.child_frame_id == child]

    probe.spin_until(lambda: frames(names.LASER_FRAME), 10.0, "world -> laser on /tf", procs)
    laser = frames(names.LASER_FRAME)[-1]
    assert laser.header.frame_id == names.WORLD_FRAME
    chosen = _pose_matrix(choice.sensor_pose)
    assert np.allclose(_matrix(laser), chosen, atol=1e-9)
    assert np.allclose(chosen, model.sensor_poses[choice.config_index], atol=1e-9)

    # object_ml follows the latest belief (the posterior after the observation).
    probe.spin_until(lambda: frames(names.OBJECT_ML_FRAME), 10.0, "world -> object_ml", procs)
    posterior = np.asarray(outcomes[0].belief)
    ml = int(np.argmax(posterior))
    probe.spin_until(
        lambda: np.allclose(
            _matrix(frames(names.OBJECT_ML_FRAME)[-1]), model.pose_transforms[ml], atol=1e-9
        ),
        10.0,
        "object_ml at the posterior's most likely pose",
        procs,
    )

    # The latched marker array holds the belief, every configuration and the choice.
    probe.spin_until(
        lambda: any(any(m.ns == NS_CHOSEN for m in a.markers) for a in markers),
        10.0,
        "markers with the chosen sensor",
        procs,
    )
    last = markers[-1].markers
    assert sum(m.ns == NS_BELIEF for m in last) == model.n_poses
    assert sum(m.ns == NS_CONFIGS for m in last) == model.n_configs

    # A subscriber created now, after the actor published its static frames, still gets them.
    static = probe.collect(TFMessage, names.TF_STATIC_TOPIC, QOS_TF_STATIC)
    probe.spin_until(
        lambda: any(
            t.child_frame_id == names.ACTOR_BASE_FRAME for m in static for t in m.transforms
        ),
        10.0,
        "the latched world -> base_link",
        procs,
    )
    by_child = {t.child_frame_id: t for m in static for t in m.transforms}
    base_link = by_child[names.ACTOR_BASE_FRAME]
    assert base_link.header.frame_id == names.WORLD_FRAME
    world_to_base = _matrix(base_link) @ _matrix(by_child["base"])
    assert by_child["base"].header.frame_id == names.ACTOR_BASE_FRAME
    assert np.allclose(world_to_base, yaw_matrix(*DEFAULT_ACTOR_BASE_IN_WORLD), atol=1e-9)
