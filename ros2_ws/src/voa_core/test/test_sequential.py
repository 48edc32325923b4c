"""Tests of voa_core.sequential: the stop rule and the (actor, configuration) choice (#15)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voa_core import similarity as simlib
from voa_core.belief import bayes_update
from voa_core.helper_voa import OwnModelVoa
from voa_core.sensor_noise import StochasticSensorModel
from voa_core.sequential import SequentialScheduler, choose_pair, next_observation

# Two configurations of a 1-beam lidar over 4 poses: A tells {0, 1} from {2, 3}, B tells
# {0, 2} from {1, 3}. Grasp g succeeds only at pose g.
PRED = np.array([[[0.4], [0.4], [0.5], [0.5]], [[0.4], [0.5], [0.4], [0.5]]], dtype=np.float32)
GAMMA = np.eye(4)
TAU1 = simlib.get("lidar_equivalence", margin=0.008)


def test_stop_rule() -> None:
    s = next_observation([0.1, 0.3, 0.3], 0.1, 0, 2)
    assert (s.assist, s.config_index, s.reason) == (True, 1, "assist")  # lowest index on ties
    assert s.net_voa == pytest.approx(0.2)
    s = next_observation([0.1, 0.3], [0.0, 0.3], 1, 2)
    assert (s.config_index, s.reason) == (0, "assist")
    s = next_observation([0.1, 0.3], 0.3, 1)
    assert (s.assist, s.reason, s.net_voa) == (False, "no_gain", pytest.approx(0.0))
    s = next_observation([0.9], 0.0, 2, 2)
    assert (s.assist, s.reason, s.observations_taken) == (False, "budget_spent", 2)
    assert math.isnan(s.net_voa)
    with pytest.raises(ValueError, match="cost"):
        next_observation([0.1, 0.2], [0.1], 0)
    with pytest.raises(ValueError, match="max_observations"):
        next_observation([0.1], 0.0, 0, -1)


def test_ties_follow_max_voa_configuration() -> None:
    """Rounding-level ties (0.3 vs 0.1 + 0.2, 5.6e-17 apart) go to the lowest index, for
    configurations and for actors, as voa_core.voa.max_voa_configuration decides x*."""
    rounded = [0.0, 0.3, 0.1 + 0.2]
    assert int(np.argmax(rounded)) == 2
    assert next_observation(rounded, 0.0, 0).config_index == 1
    c = choose_pair([[0.1 + 0.2], [0.3, 0.0]], [0.0, 0.0])
    assert max(0.1 + 0.2, 0.3) == 0.1 + 0.2  # actor 0's value is the larger float
    assert (c.actor, c.config_index) == (0, 0)
    c = choose_pair([[0.3], [0.1 + 0.2]], [0.0, 0.0])
    assert (c.actor, c.config_index) == (0, 0)  # actor 1's float is larger by rounding only
    c = choose_pair([[0.0], rounded], [0.0, 0.0])
    assert (c.actor, c.config_index) == (1, 1)
    assert choose_pair([[0.3], [0.3 + 1e-9]], [0.0, 0.0]).actor == 1  # a real difference


def run_episode(
    noise: StochasticSensorModel,
    true_pose: int,
    cost: float,
    budget: int | None,
    n_samples: int = 64,
) -> list[tuple[str, int | None]]:
    """One helper episode: estimate on the current beliefs, stop rule, the actor's literal
    update with the real (noise-free) observation, the helper's own update, repeat."""
    model = OwnModelVoa(GAMMA, PRED, TAU1, noise, min_measured_fraction=None)
    b_h = np.full(4, 0.25)
    b_a = np.full(4, 0.25)
    log: list[tuple[str, int | None]] = []
    taken = 0
    while True:
        est = model.estimate(b_h, b_a, n_samples=n_samples, seed=taken)
        step = next_observation(est.voa, cost, taken, budget)
        log.append((step.reason, step.config_index))
        if not step.assist:
            return log
        x = int(step.config_index)  # type: ignore[arg-type]
        obs = PRED[x, true_pose]
        b_a = bayes_update(b_a, TAU1.matrix(obs[None], PRED[x])[0]).posterior
        b_h = model.helper_update(b_h, obs, x).posterior
        taken += 1


@pytest.mark.parametrize("noise", [StochasticSensorModel(), StochasticSensorModel(0.001)])
def test_sequential_episode_takes_two_observations_then_stops(
    noise: StochasticSensorModel,
) -> None:
    """Uniform beliefs: VOA_A = VOA_B = 0.25 (0.25 -> 0.5), A by the lowest index. After A
    the belief is on {2, 3}: VOA_B = 0.5. After B it is on pose 3: every VOA is 0."""
    log = run_episode(noise, true_pose=3, cost=0.1, budget=None)
    assert log == [("assist", 0), ("assist", 1), ("no_gain", None)]
    assert run_episode(noise, 3, 0.1, budget=1) == [("assist", 0), ("budget_spent", None)]
    assert run_episode(noise, 3, 0.3, budget=None) == [("no_gain", None)]


