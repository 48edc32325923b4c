"""Evaluation measures of the paper: Table II (delta, delta*, advantage) and Table I (accuracy
of the predicted observations).

Table II, for a true pose ``p`` with ``g*(p)`` the best grasp for ``p``, ``g_i`` the no-help
choice and ``g_f(p)`` the actor's choice after the *real* observation from the chosen
configuration::

    delta      = E_{p~beta}[Gamma(g_f(p), p) - Gamma(g_i, p)]
    delta_star = delta / E_{p~beta}[Gamma(g*(p), p) - Gamma(g_i, p)]
    advantage  = delta_star(x*) / mean_{x'} delta_star(x')

``x*`` is always ``argmax_x VOA_x`` (:func:`voa_core.voa.max_voa_configuration`, lowest index on
ties), whether or not its VOA beats the sensing cost: the measures evaluate the VOA choice
itself; whether the helper would assist is reported separately (``assist``).

Zero denominators (within :data:`ZERO_ATOL`), as the paper's tables print them:

* delta* with no achievable gain (``g_i`` is already optimal at every pose with weight) is
  undefined: **NaN** (``-`` in tables), never a silent 1.0 or 0.0;
* the advantage is **0** when ``mean_x delta_star(x) = 0`` (no configuration helps: the paper's
  0.00 rows), and NaN when some ``delta_star`` is NaN (the mean is undefined).

Negative mean (issue #21): the advantage is a ratio to the average configuration and reads as
"how many times better than choosing at random" only when that average is a gain. With
``mean_x delta_star(x) < -ZERO_ATOL`` (sensing from an average configuration *loses* score) the
sign flips: a choice that loses (``delta_star(x*) < 0``) would get a positive ratio, and one that
gains a negative ratio. The advantage is then **NaN** (``-`` in tables: undefined, as for a 0/0
delta*), never a number of the wrong sign; delta and delta* of ``x*`` are still reported, and
they say what happened.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core.belief import as_belief
from voa_core.similarity import depth_masks, lidar_returns
from voa_core.voa import _as_scores, best_grasp, chosen_grasps, max_voa_configuration

__all__ = [
    "WILSON_Z_95",
    "ZERO_ATOL",
    "ConfigurationEvaluation",
    "DepthIoUStats",
    "LidarErrorStats",
    "advantage",
    "delta",
    "delta_star",
    "depth_iou_stats",
    "evaluate_configurations",
    "lidar_abs_error_mm",
    "wilson_interval",
]

#: Two-sided 95 % standard-normal quantile (the Wilson intervals' default).
WILSON_Z_95 = 1.959963984540054

#: Values within ZERO_ATOL (grasp-score units) of 0 count as 0 in delta* and the advantage.
ZERO_ATOL = 1e-12


def _grasp_index(g: ArrayLike, n_poses: int, n_grasps: int, name: str) -> NDArray[np.int64]:
    arr = np.asarray(g)
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name} must be an integer grasp index or (P,) integer array")
    if arr.ndim == 0:
        arr = np.full(n_poses, int(arr))
    if arr.shape != (n_poses,):
        raise ValueError(f"{name} must be a scalar or shape ({n_poses},), got {arr.shape}")
    if np.any(arr < 0) or np.any(arr >= n_grasps):
        raise ValueError(f"{name} holds a grasp index outside [0, {n_grasps})")
    return arr.astype(np.int64)


def delta(
    belief: ArrayLike, grasp_scores: ArrayLike, g_initial: ArrayLike, g_final: ArrayLike
) -> float:
    """Weighted score difference ``E_p[Gamma(g_f(p), p) - Gamma(g_i(p), p)]``.

    Parameters
    ----------
    belief : array_like, shape (P,)
        Weights of the true poses.
    grasp_scores : array_like, shape (P, G)
    g_initial, g_final : int or array_like of int, shape (P,)
        Grasp before / after the intervention, one index or one per true pose.

    Returns
    -------
    float
        In [-1, 1] (success-probability units).
    """
    gamma = _as_scores(grasp_scores)
    n, g = gamma.shape
    b = as_belief(belief, n)
    gi = _grasp_index(g_initial, n, g, "g_initial")
    gf = _grasp_index(g_final, n, g, "g_final")
    rows = np.arange(n)
    return float(b @ (gamma[rows, gf] - gamma[rows, gi]))


def delta_star(
    belief: ArrayLike,
    grasp_scores: ArrayLike,
    g_initial: ArrayLike,
    g_final: ArrayLike,
    *,
    zero_division: float = math.nan,
) -> float:
    """Fraction of the achievable gain realised: ``delta / E_p[Gamma(g*(p), p) - Gamma(g_i, p)]``.

    Parameters
    ----------
    belief, grasp_scores, g_initial, g_final
        As in :func:`delta`. ``g*(p) = argmax_g Gamma[p, g]``.
    zero_division : float
        Value when nothing could be gained and nothing was lost (0/0); default NaN (undefined,
        see the module notes). A caller that wants a number there must ask for it.

    Returns
    -------
    float
        ``<= 1``; ``zero_division`` for 0/0; NaN when no gain was possible but score was lost.
    """
    gamma = _as_scores(grasp_scores)
    n, g = gamma.shape
    b = as_belief(belief, n)
    gi = _grasp_index(g_initial, n, g, "g_initial")
    num = delta(b, gamma, gi, g_final)
    den = float(b @ (gamma.max(axis=1) - gamma[np.arange(n), gi]))
    if abs(den) <= ZERO_ATOL:
        return float(zero_division) if abs(num) <= ZERO_ATOL else math.nan
    return num / den


def advantage(delta_star_values: ArrayLike, chosen: int) -> float:
    """Advantage of choosing by VOA: ``delta_star[chosen] / mean(delta_star)``.

    Parameters
    ----------
    delta_star_values : array_like, shape (X,)
        delta* of every candidate configuration (finite or NaN).
    chosen : int
        Index of the configuration chosen by VOA (``x*``).

    Returns
    -------
    float
        0.0 when the mean is within :data:`ZERO_ATOL` of 0 (no configuration helps); NaN when
        any ``delta_star`` is NaN, and NaN when the mean is negative (below ``-ZERO_ATOL``: the
        ratio's sign would invert the verdict, see the module notes). Otherwise the ratio, which
        is negative when ``x*`` loses score while the average configuration gains.

    Raises
    ------
    ValueError
        On a non-1-D or empty input, an infinite value or a bad index.
    """
    v = np.asarray(delta_star_values, dtype=np.float64)
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"delta_star_values must be a non-empty 1-D array, got shape {v.shape}")
    if np.any(np.isinf(v)):
        raise ValueError("delta_star_values contains inf")
    if isinstance(chosen, bool) or not isinstance(chosen, (int, np.integer)):
        raise ValueError(f"chosen must be an integer index, got {chosen!r}")
    if not 0 <= chosen < v.size:
        raise ValueError(f"chosen={chosen} outside [0, {v.size})")
    if np.any(np.isnan(v)):
        return math.nan
    mean = float(v.mean())
    if abs(mean) <= ZERO_ATOL:
        return 0.0
    if mean < 0.0:
        return math.nan  # a ratio to an average loss has the wrong sign: undefined
    return float(v[chosen]) / mean


@dataclass(frozen=True)
class ConfigurationEvaluation:
    """Table II measures for every candidate configuration.

    Attributes
    ----------
    initial_grasp : int
        ``g_i``, the maximal grasp of the prior.
    final_grasp : ndarray, shape (X, P), int64
        ``g_f(p)`` per configuration and true pose (after the real observation).
    delta : ndarray, shape (X,), float64
    delta_star : ndarray, shape (X,), float64
        NaN where no gain was achievable (see the module notes).
    chosen : int
        ``x* = argmax_x VOA_x`` (:func:`voa_core.voa.max_voa_configuration`), whether or not
        it beats the cost.
    advantage : float
        ``advantage(delta_star, chosen)``.
    assist : bool
        ``VOA(x*) > cost``: whether the helper would assist (reported apart from ``x*``).
    """

    initial_grasp: int
    final_grasp: NDArray[np.int64]
    delta: NDArray[np.float64]
    delta_star: NDArray[np.float64]
    chosen: int
    advantage: float
    assist: bool


def evaluate_configurations(
    belief: ArrayLike,
    grasp_scores: ArrayLike,
    S_real: ArrayLike,
    voa_values: ArrayLike,
    *,
    cost: float = 0.0,
) -> ConfigurationEvaluation:
    """delta, delta* per configuration and the advantage of the max-VOA choice.

    Parameters
    ----------
    belief : array_like, shape (P,)
        Shared prior belief (also the weights of the true poses).
    grasp_scores : array_like, shape (P, G)
    S_real : array_like, shape (X, P, P)
        ``S_real[x, k, j] = omega(O_hat(p_j, x), O_real(p_k, x))``: the real observation for
        true pose ``k`` against the prediction for hypothesis ``j``.
    voa_values : array_like, shape (X,)
        Predicted VOA per configuration (chooses ``x*``), X >= 1.
    cost : float
        Sensing cost (success-probability units) for the ``assist`` flag only.

    Returns
    -------
    ConfigurationEvaluation
    """
    gamma = _as_scores(grasp_scores)
    n = gamma.shape[0]
    b = as_belief(belief, n)
    s = np.asarray(S_real)
    if s.ndim != 3 or s.shape[1:] != (n, n) or s.shape[0] == 0:
        raise ValueError(f"S_real must have shape (X >= 1, {n}, {n}), got {s.shape}")
    v = np.asarray(voa_values, dtype=np.float64)
    if v.shape != (s.shape[0],):
        raise ValueError(f"voa_values must have shape ({s.shape[0]},), got {v.shape}")
    gi, _ = best_grasp(b, gamma)
    gf = np.stack([chosen_grasps(b, gamma, s_x)[0] for s_x in s])
    d = np.array([delta(b, gamma, gi, g) for g in gf])
    ds = np.array([delta_star(b, gamma, gi, g) for g in gf])
    chosen = max_voa_configuration(v)
    adv = advantage(ds, chosen)
    return ConfigurationEvaluation(gi, gf, d, ds, chosen, adv, bool(v[chosen] > cost))


@dataclass(frozen=True)
class LidarErrorStats:
    """Table I lidar measures for one configuration (or a stack; then fields are arrays).

    Attributes
    ----------
    per_pose_mm : ndarray, shape (..., P), float64
        Mean absolute range error per pose over beams with a return in both, mm; NaN for a pose
        without such a beam.
    mean_mm, min_mm, max_mm : float or ndarray, shape (...)
        Mean / min / max of ``per_pose_mm`` over the poses (NaNs ignored; NaN if all are NaN).
    n_poses_compared : int or ndarray, shape (...)
        Poses with at least one comparable beam.
    """

    per_pose_mm: NDArray[np.float64]
    mean_mm: float | NDArray[np.float64]
    min_mm: float | NDArray[np.float64]
    max_mm: float | NDArray[np.float64]
    n_poses_compared: int | NDArray[np.int64]


def _nan_stats(
    x: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    ok = np.isfinite(x)
    cnt = ok.sum(axis=-1)
    safe_cnt = np.maximum(cnt, 1)
    mean = np.where(cnt > 0, np.where(ok, x, 0.0).sum(axis=-1) / safe_cnt, np.nan)
    mn = np.where(cnt > 0, np.where(ok, x, np.inf).min(axis=-1), np.nan)
    mx = np.where(cnt > 0, np.where(ok, x, -np.inf).max(axis=-1), np.nan)
    return mean, mn, mx, cnt.astype(np.int64)


def _scalarise(a: NDArray[np.generic]) -> float | int | NDArray[np.generic]:
    return a.item() if a.ndim == 0 else a


def lidar_abs_error_mm(
    predicted: ArrayLike,
    real: ArrayLike,
    *,
    min_range: float = 0.0,
    max_range: float = math.inf,
) -> LidarErrorStats:
    """Absolute error of predicted lidar scans against real ones (paper Table I), in mm.

    Parameters
    ----------
    predicted, real : array_like, shape (P, B) or (X, P, B)
        Ranges in metres (non-finite = no return), pose ``k`` of one configuration per row.
    min_range, max_range : float
        Returns outside these limits (m) are no return, as in :mod:`voa_core.similarity`.

    Returns
    -------
    LidarErrorStats
        Per pose: mean of ``|predicted - real|`` over the beams with a return in both; then
        mean / min / max over the poses.
    """
    p = np.asarray(predicted, dtype=np.float64)
    r = np.asarray(real, dtype=np.float64)
    if p.shape != r.shape or p.ndim not in (2, 3):
        raise ValueError(
            f"predicted and real must share shape (P, B) or (X, P, B), got {p.shape}, {r.shape}"
        )
    lead = p.shape[:-1]
    rp, fp = lidar_returns(p.reshape(-1, p.shape[-1]), min_range=min_range, max_range=max_range)
    rr, fr = lidar_returns(r.reshape(-1, r.shape[-1]), min_range=min_range, max_range=max_range)
    both = fp & fr
    cnt = both.sum(axis=1)
    err = np.where(both, np.abs(rp - rr), 0.0).sum(axis=1)
    per_pose = np.where(cnt > 0, 1000.0 * err / np.maximum(cnt, 1), np.nan).reshape(lead)
    mean, mn, mx, n_ok = _nan_stats(per_pose)
    return LidarErrorStats(
        per_pose_mm=per_pose,
        mean_mm=_scalarise(mean),  # type: ignore[arg-type]
        min_mm=_scalarise(mn),  # type: ignore[arg-type]
        max_mm=_scalarise(mx),  # type: ignore[arg-type]
        n_poses_compared=_scalarise(n_ok),  # type: ignore[arg-type]
    )


@dataclass(frozen=True)
class DepthIoUStats:
    """Table I depth measures for one configuration.

    Attributes
    ----------
    per_pose : ndarray, shape (P,), float64
        IoU of the predicted and real object masks per pose (two empty masks: 1.0).
    mean, min, max : float
    """

    per_pose: NDArray[np.float64]
    mean: float
    min: float
    max: float


def depth_iou_stats(predicted: ArrayLike, real: ArrayLike) -> DepthIoUStats:
    """IoU of predicted vs real depth masks per pose, and its mean / min / max (Table I).

    Parameters
    ----------
    predicted, real : array_like, shape (P, H, W)
        Depth images in metres (0 / NaN invalid), pose ``k`` at index ``k``.

    Returns
    -------
    DepthIoUStats
    """
    _, mp = depth_masks(predicted)
    _, mr = depth_masks(real)
    if mp.shape != mr.shape:
        raise ValueError(f"predicted and real shapes differ: {mp.shape} vs {mr.shape}")
    inter = (mp & mr).sum(axis=(1, 2)).astype(np.float64)
    union = (mp | mr).sum(axis=(1, 2)).astype(np.float64)
    iou = np.where(union > 0, inter / np.maximum(union, 1.0), 1.0)
    return DepthIoUStats(
        per_pose=iou, mean=float(iou.mean()), min=float(iou.min()), max=float(iou.max())
    )


def wilson_interval(
    successes: ArrayLike, trials: ArrayLike, z: float = WILSON_Z_95
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Wilson score interval of a success rate, vectorised (default 95 %).

    Parameters
    ----------
    successes, trials : (...,) int
        Counts (trials >= 1; cells with 0 trials give NaN).

    Returns
    -------
    lo, hi : (...,) float
        Bounds in [0, 1].
    """
    s = np.asarray(successes, dtype=np.float64)
    n = np.asarray(trials, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = s / n
        z2 = z * z
        centre = (p + z2 / (2 * n)) / (1 + z2 / n)
        half = z / (1 + z2 / n) * np.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)
