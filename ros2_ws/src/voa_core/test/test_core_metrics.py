"""Tests of voa_core.metrics: delta, delta*, advantage (with the 0/0 rules), Table I stats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voa_core import metrics
from voa_core.metrics import (
    advantage,
    delta,
    delta_star,
    depth_iou_stats,
    evaluate_configurations,
    lidar_abs_error_mm,
)
from voa_core.similarity import get
from voa_core.voa import value_of_assistance

FLASK = np.array(
    [
        [0.0, 0.3, 0.9, 0.1],
        [0.1, 0.6, 0.8, 0.2],
        [0.9, 0.2, 0.4, 0.0],
        [0.8, 0.1, 0.5, 0.3],
    ]
)
U4 = np.full(4, 0.25)


def test_delta_and_delta_star_hand_worked() -> None:
    """FLASK, uniform belief, g_i = 2 (0.9, 0.8, 0.4, 0.5; mean 0.65).
    g_f = (2, 2, 0, 0): scores 0.9, 0.8, 0.9, 0.8 -> delta = 0.2. Best per pose g* scores
    (0.9, 0.8, 0.9, 0.8) -> achievable 0.2 -> delta* = 1. g_f = (2, 2, 0, 2): delta = 0.125,
    delta* = 0.625. g_f = 1 everywhere: (0.3 + 0.6 + 0.2 + 0.1)/4 - 0.65 = -0.35, delta* = -1.75.
    """
    assert delta(U4, FLASK, 2, [2, 2, 0, 0]) == pytest.approx(0.2)
    assert delta_star(U4, FLASK, 2, [2, 2, 0, 0]) == pytest.approx(1.0)
    assert delta(U4, FLASK, 2, np.array([2, 2, 0, 2])) == pytest.approx(0.125)
    assert delta_star(U4, FLASK, 2, [2, 2, 0, 2]) == pytest.approx(0.625)
    assert delta(U4, FLASK, 2, 1) == pytest.approx(-0.35)
    assert delta_star(U4, FLASK, 2, 1) == pytest.approx(-1.75)


def test_delta_star_zero_division_rules() -> None:
    """Initial grasp already optimal at every pose: nothing to gain, delta* is undefined (NaN,
    "-" in tables), never a silent 1.0; a number only on request."""
    gamma = np.array([[1.0, 0.2], [0.7, 0.7]])
    b = np.array([0.5, 0.5])
    assert math.isnan(delta_star(b, gamma, 0, 0))
    assert math.isnan(delta_star(b, gamma, 0, [0, 1]))  # pose 1: both grasps equal
    assert delta_star(b, gamma, 0, 0, zero_division=0.0) == 0.0
    assert math.isnan(delta_star(b, gamma, 0, [1, 0]))  # score lost where nothing was possible
    assert math.isnan(delta_star(b, gamma, 0, [1, 0], zero_division=0.0))
    # Zero weight on the pose where something could be gained: still nothing to gain.
    assert math.isnan(delta_star([1.0, 0.0], np.array([[1.0, 0.0], [0.0, 1.0]]), 0, [0, 0]))


def test_advantage() -> None:
    """A = delta*(x*) / mean delta*; A = 0 when the mean is 0 (no configuration helps, the
    paper's 0.00 rows); NaN when a delta* is undefined (a negative mean: the next test)."""
    assert advantage([0.2, 0.0, 0.1, 0.1], 0) == pytest.approx(0.2 / 0.1)
    assert advantage([0.2, 0.0, 0.1, 0.1], 1) == 0.0
    assert advantage([0.0, 0.0, 0.0], 0) == 0.0
    assert advantage([0.0, 0.0], 1) == 0.0
    assert advantage([0.5, -0.5], 0) == 0.0  # mean 0: the rule applies to the mean
    assert advantage([0.3, -0.1], 1) == pytest.approx(-0.1 / 0.1)
    assert math.isnan(advantage([0.1, np.nan], 0))
    assert math.isnan(advantage([np.nan, np.nan], 1))
    with pytest.raises(ValueError):
        advantage([0.1, np.inf], 0)
    with pytest.raises(ValueError):
        advantage([0.1], 1)
    with pytest.raises(ValueError):
        advantage([], 0)
    with pytest.raises(ValueError):
        advantage([0.1], True)


def test_advantage_with_a_negative_mean_is_undefined() -> None:
    """mean delta* = (-0.4 + 0.1 - 0.3) / 3 = -0.2 (sensing loses on average). The ratio would
    rate the worst choice x* = 0 (delta* -0.4) at +2.0, "twice as good as average", and the
    only gaining one (x* = 1, +0.1) at -0.5: both are NaN. A positive mean keeps the ratio,
    negative when x* loses: (-0.1) / 0.1 = -1."""
    v = [-0.4, 0.1, -0.3]
    assert math.isnan(advantage(v, 0))
    assert math.isnan(advantage(v, 1))
    assert advantage([-0.1, 0.3, 0.1], 0) == pytest.approx(-1.0)
    assert advantage([-1e-13, 0.0], 0) == 0.0  # within ZERO_ATOL of 0: no configuration helps
    assert math.isnan(advantage([-1e-11, 0.0], 1))  # beyond it: a (tiny) average loss


def test_evaluate_configurations_flask() -> None:
    """Config 0 separates {0,1}|{2,3} (real observation agrees with the prediction), config 1
    separates {0,2}|{1,3} and is useless. Config 0 has the max VOA: delta = 0.2, delta* = 1;
    config 1: delta = delta* = 0; advantage = 1 / 0.5 = 2."""
    lab = [np.array([0, 0, 1, 1]), np.array([0, 1, 0, 1])]
    stack = np.stack([(la[:, None] == la[None, :]).astype(float) for la in lab])
    voa = [value_of_assistance(U4, FLASK, s) for s in stack]
    ev = evaluate_configurations(U4, FLASK, stack, voa)
    assert ev.initial_grasp == 2
    assert ev.chosen == 0
    np.testing.assert_array_equal(ev.final_grasp, [[2, 2, 0, 0], [2, 2, 2, 2]])
    np.testing.assert_allclose(ev.delta, [0.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(ev.delta_star, [1.0, 0.0], atol=1e-12)
    assert ev.advantage == pytest.approx(2.0)
    assert ev.assist
    # No VOA above the cost: x* is still argmax VOA (lowest index on the tie), A is reported
    # for it, and only the assist flag says the helper would not assist.
    none = evaluate_configurations(U4, FLASK, stack, [0.0, 0.0])
    assert none.chosen == 0 and not none.assist
    assert none.advantage == pytest.approx(2.0)
    later = evaluate_configurations(U4, FLASK, stack, [-0.2, -0.1])
    assert later.chosen == 1 and not later.assist and later.advantage == 0.0
    costly = evaluate_configurations(U4, FLASK, stack, voa, cost=0.5)
    assert costly.chosen == 0 and not costly.assist
    # g_i optimal everywhere: delta* undefined for every configuration, A undefined.
    flat = evaluate_configurations(U4, np.ones((4, 2)), stack, [0.0, 0.0])
    assert np.isnan(flat.delta_star).all() and math.isnan(flat.advantage)
    with pytest.raises(ValueError, match="voa_values"):
        evaluate_configurations(U4, FLASK, stack, [0.1])
    with pytest.raises(ValueError, match="S_real"):
        evaluate_configurations(U4, FLASK, stack[0], [0.1])
    with pytest.raises(ValueError, match="S_real"):
        evaluate_configurations(U4, FLASK, stack[:0], np.zeros(0))


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((U4, FLASK, 4, 0), "outside"),
        ((U4, FLASK, -1, 0), "outside"),
        ((U4, FLASK, 0.5, 0), "integer"),
        ((U4, FLASK, 0, [0, 1]), "shape"),
        ((np.full(3, 1 / 3), FLASK, 0, 0), "length"),
        (([np.nan, 0, 0, 1], FLASK, 0, 0), "NaN"),
        (([-1, 1, 0, 1], FLASK, 0, 0), "negative"),
        ((U4, FLASK * np.nan, 0, 0), "NaN"),
    ],
)
def test_delta_bad_input(args, match) -> None:
    with pytest.raises(ValueError, match=match):
        delta(*args)
    with pytest.raises(ValueError, match=match):
        delta_star(*args)


def test_lidar_abs_error_hand_worked() -> None:
    """Pose 0: beams (0.5 vs 0.51, 0.6 vs 0.58, inf vs 0.7 skipped) -> mean 15 mm.
    Pose 1: (1.0 vs 1.0) -> 0 mm. Pose 2: no beam with a return in both -> NaN, excluded."""
    inf = math.inf
    pred = np.array([[0.5, 0.6, inf], [1.0, inf, inf], [inf, 0.3, inf]])
    real = np.array([[0.51, 0.58, 0.7], [1.0, 2.0, inf], [0.4, inf, inf]])
    st = lidar_abs_error_mm(pred, real)
    np.testing.assert_allclose(st.per_pose_mm[:2], [15.0, 0.0], atol=1e-9)
    assert math.isnan(st.per_pose_mm[2])
    assert st.mean_mm == pytest.approx(7.5)
    assert st.min_mm == pytest.approx(0.0)
    assert st.max_mm == pytest.approx(15.0)
    assert st.n_poses_compared == 2
    stacked = lidar_abs_error_mm(np.stack([pred, pred]), np.stack([real, pred]))
    np.testing.assert_allclose(stacked.mean_mm, [7.5, 0.0])
    np.testing.assert_array_equal(stacked.n_poses_compared, [2, 3])
    cut = lidar_abs_error_mm(pred, real, max_range=0.55)
    np.testing.assert_allclose(cut.per_pose_mm[0], 10.0)
    with pytest.raises(ValueError, match="share shape"):
        lidar_abs_error_mm(pred, real[:2])
    with pytest.raises(ValueError, match=">= 0"):
        lidar_abs_error_mm(-pred, real)
    allnan = lidar_abs_error_mm(np.full((2, 3), inf), np.full((2, 3), inf))
    assert math.isnan(allnan.mean_mm) and allnan.n_poses_compared == 0


def test_depth_iou_stats_consistent_with_tau5() -> None:
    rng = np.random.default_rng(0)
    pred = (rng.uniform(size=(5, 12, 16)) < 0.4) * 1.2
    real = (rng.uniform(size=(5, 12, 16)) < 0.4) * 0.9
    pred[4] = 0.0
    real[4] = np.nan  # both empty: IoU 1 by the tau5 rule
    stats = depth_iou_stats(pred, real)
    tau5 = get("depth_iou")
    np.testing.assert_allclose(stats.per_pose, [tau5(pred[k], real[k]) for k in range(5)])
    assert stats.per_pose[4] == 1.0
    assert stats.mean == pytest.approx(stats.per_pose.mean())
    assert stats.min == stats.per_pose.min() and stats.max == stats.per_pose.max()
    with pytest.raises(ValueError):
        depth_iou_stats(pred, real[:, :, :3])


def test_zero_tolerance_constant() -> None:
    assert 0 < metrics.ZERO_ATOL < 1e-9
