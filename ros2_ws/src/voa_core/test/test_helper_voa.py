"""Tests of voa_core.helper_voa: the general VOA with the helper's own model (issue #15).

The vectorised estimate is checked against (a) the exact value of a tiny model whose
observation outcomes can be enumerated (dropout-only lidar: 2^B NaN patterns per pose), and
(b) the literal loop :func:`own_model_voa_loop`, within the Monte Carlo error.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from voa_core import similarity as simlib
from voa_core.belief import bayes_update, bayes_update_log
from voa_core.helper_voa import (
    OwnModelVoa,
    _relevant_beams,
    _restricted_similarity,
    own_model_voa_loop,
)
from voa_core.scan_coverage import scan_coverage
from voa_core.sensor_noise import StochasticSensorModel
from voa_core.voa import voa_all


def g_max_loop(weights: list[float], gamma: np.ndarray) -> int:
    """Literal g_max with the module's tie rule (lowest index within 1e-12 of the maximum)."""
    qs = [sum(weights[p] * gamma[p, g] for p in range(len(weights))) for g in range(gamma.shape[1])]
    return next(g for g in range(len(qs)) if qs[g] >= max(qs) - 1e-12)


def tiny_lidar(n_beams: int = 4, n_configs: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """3 poses seen on ``n_beams`` beams (of ``n_beams + 3``): pose 1 differs from pose 0 on
    beam 0 only and pose 2 from pose 0 on every beam, so a dropout on beam 0 hides the
    difference between poses 0 and 1. Grasp g succeeds best at pose g."""
    b = n_beams + 3
    pred = np.full((n_configs, 3, b), np.inf, dtype=np.float32)
    for x in range(n_configs):
        base = 0.4 + 0.05 * x + 0.01 * np.arange(n_beams)
        pred[x, 0, :n_beams] = base
        pred[x, 1, :n_beams] = base
        pred[x, 1, 0] = base[0] + 0.03
        pred[x, 2, :n_beams] = base + 0.02
    gamma = np.array([[0.9, 0.3, 0.2], [0.2, 0.8, 0.3], [0.1, 0.4, 0.95]])
    return pred, gamma


def exact_dropout_voa(
    pred: np.ndarray,
    gamma: np.ndarray,
    sim: simlib.Similarity,
    p_drop: float,
    beta_h: np.ndarray,
    beta_a: np.ndarray,
    rule: float | None,
    max_redraws: int,
    lost_value: float = np.nan,
    actor_rule: float = 0.8,
) -> np.ndarray:
    """Exact general VOA by enumerating every dropout pattern of every pose (no range noise).

    With the coverage rule, a pattern that fails it is redrawn: a usable pattern pi is
    delivered with probability P(pi) * sum_{k=0..R} q^k (q = P(unusable)), and with
    probability q^(R+1) nothing is delivered (the actor keeps its prior: gain 0). A delivered
    pattern the actor rejects (its own coverage threshold ``actor_rule``, or no beam with a
    range) is no observation either: gain 0.
    """
    n_x, n_p, n_b = pred.shape
    g0 = g_max_loop(list(beta_a), gamma)
    out = []
    for x in range(n_x):
        total = 0.0
        for p in range(n_p):
            patterns = []
            for mask in itertools.product([False, True], repeat=n_b):
                prob = math.prod(p_drop if lost else 1.0 - p_drop for lost in mask)
                o = pred[x, p].copy()
                o[list(mask)] = lost_value
                usable = (
                    rule is None
                    or scan_coverage(o, pred[x], sim, min_measured_fraction=rule).usable
                )
                patterns.append((prob, o, usable))
            q = sum(prob for prob, _, ok in patterns if not ok)
            boost = sum(q**k for k in range(max_redraws + 1))
            exp_gain = 0.0
            for prob, o, ok in patterns:
                if not ok:
                    continue
                actor_ok = np.any(np.isfinite(o) & (o > 0)) and (
                    scan_coverage(o, pred[x], sim, min_measured_fraction=actor_rule).usable
                )
                if not actor_ok:
                    continue
                lik = sim.matrix(o[None], pred[x])[0]
                post = bayes_update(beta_a, lik)
                g = g0 if post.degenerate else g_max_loop(list(post.posterior), gamma)
                exp_gain += prob * boost * (gamma[p, g] - gamma[p, g0])
            total += beta_h[p] * exp_gain
        out.append(total)
    return np.asarray(out)


@pytest.mark.parametrize("rule", [None, 0.75])
@pytest.mark.parametrize("lost", ["not_measured", "no_return"])
def test_estimate_matches_enumerated_exact_value(rule: float | None, lost: str) -> None:
    pred, gamma = tiny_lidar()
    sim = simlib.get("lidar_equivalence", margin=0.008)
    p_drop = 0.3
    beta_h = np.array([0.5, 0.3, 0.2])
    beta_a = np.array([0.3, 0.3, 0.4])
    lost_value = np.nan if lost == "not_measured" else np.inf
    exact = exact_dropout_voa(pred, gamma, sim, p_drop, beta_h, beta_a, rule, 3, lost_value)
    noise = StochasticSensorModel(beam_dropout=p_drop, dropout_as=lost)
    model = OwnModelVoa(gamma, pred, sim, noise, min_measured_fraction=rule, max_redraws=3)
    est = model.estimate(beta_h, beta_a, n_samples=4000, seed=11)
    assert np.all(est.stderr > 0)
    assert np.all(np.abs(est.voa - exact) < 4 * est.stderr), (est.voa, exact, est.stderr)
    assert np.all(est.stderr < 0.02)
    if rule is not None and lost == "not_measured":
        assert np.all(est.redraws > 0)  # the rule did reject draws
    # The noise-free value differs from the exact one: the check above is not vacuous.
    assert np.all(np.abs(est.deterministic_voa - exact) > 10 * est.stderr)


def test_estimate_matches_literal_loop_with_range_noise() -> None:
    rng = np.random.default_rng(3)
    n_x, n_p, n_b = 2, 5, 10
    pred = np.full((n_x, n_p, n_b + 4), np.inf, dtype=np.float32)
    for x in range(n_x):
        for p in range(n_p):
            pred[x, p, :n_b] = 0.5 + 0.006 * p * (x + 1) + 0.002 * np.arange(n_b)
    gamma = 0.1 + 0.8 * np.eye(n_p)
    beta_h = rng.dirichlet(np.full(n_p, 3.0))
    beta_a = rng.dirichlet(np.full(n_p, 3.0))
    sim = simlib.get("lidar_gaussian", sigma=0.03, miss_penalty=0.5)
    noise = StochasticSensorModel(range_noise_std=0.01, beam_dropout=0.1)
    model = OwnModelVoa(gamma, pred, sim, noise, min_measured_fraction=0.8)
    est = model.estimate(beta_h, beta_a, n_samples=3000, seed=5)
    ref, ref_se = own_model_voa_loop(
        gamma, pred, sim, noise, beta_h, beta_a, n_samples=150, seed=6, min_measured_fraction=0.8
    )
    tol = 4 * np.sqrt(est.stderr**2 + ref_se**2)
    assert np.all(np.abs(est.voa - ref) < tol), (est.voa, ref, tol)
    assert np.all(est.stderr > 0) and np.all(ref_se > 0)
    # Noise matters here: the deterministic VOA is outside the error bars of the loop.
    assert np.any(np.abs(est.deterministic_voa - ref) > 4 * ref_se)


def test_depth_estimate_matches_literal_loop() -> None:
    rng = np.random.default_rng(4)
    n_x, n_p = 2, 4
    pred = np.zeros((n_x, n_p, 6, 8), dtype=np.float32)
    for x in range(n_x):
        for p in range(n_p):
            pred[x, p, 1 : 3 + p % 2, 2 + x : 5 + p // 2] = 0.6
    gamma = 0.1 + 0.8 * np.eye(n_p)
    beta = rng.dirichlet(np.ones(n_p))
    sim = simlib.get("depth_iou")
    noise = StochasticSensorModel(depth_noise_std=0.01, pixel_dropout=0.15)
    est = OwnModelVoa(gamma, pred, sim, noise).estimate(beta, n_samples=3000, seed=1)
    ref, ref_se = own_model_voa_loop(gamma, pred, sim, noise, beta, n_samples=150, seed=2)
    assert np.all(np.abs(est.voa - ref) < 4 * np.sqrt(est.stderr**2 + ref_se**2))
    assert np.all(ref_se > 0)


def test_noise_free_model_is_the_deterministic_voa() -> None:
    rng = np.random.default_rng(7)
    pred, gamma = tiny_lidar(n_beams=5, n_configs=3)
    sim = simlib.get("lidar_gaussian", sigma=0.02)
    b_h = rng.dirichlet(np.ones(3))
    b_a = rng.dirichlet(np.ones(3))
    stack = np.stack([sim.matrix(pred[x], pred[x]) for x in range(3)])
    model = OwnModelVoa(gamma, pred, sim, StochasticSensorModel())
    est = model.estimate(b_h, b_a, n_samples=8, seed=0)
    np.testing.assert_allclose(est.voa, voa_all(b_h, gamma, stack, actor_belief=b_a), atol=1e-12)
    np.testing.assert_array_equal(est.stderr, np.zeros(3))
    shared = model.estimate(b_h, n_samples=8, seed=0)
    np.testing.assert_allclose(shared.voa, voa_all(b_h, gamma, stack), atol=1e-12)
    # The artifact's float32 stack as the deterministic likelihood: same VOA.
    given = OwnModelVoa(
        gamma, pred, sim, StochasticSensorModel(), deterministic_likelihood=stack.astype("f4")
    )
    np.testing.assert_allclose(given.estimate(b_h, b_a).voa, est.voa, atol=1e-12)


def test_seeded_and_independent_of_other_configurations() -> None:
    pred, gamma = tiny_lidar(n_configs=3)
    sim = simlib.get("lidar_gaussian", sigma=0.01)
    noise = StochasticSensorModel(range_noise_std=0.02, beam_dropout=0.2)
    model = OwnModelVoa(gamma, pred, sim, noise, min_measured_fraction=None)
    b = np.full(3, 1 / 3)
    a = model.estimate(b, n_samples=64, seed=3)
    again = model.estimate(b, n_samples=64, seed=3)
    np.testing.assert_array_equal(a.voa, again.voa)
    np.testing.assert_array_equal(a.stderr, again.stderr)
    other = model.estimate(b, n_samples=64, seed=4)
    assert not np.array_equal(a.voa, other.voa)
    # A model of the first two configurations only draws the same numbers for them.
    two = OwnModelVoa(gamma, pred[:2], sim, noise, min_measured_fraction=None)
    np.testing.assert_array_equal(two.estimate(b, n_samples=64, seed=3).voa, a.voa[:2])


def test_only_beams_without_any_range_are_left_out_and_likelihoods_are_unchanged() -> None:
    rng = np.random.default_rng(9)
    pred = np.full((6, 40), np.inf, dtype=np.float32)
    pred[:, 5:15] = rng.uniform(0.3, 0.6, (6, 10))
    pred[2, 30] = 2.5  # beyond max_range below: kept (noise could bring it into range)
    pred[3, 20] = 0.0  # the driver's no-echo: not a range
    cols = _relevant_beams(pred)
    assert cols.sum() == 11 and cols[30] and not cols[20]
    noise = StochasticSensorModel(range_noise_std=0.05, beam_dropout=0.2)
    draws = noise.perturb(np.repeat(pred, 5, axis=0), rng)
    draws[::3, 33] = np.nan  # lost beams outside the object region
    mask = np.zeros(40, dtype=bool)
    mask[:25] = True
    for sim in (
        simlib.get("lidar_exp_norm", max_range=2.6),
        simlib.get("lidar_gaussian", sigma=0.05, beam_mask="both_finite"),
        simlib.get("lidar_equivalence", margin=0.05, beam_mask=mask),
    ):
        cut = _restricted_similarity(sim, cols)
        np.testing.assert_array_equal(
            cut.matrix(draws[:, cols], pred[:, cols]), sim.matrix(draws, pred)
        )
    assert isinstance(sim.beam_mask, np.ndarray) and sim.beam_mask.shape == (40,)  # untouched


def test_undelivered_samples_keep_the_prior_grasp() -> None:
    """Every beam lost with probability 1: no draw passes the rule, every sample is
    undelivered, the actor grasps on its prior: the true VOA is 0. With coefficient 1 the
    estimate is the control variate plus a correction of -c(p_i) per sample, 0 within its
    error; the fitted coefficient sees that the gains do not follow c at all (cov 0) and gives
    plain Monte Carlo: exactly 0."""
    pred, gamma = tiny_lidar()
    sim = simlib.get("lidar_gaussian", sigma=0.01)
    model = OwnModelVoa(gamma, pred, sim, StochasticSensorModel(beam_dropout=1.0), max_redraws=2)
    est = model.estimate(np.full(3, 1 / 3), n_samples=16, seed=0, control_variate="unit")
    np.testing.assert_array_equal(est.undelivered_fraction, np.ones(2))
    np.testing.assert_array_equal(est.rejected_fraction, np.zeros(2))
    np.testing.assert_array_equal(est.redraws, np.full(2, 32))
    assert np.all(est.deterministic_voa > 0.1)
    assert np.all(np.abs(est.voa) < 4 * est.stderr)
    many = model.estimate(np.full(3, 1 / 3), n_samples=4000, seed=1, control_variate="unit")
    assert np.all(np.abs(many.voa) < 0.02)
    fitted = model.estimate(np.full(3, 1 / 3), n_samples=16, seed=0)
    np.testing.assert_array_equal(fitted.voa, np.zeros(2))
    np.testing.assert_array_equal(fitted.cv_coefficient, np.zeros(2))


def test_helper_update_uses_its_own_gaussian_model() -> None:
    pred, gamma = tiny_lidar()
    sim = simlib.get("lidar_equivalence", margin=0.001)
    noise = StochasticSensorModel(range_noise_std=0.01)
    model = OwnModelVoa(gamma, pred, sim, noise)
    obs = pred[0, 1].copy()
    obs[:4] += np.float32(0.004)  # off by 4 mm: tau1 (1 mm) rejects every pose
    assert sim.matrix(obs[None], pred[0]).sum() == 0.0
    res = model.helper_update(np.full(3, 1 / 3), obs, 0)
    fin = np.isfinite(pred[0])
    diff = np.where(fin, obs.astype(np.float64) - np.where(fin, pred[0], 0.0).astype(np.float64), 0)
    ll = -(diff**2).sum(axis=1) / (2 * 0.01**2)
    np.testing.assert_allclose(res.posterior, bayes_update_log(np.full(3, 1 / 3), ll).posterior)
    assert int(np.argmax(res.posterior)) == 1 and not res.degenerate
    # A wall on a beam no prediction has a range on, and a lost beam: the same posterior as
    # the Gaussian on all beams (the helper compares only the object's beams).
    real = obs.copy()
    real[-1], real[-2] = 0.9, np.nan
    full = noise.update_similarity(sim).log_matrix(real[None], pred[0])[0]
    np.testing.assert_allclose(
        model.helper_update(np.full(3, 1 / 3), real, 0).posterior,
        bayes_update_log(np.full(3, 1 / 3), full).posterior,
        rtol=1e-12,
    )
    with pytest.raises(ValueError, match="configuration"):
        model.helper_update(np.full(3, 1 / 3), obs, 2)


def test_stderr_is_nan_with_one_sample_and_bad_input_is_rejected() -> None:
    pred, gamma = tiny_lidar()
    sim = simlib.get("lidar_exp_norm")
    noise = StochasticSensorModel(range_noise_std=0.01)
    model = OwnModelVoa(gamma, pred, sim, noise)
    assert np.all(np.isnan(model.estimate(np.full(3, 1 / 3), n_samples=1, seed=0).stderr))
    with pytest.raises(ValueError, match="n_samples"):
        model.estimate(np.full(3, 1 / 3), n_samples=0)
    with pytest.raises(ValueError, match="helper_belief"):
        model.estimate(np.full(4, 0.25))
    with pytest.raises(ValueError, match="actor_predicted"):
        OwnModelVoa(gamma, pred[:, :2], sim, noise)
    with pytest.raises(ValueError, match="helper_predicted"):
        OwnModelVoa(gamma, pred, sim, noise, helper_predicted=pred[:1])
    with pytest.raises(ValueError, match="deterministic_likelihood"):
        OwnModelVoa(gamma, pred, sim, noise, deterministic_likelihood=np.ones((2, 3, 2)))
    with pytest.raises(ValueError, match="negative"):
        OwnModelVoa(gamma, pred, sim, noise, deterministic_likelihood=-np.ones((2, 3, 3)))
    with pytest.raises(ValueError, match="max_redraws"):
        OwnModelVoa(gamma, pred, sim, noise, max_redraws=-1)
    with pytest.raises(ValueError, match="min_measured_fraction"):
        OwnModelVoa(gamma, pred, sim, noise, min_measured_fraction=1.5)


# ------------------------------------------------------------------ issue #21: exact log space
def test_log_space_sharp_likelihood_peaking_at_a_ruled_out_pose() -> None:
    """The hand-worked case of test_core_voa (one beam at 0.5, 0.545, 0.6 m; tau3 with
    sigma = 1 mm, so log-likelihoods -1012.5 and -5000 off the diagonal): actor (0, 0.4, 0.6),
    helper (0.8, 0, 0.2), VOA 0.8 by hand (true pose 0: the actor's posterior is on pose 1,
    grasp 1, gain 1; true pose 2: grasp 0, gain 0). The noise-free stack was scaled by the
    row maximum over all poses, i.e. at the ruled-out pose 0: VOA 0.0."""
    pred = np.array([[[0.5], [0.545], [0.6]]], dtype=np.float64)
    gamma = np.array([[0.0, 1.0], [0.0, 1.0], [1.0, 0.0]])
    sim = simlib.get("lidar_gaussian", sigma=0.001)
    actor, helper = np.array([0.0, 0.4, 0.6]), np.array([0.8, 0.0, 0.2])
    ll = sim.log_matrix(pred[0], pred[0])
    assert ll[0, 1] == pytest.approx(-1012.5) and np.all(np.exp(ll[0, 1:]) == 0.0)
    free = OwnModelVoa(gamma, pred, sim, StochasticSensorModel(), log_space=True)
    est = free.estimate(helper, actor, n_samples=4, seed=0)
    np.testing.assert_allclose(est.voa, [0.8], atol=1e-12)
    np.testing.assert_array_equal(est.stderr, [0.0])
    # A noisy model (0.1 mm: far below the 45 mm between poses) samples the same choices.
    noisy = OwnModelVoa(gamma, pred, sim, StochasticSensorModel(1e-4), log_space=True)
    got = noisy.estimate(helper, actor, n_samples=64, seed=1)
    np.testing.assert_allclose(got.deterministic_voa, [0.8], atol=1e-6)
    np.testing.assert_allclose(got.voa, [0.8], atol=1e-6)
    assert got.degenerate_fraction[0] == 0.0


# ------------------------------------------------------ issue #21: control-variate coefficient
def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


def exact_margin_voa(
    pred: np.ndarray,
    gamma: np.ndarray,
    margin: float,
    sd: float,
    beta_h: np.ndarray,
    beta_a: np.ndarray,
) -> float:
    """Exact general VOA of tau1 (margin rule) under Gaussian range noise, one configuration.

    Per beam the set of hypotheses within the margin of the reading is constant between the
    breakpoints ``pred[j, b] +- margin``, and beams are independent: the VOA is a finite sum
    over one interval per beam (probabilities from the normal CDF). Beams without a range in
    any prediction are left out (no return in every scan: they agree).
    """
    beams = np.flatnonzero(np.isfinite(pred).any(axis=0))
    n_p = pred.shape[0]
    g0 = g_max_loop(list(beta_a), gamma)
    per_beam_intervals = []
    for b in beams:
        cuts = sorted({float(pred[j, b]) + s * margin for j in range(n_p) for s in (-1, 1)})
        edges = [-math.inf, *cuts, math.inf]
        ivs = []
        for lo, hi in itertools.pairwise(edges):
            mid = (
                (lo + hi) / 2
                if math.isfinite(lo) and math.isfinite(hi)
                else (hi - 1.0 if math.isfinite(hi) else lo + 1.0)
            )
            members = frozenset(j for j in range(n_p) if abs(mid - pred[j, b]) <= margin)
            ivs.append((lo, hi, members))
        per_beam_intervals.append(ivs)
    total = 0.0
    for p in range(n_p):
        if beta_h[p] <= 0:
            continue
        for combo in itertools.product(*per_beam_intervals):
            prob = 1.0
            match = frozenset(range(n_p))
            for b, (lo, hi, members) in zip(beams, combo, strict=True):
                prob *= _phi((hi - pred[p, b]) / sd) - _phi((lo - pred[p, b]) / sd)
                match = match & members
            w = [beta_a[j] if j in match else 0.0 for j in range(n_p)]
            g = g_max_loop([v / sum(w) for v in w], gamma) if sum(w) > 0 else g0
            total += beta_h[p] * prob * (gamma[p, g] - gamma[p, g0])
    return total


@pytest.mark.parametrize("noise_std", [0.0025, 0.004, 0.016])
def test_fitted_control_variate_never_does_worse_than_either_fixed_coefficient(
    noise_std: float,
) -> None:
    """tau1 (8 mm) on two beams. 2.5 mm noise: a few samples in a run change the actor's grasp
    (a fitted coefficient would be noisy; 1 is nearly exact). 4 mm: the noise seldom changes
    the grasp, the gains follow the noise-free ones and coefficient 1 removes most of the
    variance. 16 mm
    noise: the reading usually matches no pose (prior kept, gain 0) whatever the noise-free
    gain c(p) is, so cov(gain, c) < var(c) / 2 and coefficient 1 *adds* variance
    (var(gain - c) > var(gain)). The fitted coefficient is as good as the better of the two in
    both, unbiased against the exact value within the Monte Carlo error, and its reported
    standard error is the spread over seeds."""
    pred, gamma = tiny_lidar(n_beams=2, n_configs=1)
    sim = simlib.get("lidar_equivalence", margin=0.008)
    beta = np.array([0.5, 0.3, 0.2])
    model = OwnModelVoa(
        gamma,
        pred,
        sim,
        StochasticSensorModel(range_noise_std=noise_std),
        min_measured_fraction=None,
    )
    exact = exact_margin_voa(pred[0].astype(np.float64), gamma, 0.008, noise_std, beta, beta)
    n_seeds = 300
    runs = {
        cv: [model.estimate(beta, n_samples=32, seed=s, control_variate=cv) for s in range(n_seeds)]
        for cv in ("unit", "none", "fitted")
    }
    v = {cv: np.array([e.voa[0] for e in es]) for cv, es in runs.items()}
    var = {cv: float(x.var(ddof=1)) for cv, x in v.items()}
    for cv in ("unit", "none", "fitted"):  # all three unbiased
        assert abs(v[cv].mean() - exact) < 4 * math.sqrt(var[cv] / n_seeds), (cv, exact)
    if noise_std == 0.016:
        assert var["unit"] > 2.0 * var["none"]  # the premise: coefficient 1 adds variance
        assert var["fitted"] < 0.6 * var["unit"]
    else:
        assert var["unit"] < 0.3 * var["none"]  # here coefficient 1 is the good choice
        assert var["fitted"] < 0.3 * var["none"]
    assert var["fitted"] < 1.2 * min(var["unit"], var["none"])
    se = np.array([e.stderr[0] for e in runs["fitted"]])
    # The reported standard error is the spread over seeds, except for rare events: at 2.5 mm
    # most runs of 32 samples see no changed grasp and report 0, whatever the coefficient.
    want_se = math.sqrt(var["fitted"])
    if noise_std >= 0.004:
        assert se.mean() == pytest.approx(want_se, rel=0.2)
    else:
        assert 0.0 < se.mean() < 0.5 * want_se
    coef = np.array([e.cv_coefficient[0] for e in runs["fitted"]])
    assert np.all((coef >= 0.0) & (coef < 1.5))


def test_control_variate_choice_is_checked_and_few_samples_use_coefficient_one() -> None:
    pred, gamma = tiny_lidar()
    sim = simlib.get("lidar_gaussian", sigma=0.01)
    model = OwnModelVoa(gamma, pred, sim, StochasticSensorModel(range_noise_std=0.01))
    b = np.full(3, 1 / 3)
    three = model.estimate(b, n_samples=3, seed=2)
    np.testing.assert_array_equal(three.cv_coefficient, np.ones(2))
    np.testing.assert_array_equal(
        three.voa, model.estimate(b, n_samples=3, seed=2, control_variate="unit").voa
    )
    with pytest.raises(ValueError, match="control_variate"):
        model.estimate(b, control_variate="optimal")


# -------------------------------------------------------- issue #21: scans the actor rejects
def test_scans_the_actor_rejects_are_no_observation() -> None:
    """The helper applies no measured-beam rule (None) but the actor does (0.8 of the 4 object
    beams): a scan that lost any object beam (probability 1 - 0.7^4 = 0.7599) is rejected on
    receipt and the actor grasps on its prior. The enumerated exact value with that rejection
    is matched; the value that counts those scans as delivered is far outside the error."""
    pred, gamma = tiny_lidar()
    sim = simlib.get("lidar_equivalence", margin=0.008)
    beta_h, beta_a = np.array([0.5, 0.3, 0.2]), np.array([0.3, 0.3, 0.4])
    noise = StochasticSensorModel(beam_dropout=0.3)
    model = OwnModelVoa(gamma, pred, sim, noise, min_measured_fraction=None)
    est = model.estimate(beta_h, beta_a, n_samples=4000, seed=3)
    exact = exact_dropout_voa(pred, gamma, sim, 0.3, beta_h, beta_a, None, 0, actor_rule=0.8)
    counted = exact_dropout_voa(pred, gamma, sim, 0.3, beta_h, beta_a, None, 0, actor_rule=0.0)
    assert np.all(np.abs(est.voa - exact) < 4 * est.stderr), (est.voa, exact, est.stderr)
    assert np.all(np.abs(est.voa - counted) > 10 * est.stderr)
    np.testing.assert_allclose(est.rejected_fraction, 1 - 0.7**4, atol=0.03)
    np.testing.assert_array_equal(est.undelivered_fraction, np.zeros(2))
    # The actor's own threshold 0: every delivered scan is used, the "counted" value.
    lax = OwnModelVoa(
        gamma, pred, sim, noise, min_measured_fraction=None, actor_min_measured_fraction=0.0
    )
    got = lax.estimate(beta_h, beta_a, n_samples=4000, seed=3)
    assert np.all(np.abs(got.voa - counted) < 4 * got.stderr)
    # The literal loop applies the same check.
    ref, ref_se = own_model_voa_loop(
        gamma, pred, sim, noise, beta_h, beta_a, n_samples=300, seed=4, min_measured_fraction=None
    )
    assert np.all(np.abs(ref - exact) < 4 * ref_se)


def test_an_empty_depth_image_is_rejected_also_in_the_control_variate() -> None:
    """Pose 2 is out of the camera's view (empty predicted image). The actor rejects an image
    without a valid pixel (all_invalid) and keeps its prior (grasp 0). By hand, uniform
    beliefs, tau5 (IoU): true pose 0 -> grasp 0, gain 0; pose 1 -> grasp 1, gain 0.9 - 0.1 =
    0.8; pose 2 -> rejected, gain 0: VOA = 0.8 / 3. Counting the empty image as delivered
    (IoU(empty, empty) = 1 puts the posterior on pose 2, grasp 2, gain 0.8) gave 1.6 / 3."""
    pred = np.zeros((1, 3, 4, 6), dtype=np.float32)
    pred[0, 0, 1:3, 0:2] = 0.6
    pred[0, 1, 1:3, 3:5] = 0.6
    gamma = 0.1 + 0.8 * np.eye(3)
    b = np.full(3, 1 / 3)
    sim = simlib.get("depth_iou")
    est = OwnModelVoa(gamma, pred, sim, StochasticSensorModel()).estimate(b)
    np.testing.assert_allclose(est.voa, [0.8 / 3], atol=1e-12)
    stack = sim.matrix(pred[0], pred[0])[None]
    assert voa_all(b, gamma, stack)[0] == pytest.approx(1.6 / 3)  # the paper's Eq.: unchanged
    noise = StochasticSensorModel(depth_noise_std=0.001)
    noisy = OwnModelVoa(gamma, pred, sim, noise).estimate(b, n_samples=600, seed=0)
    np.testing.assert_allclose(noisy.deterministic_voa, [0.8 / 3], atol=1e-6)
    assert abs(noisy.voa[0] - 0.8 / 3) < 4 * noisy.stderr[0] + 1e-12
    assert noisy.rejected_fraction[0] == pytest.approx(1 / 3, abs=0.06)
    ref, _ = own_model_voa_loop(gamma, pred, sim, noise, b, n_samples=20, seed=1)
    np.testing.assert_allclose(ref, [0.8 / 3], atol=1e-12)
