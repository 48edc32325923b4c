"""Pose beliefs over a finite pose sample and the Bayes update (paper Eq. "belief update").

A belief is a 1-D ``float64`` array ``(n,)`` of non-negative weights summing to 1, one entry per
pose of a :class:`voa_core.poses.PoseSet`. A likelihood is a non-negative array over the same
poses: ``likelihood[j] = P_hat(o | p_j, x)`` up to a constant, e.g. a similarity
``omega(O_hat(p_j, x), o)``. Only its ratios matter.

Degenerate update convention (used everywhere in ``voa_core``): when every prior-weighted
likelihood is exactly 0 the observation is impossible under the model, the update is undefined,
and the posterior is the prior, unchanged, with ``degenerate = True`` (never NaN, never a silent
uniform belief).

Log space: a likelihood that is an exponential (tau2, tau3) can underflow to 0 for every pose
while its ratios are perfectly defined. :func:`bayes_update_log` and
:func:`bayes_update_rows_log` take ``log_likelihood`` (natural log, ``-inf`` allowed, e.g.
:meth:`voa_core.similarity.Similarity.log_matrix`) and normalise with log-sum-exp, so an update is
degenerate only when the likelihood is exactly 0 (``-inf``) for every pose with prior weight.
:func:`scaled_likelihood` converts log rows to linear rows scaled to a maximum of 1 for the
matrix API (:mod:`voa_core.voa` and :func:`bayes_update_rows`), which is invariant to a positive
factor per row.

Exact log-space rule (issue #21): with ``L[k, j] = log p(o_k | p_j)`` the posterior row is
``softmax_j(L[k, j] + log beta(j))``, and the row is shifted by the maximum of ``L[k, j] + log
beta(j)`` over the poses with ``beta(j) > 0`` only. Shifting by a maximum over *all* poses is
wrong: when a row peaks at a pose of zero weight far above the supported poses (a sharp
likelihood, more than ~745 in log units), ``exp`` rounds every supported entry to 0 and a
well-defined update turns "degenerate". :func:`scaled_joint` applies the rule and returns the
unnormalised posterior rows (maximum 1 per row) for the matrix products of :mod:`voa_core.voa`
and :mod:`voa_core.helper_voa`; :func:`bayes_update_log` / :func:`bayes_update_rows_log` follow
it already (``log 0 = -inf`` takes the zero-weight poses out of the maximum), and
:func:`scaled_likelihood` takes the maximum over the supported poses when given the ``prior``.
When every supported entry is ``-inf`` the update is degenerate (the convention above).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BELIEF_SUM_RTOL",
    "BayesResult",
    "BayesRowsResult",
    "as_belief",
    "bayes_update",
    "bayes_update_log",
    "bayes_update_rows",
    "bayes_update_rows_log",
    "scaled_joint",
    "scaled_likelihood",
    "uniform",
]

#: Relative tolerance on ``sum(belief) == 1`` accepted by :func:`as_belief` with
#: ``normalise=False``. Beliefs are renormalised exactly in either case.
BELIEF_SUM_RTOL = 1e-6


def as_belief(
    belief: ArrayLike, n: int | None = None, *, name: str = "belief", normalise: bool = True
) -> NDArray[np.float64]:
    """Validate a belief and return it as a normalised ``float64`` copy.

    Parameters
    ----------
    belief : array_like, shape (n,)
        Non-negative, finite weights with a positive sum.
    n : int, optional
        Required length (number of poses).
    name : str
        Name used in error messages.
    normalise : bool
        If True (default) any positive sum is accepted and the weights are divided by it. If
        False the sum must already be 1 within :data:`BELIEF_SUM_RTOL`.

    Returns
    -------
    ndarray, shape (n,), float64
        The belief, summing to 1.

    Raises
    ------
    ValueError
        On a wrong dimension or length, an empty array, NaN/inf, negative entries, a zero sum, or
        (``normalise=False``) a sum different from 1.
    """
    arr = np.asarray(belief)
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=True)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D (n,), got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} has length {arr.shape[0]}, expected {n}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if np.any(arr < 0):
        raise ValueError(f"{name} contains negative weights")
    total = float(arr.sum())
    if not total > 0.0:
        raise ValueError(f"{name} sums to 0; a belief needs positive total weight")
    if not normalise and abs(total - 1.0) > BELIEF_SUM_RTOL:
        raise ValueError(f"{name} sums to {total!r}, expected 1 (normalise=False)")
    arr /= total
    return arr


def uniform(n: int) -> NDArray[np.float64]:
    """Uniform belief over ``n`` poses.

    Parameters
    ----------
    n : int
        Number of poses, >= 1.

    Returns
    -------
    ndarray, shape (n,), float64
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    return np.full(int(n), 1.0 / int(n))


