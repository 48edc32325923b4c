"""Tests of voa_core.likelihood_fit (issue 21): EM recovers the parameters of data drawn from the
models, the correlation exponent calibrates the pose posterior of correlated beams, and the
held-out metrics (log-loss, top-1, reliability) on hand-worked and synthetic cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from voa_core import likelihood_fit as lf
from voa_core import similarity as sim

LIDAR_TRUE = dict(
    sigma=0.015,
    w_hit=0.7,
    w_short=0.1,
    w_max=0.08,
    w_rand=0.12,
    lambda_short=1.5,
    p_return_when_none=0.05,
    alpha=1.0,
    min_range=0.01,  # short readings below min_range (reported -inf) are then rare
    max_range=3.5,
)


def lidar_data(seed: int, n: int = 150, beams: int = 360):
    rng = np.random.default_rng(seed)
    pred = rng.uniform(0.3, 3.0, (n, beams))
    pred[rng.random((n, beams)) < 0.3] = np.inf
    return pred, lf.sample_lidar_beam_model(LIDAR_TRUE, pred, rng)


def total_loglik(params: dict, real: np.ndarray, pred: np.ndarray) -> float:
    return float(np.nansum(sim.get("lidar_beam_model", **params).beam_log_likelihood(real, pred)))


def test_em_lidar_recovers_known_parameters() -> None:
    """54 000 beams drawn from the model: every parameter within ~4 standard errors (measured
    over seeds: sigma 1 %, weights 0.003, lambda 0.06, p_return_when_none 0.002), and the fit's
    likelihood is at least the true parameters' (it is the MLE)."""
    pred, real = lidar_data(0)
    prm, trace = lf.em_lidar_beam_model(real, pred, min_range=0.01, max_range=3.5)
    assert trace.converged
    assert np.all(np.diff(trace.log_likelihood) > -1e-9)  # EM never decreases it
    assert prm["sigma"] == pytest.approx(LIDAR_TRUE["sigma"], rel=0.04)
    for k in ("w_hit", "w_short", "w_max", "w_rand"):
        assert prm[k] == pytest.approx(LIDAR_TRUE[k], abs=0.012), k
    assert prm["lambda_short"] == pytest.approx(LIDAR_TRUE["lambda_short"], rel=0.2)
    assert prm["p_return_when_none"] == pytest.approx(0.05, abs=0.008)
    assert sum(prm[k] for k in ("w_hit", "w_short", "w_max", "w_rand")) == pytest.approx(
        1, abs=1e-15
    )
    assert total_loglik(prm, real, pred) >= total_loglik(LIDAR_TRUE, real, pred)
    # A wrong start converges to the same maximum.
    prm2, _ = lf.em_lidar_beam_model(
        real, pred, min_range=0.01, max_range=3.5, init=dict(sigma=0.2, lambda_short=10.0)
    )
    assert prm2["sigma"] == pytest.approx(prm["sigma"], rel=1e-3)
    assert prm2["w_short"] == pytest.approx(prm["w_short"], abs=1e-3)


def test_em_lidar_sigma_uses_the_truncation() -> None:
    """Predictions 0.2 sigma inside the range limits: the truncated-normal M-step recovers sigma
    (standard error 0.5 %); the untruncated closed form is 7 % low on these data."""
    rng = np.random.default_rng(3)
    true = dict(LIDAR_TRUE, sigma=0.05, w_short=0.0, w_rand=0.02, w_hit=0.9, min_range=0.12)
    pred = rng.choice([0.12 + 0.01, 3.5 - 0.01], size=(100, 200))
    real = lf.sample_lidar_beam_model(true, pred, rng)
    prm, _ = lf.em_lidar_beam_model(real, pred, min_range=0.12, max_range=3.5)
    assert prm["sigma"] == pytest.approx(0.05, rel=0.025)