def test_noise_against_the_margin_changes_the_decision() -> None:
    """8 mm range noise against tau1's 8 mm margin: a reading farther than the margin from
    every prediction matches no pose (a degenerate update, the actor keeps its prior grasp), so
    a reading helps only with probability P(|N(0, 8 mm)| <= 8 mm) = erf(1 / sqrt 2) = 0.683.
    VOA_A = 0.25 (pose 2's gain 1 when {2, 3} is told from {0, 1}) becomes 0.25 * 0.683 =
    0.171. At cost 0.21 the noise-free helper senses (0.25 > 0.21) and the noisy one declines
    (0.171 < 0.21): the noise decides the episode."""
    noisy = StochasticSensorModel(range_noise_std=0.008)
    est = OwnModelVoa(GAMMA, PRED, TAU1, noisy, min_measured_fraction=None).estimate(
        np.full(4, 0.25), n_samples=4000, seed=1
    )
    want = 0.25 * math.erf(1 / math.sqrt(2))
    assert np.all(np.abs(est.voa - want) < 4 * est.stderr), (est.voa, want, est.stderr)
    assert np.all(est.stderr < 0.01) and np.all(est.degenerate_fraction > 0.25)
    assert run_episode(StochasticSensorModel(), 3, 0.21, None)[0] == ("assist", 0)
    assert run_episode(noisy, 3, 0.21, None, n_samples=2000) == [("no_gain", None)]


def test_choose_pair_largest_net_voa_and_declines() -> None:
    c = choose_pair([[0.2, 0.1], [0.05, 0.4, 0.1], [0.01]], [0.05, [0.1, 0.3, 0.0], 0.02])
    assert (c.actor, c.config_index, c.reason) == (0, 0, "assist")
    assert c.net_voa == pytest.approx(0.15)
    assert c.declined == (2,)
    np.testing.assert_allclose(c.best_net, [0.15, 0.1, -0.01])
    tie = choose_pair([[0.2], [0.2]], [0.0, 0.0])
    assert tie.actor == 0  # lowest actor index on ties
    none = choose_pair([[0.1], [0.0]], [0.2, 0.0])
    assert (none.actor, none.declined, none.reason) == (None, (0, 1), "no_gain")
    inactive = choose_pair([[0.9], [0.2]], [0.0, 0.0], active=[False, True])
    assert inactive.actor == 1 and math.isnan(inactive.best_net[0])
    with pytest.raises(ValueError, match="cost arrays"):
        choose_pair([[0.1]], [])


def test_two_actors_the_larger_net_voa_is_served_first() -> None:
    """Actor 0: uniform belief (best VOA 0.25). Actor 1: belief on {2, 3} (VOA_B = 0.5) is
    served first; after its observation its VOA is 0 and it is declined; then actor 0."""
    model = OwnModelVoa(GAMMA, PRED, TAU1, StochasticSensorModel(), min_measured_fraction=None)
    beliefs = [np.full(4, 0.25), np.array([0.0, 0.0, 0.5, 0.5])]
    truth = [0, 2]
    sched = SequentialScheduler(2, max_observations=None)
    served: list[tuple[int, int]] = []
    declined: list[int] = []
    while not sched.done:
        voas = [model.estimate(b).voa for b in beliefs]
        choice = sched.decide(voas, [0.1, 0.1])
        declined.extend(choice.declined)
        if not choice.assist:
            continue
        k, x = int(choice.actor), int(choice.config_index)  # type: ignore[arg-type]
        obs = PRED[x, truth[k]]
        beliefs[k] = bayes_update(beliefs[k], TAU1.matrix(obs[None], PRED[x])[0]).posterior
        sched.observed(k)
        served.append((k, x))
    assert served == [(1, 1), (0, 0), (0, 1)]
    assert declined == [1, 0]
    assert sched.taken == [2, 1]


def test_scheduler_budgets() -> None:
    sched = SequentialScheduler(2, max_observations=1)
    c = sched.decide([[0.3], [0.5]], [0.0, 0.0])
    assert c.actor == 1
    sched.observed(1)
    c = sched.decide([[0.3], [0.5]], [0.0, 0.0])
    assert (c.actor, c.declined, c.reason) == (None, (0, 1), "budget_spent")
    assert sched.done
    assert sched.decide([[0.3], [0.5]], [0.0, 0.0]).reason == "no_actor"
    with pytest.raises(ValueError, match="final word"):
        sched.observed(0)
    per = SequentialScheduler(2, max_per_actor=1)
    assert per.decide([[0.3], [0.5]], [0.0, 0.0]).actor == 1
    per.observed(1)
    c = per.decide([[0.3], [0.5]], [0.0, 0.0])
    assert (c.actor, c.declined) == (0, (1,))  # actor 1 spent its budget, actor 0 is served
    per.observed(0)
    c = per.decide([[0.3], [0.5]], [0.0, 0.0])
    assert (c.actor, c.declined, c.reason) == (None, (0,), "budget_spent")
    with pytest.raises(ValueError, match="n_actors"):
        SequentialScheduler(0)
