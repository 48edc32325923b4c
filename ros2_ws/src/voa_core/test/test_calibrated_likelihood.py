"""Tests of the calibrated likelihoods (issue 21): ``lidar_beam_model`` and ``depth_pixel_model``
of voa_core.similarity against literal per-beam / per-pixel loops of the documented model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voa_core import similarity as sim
from voa_core.belief import bayes_update_rows_log

INF = math.inf


def phi(x: float) -> float:
    """Standard normal CDF (accurate in both tails)."""
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def naive_beam_logp(z: float, zh: float, prm: dict) -> float | None:
    """log p(z | zhat) of one beam, transcribed from the LidarBeamModel docstring; None for a
    beam the real scan did not measure (NaN)."""
    lo, hi, s = prm["min_range"], prm["max_range"], prm["sigma"]
    if math.isnan(z):
        return None
    real_ret = z != 0.0 and z <= hi  # -inf and (0, min_range): too close, a return at lo
    pred_ret = zh != 0.0 and zh <= hi
    zz, zzh = max(z, lo), max(zh, lo)
    r = hi - lo
    if pred_ret and real_ret:
        eta = phi((hi - zzh) / s) - phi((lo - zzh) / s)
        hit = (
            prm["w_hit"] * math.exp(-((zz - zzh) ** 2) / (2 * s * s)) / (math.sqrt(2 * math.pi) * s)
        )
        hit /= eta
        lam = prm["lambda_short"]
        short = 0.0
        if zz < zzh:
            short = prm["w_short"] * lam * math.exp(-lam * zz) / (1.0 - math.exp(-lam * zzh))
        p = hit + short + prm["w_rand"] / r
    elif pred_ret:
        p = prm["w_max"]
    elif real_ret:
        p = prm["p_return_when_none"] / r
    else:
        p = 1.0 - prm["p_return_when_none"]
    return math.log(p) if p > 0 else -INF


def naive_beam_bound(z: float, prm: dict) -> float:
    """log c(z), the documented per-beam upper bound (0 for NaN or an impossible category)."""
    lo, hi, s = prm["min_range"], prm["max_range"], prm["sigma"]
    if math.isnan(z):
        return 0.0
    r = hi - lo
    if z != 0.0 and z <= hi:
        zz = max(z, lo)
        lam = prm["lambda_short"]
        eta_min = phi(r / s) - 0.5
        c = max(
            prm["p_return_when_none"] / r,
            prm["w_hit"] / (math.sqrt(2 * math.pi) * s * eta_min)
            + prm["w_short"] * lam * math.exp(-lam * zz) / (1.0 - math.exp(-lam * zz))
            + prm["w_rand"] / r,
        )
    else:
        c = max(prm["w_max"], 1.0 - prm["p_return_when_none"])
    return math.log(c) if c > 0 else 0.0


def naive_lidar(real: np.ndarray, pred: np.ndarray, prm: dict) -> tuple[np.ndarray, np.ndarray]:
    """(log_likelihood, log_matrix) by a loop over real scans, poses and beams."""
    alpha = prm["alpha"]
    ll = np.zeros((real.shape[0], pred.shape[0]))
    ref = np.zeros(real.shape[0])
    for k in range(real.shape[0]):
        ref[k] = alpha * sum(naive_beam_bound(float(z), prm) for z in real[k])
        for j in range(pred.shape[0]):
            total = 0.0
            for i in range(real.shape[1]):
                lp = naive_beam_logp(float(real[k, i]), float(pred[j, i]), prm)
                if lp is not None:
                    total += lp
            ll[k, j] = alpha * total
    return ll, np.minimum(ll - ref[:, None], 0.0)


LIDAR_PARAMS = [
    {},
    # wide hit, ranges near the limits (eta < 1), strong short readings
    dict(sigma=0.08, w_hit=0.6, w_short=0.2, w_max=0.1, w_rand=0.1, lambda_short=3.0),
    # no random or short component: far returns only have the (tiny) Gaussian
    dict(sigma=0.05, w_hit=0.9, w_short=0.0, w_max=0.1, w_rand=0.0, alpha=0.3),
    # no "max" component and certain returns on predicted-none beams: -inf entries
    dict(w_hit=0.8, w_short=0.1, w_max=0.0, w_rand=0.1, p_return_when_none=1.0, alpha=0.5),
    dict(p_return_when_none=0.0, lambda_short=0.01, min_range=0.05, max_range=1.2),
]


def full_params(extra: dict) -> dict:
    prm = dict(
        sigma=0.02,
        w_hit=0.85,
        w_short=0.05,
        w_max=0.05,
        w_rand=0.05,
        lambda_short=1.0,
        p_return_when_none=0.02,
        alpha=1.0,
        min_range=0.12,
        max_range=1.0,
    )
    prm.update(extra)
    return prm


def random_lidar(rng: np.random.Generator, n_real: int, n_pred: int, beams: int):
    """Predicted scans with returns (some near the limits), +inf, 0.0, -inf and beyond-range
    beams; real scans near some of them with NaN, +inf, -inf, 0.0 and too-close beams."""
    pred = rng.uniform(0.1, 1.05, (n_pred, beams))
    pred[rng.random((n_pred, beams)) < 0.25] = INF
    pred[rng.random((n_pred, beams)) < 0.05] = 0.0
    pred[rng.random((n_pred, beams)) < 0.03] = -INF
    pred[0] = INF  # a pose predicted invisible
    src = pred[rng.integers(0, n_pred, n_real)]
    real = np.where(
        np.isfinite(src), src + rng.normal(0, 0.03, src.shape), rng.uniform(0.1, 1.1, src.shape)
    )
    real[rng.random(real.shape) < 0.15] = INF
    real[rng.random(real.shape) < 0.08] = np.nan
    real[rng.random(real.shape) < 0.06] = 0.0
    real[rng.random(real.shape) < 0.04] = -INF
    real[rng.random(real.shape) < 0.04] = 0.05  # finite, below min_range: too close
    real = np.abs(real)
    real[rng.random(real.shape) < 0.04] = -INF
    real[-1] = np.nan  # nothing measured
    return real, pred


@pytest.mark.parametrize("extra", LIDAR_PARAMS)
def test_lidar_beam_model_matches_loop(extra: dict) -> None:
    rng = np.random.default_rng(len(extra))
    prm = full_params(extra)
    real, pred = random_lidar(rng, 6, 7, 23)
    model = sim.get("lidar_beam_model", **prm)
    ll_ref, lm_ref = naive_lidar(real, pred, prm)
    ll = model.log_likelihood(real, pred)
    np.testing.assert_allclose(ll, ll_ref, rtol=1e-11, atol=1e-9)
    lm = model.log_matrix(real, pred)
    np.testing.assert_allclose(lm, lm_ref, rtol=1e-11, atol=1e-9)
    assert np.all(lm <= 0.0)
    np.testing.assert_allclose(model.matrix(real, pred), np.exp(lm_ref), rtol=1e-9, atol=1e-300)
    # one pair, and float32 input, give the same
    assert model(real[1], pred[2]) == pytest.approx(math.exp(lm_ref[1, 2]), rel=1e-9, abs=1e-300)
    np.testing.assert_allclose(
        model.log_likelihood(real.astype(np.float32), pred.astype(np.float32)),
        naive_lidar(real.astype(np.float32).astype(np.float64), pred.astype(np.float32), prm)[0],
        rtol=1e-11,
        atol=1e-9,
    )
    # beam by beam on aligned pairs
    bl = model.beam_log_likelihood(real, pred[:6])
    for k in range(6):
        for i in range(23):
            lp = naive_beam_logp(float(real[k, i]), float(pred[k, i]), prm)
            if lp is None:
                assert math.isnan(bl[k, i])
            else:
                assert bl[k, i] == pytest.approx(lp, rel=1e-12, abs=1e-12)


def test_lidar_nan_beams_use_the_same_beams_for_every_pose() -> None:
    """A NaN beam of the real scan is left out for every pose: the likelihood equals that of the
    scan without the beam, whatever the poses predict there."""
    rng = np.random.default_rng(5)
    real, pred = random_lidar(rng, 3, 5, 19)
    real[:, 4] = np.nan
    model = sim.get("lidar_beam_model", max_range=1.0)
    keep = np.r_[0:4, 5:19]
    np.testing.assert_allclose(
        model.log_likelihood(real, pred), model.log_likelihood(real[:, keep], pred[:, keep])
    )
    with pytest.raises(ValueError, match="NaN"):
        model.log_matrix(real, np.where(np.isinf(pred), np.nan, pred))


def test_lidar_bound_is_an_upper_bound() -> None:
    """c(z) >= p(z | zhat) for many predicted ranges (incl. at the limits), so matrix <= 1."""
    prm = full_params(dict(sigma=0.05, w_short=0.3, w_hit=0.6, lambda_short=4.0))
    model = sim.get("lidar_beam_model", **prm)
    zs = np.array([[0.12, 0.125, 0.3, 0.999, 1.0, -INF, INF]])
    zh = np.concatenate([np.linspace(0.12, 1.0, 500), [INF, 0.0]])[:, None] * np.ones((1, 7))
    bl = model.beam_log_likelihood(np.repeat(zs, zh.shape[0], axis=0), zh)
    bound = model.reference_log_bound(zs)
    assert np.all(bl <= bound + 1e-12)
    assert np.all(model.log_matrix(zs, zh) <= 0.0)


def test_lidar_log_matrix_finite_where_matrix_underflows() -> None:
    """360 beams, 5 cm off on every beam at sigma = 1 cm: exp underflows, the log does not, and
    the log-space Bayes update still ranks the poses."""
    b = 360
    real = np.full((1, b), 0.5)
    pred = np.stack([np.full(b, 0.55), np.full(b, 0.56), np.full(b, 0.7)])
    model = sim.get(
        "lidar_beam_model", sigma=0.01, w_hit=0.97, w_short=0.01, w_max=0.01, w_rand=0.01
    )
    assert np.all(model.matrix(real, pred) == 0.0)
    lm = model.log_matrix(real, pred)
    assert np.all(np.isfinite(lm)) and lm[0, 0] > lm[0, 1] > lm[0, 2]
    post = bayes_update_rows_log(np.ones(3) / 3, lm).posterior
    assert post[0, 0] > 0.99


def test_lidar_alpha_scales_the_log_likelihood() -> None:
    rng = np.random.default_rng(2)
    real, pred = random_lidar(rng, 4, 6, 30)
    one = sim.get("lidar_beam_model", max_range=1.0).log_likelihood(real, pred)
    half = sim.get("lidar_beam_model", max_range=1.0, alpha=0.25).log_likelihood(real, pred)
    np.testing.assert_allclose(half, 0.25 * one)


def test_lidar_beam_model_rejects_bad_parameters() -> None:
    for bad in (
        dict(sigma=0.0),
        dict(w_hit=0.9),  # weights do not sum to 1
        dict(w_rand=-0.05, w_hit=0.95),
        dict(alpha=0.0),
        dict(alpha=1.5),
        dict(min_range=0.0),
        dict(max_range=INF),
        dict(min_range=2.0, max_range=1.0),
        dict(p_return_when_none=1.5),
        dict(lambda_short=0.0),
    ):
        with pytest.raises(ValueError):
            sim.get("lidar_beam_model", **bad)
    with pytest.raises(ValueError, match=">= 0"):
        sim.get("lidar_beam_model").log_matrix(np.array([[-0.5, 1.0]]), np.ones((2, 2)))


# -- depth --------------------------------------------------------------------------------------


def naive_pixel_logp(d: float, dh: float, prm: dict) -> float:
    vr = math.isfinite(d) and d > 0
    vp = math.isfinite(dh) and dh > 0
    s, w, big_d = prm["sigma"], prm["w_hit"], prm["max_depth"]
    if vr and vp:
        g = w * math.exp(-((d - dh) ** 2) / (2 * s * s)) / (math.sqrt(2 * math.pi) * s)
        p = (1 - prm["p_dropout"]) * (g + (1 - w) / big_d)
    elif vp:
        p = prm["p_dropout"]
    elif vr:
        p = prm["p_spurious"] / big_d
    else:
        p = 1 - prm["p_spurious"]
    return math.log(p) if p > 0 else -INF


def naive_pixel_bound(d: float, prm: dict) -> float:
    s, w, big_d = prm["sigma"], prm["w_hit"], prm["max_depth"]
    if math.isfinite(d) and d > 0:
        c = max(
            (1 - prm["p_dropout"]) * (w / (math.sqrt(2 * math.pi) * s) + (1 - w) / big_d),
            prm["p_spurious"] / big_d,
        )
    else:
        c = max(prm["p_dropout"], 1 - prm["p_spurious"])
    return math.log(c) if c > 0 else 0.0


DEPTH_PARAMS = [
    {},
    dict(sigma=0.05, w_hit=0.5, p_dropout=0.3, p_spurious=0.2, alpha=0.2, max_depth=1.5),
    dict(w_hit=1.0, p_dropout=0.0, p_spurious=0.0),  # -inf entries, no outlier floor
]


@pytest.mark.parametrize("extra", DEPTH_PARAMS)
def test_depth_pixel_model_matches_loop(extra: dict) -> None:
    prm = dict(sigma=0.01, w_hit=0.9, p_dropout=0.1, p_spurious=0.02, alpha=1.0, max_depth=2.0)
    prm.update(extra)
    rng = np.random.default_rng(7 + len(extra))
    h, w = 5, 6
    pred = rng.uniform(0.3, 0.6, (5, h, w))
    pred[rng.random(pred.shape) < 0.4] = 0.0
    pred[rng.random(pred.shape) < 0.05] = np.nan
    pred[0] = 0.0  # invisible
    src = pred[rng.integers(0, 5, 4)]
    real = np.where(src > 0, src + rng.normal(0, 0.02, src.shape), 0.0)
    real = np.where(rng.random(real.shape) < 0.1, rng.uniform(0.2, 0.8, real.shape), real)
    real[rng.random(real.shape) < 0.1] = 0.0
    real[rng.random(real.shape) < 0.05] = np.nan
    real[rng.random(real.shape) < 0.03] = INF
    real[-1] = 0.0
    model = sim.get("depth_pixel_model", **prm)
    ll_ref = np.zeros((4, 5))
    ref = np.zeros(4)
    for k in range(4):
        ref[k] = prm["alpha"] * sum(naive_pixel_bound(float(v), prm) for v in real[k].ravel())
        for j in range(5):
            ll_ref[k, j] = prm["alpha"] * sum(
                naive_pixel_logp(float(a), float(b), prm)
                for a, b in zip(real[k].ravel(), pred[j].ravel(), strict=True)
            )
    np.testing.assert_allclose(model.log_likelihood(real, pred), ll_ref, rtol=1e-11, atol=1e-9)
    lm = model.log_matrix(real, pred)
    np.testing.assert_allclose(lm, np.minimum(ll_ref - ref[:, None], 0.0), rtol=1e-11, atol=1e-9)
    assert np.all(lm <= 0.0)
    pix = model.pixel_log_likelihood(real, pred[:4])
    for k in range(4):
        for a, b, got in zip(real[k].ravel(), pred[k].ravel(), pix[k].ravel(), strict=True):
            assert got == pytest.approx(naive_pixel_logp(float(a), float(b), prm), rel=1e-12)


def test_depth_log_matrix_finite_where_matrix_underflows() -> None:
    pred = np.full((2, 40, 40), 0.5)
    pred[1] += 0.001
    real = pred[:1] + 0.08  # 8 sigma off on 1600 pixels
    model = sim.get("depth_pixel_model", sigma=0.01, w_hit=0.999)
    assert np.all(model.matrix(real, pred) == 0.0)
    lm = model.log_matrix(real, pred)
    assert np.all(np.isfinite(lm)) and lm[0, 1] > lm[0, 0]


def test_registry_keeps_tau1_to_tau6() -> None:
    assert sim.names() == [
        "lidar_equivalence",
        "lidar_exp_norm",
        "lidar_gaussian",
        "depth_ssim_structure",
        "depth_iou",
        "depth_contour",
    ]
    assert sim.likelihood_names() == ["lidar_beam_model", "depth_pixel_model"]
    assert sim.get("lidar_beam_model").sensor == "lidar"
    assert sim.get("depth_pixel_model").sensor == "depth"
    with pytest.raises(KeyError, match="lidar_beam_model"):
        sim.get("lidar_beam")
    with pytest.raises(TypeError):
        sim.get("depth_pixel_model", sgima=0.1)
