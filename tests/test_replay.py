"""Record a live dry-run episode (helper + actor + predicted sensor) with the ``recorder``, then
replay the recorded ``/voa/episode``, ``/voa/sensor_choice`` and ``/voa/assistance`` with the
``player`` into a fresh actor: it must take exactly the live decisions (grasp, expected score,
belief), and the recorded bag must hold what the live graph published. Private netns.
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from ros_harness import bringup_node, python_node, wait_until

from voa_core import names

pytestmark = pytest.mark.ros

DATA = Path(__file__).parent / "data"
TIMEOUT_EPISODE = 60.0  # s: decision, placement, observation, update, planning
TIMEOUT_ON_DISK = 10.0  # s: the recorder writes 1-s segments
REPLAYED = [names.EPISODE_TOPIC, names.SENSOR_CHOICE_TOPIC, names.ASSISTANCE_TOPIC]
RECORDED = REPLAYED + [names.ACTOR_BELIEF_TOPIC, names.GRASP_OUTCOME_TOPIC, names.TRUE_POSE_TOPIC]
#: On top of sim.launch.py's parameter files (update function lidar_exp_norm).
ACTOR_PARAMS = {"execution": "dry_run", "assistance_timeout": 8.0}


def _informative_pose(model) -> int:
    """A true pose whose observation from x* changes the actor's grasp."""
    from voa_core.belief import bayes_update
    from voa_core.voa import best_grasp, voa_all

    prior = np.asarray(model.pose_set.weights)
    x = int(np.argmax(voa_all(prior, model.grasp_scores, model.similarity["lidar_exp_norm"])))
    sim = model.similarity_function("lidar_exp_norm")
    g0, _ = best_grasp(prior, model.grasp_scores)
    for k in range(model.n_poses):
        lik = sim.matrix(model.observations[x, k][None], model.observations[x])[0]
        if best_grasp(bayes_update(prior, lik).posterior, model.grasp_scores)[0] != g0:
            return k
    raise AssertionError("the test model must make assistance change the grasp")


def _bag_topic_counts(bag: Path) -> Counter[str]:
    from voa_core.bags import BagReader

    if not (bag / "metadata.yaml").exists():
        return Counter()
    return Counter(m.topic for m in BagReader(bag).raw_messages(RECORDED))


def _bag_complete(bag: Path) -> bool:
    """Every recorded topic is on disk, the actor's belief twice (prior, then updated)."""
    counts = _bag_topic_counts(bag)
    return set(RECORDED) <= set(counts) and counts[names.ACTOR_BELIEF_TOPIC] >= 2


