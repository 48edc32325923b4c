"""VoaPlanner against voa_core and hand-worked cases."""

from __future__ import annotations

import numpy as np
import pytest

from voa_core import similarity as simlib
from voa_core.helper_voa import OwnModelVoa
from voa_core.sensing_cost import TravelCost
from voa_core.sensor_noise import StochasticSensorModel
from voa_core.voa import voa_all
from voa_helper.planner import VoaPlanner, decision_seed

GAMMA = np.array([[0.9, 0.1, 0.5], [0.2, 0.8, 0.5], [0.1, 0.3, 0.6]])


def test_perfect_and_useless_sensors() -> None:
    # Config 0 tells every pose apart (identity), config 1 nothing (all ones).
    stack = np.stack([np.eye(3), np.ones((3, 3))])
    planner = VoaPlanner(GAMMA, stack)
    d = planner.decide([0.5, 0.3, 0.2])
    # Worked: g0 = 0 (0.53); perfect information 0.81 -> VOA 0.28; useless -> 0.
    assert d.voa == pytest.approx([0.28, 0.0])
    assert d.config_index == 0 and d.assist and d.no_help_grasp == 0
    assert d.expected_without_help == pytest.approx(0.53)
    assert d.expected_with_help == pytest.approx(0.81)
    assert d.decision_time >= 0


def test_cost_suppresses_assistance() -> None:
    planner = VoaPlanner(GAMMA, np.eye(3)[None], sensing_cost=0.3)
    d = planner.decide([0.5, 0.3, 0.2])
    assert d.config_index is None and not d.assist
    assert d.expected_with_help == d.expected_without_help
    assert planner.decide([0.5, 0.3, 0.2], sensing_cost=0.1).config_index == 0


def test_matches_voa_all_on_random_models() -> None:
    rng = np.random.default_rng(1)
    gamma = rng.uniform(size=(20, 5))
    stack = rng.uniform(size=(6, 20, 20))
    belief = rng.dirichlet(np.ones(20))
    d = VoaPlanner(gamma, stack).decide(belief)
    assert d.voa == pytest.approx(voa_all(belief, gamma, stack))


def test_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="similarity_stack"):
        VoaPlanner(GAMMA, np.eye(4)[None])
    with pytest.raises(ValueError, match="grasp_scores"):
        VoaPlanner(np.ones(3), np.eye(3)[None])
    planner = VoaPlanner(GAMMA, np.eye(3)[None])
    with pytest.raises(ValueError):
        planner.decide([0.5, 0.5])
    with pytest.raises(ValueError):
        planner.decide([0.5, np.nan, 0.5])
    with pytest.raises(ValueError):
        planner.decide([0.5, -0.1, 0.6])


# -- issue #15: own model, travel cost, sequential stop rule -----------------------------------

PRED4 = np.array([[[0.4], [0.4], [0.5], [0.5]], [[0.4], [0.5], [0.4], [0.5]]], dtype=np.float32)


def _own(noise: StochasticSensorModel) -> tuple[OwnModelVoa, np.ndarray]:
    sim = simlib.get("lidar_equivalence")
    stack = np.stack([sim.matrix(PRED4[x], PRED4[x]) for x in range(2)])
    return OwnModelVoa(np.eye(4), PRED4, sim, noise, min_measured_fraction=None), stack


def test_shared_default_is_the_paper_decision() -> None:
    _, stack = _own(StochasticSensorModel())
    d = VoaPlanner(np.eye(4), stack, sensing_cost=0.1).decide(np.full(4, 0.25))
    assert d.helper_model == "shared" and d.reason == "assist"
    np.testing.assert_allclose(d.voa, [0.25, 0.25])
    np.testing.assert_array_equal(d.stderr, [0.0, 0.0])
    np.testing.assert_array_equal(d.costs, [0.1, 0.1])
    assert d.config_index == 0


def test_own_model_with_noise_reports_stderr_and_differs_from_shared() -> None:
    """Range noise 8 mm against tau1's 8 mm margin: some draws leave the margin of their own
    pose and land in no pose's (degenerate: prior kept), so the own-model VOA is below the
    shared one, by more than its error."""
    own, stack = _own(StochasticSensorModel(range_noise_std=0.008))
    planner = VoaPlanner(np.eye(4), stack, own_model=own, n_samples=400)
    d = planner.decide(np.full(4, 0.25), seed=3)
    assert d.helper_model == "own" and np.all(d.stderr > 0)
    assert np.all(d.voa < 0.25 - 4 * d.stderr)
    again = planner.decide(np.full(4, 0.25), seed=3)
    np.testing.assert_array_equal(again.voa, d.voa)
    # The helper's own belief differs from the actor's: the VOA follows the helper's.
    sure = planner.decide(np.full(4, 0.25), helper_belief=[0.0, 0.0, 0.0, 1.0], seed=3)
    assert sure.expected_without_help == pytest.approx(0.0)  # g0 = 0 fails at pose 3


def test_travel_cost_changes_the_choice() -> None:
    _, stack = _own(StochasticSensorModel())
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[1, 0, 3] = 1.0  # configuration 1 is 1 m east of configuration 0
    travel = TravelCost(base=0.01, per_metre=0.05)
    planner = VoaPlanner(np.eye(4), stack, travel=travel, config_poses=poses)
    here = poses[1]
    d = planner.decide(np.full(4, 0.25), current_pose=here)
    np.testing.assert_allclose(d.costs, [0.06, 0.01])
    assert d.config_index == 1  # equal VOA: the nearer one
    assert planner.decide(np.full(4, 0.25), current_pose=poses[0]).config_index == 0
    with pytest.raises(ValueError, match="config_poses"):
        VoaPlanner(np.eye(4), stack, travel=travel)


def test_sequential_budget_and_seeds() -> None:
    _, stack = _own(StochasticSensorModel())
    planner = VoaPlanner(np.eye(4), stack, sensing_cost=0.1, max_observations=2)
    assert planner.sequential
    d = planner.decide([0.0, 0.0, 0.5, 0.5], observations_taken=1)
    assert d.config_index == 1 and d.reason == "assist"
    d = planner.decide([0.0, 0.0, 0.5, 0.5], observations_taken=2)
    assert d.config_index is None and d.reason == "budget_spent"
    assert planner.decide([0.0, 0.0, 0.0, 1.0], observations_taken=1).reason == "no_gain"
    assert decision_seed(0, "ep", 1) == decision_seed(0, "ep", 1)
    assert (
        len({decision_seed(0, "ep", 1), decision_seed(0, "ep", 2), decision_seed(1, "ep", 1)}) == 3
    )
    with pytest.raises(ValueError, match="max_observations"):
        VoaPlanner(np.eye(4), stack, max_observations=0)
