"""The lab's sensor movers over DDS: an operator confirming a placement (``manual``) and a mobile
base reporting its arrival (``mobile_lidar``). The test process plays the operator / the base."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ros_harness import python_node

from voa_core import names

pytestmark = pytest.mark.ros

DATA = Path(__file__).parent / "data"
TIMEOUT_EPISODE = 60.0
SENSOR_PLACED = names.private_name(names.HELPER_NODE, names.SENSOR_PLACED_SERVICE)


def _best_config(artifact: Path) -> int:
    from voa_core.artifact import load_artifact
    from voa_core.voa import voa_all

    model = load_artifact(artifact)
    voa = voa_all(
        model.pose_set.weights, model.grasp_scores, np.asarray(model.similarity["lidar_exp_norm"])
    )
    assert voa.max() > 0
    return int(np.argmax(voa))


def _graph(launch_node, artifact: Path, mover: str, x_star: int, move_timeout: float):
    common = {"artifact_dir": str(artifact)}
    return [
        # The sensor already sits at x* (the operator / the base put it there).
        launch_node(
            "sensor",
            python_node(
                "voa_sim_bridge.predicted_sensor_node",
                params={**common, "true_pose_index": 3, "initial_config": x_star},
            ),
        ),
        launch_node(
            "helper",
            python_node(
                "voa_helper.helper_node",
                params={
                    **common,
                    "update_function": "lidar_exp_norm",
                    "mover": mover,
                    "move_timeout": move_timeout,
                    "observation_timeout": 10.0,
                },
            ),
        ),
        launch_node(
            "actor",
            python_node(
                "voa_actor.actor_node",
                params={
                    **common,
                    "update_function": "lidar_exp_norm",
                    "execution": "dry_run",
                    "assistance_timeout": move_timeout + 20.0,
                },
            ),
        ),
    ]


def _start_episode(probe, procs, episode_id: str):
    from voa_interfaces.msg import Episode, GraspOutcome, SensorChoice
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE

    outcomes = probe.collect(GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE)
    choices = probe.collect(SensorChoice, names.SENSOR_CHOICE_TOPIC, QOS_LATCHED)
    # the actor on /voa/episode; the helper on /voa/actor_belief
    pub = probe.episode_publisher(
        episode_readers=1, belief_readers=1, timeout=30.0, processes=procs
    )
    pub.publish(Episode(episode_id=episode_id, object_id="mug"))
    probe.spin_until(
        lambda: any(c.episode_id == episode_id for c in choices),
        30.0,
        "the helper's SensorChoice",
        procs,
    )
    return outcomes, [c for c in choices if c.episode_id == episode_id][-1]


def test_manual_mover_waits_for_the_operator(probe, launch_node, mug_artifact) -> None:
    from std_srvs.srv import Trigger

    x_star = _best_config(mug_artifact)
    procs = _graph(launch_node, mug_artifact, "manual", x_star, move_timeout=30.0)
    # Nothing requested yet: the confirmation is refused.
    early = probe.call_service(Trigger, SENSOR_PLACED, Trigger.Request(), processes=procs)
    assert not early.success
    outcomes, choice = _start_episode(probe, procs, "mug-manual")
    assert choice.assist and choice.config_index == x_star
    probe.spin_until(
        lambda: "place the sensor at configuration" in procs[1].log_text(),
        30.0,
        "the helper asking the operator",
        procs,
    )
    probe.spin(1.0)
    assert not outcomes, "the helper must not observe before the operator confirms"
    res = probe.call_service(Trigger, SENSOR_PLACED, Trigger.Request(), processes=procs)
    assert res.success
    probe.wait_for_messages(outcomes, 1, "a GraspOutcome", TIMEOUT_EPISODE, procs)
    assert outcomes[0].assisted and outcomes[0].config_index == x_star


@pytest.mark.parametrize("offset", [0.0, 0.2])
def test_mobile_lidar_mover_needs_an_arrival_near_the_goal(
    probe, launch_node, mug_artifact, offset
) -> None:
    from geometry_msgs.msg import PoseStamped

    from voa_ros_common.qos import QOS_RELIABLE

    x_star = _best_config(mug_artifact)
    procs = _graph(launch_node, mug_artifact, "mobile_lidar", x_star, move_timeout=6.0)
    from voa_core.artifact import load_artifact
    from voa_ros_common.conversions import matrix_to_pose_msg

    arrived = probe.node.create_publisher(PoseStamped, names.SENSOR_ARRIVED_TOPIC, QOS_RELIABLE)
    outcomes, choice = _start_episode(probe, procs, f"mug-mobile-{offset}")
    assert choice.assist and choice.config_index == x_star
    # The base drives to the goal and then reports where it stands, 5 times a second, as a
    # localised base does (offset m off the goal).
    report = PoseStamped()
    report.header.frame_id = names.WORLD_FRAME
    report.pose = matrix_to_pose_msg(load_artifact(mug_artifact).sensor_poses[x_star])
    report.pose.position.x += offset
    probe.spin_until(
        lambda: arrived.get_subscription_count() > 0,
        30.0,
        "the helper subscribing to /voa/sensor_arrived",
        procs,
    )
    probe.node.create_timer(0.2, lambda: arrived.publish(report))
    probe.wait_for_messages(outcomes, 1, "a GraspOutcome", TIMEOUT_EPISODE, procs)
    if offset == 0.0:
        assert outcomes[0].assisted and outcomes[0].config_index == x_star
    else:  # 20 cm off: not arrived; the helper gives up and the actor grasps on its prior
        assert not outcomes[0].assisted
        assert "sensor mover failed" in procs[1].log_text()