def test_em_depth_recovers_known_parameters() -> None:
    rng = np.random.default_rng(1)
    pred = np.zeros((100, 30, 40))
    pred[:, 5:25, 8:30] = rng.uniform(0.3, 0.7, (100, 1, 1))
    true = dict(sigma=0.004, w_hit=0.85, p_dropout=0.12, p_spurious=0.03, alpha=1.0, max_depth=2.0)
    real = lf.sample_depth_pixel_model(true, pred, rng)
    prm, trace = lf.em_depth_pixel_model(real, pred, max_depth=2.0)
    assert trace.converged and np.all(np.diff(trace.log_likelihood) > -1e-12)
    assert prm["sigma"] == pytest.approx(0.004, rel=0.03)
    assert prm["w_hit"] == pytest.approx(0.85, abs=0.01)
    assert prm["p_dropout"] == pytest.approx(0.12, abs=0.01)
    assert prm["p_spurious"] == pytest.approx(0.03, abs=0.005)


def test_em_floors_unseen_categories() -> None:
    """Clean data without any max / short / random reading: the floors keep every category
    possible, so an unusual real scan does not make every pose impossible."""
    pred = np.full((20, 30), 0.5)
    real = pred + np.random.default_rng(0).normal(0, 0.01, pred.shape)
    prm, _ = lf.em_lidar_beam_model(real, pred)
    assert prm["w_max"] >= 1e-6 and prm["w_rand"] >= 1e-6 and prm["p_return_when_none"] >= 1e-6
    model = sim.get("lidar_beam_model", **prm)
    odd = real[:1].copy()
    odd[0, :5] = np.inf
    assert np.all(np.isfinite(model.log_matrix(odd, pred[:3])))
    with pytest.raises(ValueError):
        lf.em_lidar_beam_model(real, pred, min_probability=0.5)


# -- the correlation exponent ----------------------------------------------------------------


N_POSES, N_OBJ = 40, 60
TAU, NOISE, STEP = 0.005, 0.005, 0.004  # shared offset, per-beam noise, pose spacing (m)


def correlated_problem(seed: int, n: int, tau: float = TAU):
    """Poses whose object sector is ``STEP`` m further per pose; readings with one offset
    ``N(0, tau^2)`` shared by every beam of a reading plus independent per-beam noise."""
    rng = np.random.default_rng(seed)
    pred = np.full((N_POSES, 360), np.inf)
    base = 0.5 + 0.05 * np.sin(np.linspace(0, 3, N_OBJ))
    for j in range(N_POSES):
        pred[j, 100 : 100 + N_OBJ] = base + STEP * j
    t = rng.integers(0, N_POSES, n)
    real = pred[t] + rng.normal(0, tau, (n, 1)) + rng.normal(0, NOISE, (n, 360))
    return pred, real, t


def test_exponent_calibrates_correlated_beams() -> None:
    """A shared per-reading offset makes the 60 beams worth about one: the product of per-beam
    likelihoods (alpha = 1) is overconfident; the fitted alpha is far below 1, near the
    Gaussian theory ``(tau^2 + s^2) / (n tau^2 + s^2)`` = 0.033, and the held-out posterior is
    calibrated."""
    pred, real, t = correlated_problem(1, 900)
    fit = lf.fit_lidar_beam_model(real[:600], t[:600], pred, holdout_fraction=0.5, seed=0)
    theory = (TAU**2 + NOISE**2) / (N_OBJ * TAU**2 + NOISE**2)
    assert fit.exponent.alpha < 0.1
    assert theory / 1.6 < fit.exponent.alpha < theory * 1.6
    assert fit.exponent.log_loss < fit.exponent.log_loss_at_one - 5.0
    assert fit.em_rows.sum() == 300 and fit.exponent_rows.sum() == 300
    test_real, test_t = real[600:], t[600:]
    fitted = lf.evaluate_similarity(fit.similarity(), test_real, test_t, pred)
    naive = lf.evaluate_similarity(
        sim.get("lidar_beam_model", **dict(fit.params, alpha=1.0)), test_real, test_t, pred
    )
    # alpha = 1: confident (~0.9) and right a third of the time.
    assert naive.mean_confidence - naive.top1 > 0.4
    assert naive.confidence_reliability.ece > 0.4
    # fitted: confidence matches accuracy, reliability near the diagonal, better log-loss.
    assert abs(fitted.mean_confidence - fitted.top1) < 0.06
    assert fitted.confidence_reliability.ece < 0.08
    assert fitted.reliability.ece < 0.3 * naive.reliability.ece
    rel = fitted.reliability
    full = rel.count >= 30
    assert np.all(np.abs(rel.frequency[full] - rel.mean_predicted[full]) < 0.1)
    assert fitted.log_loss < naive.log_loss - 5.0
    assert fitted.top1 == pytest.approx(naive.top1)  # same ranking, only sharper / flatter


