"""Fitting and scoring the calibrated observation likelihoods (issue 21).

The models are :class:`voa_core.similarity.LidarBeamModel` (``"lidar_beam_model"``) and
:class:`voa_core.similarity.DepthPixelModel` (``"depth_pixel_model"``). Fitting has two stages:

1. **Mixture parameters by maximum likelihood (EM)** on pairs (real reading, predicted reading of
   the pose the reading was taken at): :func:`em_lidar_beam_model`, :func:`em_depth_pixel_model`.
   E-step: responsibilities of the mixture components per beam / pixel; M-step: weights in closed
   form, ``sigma`` and ``lambda_short`` by 1-D maximisation of their expected complete
   log-likelihood (closed form where the truncation normalisers are 1). The categorical
   probabilities (``w_max``, ``p_return_when_none``, ``p_dropout``, ``p_spurious``) are
   frequencies, their exact maximum-likelihood estimates.
2. **Correlation exponent alpha by held-out log-loss** (:func:`fit_exponent`): beams / pixels of
   one reading are not independent, so the product of per-beam likelihoods is far too sharp.
   ``alpha`` minimises the mean ``-log posterior(true pose)`` over readings *not* used by EM,
   with the posterior over the discrete pose set under a uniform or given prior; the loss is
   convex in ``alpha`` (log-sum-exp of affine functions minus a linear one), so the bounded
   1-D search (:func:`scipy.optimize.minimize_scalar`) finds its minimum.

:func:`fit_lidar_beam_model` and :func:`fit_depth_pixel_model` do both and return a
:class:`LikelihoodFit` whose ``params`` are exactly the keyword parameters of
``voa_core.similarity.get(fit.name, **fit.params)``.

Scoring (:func:`evaluate_similarity`, :func:`posterior_metrics`) works for the fitted models and
for any registered similarity (tau1-tau6), so they can be compared on the same held-out
readings: log-loss, top-1 pose accuracy, the posterior weight of the true pose, and reliability
data (posterior bins vs frequency of being the true pose).

Off-grid readings
-----------------
The true pose of a real reading is continuous; the pose set is discrete. A reading is labelled
with its **nearest set pose** (:func:`nearest_pose_index`), and the predicted observation of the
true pose passed to EM is either rendered at the continuous pose (``predicted_true``, a cleaner
noise model) or, by default, the nearest set pose's prediction, in which case ``sigma`` and the
outlier weights absorb the offset inside the cell; the exponent is always fitted against the
discrete set, as the actor uses it. TODO (integrator): marginalise the likelihood over offsets
inside the cell (e.g. average the predictions of a few poses sampled in the cell) instead of
absorbing them into the noise.

Usage::

    from voa_core import likelihood_fit as lf, similarity
    idx, _ = lf.nearest_pose_index(true_poses, pose_set.as_array())
    fit = lf.fit_lidar_beam_model(real, idx, predicted_set, min_range=0.12, max_range=3.5)
    sim = similarity.get(fit.name, **fit.params)          # the fitted model (== fit.similarity())
    log_lik = sim.log_matrix(observations, predicted_set)  # (K, P), for bayes_update_rows_log
    metrics = lf.evaluate_similarity(sim, real_test, idx_test, predicted_set)

Conventions: ranges and depths in metres, densities in 1/m, logs natural. ``real`` is ``(N, B)``
(lidar) or ``(N, H, W)`` (depth); ``true_index`` is ``(N,)`` int into ``predicted_set`` ``(P,
...)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar
from scipy.special import logsumexp, ndtr, ndtri

from voa_core import similarity as _similarity
from voa_core.poses import wrap_angle

__all__ = [
    "DEFAULT_ALPHA_BOUNDS",
    "DEFAULT_MIN_PROBABILITY",
    "EmTrace",
    "ExponentFit",
    "LikelihoodFit",
    "PosteriorMetrics",
    "Reliability",
    "em_depth_pixel_model",
    "em_lidar_beam_model",
    "evaluate_similarity",
    "fit_depth_pixel_model",
    "fit_exponent",
    "fit_lidar_beam_model",
    "log_posterior",
    "nearest_pose_index",
    "posterior_metrics",
    "sample_depth_pixel_model",
    "sample_lidar_beam_model",
    "split_rows",
]

#: Search interval of the correlation exponent (the models accept (0, 1]).
DEFAULT_ALPHA_BOUNDS = (1e-4, 1.0)
#: Floor of fitted weights and probabilities (see :func:`em_lidar_beam_model`).
DEFAULT_MIN_PROBABILITY = 1e-6
_SQRT_2PI = math.sqrt(2.0 * math.pi)
_TINY = 1e-300


# -- results --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EmTrace:
    """Convergence record of an EM fit.

    Attributes
    ----------
    n_iter : int
        Iterations run.
    converged : bool
        The mean log-likelihood changed by less than ``tol`` (absolute, nats per beam / pixel).
    log_likelihood : tuple of float
        Mean log-likelihood per measured beam / pixel (nats, densities in 1/m) after each
        M-step; non-decreasing up to the tolerance of the 1-D M-steps.
    n_data : int
        Measured beams / pixels used.
    """

    n_iter: int
    converged: bool
    log_likelihood: tuple[float, ...]
    n_data: int


@dataclass(frozen=True)
class ExponentFit:
    """Correlation exponent fitted by log-loss of the true pose's posterior.

    Attributes
    ----------
    alpha : float
        The minimiser in the bounds.
    log_loss : float
        Mean ``-log posterior(true pose)`` (nats per reading) at ``alpha`` on the rows used.
    log_loss_at_one : float
        The same at ``alpha = 1`` (naive independent beams).
    n_rows : int
        Readings used.
    n_impossible : int
        Readings left out because the true pose had likelihood 0 (``-inf``) for every alpha.
    """

    alpha: float
    log_loss: float
    log_loss_at_one: float
    n_rows: int
    n_impossible: int


@dataclass(frozen=True)
class LikelihoodFit:
    """A fitted calibrated likelihood.

    Attributes
    ----------
    name : str
        Registry name, ``'lidar_beam_model'`` or ``'depth_pixel_model'``.
    params : dict
        Keyword parameters: ``voa_core.similarity.get(name, **params)`` builds the model (plain
        floats, YAML-safe, e.g. for an artifact's ``similarity_params``).
    em : EmTrace
    exponent : ExponentFit
    em_rows : ndarray, shape (N,), bool
        Readings used by EM; the exponent used the others (``exponent_rows``).
    exponent_rows : ndarray, shape (N,), bool
    """

    name: str
    params: dict[str, float]
    em: EmTrace
    exponent: ExponentFit
    em_rows: NDArray[np.bool_] = field(repr=False)
    exponent_rows: NDArray[np.bool_] = field(repr=False)

    def similarity(self) -> _similarity.Similarity:
        """The fitted model, ``similarity.get(self.name, **self.params)``."""
        return _similarity.get(self.name, **self.params)


@dataclass(frozen=True)
class Reliability:
    """Reliability-diagram data: predicted probabilities binned on [0, 1] vs observed frequency.

    Attributes
    ----------
    edges : ndarray, shape (n_bins + 1,)
    mean_predicted : ndarray, shape (n_bins,)
        Mean predicted probability in each bin (NaN when empty).
    frequency : ndarray, shape (n_bins,)
        Fraction of the bin's entries that are the true pose (NaN when empty).
    count : ndarray, shape (n_bins,), int
    ece : float
        Expected calibration error ``sum_b count_b / total * |frequency_b - mean_predicted_b|``.
    """

    edges: NDArray[np.float64]
    mean_predicted: NDArray[np.float64]
    frequency: NDArray[np.float64]
    count: NDArray[np.int64]
    ece: float


@dataclass(frozen=True)
class PosteriorMetrics:
    """Held-out quality of a likelihood as a pose posterior.

    Attributes
    ----------
    n : int
        Readings scored.
    log_loss : float
        Mean ``-log posterior(true pose)``, nats per reading (``inf`` when some reading gives the
        true pose probability 0, as tau1 does).
    top1 : float
        Top-1 pose accuracy; a tie for the maximum that includes the true pose counts
        ``1 / ties``.
    true_weight_median, true_weight_mean : float
        Median / mean posterior weight of the true pose.
    mean_confidence : float
        Mean posterior weight of the most probable pose (compare with ``top1``: much larger
        means overconfident).
    reliability : Reliability
        Over every (reading, pose) posterior entry: is that pose the true one?
    confidence_reliability : Reliability
        Over readings: maximum posterior weight vs whether that pose is the true one.
    n_degenerate : int
        Readings whose likelihood was 0 for every pose with prior weight (posterior = prior).
    """

    n: int
    log_loss: float
    top1: float
    true_weight_median: float
    true_weight_mean: float
    mean_confidence: float
    reliability: Reliability
    confidence_reliability: Reliability
    n_degenerate: int


# -- shared helpers -------------------------------------------------------------------------------


def _log_prior(prior: ArrayLike | None, n: int) -> NDArray[np.float64]:
    if prior is None:
        return np.full(n, -math.log(n))
    p = np.asarray(prior, dtype=np.float64)
    if p.shape != (n,) or not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        raise ValueError(f"prior must be finite, >= 0, with a positive sum and shape ({n},)")
    with np.errstate(divide="ignore"):
        return np.log(p / p.sum())


def _true_index(true_index: ArrayLike, n_rows: int, n_poses: int) -> NDArray[np.intp]:
    t = np.asarray(true_index)
    if t.shape != (n_rows,) or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"true_index must be an int array of shape ({n_rows},)")
    if n_rows and (t.min() < 0 or t.max() >= n_poses):
        raise ValueError(f"true_index must be in [0, {n_poses})")
    return t.astype(np.intp)


def log_posterior(
    log_lik: ArrayLike, prior: ArrayLike | None = None, exponent: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Log posterior rows ``log softmax(exponent * log_lik + log prior)``.

    Parameters
    ----------
    log_lik : array_like, shape (N, P)
        Log-likelihood of each reading under each pose (any per-row offset; ``-inf`` allowed).
    prior : array_like, shape (P,), optional
        Prior weights (uniform by default).
    exponent : float
        Multiplies ``log_lik`` (a tempering / correlation exponent), > 0.

    Returns
    -------
    log_post : ndarray, shape (N, P)
    degenerate : ndarray, shape (N,), bool
        Rows with likelihood 0 for every pose with prior weight: their posterior is the prior
        (the rule of :func:`voa_core.belief.bayes_update_log`).
    """
    ll = np.asarray(log_lik, dtype=np.float64)
    if ll.ndim != 2 or np.any(np.isnan(ll)) or np.any(ll == np.inf):
        raise ValueError("log_lik must be (N, P) without NaN or +inf")
    lp = _log_prior(prior, ll.shape[1])
    joint = exponent * ll + lp
    norm = logsumexp(joint, axis=1, keepdims=True)
    degenerate = ~np.isfinite(norm[:, 0])
    with np.errstate(invalid="ignore"):
        out = joint - norm
    out[degenerate] = lp
    return out, degenerate


def _exponent_loss(
    log_lik: NDArray[np.float64], t: NDArray[np.intp], lp: NDArray[np.float64], a: float
) -> float:
    joint = a * log_lik + lp
    norm = logsumexp(joint, axis=1)
    rows = np.arange(t.shape[0])
    true = joint[rows, t]
    deg = ~np.isfinite(norm)
    loss = np.where(deg, -lp[t], norm - np.where(deg, 0.0, true))
    return float(loss.mean())


def fit_exponent(
    log_lik: ArrayLike,
    true_index: ArrayLike,
    prior: ArrayLike | None = None,
    bounds: tuple[float, float] = DEFAULT_ALPHA_BOUNDS,
) -> ExponentFit:
    """Exponent ``a`` minimising the mean ``-log posterior(true pose)`` of ``a * log_lik``.

    Parameters
    ----------
    log_lik : array_like, shape (N, P)
        Log-likelihood at exponent 1 (e.g. ``model.log_matrix(real, predicted_set)`` of a model
        built with ``alpha=1``, or any similarity's ``log_matrix``).
    true_index : array_like of int, shape (N,)
        Pose of each reading (nearest set pose).
    prior : array_like, shape (P,), optional
        Uniform by default.
    bounds : (float, float)
        Search interval, ``0 < low < high``.

    Returns
    -------
    ExponentFit
        Rows whose true pose has likelihood ``-inf`` while another pose's is finite are left
        out (their loss is infinite for every exponent) and counted in ``n_impossible``.
    """
    ll = np.asarray(log_lik, dtype=np.float64)
    if ll.ndim != 2:
        raise ValueError(f"log_lik must be (N, P), got {ll.shape}")
    t = _true_index(true_index, ll.shape[0], ll.shape[1])
    lo, hi = float(bounds[0]), float(bounds[1])
    if not 0.0 < lo < hi:
        raise ValueError("bounds must satisfy 0 < low < high")
    lp = _log_prior(prior, ll.shape[1])
    true_ll = ll[np.arange(t.shape[0]), t]
    finite_any = np.isfinite(ll + lp).any(axis=1)
    impossible = (~np.isfinite(true_ll) | ~np.isfinite(lp[t])) & finite_any
    keep = ~impossible
    llk, tk = ll[keep], t[keep]
    if tk.size == 0:
        raise ValueError("no reading gives its true pose a positive likelihood")
    res = minimize_scalar(
        lambda x: _exponent_loss(llk, tk, lp, x),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-7 * hi},
    )
    a = float(res.x)
    # The bounded search never evaluates the end points exactly: compare them too.
    cand = [(float(_exponent_loss(llk, tk, lp, x)), x) for x in (a, lo, hi)]
    loss, a = min(cand)
    return ExponentFit(
        alpha=float(a),
        log_loss=float(loss),
        log_loss_at_one=_exponent_loss(llk, tk, lp, 1.0),
        n_rows=int(tk.size),
        n_impossible=int(impossible.sum()),
    )


