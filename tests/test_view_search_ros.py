"""A searched view through the node graph over DDS (issue #23): the helper with
``sensor_search: continuous`` publishes ``SensorChoice`` with ``config_index`` -1 and the pose
itself, the simulated mover takes it to the sensor stand-in (which checks the same limits and
predicts the observation there), TF shows the sensor at that pose, the actor updates on the
observation from it, and the sequential helper searches again on the posterior."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ros_harness import python_node

from voa_core import names
from voa_core.transforms import position_quaternion_to_matrix

pytestmark = pytest.mark.ros

TIMEOUT_EPISODE = 90.0  # s: two searches, placements and observations


def _matrix(p, o) -> np.ndarray:
    return position_quaternion_to_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])


def test_a_searched_view_flows_to_the_mover_tf_and_the_actor(
    probe, launch_node, mug_artifact: Path
) -> None:
    from tf2_msgs.msg import TFMessage

    from voa_core.artifact import load_artifact
    from voa_core.view_search import view_limits_from_model
    from voa_core.voa import TIE_ATOL
    from voa_interfaces.msg import Episode, GraspOutcome, SensorChoice
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE
    from voa_ros_common.tf import QOS_TF

    model = load_artifact(mug_artifact)
    common = {"artifact_dir": str(mug_artifact), "update_function": "lidar_exp_norm"}
    procs = [
        launch_node(
            "predicted_sensor",
            python_node(
                "voa_sim_bridge.predicted_sensor_node",
                params={"artifact_dir": str(mug_artifact), "true_pose_index": 3},
            ),
        ),
        launch_node(
            "helper",
            python_node(
                "voa_helper.helper_node",
                params={
                    **common,
                    "mover": "simulated",
                    "sensor_search": "continuous",
                    "sensor_search_evaluations": 16,
                    "max_observations": 2,
                    "observation_timeout": 15.0,
                    "move_timeout": 15.0,
                    "belief_timeout": 30.0,
                },
            ),
        ),
        launch_node(
            "actor",
            python_node(
                "voa_actor.actor_node",
                params={**common, "execution": "dry_run", "decision_timeout": 60.0},
            ),
        ),
    ]
    tf_msgs = probe.collect(TFMessage, names.TF_TOPIC, QOS_TF)
    choices = probe.collect(SensorChoice, names.SENSOR_CHOICE_TOPIC, QOS_LATCHED)
    outcomes = probe.collect(GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE)
    probe.spin_until(
        lambda: probe.node.count_publishers(names.TF_TOPIC) >= 2,
        30.0,
        "the helper's and the actor's /tf publishers",
        procs,
    )
    pub = probe.episode_publisher(episode_readers=1, belief_readers=1, processes=procs)
    pub.publish(Episode(episode_id="search-1", object_id="mug", drop_height=0.2))
    probe.wait_for_messages(outcomes, 1, "a GraspOutcome", TIMEOUT_EPISODE, procs)
    probe.spin_until(lambda: len(choices) >= 2, 10.0, "the helper's final word", procs)

    first = choices[0]
    assert first.sensor_search == "continuous"
    assert first.assist and first.searched and first.config_index == -1
    voa = np.asarray(first.voa)
    assert first.best_fixed_index == int(np.argmax(voa))
    assert first.chosen_voa >= voa.max() - TIE_ATOL
    chosen = _matrix(first.sensor_pose.position, first.sensor_pose.orientation)
    view_limits_from_model(model).check_pose(chosen)  # inside the mover's area
    assert not any(np.allclose(chosen, p, atol=1e-6) for p in model.sensor_poses)
    assert "sent the observation from the searched view" in procs[1].log_text()

    # TF: the laser where the searched view put it
    lasers = [t for m in tf_msgs for t in m.transforms if t.child_frame_id == names.LASER_FRAME]
    assert lasers, "world -> laser on /tf"
    t = lasers[0].transform
    assert np.allclose(_matrix(t.translation, t.rotation), chosen, atol=1e-9)

    # the actor used the observation from the searched view
    out = outcomes[0]
    assert out.assisted and out.config_index in (-1, *range(model.n_configs))
    # the sequential helper decided again on the actor's posterior, with a search
    later = choices[1:]
    assert all(c.sensor_search == "continuous" for c in later)
    assert not np.allclose(np.asarray(later[0].voa), voa)  # another belief, other VOA

    # the simulator's side refuses a searched pose outside the same limits, naming the limit
    from voa_interfaces.srv import PlaceSensor
    from voa_ros_common.conversions import matrix_to_pose_msg

    req = PlaceSensor.Request()
    req.config_index = -1
    req.target.header.frame_id = names.WORLD_FRAME
    far = np.eye(4)
    far[:3, 3] = (3.0, 3.0, float(chosen[2, 3]))
    req.target.pose = matrix_to_pose_msg(far)
    res = probe.call_service(PlaceSensor, names.PLACE_SENSOR_SERVICE, req, processes=procs)
    assert not res.success and res.message.startswith("refused: reachable_area: ")