def _as_likelihood(likelihood: ArrayLike, name: str = "likelihood") -> NDArray[np.float64]:
    arr = np.asarray(likelihood)
    if arr.dtype == np.bool_:
        arr = arr.astype(np.float64)
    if not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if np.any(arr < 0):
        raise ValueError(f"{name} contains negative values")
    return arr


@dataclass(frozen=True)
class BayesResult:
    """Result of one Bayes update.

    Attributes
    ----------
    posterior : ndarray, shape (n,), float64
        Updated belief, sums to 1. Equal to the prior when ``degenerate``.
    degenerate : bool
        True when every prior-weighted likelihood is 0 (the observation is impossible under the
        model); the posterior is then the prior, unchanged.
    log_evidence : float
        ``log(sum_j prior[j] * likelihood[j])``, the log of the normaliser (natural log, in the
        units of the unnormalised likelihood); ``-inf`` when ``degenerate``.
    """

    posterior: NDArray[np.float64]
    degenerate: bool
    log_evidence: float


def bayes_update(prior: ArrayLike, likelihood: ArrayLike) -> BayesResult:
    """Bayes' rule on a finite pose sample: ``posterior ∝ likelihood * prior``.

    Parameters
    ----------
    prior : array_like, shape (n,)
        Prior belief (non-negative, finite, positive sum; renormalised).
    likelihood : array_like, shape (n,)
        Non-negative, finite, unnormalised observation likelihood per pose.

    Returns
    -------
    BayesResult
        Posterior, degenerate flag and log evidence (see the module docstring for the
        degenerate convention).

    Raises
    ------
    ValueError
        On NaN/inf or negative entries, a zero-sum prior, or shapes that differ.
    """
    p = as_belief(prior, name="prior")
    lik = _as_likelihood(likelihood)
    if lik.shape != p.shape:
        raise ValueError(f"likelihood shape {lik.shape} does not match prior shape {p.shape}")
    joint = p * lik
    evidence = float(joint.sum())
    if evidence <= 0.0:
        return BayesResult(posterior=p, degenerate=True, log_evidence=-math.inf)
    return BayesResult(
        posterior=joint / evidence, degenerate=False, log_evidence=math.log(evidence)
    )


@dataclass(frozen=True)
class BayesRowsResult:
    """Result of :func:`bayes_update_rows` (one update per row of observations).

    Attributes
    ----------
    posterior : ndarray, shape (m, n), float64
        Row ``i`` is the posterior after observation ``i``; rows sum to 1.
    degenerate : ndarray, shape (m,), bool
        Rows whose prior-weighted likelihood is all zero (posterior = prior).
    log_evidence : ndarray, shape (m,), float64
        Log normaliser per row, ``-inf`` for degenerate rows.
    """

    posterior: NDArray[np.float64]
    degenerate: NDArray[np.bool_]
    log_evidence: NDArray[np.float64]


