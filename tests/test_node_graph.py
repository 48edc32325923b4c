"""The helper, actor and a sensor stand-in as separate processes over DDS (private netns).

The sensor stand-in publishes the artifact's predicted scans of a known true pose, so every
decision the nodes make can be recomputed here from the artifact and compared exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ros_harness import bringup_node, python_node

from voa_core import names

pytestmark = pytest.mark.ros

DATA = Path(__file__).parent / "data"
TIMEOUT_EPISODE = 60.0  # s: decision, placement, observation, update, planning


def _start_graph(
    launch_node,
    artifact: Path,
    *,
    true_pose: int,
    cost: float = 0.0,
    sensor: bool = True,
    sensor_params: dict | None = None,
    assistance_timeout: float = 30.0,
):
    procs = []
    if sensor:
        procs.append(
            launch_node(
                "predicted_sensor",
                python_node(
                    "voa_sim_bridge.predicted_sensor_node",
                    params={
                        "artifact_dir": str(artifact),
                        "true_pose_index": true_pose,
                        **(sensor_params or {}),
                    },
                ),
            )
        )
    # The helper and the actor take sim.launch.py's parameter files (update function
    # lidar_exp_norm, simulated mover); the test overrides its cost, timeouts and a dry run.
    procs.append(
        launch_node(
            "helper",
            bringup_node(
                "voa_helper.helper_node",
                params={
                    "artifact_dir": str(artifact),
                    "sensing_cost": cost,
                    "observation_timeout": 15.0,
                    "move_timeout": 15.0,
                },
            ),
        )
    )
    procs.append(
        launch_node(
            "actor",
            bringup_node(
                "voa_actor.actor_node",
                params={
                    "artifact_dir": str(artifact),
                    "execution": "dry_run",
                    "assistance_timeout": assistance_timeout,
                },
            ),
        )
    )
    return procs


def _run_episode(probe, procs, episode_id: str):
    from voa_interfaces.msg import Episode, GraspOutcome, PoseBelief, SensorChoice
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE

    outcomes = probe.collect(GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE)
    choices = probe.collect(SensorChoice, names.SENSOR_CHOICE_TOPIC, QOS_LATCHED)
    beliefs = probe.collect(PoseBelief, names.ACTOR_BELIEF_TOPIC, QOS_LATCHED)
    # the actor on /voa/episode; the probe and the helper on /voa/actor_belief
    pub = probe.episode_publisher(
        episode_readers=1, belief_readers=2, timeout=30.0, processes=procs
    )
    ep = Episode(episode_id=episode_id, object_id="mug", drop_height=0.2)
    pub.publish(ep)
    probe.wait_for_messages(outcomes, 1, "a GraspOutcome", TIMEOUT_EPISODE, procs)
    # The actor acted on the helper's SensorChoice, but the probe may receive the two topics in
    # either order (a declined assistance is followed at once by the dry-run outcome).
    probe.spin_until(
        lambda: any(c.episode_id == episode_id for c in choices),
        10.0,
        "the helper's SensorChoice",
        procs,
    )
    return outcomes[0], [c for c in choices if c.episode_id == episode_id], beliefs


def test_full_lidar_episode_matches_the_artifact(probe, launch_node, mug_artifact) -> None:
    from voa_core.artifact import load_artifact
    from voa_core.belief import bayes_update
    from voa_core.voa import best_grasp, voa_all

    model = load_artifact(mug_artifact)
    prior = np.asarray(model.pose_set.weights)
    S = np.asarray(model.similarity["lidar_exp_norm"])
    voa = voa_all(prior, model.grasp_scores, S)
    x_star = int(np.argmax(voa))
    assert voa[x_star] > 0, "the test model must make assistance worthwhile"
    # A true pose whose observation from x* changes the actor's grasp.
    g0, _ = best_grasp(prior, model.grasp_scores)
    sim = model.similarity_function("lidar_exp_norm")
    k = next(
        k
        for k in range(model.n_poses)
        if best_grasp(
            bayes_update(
                prior,
                sim.matrix(model.observations[x_star, k][None], model.observations[x_star])[0],
            ).posterior,
            model.grasp_scores,
        )[0]
        != g0
    )

    procs = _start_graph(launch_node, mug_artifact, true_pose=k)
    outcome, choices, beliefs = _run_episode(probe, procs, "mug-graph-1")

    assert len(choices) == 1 and choices[0].assist and choices[0].config_index == x_star
    assert np.allclose(choices[0].voa, voa, atol=1e-9)
    lik = sim.matrix(model.observations[x_star, k][None], model.observations[x_star])[0]
    posterior = bayes_update(prior, lik).posterior
    g_expected, e_expected = best_grasp(posterior, model.grasp_scores)
    assert outcome.assisted and outcome.config_index == x_star
    assert outcome.grasp_index == g_expected != g0
    assert outcome.expected_score == pytest.approx(e_expected)
    assert np.allclose(outcome.belief, posterior, atol=1e-12)
    assert outcome.reason == "dry_run" and not outcome.executed
    # The updated belief and the outcome travel on different topics: either may arrive first.
    probe.spin_until(
        lambda: any(b.episode_id == "mug-graph-1" and b.source != "prior" for b in beliefs),
        10.0,
        "the actor's updated belief on /voa/actor_belief",
        procs,
    )
    mine = [b for b in beliefs if b.episode_id == "mug-graph-1"]
    assert mine[-1].source == "observation"
    assert np.allclose(mine[-1].weights, posterior, atol=1e-12)


def test_no_assistance_when_voa_is_below_the_cost(probe, launch_node, mug_artifact) -> None:
    from voa_core.artifact import load_artifact
    from voa_core.voa import best_grasp

    model = load_artifact(mug_artifact)
    procs = _start_graph(launch_node, mug_artifact, true_pose=0, cost=1.0)
    outcome, choices, _ = _run_episode(probe, procs, "mug-graph-2")
    assert len(choices) == 1 and not choices[0].assist and choices[0].config_index == -1
    g0, e0 = best_grasp(model.pose_set.weights, model.grasp_scores)
    assert not outcome.assisted and outcome.grasp_index == g0
    assert outcome.expected_score == pytest.approx(e0)


def test_sensor_timeout_actor_grasps_on_its_belief(probe, launch_node, mug_artifact) -> None:
    from voa_core.artifact import load_artifact
    from voa_core.voa import best_grasp

    model = load_artifact(mug_artifact)
    # No sensor stand-in: the placement service never appears, the helper gives up, and the
    # actor's assistance timeout expires.
    procs = _start_graph(
        launch_node, mug_artifact, true_pose=0, sensor=False, assistance_timeout=6.0
    )
    outcome, choices, _ = _run_episode(probe, procs, "mug-graph-3")
    assert choices[0].assist
    g0, _ = best_grasp(model.pose_set.weights, model.grasp_scores)
    assert not outcome.assisted and outcome.config_index == -1 and outcome.grasp_index == g0


@pytest.mark.parametrize(
    ("fault", "reason"),
    [
        ("wrong_beam_count", "wrong_shape"),
        ("no_return", "all_invalid"),
        ("wrong_increment", "wrong_shape"),
    ],
)
def test_malformed_observation_is_rejected(probe, launch_node, mug_artifact, fault, reason):
    from voa_core.artifact import load_artifact
    from voa_core.voa import best_grasp

    model = load_artifact(mug_artifact)
    procs = _start_graph(launch_node, mug_artifact, true_pose=0, sensor_params={"fault": fault})
    outcome, choices, beliefs = _run_episode(probe, procs, f"mug-bad-{fault}")
    assert choices[0].assist
    # Rejected: the belief stayed the prior, and the grasp is the no-help grasp.
    g0, _ = best_grasp(model.pose_set.weights, model.grasp_scores)
    assert not outcome.assisted and outcome.grasp_index == g0
    assert np.allclose(outcome.belief, model.pose_set.weights)
    assert all(b.source == "prior" for b in beliefs if b.episode_id == f"mug-bad-{fault}")
    actor_log = procs[-1].log_text()
    assert f"observation rejected ({reason}" in actor_log


def test_a_scan_that_lost_the_object_beams_is_not_sent(probe, launch_node, mug_artifact):
    """Every scan is NaN (not measured): the helper counts each and takes the next one, never
    sends one, and the actor grasps on the prior after its assistance timeout."""
    from voa_core.artifact import load_artifact
    from voa_core.voa import best_grasp

    model = load_artifact(mug_artifact)
    procs = _start_graph(
        launch_node,
        mug_artifact,
        true_pose=0,
        sensor_params={"fault": "nan_ranges"},
        assistance_timeout=20.0,
    )
    outcome, choices, beliefs = _run_episode(probe, procs, "mug-lost-beams")
    assert choices[0].assist
    g0, _ = best_grasp(model.pose_set.weights, model.grasp_scores)
    assert not outcome.assisted and outcome.grasp_index == g0
    assert all(b.source == "prior" for b in beliefs if b.episode_id == "mug-lost-beams")
    helper_log = procs[1].log_text()
    assert "scan rejected (too_few_measured, 1 so far)" in helper_log
    assert "scan rejected (too_few_measured, 2 so far)" in helper_log  # took the next scan
    assert "no usable observation" in helper_log
    assert "observation rejected" not in procs[-1].log_text()  # nothing reached the actor


@pytest.mark.parametrize(("name", "value"), [("joint_speed", 5.0), ("tool_speed", 0.0)])
def test_actor_refuses_a_motion_speed_outside_the_limits(mug_artifact, name, value) -> None:
    import subprocess

    argv = python_node(
        "voa_actor.actor_node",
        params={"artifact_dir": str(mug_artifact), "execution": "ur", name: value},
    )
    run = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert run.returncode != 0
    assert f"parameter {name} must be in (0" in run.stdout + run.stderr


def test_actor_holds_a_decision_that_arrives_before_its_episode(
    probe, launch_node, mug_artifact
) -> None:
    """DDS orders messages per topic only (and a replay has no causality at all): a
    SensorChoice published before its Episode must still be the one the actor acts on, and an
    Assistance for an ended episode is rejected and counted."""
    from voa_interfaces.msg import Assistance, Episode, GraspOutcome, SensorChoice
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE

    actor = launch_node(
        "actor",
        bringup_node(
            "voa_actor.actor_node",
            params={
                "artifact_dir": str(mug_artifact),
                "execution": "dry_run",
                "decision_timeout": 60.0,  # far beyond the wait below: only the choice ends it
            },
        ),
    )
    outcomes = probe.collect(GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE)
    episodes = probe.node.create_publisher(Episode, names.EPISODE_TOPIC, QOS_RELIABLE)
    choices = probe.node.create_publisher(SensorChoice, names.SENSOR_CHOICE_TOPIC, QOS_LATCHED)
    helps = probe.node.create_publisher(Assistance, names.ASSISTANCE_TOPIC, QOS_RELIABLE)
    probe.spin_until(
        lambda: (
            min(
                episodes.get_subscription_count(),
                choices.get_subscription_count(),
                helps.get_subscription_count(),
            )
            > 0
        ),
        30.0,
        "the actor subscribing",
        [actor],
    )
    choices.publish(SensorChoice(episode_id="early-1", object_id="mug", assist=False))
    probe.spin(0.5)  # the choice is in the actor before the episode exists
    episodes.publish(Episode(episode_id="early-1", object_id="mug", drop_height=0.2))
    probe.wait_for_messages(outcomes, 1, "the GraspOutcome of early-1", 20.0, [actor])
    assert outcomes[0].episode_id == "early-1" and not outcomes[0].assisted
    log = actor.log_text()
    assert "episode early-1: the helper declined to assist" in log
    assert "no SensorChoice" not in log

    helps.publish(Assistance(episode_id="early-1", object_id="mug", sensor_type="lidar"))
    probe.spin_until(
        lambda: "observation rejected (wrong_episode, 1 so far)" in actor.log_text(),
        10.0,
        "the late Assistance rejected",
        [actor],
    )