def test_exponent_stays_near_one_for_independent_beams() -> None:
    """Control: without the shared offset (beams independent, as the model assumes) the fitted
    exponent is near 1, so the procedure does not shrink alpha by itself."""
    rng = np.random.default_rng(4)
    pred = np.full((30, 120), np.inf)
    pred[:, 10:70] = 0.5 + 0.0007 * np.arange(30)[:, None]  # posterior uncertain at 5 mm noise
    t = rng.integers(0, 30, 600)
    real = pred[t] + rng.normal(0, NOISE, (600, 120))
    fit = lf.fit_lidar_beam_model(real, t, pred, holdout_fraction=0.5, seed=1)
    assert fit.exponent.alpha > 0.75


def test_depth_exponent_below_one_for_correlated_pixels() -> None:
    rng = np.random.default_rng(5)
    h, w, p = 16, 16, 12
    pred = np.zeros((p, h, w))
    pred[:, 4:12, 4:12] = 0.4 + 0.002 * np.arange(p)[:, None, None]
    t = rng.integers(0, p, 400)
    real = pred[t] + (rng.normal(0, 0.003, (400, 1, 1)) + rng.normal(0, 0.003, (400, h, w)))
    real = np.where(pred[t] > 0, real, 0.0)
    fit = lf.fit_depth_pixel_model(real, t, pred, holdout_fraction=0.5, max_depth=1.0)
    assert fit.exponent.alpha < 0.2
    assert fit.exponent.log_loss < fit.exponent.log_loss_at_one
    assert sim.get(fit.name, **fit.params).alpha == fit.exponent.alpha


def test_fit_exponent_is_the_grid_minimum() -> None:
    rng = np.random.default_rng(6)
    ll = rng.normal(0, 30, (50, 8))
    t = rng.integers(0, 8, 50)
    ll[np.arange(50), t] += 40.0
    prior = rng.uniform(0.5, 1.5, 8)
    ex = lf.fit_exponent(ll, t, prior)
    grid = np.linspace(1e-4, 1.0, 1001)
    losses = [lf.posterior_metrics(ll, t, prior, exponent=a).log_loss for a in grid]
    assert ex.log_loss <= min(losses) + 1e-7
    assert ex.alpha == pytest.approx(grid[int(np.argmin(losses))], abs=1.5e-3)
    assert ex.log_loss_at_one == pytest.approx(lf.posterior_metrics(ll, t, prior).log_loss)


def test_fit_exponent_leaves_out_impossible_rows() -> None:
    ll = np.array([[0.0, -1.0], [-np.inf, 0.0], [-np.inf, -np.inf]])
    ex = lf.fit_exponent(ll, np.array([0, 0, 1]))
    assert ex.n_impossible == 1 and ex.n_rows == 2


# -- metrics ---------------------------------------------------------------------------------


def test_posterior_metrics_hand_worked() -> None:
    # reading 0: posterior [0.5, 0.25, 0.25], true 0; reading 1: [1/3] * 3 tie, true 2;
    # reading 2: all -inf (degenerate -> prior), true 1.
    with np.errstate(divide="ignore"):
        ll = np.log(np.array([[2.0, 1.0, 1.0], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]))
    m = lf.posterior_metrics(ll, np.array([0, 2, 1]), n_bins=4)
    assert m.n == 3 and m.n_degenerate == 1
    assert m.log_loss == pytest.approx((math.log(2) + 2 * math.log(3)) / 3)
    assert m.top1 == pytest.approx((1 + 1 / 3 + 1 / 3) / 3)
    assert m.true_weight_median == pytest.approx(1 / 3)
    assert m.mean_confidence == pytest.approx((0.5 + 2 / 3) / 3)
    rel = m.reliability  # 9 entries: 0.25 x2 (bin 1), 1/3 x6 (bin 1), 0.5 (bin 2)
    np.testing.assert_array_equal(rel.count, [0, 8, 1, 0])
    assert rel.frequency[1] == pytest.approx(2 / 8) and rel.frequency[2] == 1.0
    assert rel.mean_predicted[1] == pytest.approx((0.5 + 2.0) / 8)
    assert math.isnan(rel.frequency[0])
    # a zero posterior for the true pose: infinite log-loss
    assert lf.posterior_metrics(np.array([[0.0, -np.inf]]), np.array([1])).log_loss == math.inf