def bayes_update_rows(prior: ArrayLike, likelihood_rows: ArrayLike) -> BayesRowsResult:
    """Vectorised :func:`bayes_update` for ``m`` independent observations.

    Parameters
    ----------
    prior : array_like, shape (n,)
        Prior belief shared by all rows.
    likelihood_rows : array_like, shape (m, n)
        ``likelihood_rows[i, j]`` = likelihood of observation ``i`` under pose ``j``. For a
        similarity matrix ``S`` of one sensor configuration (``S[k, j] = omega(O_hat(p_j),
        O_hat(p_k))``) row ``k`` is the update after the observation predicted for pose ``k``.

    Returns
    -------
    BayesRowsResult

    Raises
    ------
    ValueError
        On NaN/inf or negative entries, a zero-sum prior or a shape mismatch.
    """
    p = as_belief(prior, name="prior")
    lik = _as_likelihood(likelihood_rows, name="likelihood_rows")
    if lik.ndim != 2 or lik.shape[1] != p.shape[0]:
        raise ValueError(f"likelihood_rows must have shape (m, {p.shape[0]}), got {lik.shape}")
    joint = lik * p[None, :]
    evidence = joint.sum(axis=1)
    degenerate = evidence <= 0.0
    safe = np.where(degenerate, 1.0, evidence)
    post = joint / safe[:, None]
    post[degenerate] = p
    with np.errstate(divide="ignore"):
        log_ev = np.where(degenerate, -np.inf, np.log(safe))
    return BayesRowsResult(posterior=post, degenerate=degenerate, log_evidence=log_ev)


def _as_log_likelihood(log_likelihood: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(log_likelihood)
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} contains NaN")
    if np.any(arr == np.inf):
        raise ValueError(f"{name} contains +inf (a likelihood is finite)")
    return arr


