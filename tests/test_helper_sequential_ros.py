"""Issue #15 over DDS (private netns): the helper's own model, sequential sensing, travel cost.

The helper, the actor (dry run) and the predicted-sensor stand-in (the artifact's O_hat of a
known true pose) run as separate processes; every decision is recomputed here from the
artifact with voa_core and compared.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ros_harness import bringup_node, python_node

from voa_core import names

pytestmark = pytest.mark.ros

TIMEOUT_EPISODE = 90.0  # s: up to three decisions, placements, observations and updates
UPDATE = "lidar_exp_norm"  # the update function of sim.launch.py's parameter files


def _graph(launch_node, artifact: Path, true_pose: int, helper: dict) -> list:
    sensor = launch_node(
        "predicted_sensor",
        python_node(
            "voa_sim_bridge.predicted_sensor_node",
            params={"artifact_dir": str(artifact), "true_pose_index": true_pose},
        ),
    )
    h = launch_node(
        "helper",
        bringup_node(
            "voa_helper.helper_node",
            params={
                "artifact_dir": str(artifact),
                "observation_timeout": 15.0,
                "move_timeout": 15.0,
                **helper,
            },
        ),
    )
    actor = launch_node(
        "actor",
        bringup_node(
            "voa_actor.actor_node",
            params={"artifact_dir": str(artifact), "execution": "dry_run"},
        ),
    )
    return [sensor, h, actor]


def _episode(probe, procs, episode_id: str):
    from voa_interfaces.msg import Episode, GraspOutcome, PoseBelief, SensorChoice
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE

    outcomes = probe.collect(GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE)
    choices = probe.collect(SensorChoice, names.SENSOR_CHOICE_TOPIC, QOS_LATCHED)
    beliefs = probe.collect(PoseBelief, names.ACTOR_BELIEF_TOPIC, QOS_LATCHED)
    pub = probe.episode_publisher(
        episode_readers=1, belief_readers=2, timeout=30.0, processes=procs
    )
    pub.publish(Episode(episode_id=episode_id, object_id="mug", drop_height=0.2))
    probe.wait_for_messages(outcomes, 1, "a GraspOutcome", TIMEOUT_EPISODE, procs)
    probe.spin_until(
        lambda: (
            any(c.episode_id == episode_id and not c.assist for c in choices)
            or any(c.episode_id == episode_id and not c.sequential for c in choices)
        ),
        10.0,
        "the helper's last SensorChoice",
        procs,
    )
    return outcomes[0], [c for c in choices if c.episode_id == episode_id], beliefs


def _model(artifact: Path):
    from voa_core.artifact import load_artifact

    m = load_artifact(artifact)
    return m, m.similarity_function(UPDATE), np.asarray(m.similarity[UPDATE])


def test_own_model_with_noise(probe, launch_node, mug_artifact) -> None:
    """helper_model own, 5 mm range noise, 10 % dropout: the VOA and its standard errors are
    the OwnModelVoa estimate of the artifact with the node's seed for (episode, step 0)."""
    from voa_core.helper_voa import OwnModelVoa
    from voa_core.scan_coverage import DEFAULT_MIN_MEASURED_FRACTION
    from voa_core.sensor_noise import StochasticSensorModel
    from voa_helper.planner import decision_seed

    model, sim, stack = _model(mug_artifact)
    prior = np.asarray(model.pose_set.weights)
    noise = StochasticSensorModel(range_noise_std=0.005, beam_dropout=0.1)
    own = OwnModelVoa(
        model.grasp_scores,
        model.similarity_input(),
        sim,
        noise,
        deterministic_likelihood=stack,
        min_measured_fraction=DEFAULT_MIN_MEASURED_FRACTION,
    )
    est = own.estimate(prior, prior, n_samples=48, seed=decision_seed(7, "mug-own-1", 0))
    assert np.any(est.stderr > 0) and np.any(est.voa != est.deterministic_voa)
    procs = _graph(
        launch_node,
        mug_artifact,
        true_pose=0,
        helper={
            "helper_model": "own",
            "range_noise_std": 0.005,
            "beam_dropout": 0.1,
            "n_samples": 48,
            "seed": 7,
        },
    )
    outcome, choices, _ = _episode(probe, procs, "mug-own-1")
    assert len(choices) == 1
    c = choices[0]
    assert c.helper_model == "own" and not c.sequential
    np.testing.assert_allclose(c.voa, est.voa, atol=1e-12)
    np.testing.assert_allclose(c.voa_stderr, est.stderr, atol=1e-12)
    x = int(np.argmax(est.voa))
    assert c.assist == (est.voa[x] > 0) and (not c.assist or c.config_index == x)
    assert outcome.assisted == c.assist