def test_replay_reproduces_the_live_decisions(probe, launch_node, mug_artifact, tmp_path):
    from voa_core.artifact import load_artifact
    from voa_core.bags import BagReader
    from voa_interfaces.msg import Episode, GraspOutcome, PoseBelief, TruePose
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE

    model = load_artifact(mug_artifact)
    k = _informative_pose(model)
    bag = tmp_path / "live"
    art = str(mug_artifact)

    # -- live episode, recorded ------------------------------------------------------------
    rec = launch_node(
        "recorder", python_node("voa_recording.recorder_node", params={"output": str(bag)})
    )
    live = [
        launch_node(
            "predicted_sensor",
            python_node(
                "voa_sim_bridge.predicted_sensor_node",
                params={"artifact_dir": art, "true_pose_index": k},
            ),
        ),
        launch_node(
            "helper",
            bringup_node(
                "voa_helper.helper_node",
                params={
                    "artifact_dir": art,
                    "observation_timeout": 5.0,
                    "move_timeout": 5.0,
                },
            ),
        ),
        launch_node(
            "actor",
            bringup_node("voa_actor.actor_node", params={"artifact_dir": art, **ACTOR_PARAMS}),
        ),
    ]
    procs = [rec, *live]
    outcomes: list = []
    live_sub = probe.node.create_subscription(
        GraspOutcome, names.GRASP_OUTCOME_TOPIC, outcomes.append, QOS_RELIABLE
    )
    # the actor and the recorder on both topics (the helper on /voa/actor_belief)
    pub = probe.episode_publisher(
        episode_readers=2, belief_readers=2, timeout=30.0, processes=procs
    )
    # Every recorded topic: the recorder subscribed, and so did the actor or helper using it
    # (the probe cannot see matches between two other processes; this is the closest check).
    users = {
        names.EPISODE_TOPIC: names.ACTOR_NODE,
        names.SENSOR_CHOICE_TOPIC: names.ACTOR_NODE,
        names.ASSISTANCE_TOPIC: names.ACTOR_NODE,
        names.ACTOR_BELIEF_TOPIC: names.HELPER_NODE,
        names.TRUE_POSE_TOPIC: names.PREDICTED_SENSOR_NODE,
    }
    for t in RECORDED:
        want = {names.RECORDER_NODE, users.get(t, names.RECORDER_NODE)}
        probe.spin_until(
            lambda t=t, want=want: (
                want <= {i.node_name for i in probe.node.get_subscriptions_info_by_topic(t)}
            ),
            30.0,
            f"{sorted(want)} subscribing to {t}",
            procs,
        )
    probe.spin_until(
        lambda: live_sub.get_publisher_count() >= 1,
        30.0,
        "the actor's /voa/grasp_outcome publisher matching the probe",
        procs,
    )
    # The recorder's subscriptions matched to the live publishers (it logs every change).
    for t in (
        names.GRASP_OUTCOME_TOPIC,
        names.ACTOR_BELIEF_TOPIC,
        names.SENSOR_CHOICE_TOPIC,
        names.ASSISTANCE_TOPIC,
    ):
        pattern = re.compile(re.escape(t) + r": [1-9]\d* publisher\(s\) matched")
        probe.spin_until(
            lambda pattern=pattern: bool(pattern.search(rec.log_text())),
            30.0,
            f"the recorder matched to the publisher of {t}",
            procs,
        )
    truth = probe.node.create_publisher(TruePose, names.TRUE_POSE_TOPIC, QOS_RELIABLE)
    probe.spin_until(
        lambda: truth.get_subscription_count() >= 2,
        30.0,
        "the sensor and the recorder subscribing to /voa/sim/true_pose",
        procs,
    )
    truth.publish(TruePose(episode_id="mug-replay-1", object_id="mug", nearest_pose_index=k))
    pub.publish(Episode(episode_id="mug-replay-1", object_id="mug", drop_height=0.2))
    probe.wait_for_messages(outcomes, 1, "the live GraspOutcome", TIMEOUT_EPISODE, procs)
    live_out = outcomes[0]
    try:
        wait_until(
            lambda: _bag_complete(bag),
            TIMEOUT_ON_DISK,
            f"{RECORDED} (the belief twice) in the recorded bag",
            processes=procs,
        )
    except TimeoutError as exc:
        raise TimeoutError(
            f"{exc}; the bag has {dict(_bag_topic_counts(bag))}; recorder log:\n"
            f"{rec.log_text()[-3000:]}"
        ) from None
    assert rec.stop() == 0
    for p in live:
        p.stop()

    r = BagReader(bag)
    msgs = list(r.messages(RECORDED))  # asked by the graph's (relative) names
    recorded = {t: [m for m in msgs if m.topic == t] for t in RECORDED}
    assert not r.damage
    (rec_out,) = [m.msg for m in recorded[names.GRASP_OUTCOME_TOPIC]]
    assert rec_out.grasp_index == live_out.grasp_index
    assert rec_out.expected_score == live_out.expected_score
    np.testing.assert_array_equal(rec_out.belief, live_out.belief)
    assert live_out.assisted and live_out.config_index >= 0, "the live episode must be assisted"
    rec_beliefs = [
        (m.msg.source, np.asarray(m.msg.weights)) for m in recorded[names.ACTOR_BELIEF_TOPIC]
    ]
    assert [s for s, _ in rec_beliefs] == ["prior", "observation"]
    from rosbags.interfaces import QosDurability
    from rosbags.rosbag2 import Reader

    with Reader(bag) as rr:  # the belief is recorded as offered: latched, depth 1
        conns = {c.topic: c for c in rr.connections}  # full names, as ros2 bag stores them
        belief_conn = conns[names.resolve_name(names.ACTOR_BELIEF_TOPIC)]
        (qos,) = belief_conn.ext.offered_qos_profiles
        assert qos.depth == 1 and qos.durability == QosDurability.TRANSIENT_LOCAL

    # -- replay into a fresh actor ---------------------------------------------------------
    replay_out: list = []
    out_sub = probe.node.create_subscription(
        GraspOutcome, names.GRASP_OUTCOME_TOPIC, replay_out.append, QOS_RELIABLE
    )
    replay_beliefs = probe.collect(PoseBelief, names.ACTOR_BELIEF_TOPIC, QOS_LATCHED)
    actor = launch_node(
        "actor_replay",
        bringup_node("voa_actor.actor_node", params={"artifact_dir": art, **ACTOR_PARAMS}),
    )
    # the live actor is gone: a matched publisher is the fresh actor's
    probe.spin_until(
        lambda: out_sub.get_publisher_count() >= 1,
        30.0,
        "the replay actor's /voa/grasp_outcome publisher matching the probe",
        [actor],
    )
    player = launch_node(
        "player",
        python_node(
            "voa_recording.player_node",
            params={
                "bag": str(bag),
                "topics": REPLAYED,
                "wait_for_subscribers": REPLAYED,
                # recorded speed: a replay keeps the delays, not the causality (live, the
                # helper decides only after the actor's prior belief), so the decision may
                # reach the fresh actor before its episode has started; the actor holds it
                "rate": 1.0,
                "linger": 2.0,
            },
        ),
    )
    probe.wait_for_messages(replay_out, 1, "the replayed GraspOutcome", TIMEOUT_EPISODE, [actor])
    out = replay_out[0]
    logs = (
        f"replay actor log:\n{actor.log_text()[-3000:]}\nplayer log:\n{player.log_text()[-2000:]}"
    )
    assert out.episode_id == live_out.episode_id, logs
    assert (out.grasp_index, out.assisted, out.config_index) == (
        live_out.grasp_index,
        live_out.assisted,
        live_out.config_index,
    ), logs
    assert out.expected_score == live_out.expected_score
    np.testing.assert_array_equal(out.belief, live_out.belief)
    probe.spin_until(
        lambda: len(replay_beliefs) >= 1 and replay_beliefs[-1].source == "observation",
        10.0,
        "the replayed actor's updated belief",
        [actor],
    )
    np.testing.assert_array_equal(replay_beliefs[-1].weights, rec_beliefs[-1][1])
    wait_until(lambda: not player.alive(), 30.0, "the player to finish")
    assert player.stop() == 0
    assert "played 3 messages" in player.log_text()

    # -- the recorded episode bag evaluates ------------------------------------------------
    from voa_core.cli import main as voa_main
    from voa_core.voa import best_grasp

    ev = tmp_path / "eval"
    assert voa_main(["evaluate", str(bag), "--out", str(ev), "--artifact", art, "--quiet"]) == 0
    import json

    (st,) = json.loads((ev / "tables.json").read_text())["episodes"]
    g0, _ = best_grasp(model.pose_set.weights, model.grasp_scores)
    assert st["n_episodes"] == 1 and st["n_assisted"] == 1 and st["n_scored"] == 1
    assert st["score_voa"] == pytest.approx(model.grasp_scores[k, live_out.grasp_index])
    assert st["score_no_help"] == pytest.approx(model.grasp_scores[k, g0])
    assert (ev / "plots" / "beliefs_episodes.png").is_file()