def _log_normalise(
    log_prior: NDArray[np.float64], log_lik: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
    """Posterior rows, degenerate flags and log evidence of ``log_lik`` (..., n) by log-sum-exp."""
    joint = log_lik + log_prior
    mx = joint.max(axis=-1, keepdims=True)
    degenerate = mx[..., 0] == -np.inf
    shifted = np.exp(joint - np.where(np.isfinite(mx), mx, 0.0))
    total = shifted.sum(axis=-1, keepdims=True)
    safe = np.where(total > 0.0, total, 1.0)
    post = shifted / safe
    with np.errstate(divide="ignore"):
        log_ev = np.where(degenerate, -np.inf, mx[..., 0] + np.log(safe[..., 0]))
    return post, degenerate, log_ev


def bayes_update_log(prior: ArrayLike, log_likelihood: ArrayLike) -> BayesResult:
    """Bayes' rule with a log-likelihood, normalised in log space (log-sum-exp).

    Parameters
    ----------
    prior : array_like, shape (n,)
        Prior belief (non-negative, finite, positive sum; renormalised).
    log_likelihood : array_like, shape (n,)
        Natural log of the unnormalised likelihood per pose; ``-inf`` = likelihood 0, NaN and
        ``+inf`` are rejected. Any constant offset cancels.

    Returns
    -------
    BayesResult
        Equal to ``bayes_update(prior, exp(log_likelihood))`` whenever that does not underflow;
        degenerate (posterior = prior) only when every pose with prior weight has
        ``log_likelihood = -inf``. ``log_evidence`` is in the units of ``exp(log_likelihood)``.

    Raises
    ------
    ValueError
        On NaN or +inf entries, a bad prior, or shapes that differ.
    """
    p = as_belief(prior, name="prior")
    ll = _as_log_likelihood(log_likelihood, "log_likelihood")
    if ll.shape != p.shape:
        raise ValueError(f"log_likelihood shape {ll.shape} does not match prior shape {p.shape}")
    with np.errstate(divide="ignore"):
        log_p = np.log(p)
    post, deg, log_ev = _log_normalise(log_p, ll)
    if bool(deg):
        return BayesResult(posterior=p, degenerate=True, log_evidence=-math.inf)
    return BayesResult(posterior=post, degenerate=False, log_evidence=float(log_ev))


def bayes_update_rows_log(prior: ArrayLike, log_likelihood_rows: ArrayLike) -> BayesRowsResult:
    """Vectorised :func:`bayes_update_log` for ``m`` independent observations.

    Parameters
    ----------
    prior : array_like, shape (n,)
    log_likelihood_rows : array_like, shape (m, n)
        Row ``i``: natural-log likelihood of observation ``i`` under every pose, e.g.
        ``sim.log_matrix(observations, predicted)``.

    Returns
    -------
    BayesRowsResult
    """
    p = as_belief(prior, name="prior")
    ll = _as_log_likelihood(log_likelihood_rows, "log_likelihood_rows")
    if ll.ndim != 2 or ll.shape[1] != p.shape[0]:
        raise ValueError(f"log_likelihood_rows must have shape (m, {p.shape[0]}), got {ll.shape}")
    with np.errstate(divide="ignore"):
        log_p = np.log(p)
    post, deg, log_ev = _log_normalise(log_p[None, :], ll)
    post[deg] = p
    return BayesRowsResult(posterior=post, degenerate=deg, log_evidence=log_ev)


def scaled_likelihood(
    log_likelihood_rows: ArrayLike, prior: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Linear likelihood rows from log rows, each scaled so its maximum over the supported
    poses is 1.

    Bayes' rule (and so the VOA and every chosen grasp) is unchanged by a positive factor per
    observation, so these rows can replace ``exp(log_likelihood_rows)``, which may underflow to
    all zeros. Entries far below a row's maximum (more than ~745 in log units) still round to
    0: they carry no weight next to the maximum anyway.

    Parameters
    ----------
    log_likelihood_rows : array_like, shape (..., n)
        Natural-log likelihoods, ``-inf`` allowed.
    prior : array_like, shape (n,), optional
        The belief the rows will update. Given, the maximum is taken over the poses with
        positive weight only and the zero-weight poses are set to 0 (they carry no posterior
        weight; a row that peaks at one of them would otherwise round every supported entry to
        0, see the module notes). None: every pose counts (exact for a prior with full support).

    Returns
    -------
    ndarray, same shape, float64 in [0, 1]
        Rows whose (supported) entries are all ``-inf`` are all 0 (a degenerate update).
    """
    ll = _as_log_likelihood(log_likelihood_rows, "log_likelihood_rows")
    if ll.ndim == 0 or ll.shape[-1] == 0:
        raise ValueError(f"log_likelihood_rows must have a non-empty last axis, got {ll.shape}")
    if prior is not None:
        p = as_belief(prior, ll.shape[-1], name="prior")
        ll = np.where(p > 0, ll, -np.inf)
    mx = ll.max(axis=-1, keepdims=True)
    return np.exp(ll - np.where(np.isfinite(mx), mx, 0.0))


def scaled_joint(prior: ArrayLike, log_likelihood_rows: ArrayLike) -> NDArray[np.float64]:
    """Unnormalised posterior rows ``exp(L + log beta - max_{j: beta(j) > 0}(L + log beta))``.

    The module's exact log-space rule: row ``k`` divided by its sum is
    ``softmax_j(L[k, j] + log beta(j))``, the posterior after observation ``k``, computed without
    underflow of the supported poses whatever the scale of ``L``. Use it in place of
    ``likelihood * beta`` in a matrix product, e.g. ``scaled_joint(beta, L) @ [Gamma | 1]`` is
    ``[expected scores | evidence]`` up to a positive factor per row.

    Parameters
    ----------
    prior : array_like, shape (n,)
        Belief ``beta`` (non-negative, positive sum; renormalised).
    log_likelihood_rows : array_like, shape (..., n)
        ``L``: natural-log likelihoods, ``-inf`` allowed (NaN and ``+inf`` rejected).

    Returns
    -------
    ndarray, same shape as ``log_likelihood_rows``, float64 in [0, 1]
        Each row's maximum is 1; entries of zero-weight poses are 0; a row whose supported
        entries are all ``-inf`` is all 0 (degenerate: the caller keeps the prior).

    Raises
    ------
    ValueError
        On a bad prior, NaN/+inf, or a last axis that is not ``n`` long.
    """
    p = as_belief(prior, name="prior")
    ll = _as_log_likelihood(log_likelihood_rows, "log_likelihood_rows")
    if ll.ndim == 0 or ll.shape[-1] != p.shape[0]:
        raise ValueError(
            f"log_likelihood_rows must have a last axis of {p.shape[0]} poses, got {ll.shape}"
        )
    with np.errstate(divide="ignore"):
        joint = ll + np.log(p)  # -inf at zero-weight poses: out of the maximum below
    mx = joint.max(axis=-1, keepdims=True)
    out: NDArray[np.float64] = np.exp(joint - np.where(np.isfinite(mx), mx, 0.0))
    return out