def _sequence(model, sim, stack, k: int, cost: float, budget: int):
    """The expected episode, literally: VOA on the actor's belief, the stop rule, the actor's
    Bayes update with O_hat(k, x)."""
    from voa_core.belief import bayes_update
    from voa_core.sequential import next_observation
    from voa_core.voa import voa_all

    b = np.asarray(model.pose_set.weights, dtype=np.float64)
    obs = model.similarity_input()
    steps = []
    for taken in range(budget + 1):
        v = voa_all(b, model.grasp_scores, stack)
        st = next_observation(v, cost, taken, budget)
        steps.append((st.reason, st.config_index, v))
        if not st.assist:
            return steps, b
        x = int(st.config_index)
        b = bayes_update(b, sim.matrix(obs[x, k][None], obs[x])[0]).posterior
    raise AssertionError("unreachable")


def test_sequential_episode_takes_two_observations_then_stops(
    probe, launch_node, mug_artifact
) -> None:
    model, sim, stack = _model(mug_artifact)
    cost = 0.01
    case = None
    for k in range(model.n_poses):
        steps, final = _sequence(model, sim, stack, k, cost, 3)
        if [s[0] for s in steps] == ["assist", "assist", "no_gain"]:
            case = (k, steps, final)
            break
    assert case is not None, "the test model has no pose with a two-observation episode"
    k, steps, final = case
    procs = _graph(
        launch_node,
        mug_artifact,
        true_pose=k,
        helper={"sensing_cost": cost, "max_observations": 3},
    )
    outcome, choices, beliefs = _episode(probe, procs, "mug-seq-1")
    assert [(c.assist, c.reason) for c in choices] == [
        (True, "assist"),
        (True, "assist"),
        (False, "no_gain"),
    ]
    assert all(c.sequential for c in choices)
    assert [c.config_index for c in choices] == [steps[0][1], steps[1][1], -1]
    assert [c.observations_taken for c in choices] == [0, 1, 2]
    for c, (_, _, v) in zip(choices, steps, strict=True):
        np.testing.assert_allclose(c.voa, v, atol=1e-9)
    assert outcome.assisted and outcome.config_index == steps[1][1]
    np.testing.assert_allclose(outcome.belief, final, atol=1e-12)
    mine = [b.source for b in beliefs if b.episode_id == "mug-seq-1"]
    assert mine == ["prior", "observation", "observation"]


def test_travel_cost_changes_the_choice(probe, launch_node, mug_artifact) -> None:
    """The sensor starts at configuration s, whose VOA is below the best one x*; a cost per
    metre makes s (no travel) the better net choice."""
    from voa_core.sensing_cost import pose_distance
    from voa_core.voa import voa_all

    model, _, stack = _model(mug_artifact)
    prior = np.asarray(model.pose_set.weights)
    v = voa_all(prior, model.grasp_scores, stack)
    x_star = int(np.argmax(v))
    s = next(i for i in np.argsort(-v) if i != x_star and v[i] > 0)
    d, _ = pose_distance(model.sensor_poses[s], model.sensor_poses)
    per_metre = 2.0 * (v[x_star] - v[s]) / np.min(d[np.arange(len(d)) != s])
    procs = _graph(
        launch_node,
        mug_artifact,
        true_pose=0,
        helper={"cost_per_metre": float(per_metre), "sensor_start_config": int(s)},
    )
    outcome, choices, _ = _episode(probe, procs, "mug-travel-1")
    assert len(choices) == 1 and choices[0].assist
    assert choices[0].config_index == s != x_star
    np.testing.assert_allclose(choices[0].costs, per_metre * d, atol=1e-9)
    assert outcome.config_index == s


