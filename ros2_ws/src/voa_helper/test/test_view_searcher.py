"""The helper's view search on top of its fixed-set decision (issue #23, ``sensor_search:
continuous``): it starts from the fixed decision, keeps a configuration it cannot beat, takes a
searched pose inside the limits as ``config_index`` -1, and applies the same stop rule."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from voa_core.artifact import load_artifact
from voa_core.view_search import view_limits_from_model
from voa_core.voa import TIE_ATOL
from voa_helper.planner import ViewSearcher, VoaPlanner

FN = "lidar_exp_norm"


@pytest.fixture(scope="module")
def setup(mug_artifact: Path):
    model = load_artifact(mug_artifact)
    planner = VoaPlanner(model.grasp_scores, model.similarity[FN], 0.0, max_observations=2)
    limits = view_limits_from_model(model)
    return model, planner, ViewSearcher(model, FN, limits, max_evaluations=16), limits


def test_the_searched_decision_starts_from_the_fixed_one_and_stays_in_the_limits(setup) -> None:
    model, planner, searcher, limits = setup
    prior = np.asarray(model.pose_set.weights, dtype=np.float64)
    fixed = planner.decide(prior)
    got = searcher.decide(fixed, planner, prior, seed=3)
    view = got.view
    assert view is not None and view.joints is None  # a laser: no arm joints
    assert view.best_fixed_index == fixed.config_index
    assert view.best_fixed_voa == pytest.approx(fixed.voa[fixed.config_index], abs=1e-12)
    assert view.voa >= view.best_fixed_voa - TIE_ATOL
    np.testing.assert_array_equal(got.voa, fixed.voa)  # the fixed set's VOA is still reported
    assert got.assist and got.reason == "assist"
    assert got.expected_with_help == pytest.approx(fixed.expected_without_help + view.voa)
    assert got.chosen_voa == pytest.approx(view.voa)
    # on this artifact the search beats the fixed ring: a searched pose, config_index -1
    assert not view.from_fixed and view.voa > view.best_fixed_voa + TIE_ATOL
    assert got.config_index == -1 and got.searched
    limits.check_pose(view.pose)  # what the mover will check
    # the same belief and seed: the same view (the node's decisions are reproducible)
    again = searcher.decide(fixed, planner, prior, seed=3).view
    assert again is not None and np.array_equal(again.pose, view.pose)


def test_the_stop_rule_applies_to_the_searched_view(setup) -> None:
    model, planner, searcher, _ = setup
    prior = np.asarray(model.pose_set.weights, dtype=np.float64)
    costly = searcher.decide(planner.decide(prior, 5.0), planner, prior, sensing_cost=5.0)
    assert costly.config_index is None and costly.reason == "no_gain"
    assert costly.view is not None and costly.view.cost == pytest.approx(5.0)
    assert costly.expected_with_help == costly.expected_without_help
    spent = planner.decide(prior, observations_taken=2)
    done = searcher.decide(spent, planner, prior)
    assert done.config_index is None and done.reason == "budget_spent"
    assert done.view is None  # no search once the budget is spent