def test_evaluate_similarity_compares_tau_and_fitted_models() -> None:
    pred, real, t = correlated_problem(2, 120)
    fit = lf.fit_lidar_beam_model(real[:80], t[:80], pred, seed=3)
    out = {}
    for name, s in (
        ("fit", fit.similarity()),
        ("tau1", sim.get("lidar_equivalence")),
        ("tau2", sim.get("lidar_exp_norm")),
        ("tau3", sim.get("lidar_gaussian", sigma=0.02)),
    ):
        out[name] = lf.evaluate_similarity(s, real[80:], t[80:], pred)
    assert out["fit"].log_loss < min(out[k].log_loss for k in ("tau1", "tau2", "tau3"))
    # the 8 mm rule accepts no pose: every update is degenerate, the posterior stays uniform
    assert out["tau1"].n_degenerate == 40
    assert out["tau1"].log_loss == pytest.approx(math.log(N_POSES))
    # depth similarities run through the same metrics
    rng = np.random.default_rng(0)
    dpred = np.zeros((5, 12, 12))
    for j in range(5):
        dpred[j, 2 + j : 8 + j, 3:9] = 0.5
    dreal = np.where(dpred > 0, dpred + rng.normal(0, 0.002, dpred.shape), 0.0)
    for name in ("depth_ssim_structure", "depth_iou", "depth_contour", "depth_pixel_model"):
        m = lf.evaluate_similarity(sim.get(name), dreal, np.arange(5), dpred)
        assert m.n == 5 and 0.0 <= m.top1 <= 1.0


def test_fit_params_build_the_model_and_are_yaml_safe() -> None:
    pred, real, t = correlated_problem(3, 60)
    fit = lf.fit_lidar_beam_model(real, t, pred, holdout_fraction=0.3)
    assert set(fit.params) == {
        "sigma",
        "w_hit",
        "w_short",
        "w_max",
        "w_rand",
        "lambda_short",
        "p_return_when_none",
        "alpha",
        "min_range",
        "max_range",
    }
    assert yaml.safe_load(yaml.safe_dump(fit.params)) == fit.params
    model = sim.get(fit.name, **fit.params)
    np.testing.assert_array_equal(
        model.log_matrix(real, pred), fit.similarity().log_matrix(real, pred)
    )
    with pytest.raises(ValueError):
        lf.fit_lidar_beam_model(real, t[:-1], pred)
    with pytest.raises(ValueError):
        lf.fit_lidar_beam_model(real, t, pred, exponent_rows=np.ones(60, bool))


def test_nearest_pose_index() -> None:
    pose_set = np.array(
        [[0, 0.0, 0.0, 0.0], [0, 0.0, 0.1, 0.0], [1, 0.0, 0.0, 0.0], [0, 3.0, 0.0, 0.0]]
    )
    true = np.array(
        [[0, 0.1, 0.04, 0.0], [0, 0.0, 0.06, 0.01], [1, 2.0, 0.3, 0.0], [0, -3.1, 0.0, 0.0]]
    )
    idx, dist = lf.nearest_pose_index(true, pose_set)
    np.testing.assert_array_equal(idx, [0, 1, 2, 3])  # the last one: yaw wraps around
    assert dist[0] == pytest.approx(math.hypot(0.04, 0.05 * 0.1))
    with pytest.raises(ValueError, match="category"):
        lf.nearest_pose_index(np.array([[2, 0, 0, 0]]), pose_set)