def test_two_actors_the_larger_net_voa_is_served_first(probe, launch_node, mug_artifact) -> None:
    """Two actors in namespaces a and b with different update functions (tau1, tau2): the
    helper serves the one whose best net VOA is larger first, then the other, one observation
    each (max_observations), and ends each with its final word (budget_spent)."""
    from voa_core.voa import voa_all
    from voa_interfaces.msg import Assistance, Episode, GraspOutcome, SensorChoice
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE

    model, _, _ = _model(mug_artifact)
    prior = np.asarray(model.pose_set.weights)
    functions = {"a": "lidar_equivalence", "b": UPDATE}
    voa = {
        ns: voa_all(prior, model.grasp_scores, np.asarray(model.similarity[fn]))
        for ns, fn in functions.items()
    }
    assert min(v.max() for v in voa.values()) > 0 and voa["a"].max() != voa["b"].max()
    first = max(voa, key=lambda ns: voa[ns].max())
    second = "b" if first == "a" else "a"
    procs = [
        launch_node(
            "predicted_sensor",
            python_node(
                "voa_sim_bridge.predicted_sensor_node",
                params={"artifact_dir": str(mug_artifact), "true_pose_index": 0},
            ),
        ),
        launch_node(
            "helper",
            bringup_node(
                "voa_helper.helper_node",
                params={
                    "artifact_dir": str(mug_artifact),
                    "actor_namespaces": ["a", "b"],
                    "actor_update_functions": [functions["a"], functions["b"]],
                    "actor_gather_time": 3.0,
                },
            ),
        ),
    ]
    for ns, fn in functions.items():
        procs.append(
            launch_node(
                f"actor_{ns}",
                bringup_node(
                    "voa_actor.actor_node",
                    params={
                        "artifact_dir": str(mug_artifact),
                        "execution": "dry_run",
                        "update_function": fn,
                        "decision_timeout": 40.0,
                    },
                    namespace=ns,
                ),
            )
        )
    choices = {
        ns: probe.collect(SensorChoice, f"/{ns}/{names.SENSOR_CHOICE_TOPIC}", QOS_LATCHED)
        for ns in functions
    }
    assists = {
        ns: probe.collect(Assistance, f"/{ns}/{names.ASSISTANCE_TOPIC}", QOS_RELIABLE)
        for ns in functions
    }
    outcomes = {
        ns: probe.collect(GraspOutcome, f"/{ns}/{names.GRASP_OUTCOME_TOPIC}", QOS_RELIABLE)
        for ns in functions
    }
    pubs = {
        ns: probe.episode_publisher(
            episode_readers=1, belief_readers=1, timeout=30.0, processes=procs, namespace=f"/{ns}"
        )
        for ns in functions
    }
    for ns, pub in pubs.items():
        pub.publish(Episode(episode_id=f"two-{ns}", object_id="mug", drop_height=0.2))
    for ns in functions:
        probe.wait_for_messages(outcomes[ns], 1, f"a GraspOutcome in /{ns}", TIMEOUT_EPISODE, procs)
    probe.spin_until(
        lambda: all(len(choices[ns]) >= 2 for ns in functions), 10.0, "final words", procs
    )

    def stamp(m) -> float:
        return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec

    for ns in functions:
        cs = choices[ns]
        assert [(c.assist, c.reason) for c in cs] == [(True, "assist"), (False, "budget_spent")]
        assert all(c.sequential for c in cs)
        assert cs[0].update_function == functions[ns]
        np.testing.assert_allclose(cs[0].voa, voa[ns], atol=1e-9)
        assert cs[0].config_index == int(np.argmax(voa[ns]))
        assert len(assists[ns]) == 1 and outcomes[ns][0].assisted
    # The larger net VOA first: its choice and its observation before the other's choice.
    assert stamp(choices[first][0]) < stamp(choices[second][0])
    assert stamp(assists[first][0]) < stamp(choices[second][0])
    # The first actor's final word comes at the decision that serves the second.
    assert stamp(choices[first][1]) <= stamp(choices[second][0]) + 1e-3