def split_rows(n: int, holdout_fraction: float, seed: int) -> NDArray[np.bool_]:
    """Random boolean mask ``(n,)`` of the rows *kept for EM*; the others (``round(n *
    holdout_fraction)``, at least 1 when ``0 < holdout_fraction`` and ``n >= 2``) are held out
    for the exponent. ``holdout_fraction = 0``: every row for both (in-sample exponent)."""
    if not 0.0 <= holdout_fraction < 1.0:
        raise ValueError("holdout_fraction must be in [0, 1)")
    keep = np.ones(n, dtype=bool)
    if holdout_fraction == 0.0 or n < 2:
        return keep
    n_out = min(n - 1, max(1, int(round(n * holdout_fraction))))
    keep[np.random.default_rng(seed).permutation(n)[:n_out]] = False
    return keep


def _reliability(p: NDArray[np.float64], y: NDArray[Any], n_bins: int) -> Reliability:
    """Bin the predictions ``p`` on [0, 1]; ``y`` the outcomes (bool, or fractional credit)."""
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    b = np.clip(np.searchsorted(edges, p, side="right") - 1, 0, n_bins - 1)
    count = np.bincount(b, minlength=n_bins).astype(np.int64)
    s_p = np.bincount(b, weights=p, minlength=n_bins)
    s_y = np.bincount(b, weights=y.astype(np.float64), minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.where(count > 0, s_p / count, np.nan)
        freq = np.where(count > 0, s_y / count, np.nan)
    total = max(1, int(count.sum()))
    ece = float(np.nansum(count / total * np.abs(freq - mean_p)))
    return Reliability(edges=edges, mean_predicted=mean_p, frequency=freq, count=count, ece=ece)


def posterior_metrics(
    log_lik: ArrayLike,
    true_index: ArrayLike,
    prior: ArrayLike | None = None,
    *,
    exponent: float = 1.0,
    n_bins: int = 10,
) -> PosteriorMetrics:
    """Metrics of the posterior ``softmax(exponent * log_lik + log prior)`` (see
    :class:`PosteriorMetrics`).

    Parameters
    ----------
    log_lik : array_like, shape (N, P)
        Log-likelihood of each held-out reading under each pose.
    true_index : array_like of int, shape (N,)
    prior : array_like, shape (P,), optional
        Uniform by default.
    exponent : float
        Tempering exponent applied to ``log_lik`` (1: as given).
    n_bins : int
        Reliability bins on [0, 1].
    """
    lpost, deg = log_posterior(log_lik, prior, exponent)
    n, n_p = lpost.shape
    t = _true_index(true_index, n, n_p)
    rows = np.arange(n)
    post = np.exp(lpost)
    w_true = post[rows, t]
    with np.errstate(divide="ignore"):
        log_loss = float(np.mean(-lpost[rows, t])) if n else math.nan
    mx = post.max(axis=1)
    is_max = post >= mx[:, None] * (1.0 - 1e-12)
    ties = is_max.sum(axis=1)
    top1 = float(np.mean(is_max[rows, t] / ties)) if n else math.nan
    y = np.zeros((n, n_p), dtype=bool)
    y[rows, t] = True
    conf_true = is_max[rows, t] / ties
    return PosteriorMetrics(
        n=int(n),
        log_loss=log_loss,
        top1=top1,
        true_weight_median=float(np.median(w_true)) if n else math.nan,
        true_weight_mean=float(np.mean(w_true)) if n else math.nan,
        mean_confidence=float(np.mean(mx)) if n else math.nan,
        reliability=_reliability(post.ravel(), y.ravel(), n_bins),
        confidence_reliability=_reliability(mx, conf_true, n_bins),
        n_degenerate=int(deg.sum()),
    )


def evaluate_similarity(
    similarity: _similarity.Similarity,
    real: ArrayLike,
    true_index: ArrayLike,
    predicted_set: ArrayLike,
    prior: ArrayLike | None = None,
    *,
    exponent: float = 1.0,
    n_bins: int = 10,
) -> PosteriorMetrics:
    """:func:`posterior_metrics` of ``similarity.log_matrix(real, predicted_set)``.

    Works for every registered similarity (tau1-tau6 as they are, without a fitted exponent
    unless ``exponent`` is given) and for the calibrated models, on the same readings.

    Parameters
    ----------
    similarity : Similarity
        E.g. ``fit.similarity()`` or ``voa_core.similarity.get('lidar_exp_norm')``.
    real : array_like, shape (N, B) or (N, H, W)
        Held-out real readings.
    true_index : array_like of int, shape (N,)
        Nearest set pose of each reading.
    predicted_set : array_like, shape (P, B) or (P, H, W)
        Predicted observation of every set pose.
    prior : array_like, shape (P,), optional
    exponent, n_bins
        See :func:`posterior_metrics`.
    """
    ll = similarity.log_matrix(real, predicted_set)
    return posterior_metrics(ll, true_index, prior, exponent=exponent, n_bins=n_bins)


def nearest_pose_index(
    true_poses: ArrayLike, pose_set: ArrayLike, *, yaw_scale: float = 0.05
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Nearest set pose of each continuous pose (same stable category only).

    Parameters
    ----------
    true_poses : array_like, shape (N, 4)
        ``[category, yaw (rad), x (m), y (m)]`` (:meth:`voa_core.poses.PoseSet.as_array`).
    pose_set : array_like, shape (P, 4)
        The discrete pose set, same columns.
    yaw_scale : float
        Metres per radian of yaw difference in the distance ``sqrt(dx^2 + dy^2 + (yaw_scale *
        wrap(dyaw))^2)`` (default 0.05 m/rad, about an object's radius). Rotational symmetries
        of the object are not taken into account.

    Returns
    -------
    index : ndarray, shape (N,), intp
    distance : ndarray, shape (N,), float64, m

    Raises
    ------
    ValueError
        When a pose's category has no pose in the set.
    """
    tp = np.asarray(true_poses, dtype=np.float64)
    ps = np.asarray(pose_set, dtype=np.float64)
    if tp.ndim != 2 or tp.shape[1] != 4 or ps.ndim != 2 or ps.shape[1] != 4:
        raise ValueError("poses must have shape (n, 4): category, yaw, x, y")
    d2 = (
        (tp[:, None, 2] - ps[None, :, 2]) ** 2
        + (tp[:, None, 3] - ps[None, :, 3]) ** 2
        + (yaw_scale * wrap_angle(tp[:, None, 1] - ps[None, :, 1])) ** 2
    )
    d2[tp[:, None, 0] != ps[None, :, 0]] = np.inf
    idx = np.argmin(d2, axis=1)
    dist = np.sqrt(d2[np.arange(tp.shape[0]), idx])
    if np.any(~np.isfinite(dist)):
        raise ValueError("a pose's category has no pose in the set")
    return idx.astype(np.intp), dist


# -- lidar ----------------------------------------------------------------------------------------


def _lidar_hit_log(
    z: NDArray[np.float64], zh: NDArray[np.float64], sigma: float, lo: float, hi: float
) -> NDArray[np.float64]:
    """log of the truncated normal density ``N(z; zh, sigma^2) / eta(zh)`` (1/m)."""
    eta = ndtr((hi - zh) / sigma) - ndtr((lo - zh) / sigma)
    return -0.5 * ((z - zh) / sigma) ** 2 - math.log(_SQRT_2PI * sigma) - np.log(eta)


def _lidar_short_log(
    z: NDArray[np.float64], zh: NDArray[np.float64], lam: float
) -> NDArray[np.float64]:
    """log of ``lambda e^{-lambda z} / (1 - e^{-lambda zh})`` for ``z < zh`` (else -inf)."""
    with np.errstate(divide="ignore"):
        val = math.log(lam) - lam * z - np.log(-np.expm1(-lam * zh))
    return np.where(z < zh, val, -np.inf)


def _argmax_1d(fn: Callable[[float], float], lo: float, hi: float) -> float:
    res = minimize_scalar(
        lambda x: -fn(x), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
    )
    return float(res.x)


def _m_sigma(
    z: NDArray[np.float64], zh: NDArray[np.float64], g: NDArray[np.float64], lo: float, hi: float
) -> float:
    """``sigma`` maximising ``sum g log(N(z; zh, sigma^2) / eta_sigma(zh))``: the untruncated
    closed form, refined by a bounded search when a prediction is within 12 sigma of a limit."""
    d = z - zh
    s0 = math.sqrt(max(float(np.sum(g * d * d) / np.sum(g)), 1e-12))
    sel = g > 1e-12
    zs, zhs, gs = z[sel], zh[sel], g[sel]
    if not np.any((zhs - lo < 12 * s0) | (hi - zhs < 12 * s0)):
        return s0
    ls = _argmax_1d(
        lambda x: float(np.sum(gs * _lidar_hit_log(zs, zhs, math.exp(x), lo, hi))),
        math.log(s0) - 1.5,
        math.log(s0) + 1.5,
    )
    return math.exp(ls)


def _m_lambda(z: NDArray[np.float64], zh: NDArray[np.float64], g: NDArray[np.float64]) -> float:
    """``lambda`` maximising ``sum g log(lambda e^{-lambda z} / (1 - e^{-lambda zh}))`` by a
    bounded search (in log lambda, within [1e-3, 1e3] 1/m) around the untruncated closed form
    ``sum g / sum g z``."""
    sel = g > 1e-12
    zs, zhs, gs = z[sel], zh[sel], g[sel]
    lam0 = float(np.sum(gs) / max(float(np.sum(gs * zs)), 1e-12))
    l0 = math.log(min(max(lam0, 1e-3), 1e3))
    lx = _argmax_1d(
        lambda x: float(np.sum(gs * _lidar_short_log(zs, zhs, math.exp(x)))),
        max(math.log(1e-3), l0 - 4.0),
        min(math.log(1e3), l0 + 4.0),
    )
    return math.exp(lx)


def em_lidar_beam_model(
    real: ArrayLike,
    predicted: ArrayLike,
    *,
    min_range: float = 0.12,
    max_range: float = 3.5,
    init: dict[str, float] | None = None,
    max_iter: int = 500,
    tol: float = 1e-10,
    min_probability: float = DEFAULT_MIN_PROBABILITY,
) -> tuple[dict[str, float], EmTrace]:
    """Maximum-likelihood mixture parameters of the lidar beam model by EM (``alpha = 1``).

    Parameters
    ----------
    real : array_like, shape (N, B)
        Real scans (m), the module's beam rules (NaN not measured, ...).
    predicted : array_like, shape (N, B)
        Predicted scan of the pose each real scan was taken at (m, no NaN).
    min_range, max_range : float
        Sensor limits (m), fixed (not fitted).
    init : dict, optional
        Starting values of ``sigma``, ``w_hit``, ``w_short``, ``w_rand``, ``lambda_short``
        (defaults from the data: ``sigma`` from the median absolute residual).
    max_iter : int
    tol : float
        Stop when the mean log-likelihood per beam changes by less than this (nats).
    min_probability : float
        Floor of every weight and probability after EM (default 1e-6; the largest weight gives
        up what the floors add), so an event the fit data never showed (e.g. no ``max``
        reading) does not get likelihood 0, which would make the true pose impossible. 0
        disables it.

    Returns
    -------
    params : dict
        Keyword parameters of ``similarity.get('lidar_beam_model', **params)`` with
        ``alpha = 1.0``.
    trace : EmTrace

    Notes
    -----
    ``w_max`` is the fraction of no-return readings on beams predicted to return and
    ``p_return_when_none`` the fraction of returns on beams predicted to have none (their exact
    MLEs: those categories have no other component). On the real returns of beams predicted to
    return, EM splits hit / short / random: the weights are mean responsibilities (rescaled
    so the four weights sum to 1), ``sigma`` and ``lambda_short`` maximise the responsibility-
    weighted log density including the truncation normalisers (bounded 1-D searches around the
    untruncated closed forms). Too-close readings enter as returns at ``min_range``, as the model
    evaluates them.
    """
    model0 = _similarity.LidarBeamModel(min_range=min_range, max_range=max_range)
    rb = model0.readings(real)
    pb = model0.readings(predicted, allow_nan=False)
    if rb.z.shape != pb.z.shape:
        raise ValueError(f"real {rb.z.shape} and predicted {pb.z.shape} shapes differ")
    lo, hi = float(min_range), float(max_range)
    span = hi - lo
    on = pb.ret & rb.measured  # beams predicted to return, measured
    none = ~pb.ret & rb.measured
    n_on, n_none = int(on.sum()), int(none.sum())
    n_data = n_on + n_none
    if n_data == 0:
        raise ValueError("no measured beam")
    n_max = int((on & rb.no_return).sum())
    ret_on = on & rb.ret
    z, zh = rb.z[ret_on], pb.z[ret_on]
    p_ret_none = float((none & rb.ret).sum() / n_none) if n_none else 0.0
    w_max = n_max / n_on if n_on else 0.0
    const = 0.0  # log-likelihood of the categorical beams (fixed)
    if n_none:
        n_r = int((none & rb.ret).sum())
        if n_r:
            const += n_r * math.log(p_ret_none / span)
        if n_none - n_r:
            const += (n_none - n_r) * math.log(1.0 - p_ret_none)
    if n_max:
        const += n_max * math.log(w_max)
    prm: dict[str, float] = {
        "w_max": w_max,
        "p_return_when_none": p_ret_none,
        "min_range": lo,
        "max_range": hi,
    }
    rest = 1.0 - w_max
    d = z - zh
    mad = float(np.median(np.abs(d))) if d.size else 0.01
    start = {
        "sigma": min(max(1.4826 * mad, 1e-3), span / 10.0),
        "w_hit": 0.8 * rest,
        "w_short": 0.1 * rest,
        "w_rand": 0.1 * rest,
        "lambda_short": 1.0,
    }
    start.update(init or {})
    sigma, lam = float(start["sigma"]), float(start["lambda_short"])
    w = np.array([start["w_hit"], start["w_short"], start["w_rand"]], dtype=np.float64)
    w = w / w.sum() * rest if w.sum() > 0 else np.array([rest, 0.0, 0.0])
    trace: list[float] = []
    converged = False
    it = 0
    if z.size == 0:  # no return on a predicted-return beam: nothing to mix
        w = np.array([rest, 0.0, 0.0])
        trace.append(const / n_data)
        converged = True
    while z.size and it < max_iter:
        it += 1
        # E-step (log space, so far-off returns do not underflow).
        with np.errstate(divide="ignore"):
            lw = np.log(w)
        comp = np.stack(
            [
                lw[0] + _lidar_hit_log(z, zh, sigma, lo, hi),
                lw[1] + _lidar_short_log(z, zh, lam),
                np.full(z.shape, lw[2] - math.log(span)),
            ]
        )
        tot = logsumexp(comp, axis=0)
        trace.append((float(tot.sum()) + const) / n_data)
        if len(trace) > 1 and abs(trace[-1] - trace[-2]) < tol:
            converged = True
            break
        with np.errstate(invalid="ignore"):
            resp = np.exp(comp - tot)
        resp = np.nan_to_num(resp)
        # M-step.
        s = resp.sum(axis=1)
        w = s / s.sum() * rest
        if s[0] > 0:
            sigma = _m_sigma(z, zh, resp[0], lo, hi)
        if s[1] > 1e-9:
            lam = _m_lambda(z, zh, resp[1])
    prm.update(
        sigma=float(sigma),
        w_hit=float(w[0]),
        w_short=float(w[1]),
        w_rand=float(w[2]),
        lambda_short=float(lam),
        alpha=1.0,
    )
    f = _check_floor(min_probability)
    for k in ("w_short", "w_max", "w_rand"):
        prm[k] = max(prm[k], f)
    prm["p_return_when_none"] = min(max(prm["p_return_when_none"], f), 1.0 - f)
    _fix_weights(prm, ("w_hit", "w_short", "w_max", "w_rand"))
    return prm, EmTrace(it, converged, tuple(trace), n_data)


def _check_floor(f: float) -> float:
    if not (math.isfinite(f) and 0.0 <= f < 0.01):
        raise ValueError("min_probability must be in [0, 0.01)")
    return float(f)


def _fix_weights(prm: dict[str, float], keys: tuple[str, ...]) -> None:
    """Make the weights sum to 1 in float64: the largest becomes 1 minus the others (it absorbs
    the rounding and the floors, so floored weights keep their value)."""
    vals = {k: max(0.0, float(prm[k])) for k in keys}
    big = max(keys, key=lambda k: vals[k])
    vals[big] = max(0.0, 1.0 - sum(v for k, v in vals.items() if k != big))
    prm.update(vals)


def _prepare_fit(
    real: ArrayLike,
    true_index: ArrayLike,
    predicted_set: ArrayLike,
    predicted_true: ArrayLike | None,
    exponent_rows: ArrayLike | None,
    holdout_fraction: float,
    seed: int,
    ndim: int,
) -> tuple[NDArray[Any], NDArray[np.intp], NDArray[Any], NDArray[Any], NDArray[np.bool_]]:
    r = np.asarray(real)
    ps = np.asarray(predicted_set)
    if r.ndim != ndim or ps.ndim != ndim or r.shape[1:] != ps.shape[1:]:
        raise ValueError(f"real {r.shape} and predicted_set {ps.shape} must be {ndim}-D alike")
    t = _true_index(true_index, r.shape[0], ps.shape[0])
    pt = ps[t] if predicted_true is None else np.asarray(predicted_true)
    if pt.shape != r.shape:
        raise ValueError(f"predicted_true {pt.shape} must have the shape of real {r.shape}")
    if exponent_rows is None:
        em_rows = split_rows(r.shape[0], holdout_fraction, seed)
    else:
        ex = np.asarray(exponent_rows, dtype=bool)
        if ex.shape != (r.shape[0],) or ex.all() or not ex.any():
            raise ValueError("exponent_rows must be a (N,) bool mask with both values")
        em_rows = ~ex
    return r, t, ps, pt, em_rows


def fit_lidar_beam_model(
    real: ArrayLike,
    true_index: ArrayLike,
    predicted_set: ArrayLike,
    *,
    predicted_true: ArrayLike | None = None,
    prior: ArrayLike | None = None,
    exponent_rows: ArrayLike | None = None,
    holdout_fraction: float = 0.5,
    seed: int = 0,
    min_range: float = 0.12,
    max_range: float = 3.5,
    alpha_bounds: tuple[float, float] = DEFAULT_ALPHA_BOUNDS,
    init: dict[str, float] | None = None,
    max_iter: int = 500,
    tol: float = 1e-10,
    min_probability: float = DEFAULT_MIN_PROBABILITY,
) -> LikelihoodFit:
    """Fit ``lidar_beam_model``: EM on some readings, then ``alpha`` on the held-out others.

    Parameters
    ----------
    real : array_like, shape (N, B)
        Real scans (m) at known poses.
    true_index : array_like of int, shape (N,)
        Index into ``predicted_set`` of each scan's (nearest) pose.
    predicted_set : array_like, shape (P, B)
        Predicted scan of every set pose (m), the hypotheses of the posterior.
    predicted_true : array_like, shape (N, B), optional
        Predicted scan at each reading's true (continuous) pose for EM; default
        ``predicted_set[true_index]`` (the offset inside the cell is then absorbed by the noise).
    prior : array_like, shape (P,), optional
        Prior of the exponent's posterior (uniform by default).
    exponent_rows : array_like of bool, shape (N,), optional
        Readings for the exponent (the others for EM); default a random ``holdout_fraction``.
    holdout_fraction : float
        Fraction held out for the exponent when ``exponent_rows`` is not given; 0 = use every
        reading for both (in-sample exponent).
    seed : int
        Seed of the random split.
    min_range, max_range : float
        Sensor limits (m), stored in ``params``.
    alpha_bounds : (float, float)
        Search interval of the exponent.
    init, max_iter, tol, min_probability
        See :func:`em_lidar_beam_model`.

    Returns
    -------
    LikelihoodFit
        ``similarity.get('lidar_beam_model', **fit.params)`` is the fitted model.
    """
    r, t, ps, pt, em_rows = _prepare_fit(
        real, true_index, predicted_set, predicted_true, exponent_rows, holdout_fraction, seed, 2
    )
    prm, trace = em_lidar_beam_model(
        r[em_rows],
        pt[em_rows],
        min_range=min_range,
        max_range=max_range,
        init=init,
        max_iter=max_iter,
        tol=tol,
        min_probability=min_probability,
    )
    return _fit_exponent_on_the_rest(
        "lidar_beam_model", prm, trace, r, t, ps, em_rows, prior, alpha_bounds
    )


def _fit_exponent_on_the_rest(
    name: str,
    prm: dict[str, float],
    trace: EmTrace,
    real: NDArray[Any],
    true_index: NDArray[np.intp],
    predicted_set: NDArray[Any],
    em_rows: NDArray[np.bool_],
    prior: ArrayLike | None,
    alpha_bounds: tuple[float, float],
) -> LikelihoodFit:
    """The exponent fitted on the readings EM did not use (all of them when EM used all),
    written into the EM parameters: the fit of either likelihood's ``fit_*`` function."""
    ex_rows = ~em_rows if (~em_rows).any() else em_rows
    model1 = _similarity.get(name, **prm)
    log_lik = model1.log_matrix(real[ex_rows], predicted_set)
    ex = fit_exponent(log_lik, true_index[ex_rows], prior, alpha_bounds)
    prm["alpha"] = ex.alpha
    return LikelihoodFit(name, prm, trace, ex, em_rows, ex_rows)


def sample_lidar_beam_model(
    params: dict[str, float], predicted: ArrayLike, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Draw real scans from the beam model (``alpha`` is ignored: beams are independent).

    Parameters
    ----------
    params : dict
        Keyword parameters of ``lidar_beam_model``.
    predicted : array_like, shape (N, B)
        Predicted scans (m); one draw per row.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (N, B), float64
        Ranges (m); ``+inf`` = no return; a short reading below ``min_range`` is reported as
        ``-inf`` (too close).
    """
    model = _similarity.LidarBeamModel(**params)
    pb = model.readings(predicted, allow_nan=False)
    lo, hi, s = model.min_range, model.max_range, model.sigma
    shape = pb.z.shape
    zh = pb.z
    u = rng.random(shape)
    c = np.cumsum([model.w_hit, model.w_short, model.w_max])
    comp = np.searchsorted(c, u, side="right")  # 0 hit, 1 short, 2 max, 3 rand
    # hit: normal truncated to [lo, hi] by the inverse CDF
    a, b = ndtr((lo - zh) / s), ndtr((hi - zh) / s)
    hit = zh + s * ndtri(a + rng.random(shape) * (b - a))
    hit = np.clip(hit, lo, hi)
    lam = model.lambda_short
    short = -np.log1p(-rng.random(shape) * -np.expm1(-lam * zh)) / lam
    short = np.where(short < lo, -np.inf, short)
    rand = rng.uniform(lo, hi, shape)
    out = np.select([comp == 0, comp == 1, comp == 2], [hit, short, np.inf], default=rand)
    # predicted none: a uniform return with p_return_when_none
    spur = rng.random(shape) < model.p_return_when_none
    none_val = np.where(spur, rng.uniform(lo, hi, shape), np.inf)
    return np.where(pb.ret, out, none_val)


# -- depth ----------------------------------------------------------------------------------------


def em_depth_pixel_model(
    real: ArrayLike,
    predicted: ArrayLike,
    *,
    max_depth: float = 2.0,
    init: dict[str, float] | None = None,
    max_iter: int = 500,
    tol: float = 1e-10,
    min_probability: float = DEFAULT_MIN_PROBABILITY,
) -> tuple[dict[str, float], EmTrace]:
    """Maximum-likelihood parameters of the depth pixel model by EM (``alpha = 1``).

    Parameters
    ----------
    real, predicted : array_like, shape (N, H, W)
        Real images and the predicted image of each one's pose (m; 0 / NaN invalid).
    max_depth : float
        Support of the uniform densities (m), fixed.
    init : dict, optional
        Starting ``sigma``, ``w_hit``.
    max_iter, tol, min_probability
        As :func:`em_lidar_beam_model` (``w_hit``, ``p_dropout``, ``p_spurious`` are kept in
        ``[min_probability, 1 - min_probability]``).

    Returns
    -------
    params : dict
        Keyword parameters of ``similarity.get('depth_pixel_model', **params)``, ``alpha=1``.
    trace : EmTrace

    Notes
    -----
    ``p_dropout`` and ``p_spurious`` are frequencies; on pixels valid in both the residual
    mixture ``w N(r; 0, sigma^2) + (1 - w) / max_depth`` has closed-form M-steps.
    """
    dr, vr = _similarity._depth64(real)
    dp, vp = _similarity._depth64(predicted)
    if dr.shape != dp.shape:
        raise ValueError(f"real {dr.shape} and predicted {dp.shape} shapes differ")
    n_vp, n_ip = int(vp.sum()), int((~vp).sum())
    n_drop, n_spur = int((vp & ~vr).sum()), int((~vp & vr).sum())
    p_drop = n_drop / n_vp if n_vp else 0.0
    p_spur = n_spur / n_ip if n_ip else 0.0
    both = vp & vr
    res = (dr - dp)[both]
    u = 1.0 / float(max_depth)

    def xlogy(n: int, p: float) -> float:
        return n * math.log(p) if n else 0.0

    const = (
        xlogy(n_drop, p_drop)
        + xlogy(n_vp - n_drop, 1.0 - p_drop)
        + xlogy(n_spur, p_spur * u)
        + xlogy(n_ip - n_spur, 1.0 - p_spur)
    )
    n_data = int(dr.size)
    mad = float(np.median(np.abs(res))) if res.size else 0.01
    sigma = float((init or {}).get("sigma", max(1.4826 * mad, 1e-4)))
    w = float((init or {}).get("w_hit", 0.9))
    trace: list[float] = []
    converged = res.size == 0
    it = 0
    if converged:
        trace.append(const / n_data)
    while res.size and it < max_iter:
        it += 1
        lg = math.log(max(w, _TINY)) - 0.5 * (res / sigma) ** 2 - math.log(_SQRT_2PI * sigma)
        lu = np.full(res.shape, math.log(max(1.0 - w, _TINY)) + math.log(u))
        if w >= 1.0:
            lu[:] = -np.inf
        tot = np.logaddexp(lg, lu)
        trace.append((float(tot.sum()) + const) / n_data)
        if len(trace) > 1 and abs(trace[-1] - trace[-2]) < tol:
            converged = True
            break
        g = np.exp(lg - tot)
        w = float(g.mean())
        sg = float(g.sum())
        if sg > 0:
            sigma = math.sqrt(max(float(np.sum(g * res * res) / sg), 1e-16))
    f = _check_floor(min_probability)

    def clip(x: float) -> float:
        return float(min(max(x, f), 1.0 - f))

    prm = {
        "sigma": float(sigma),
        "w_hit": clip(w),
        "p_dropout": clip(p_drop),
        "p_spurious": clip(p_spur),
        "alpha": 1.0,
        "max_depth": float(max_depth),
    }
    return prm, EmTrace(it, bool(converged), tuple(trace), n_data)


def fit_depth_pixel_model(
    real: ArrayLike,
    true_index: ArrayLike,
    predicted_set: ArrayLike,
    *,
    predicted_true: ArrayLike | None = None,
    prior: ArrayLike | None = None,
    exponent_rows: ArrayLike | None = None,
    holdout_fraction: float = 0.5,
    seed: int = 0,
    max_depth: float = 2.0,
    alpha_bounds: tuple[float, float] = DEFAULT_ALPHA_BOUNDS,
    init: dict[str, float] | None = None,
    max_iter: int = 500,
    tol: float = 1e-10,
    min_probability: float = DEFAULT_MIN_PROBABILITY,
) -> LikelihoodFit:
    """Fit ``depth_pixel_model`` (EM, then ``alpha`` on held-out readings).

    Parameters
    ----------
    real : array_like, shape (N, H, W)
        Real depth images (m) at the actor's downsampled resolution
        (:func:`voa_core.depth_image.downsample_depth`), 0 = invalid.
    true_index : array_like of int, shape (N,)
    predicted_set : array_like, shape (P, H, W)
    predicted_true, prior, exponent_rows, holdout_fraction, seed, alpha_bounds
        As :func:`fit_lidar_beam_model`.
    max_depth : float
        Support of the uniform densities (m), stored in ``params``.
    init, max_iter, tol, min_probability
        See :func:`em_depth_pixel_model`.

    Returns
    -------
    LikelihoodFit
    """
    r, t, ps, pt, em_rows = _prepare_fit(
        real, true_index, predicted_set, predicted_true, exponent_rows, holdout_fraction, seed, 3
    )
    prm, trace = em_depth_pixel_model(
        r[em_rows],
        pt[em_rows],
        max_depth=max_depth,
        init=init,
        max_iter=max_iter,
        tol=tol,
        min_probability=min_probability,
    )
    return _fit_exponent_on_the_rest(
        "depth_pixel_model", prm, trace, r, t, ps, em_rows, prior, alpha_bounds
    )


def sample_depth_pixel_model(
    params: dict[str, float], predicted: ArrayLike, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Draw real depth images from the pixel model (pixels independent).

    Parameters
    ----------
    params : dict
        Keyword parameters of ``depth_pixel_model``.
    predicted : array_like, shape (N, H, W)
        Predicted images (m, 0 / NaN invalid).
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (N, H, W), float64
        Depth (m), 0 = invalid. A Gaussian draw at or below 0 m is reported invalid.
    """
    model = _similarity.DepthPixelModel(**params)
    dp, vp = _similarity._depth64(predicted)
    shape = dp.shape
    hit = rng.random(shape) < model.w_hit
    val = np.where(
        hit, dp + model.sigma * rng.standard_normal(shape), rng.uniform(0, model.max_depth, shape)
    )
    keep = rng.random(shape) >= model.p_dropout
    out_valid = np.where(keep, val, 0.0)
    spur = rng.random(shape) < model.p_spurious
    out_invalid = np.where(spur, rng.uniform(0, model.max_depth, shape), 0.0)
    out = np.where(vp, out_valid, out_invalid)
    return np.maximum(out, 0.0)
