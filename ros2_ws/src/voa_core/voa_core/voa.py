"""Value of Assistance (VOA) for grasping: the paper's Eq. "voasimple", its general form,
Algorithm 2 (a literal transcription for tests) and the choice of assistance.

Conventions (shared by every function here)
-------------------------------------------
``grasp_scores`` ``Gamma`` is ``(P, G)`` float in [0, 1]: ``Gamma[p, g]`` = probability that grasp
``g`` succeeds at pose ``p``. A similarity matrix ``S`` of one sensor configuration ``x`` is
``(P, P)`` with ``S[k, j] = omega(O_hat(p_j, x), O_hat(p_k, x))``: row ``k`` is the observation the
helper predicts when the true pose is ``p_k``, column ``j`` the hypothesis ``p_j``. Entries must be
finite and ``>= 0`` (they are likelihoods up to a constant per row; values above 1 are accepted).

* Posterior after the observation predicted for true pose ``k``:
  ``beta_k(j) ∝ S[k, j] * beta_actor(j)``. A row whose prior-weighted likelihood is all zero is
  *degenerate*: the actor keeps its prior (as :func:`voa_core.belief.bayes_update` does) and so
  chooses the no-help grasp.
* Maximal grasp: the lowest index ``g`` with ``E[g] >= max(E) - TIE_ATOL`` where ``E`` is the
  expected grasp score under the (normalised) belief. The absolute tolerance :data:`TIE_ATOL`
  makes the choice independent of floating-point summation order (matrix products and the
  reference loops round differently); exact ties pick the lowest index.
* VOA (Eq. voasimple, deterministic predicted observation)::

      VOA_x = sum_k beta_h(k) * (Gamma[k, g_k] - Gamma[k, g0])

  with ``g0`` the maximal grasp of the actor's prior and ``g_k`` that of the posterior for row
  ``k``. The helper and the actor share the belief unless ``actor_belief`` is given (Algorithm 2
  takes both). VOA can be negative when the similarity is not a Bayesian-consistent model (e.g.
  a non-transitive margin rule); it is reported, never clipped.

Implementation: ``E_unnormalised = S @ [beta_a * Gamma | beta_a]`` is one matrix product per
configuration (the last column is the row evidence), so no ``(P, P)`` posterior is formed. Cost
``O(|X| |P|^2 |G|)``, memory ``O(chunk * |P| * (|P| + |G|))``.
"""

from __future__ import annotations

import math
import mmap
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core.belief import _as_likelihood, as_belief, scaled_joint

__all__ = [
    "DEFAULT_MAX_CHUNK_BYTES",
    "TIE_ATOL",
    "GeneralVoaResult",
    "VoaDetails",
    "best_grasp",
    "choose_assistance",
    "max_voa_configuration",
    "chosen_grasps",
    "value_of_assistance",
    "value_of_assistance_general",
    "voa_all",
    "voa_details",
    "voa_reference_loop",
]

#: Absolute tolerance (in grasp-score units, i.e. probability) for ties between expected grasp
#: scores; the lowest index among grasps within TIE_ATOL of the maximum is chosen.
TIE_ATOL = 1e-12

#: Default working-memory budget of :func:`voa_all` for one chunk of configurations, bytes.
DEFAULT_MAX_CHUNK_BYTES = 128 * 2**20


def _as_scores(grasp_scores: ArrayLike, n_poses: int | None = None) -> NDArray[np.float64]:
    g = np.asarray(grasp_scores)
    if g.dtype == np.bool_ or not np.issubdtype(g.dtype, np.number):
        raise ValueError(f"grasp_scores must be numeric, got dtype {g.dtype}")
    g = g.astype(np.float64, copy=False)
    if g.ndim != 2 or g.shape[0] == 0 or g.shape[1] == 0:
        raise ValueError(f"grasp_scores must be a non-empty (P, G) matrix, got shape {g.shape}")
    if n_poses is not None and g.shape[0] != n_poses:
        raise ValueError(f"grasp_scores has {g.shape[0]} rows (poses), expected {n_poses}")
    if not np.all(np.isfinite(g)):
        raise ValueError("grasp_scores contains NaN or inf")
    if np.any(g < 0) or np.any(g > 1):
        raise ValueError("grasp_scores must lie in [0, 1] (success probabilities)")
    return g


def _check_similarity(s: NDArray[Any], n: int, name: str = "S") -> NDArray[np.float64]:
    if s.dtype == np.bool_:
        s = s.astype(np.float64)
    if not np.issubdtype(s.dtype, np.number):
        raise ValueError(f"{name} must be numeric, got dtype {s.dtype}")
    if s.shape[-2:] != (n, n):
        raise ValueError(f"{name} must be ({n}, {n}) per configuration, got shape {s.shape}")
    s64 = s.astype(np.float64, copy=False)
    if s64.size:
        # Two reductions without temporaries: NaN propagates through min/max, inf shows up.
        lo, hi = float(s64.min()), float(s64.max())
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"{name} contains NaN or inf")
        if lo < 0:
            raise ValueError(f"{name} contains negative similarities")
    return s64


def _argmax_tol(e: NDArray[np.float64], scale: NDArray[np.float64] | float) -> NDArray[np.intp]:
    """Lowest index within ``TIE_ATOL * scale`` of the row maximum, along the last axis."""
    mx = e.max(axis=-1, keepdims=True)
    sc = np.asarray(scale, dtype=np.float64)
    thr = mx - TIE_ATOL * (sc[..., None] if sc.ndim else sc)
    return np.argmax(e >= thr, axis=-1)


def best_grasp(belief: ArrayLike, grasp_scores: ArrayLike) -> tuple[int, float]:
    """Maximal grasp of a belief (Definition "expected grasp score").

    Parameters
    ----------
    belief : array_like, shape (P,)
        Pose belief (non-negative, positive sum; renormalised).
    grasp_scores : array_like, shape (P, G)
        Success probabilities in [0, 1].

    Returns
    -------
    index : int
        ``argmax_g sum_p belief[p] * Gamma[p, g]``; the lowest index among grasps within
        :data:`TIE_ATOL` of the maximum.
    expected_score : float
        Expected success probability of that grasp under the belief.

    Raises
    ------
    ValueError
        On shape mismatches, NaN/inf, negative weights or scores outside [0, 1].
    """
    gamma = _as_scores(grasp_scores)
    b = as_belief(belief, gamma.shape[0])
    e = b @ gamma
    g = int(_argmax_tol(e[None, :], 1.0)[0])
    return g, float(e[g])


def _prepare(
    belief: ArrayLike, grasp_scores: ArrayLike, actor_belief: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int]:
    """Checked ``(Gamma, beta_h, beta_a, g0)``: ``g0`` the actor's grasp without an
    observation."""
    gamma = _as_scores(grasp_scores)
    n = gamma.shape[0]
    beta_h = as_belief(belief, n, name="belief")
    beta_a = beta_h if actor_belief is None else as_belief(actor_belief, n, name="actor_belief")
    e0 = beta_a @ gamma
    g0 = int(_argmax_tol(e0[None, :], 1.0)[0])
    return gamma, beta_h, beta_a, g0


def _scaled_products(
    s: NDArray[np.float64], beta: NDArray[np.float64], gamma: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``[expected scores | evidence]`` after each observation, up to a positive factor per row:
    ``(s * beta) / max_j (s * beta) @ [Gamma | 1]``, the same up to that factor as
    ``s @ [beta*Gamma | beta]``.

    Dividing each row of the joint ``s * beta`` by its maximum before the product changes neither
    the posterior nor the chosen grasp, but tiny likelihoods or prior weights (e.g. 5e-324, found
    by hypothesis) no longer underflow ``beta * Gamma`` or ``s @ (beta * Gamma)`` to zero while the
    evidence stays positive, which made the expected scores tie at 0 and chose a wrong grasp.
    ``s``: (..., P, P), ``beta``: (P,), ``gamma``: (P, G); returns (..., P, G + 1)."""
    joint = s * beta
    top = np.max(joint, axis=-1, keepdims=True)
    joint /= np.where(top > 0.0, top, 1.0)
    gamma1 = np.empty((gamma.shape[0], gamma.shape[1] + 1))
    gamma1[:, :-1] = gamma
    gamma1[:, -1] = 1.0
    lead = joint.shape[:-1]
    out: NDArray[np.float64] = (joint.reshape(-1, joint.shape[-1]) @ gamma1).reshape(*lead, -1)
    return out


def _chosen_from_products(
    prod: NDArray[np.float64], g0: int
) -> tuple[NDArray[np.intp], NDArray[np.bool_], NDArray[np.float64]]:
    """From ``prod = S @ [beta*Gamma | beta]`` (..., P, G+1): chosen grasp, degenerate, evidence."""
    e = prod[..., :-1]
    evidence = prod[..., -1]
    degenerate = evidence <= 0.0
    g = _argmax_tol(e, evidence)
    g = np.where(degenerate, g0, g)
    return g, degenerate, evidence


def _voa_from_chosen(
    gamma: NDArray[np.float64], beta_h: NDArray[np.float64], g: NDArray[np.intp], g0: int
) -> NDArray[np.float64]:
    rows = np.arange(gamma.shape[0])
    picked = gamma[rows, g]  # (..., P)
    out: NDArray[np.float64] = picked @ beta_h - float(beta_h @ gamma[:, g0])
    return out


def chosen_grasps(
    belief: ArrayLike, grasp_scores: ArrayLike, S: ArrayLike
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """The actor's grasp after each row's observation (degenerate rows keep the prior's grasp).

    Useful also for evaluation: with ``S[k, j] = omega(O_hat(p_j), O_real(p_k))`` (the real
    reading for true pose ``k`` against the predictions) this gives ``g_f`` per true pose.

    Parameters
    ----------
    belief : array_like, shape (P,)
        The actor's prior belief.
    grasp_scores : array_like, shape (P, G)
    S : array_like, shape (M, P)
        ``S[k, j]`` = likelihood of observation ``k`` under hypothesis ``j`` (``M`` observations,
        usually ``M = P``).

    Returns
    -------
    grasp : ndarray, shape (M,), int64
    degenerate : ndarray, shape (M,), bool
    """
    gamma = _as_scores(grasp_scores)
    beta = as_belief(belief, gamma.shape[0])
    s = np.asarray(S)
    if s.ndim != 2 or s.shape[1] != gamma.shape[0]:
        raise ValueError(f"S must have shape (M, {gamma.shape[0]}), got {s.shape}")
    s64 = _as_likelihood(s, name="S")
    e0 = beta @ gamma
    g0 = int(_argmax_tol(e0[None, :], 1.0)[0])
    g, deg, _ = _chosen_from_products(_scaled_products(s64, beta, gamma), g0)
    return g.astype(np.int64), deg


@dataclass(frozen=True)
class VoaDetails:
    """Everything :func:`voa_details` computes for one sensor configuration.

    Attributes
    ----------
    voa : float
        ``expected_with_help - expected_without_help`` (Eq. voasimple).
    no_help_grasp : int
        ``g0``, the maximal grasp of the actor's prior.
    chosen_grasp : ndarray, shape (P,), int64
        ``g_k``: the actor's grasp after the observation predicted for true pose ``k``.
    degenerate : ndarray, shape (P,), bool
        Rows whose update was degenerate (prior kept, ``g_k = g0``).
    expected_without_help : float
        ``sum_k beta_h(k) Gamma[k, g0]``.
    expected_with_help : float
        ``sum_k beta_h(k) Gamma[k, g_k]``.
    score_with_help : ndarray, shape (P,), float64
        ``Gamma[k, g_k]``, success probability at the true pose ``k``.
    posterior_confidence : ndarray, shape (P,), float64
        Maximal *expected* score under the updated belief of row ``k`` (the actor's confidence;
        the quantity the authors' tables reported as gamma*(beta')).
    """

    voa: float
    no_help_grasp: int
    chosen_grasp: NDArray[np.int64]
    degenerate: NDArray[np.bool_]
    expected_without_help: float
    expected_with_help: float
    score_with_help: NDArray[np.float64]
    posterior_confidence: NDArray[np.float64]


def voa_details(
    belief: ArrayLike,
    grasp_scores: ArrayLike,
    S: ArrayLike,
    *,
    actor_belief: ArrayLike | None = None,
) -> VoaDetails:
    """VOA of one configuration with the per-pose choices behind it.

    Parameters
    ----------
    belief : array_like, shape (P,)
        Helper belief over the true pose (also the actor's unless ``actor_belief`` is given).
    grasp_scores : array_like, shape (P, G)
    S : array_like, shape (P, P)
        Similarity matrix of the configuration (module conventions).
    actor_belief : array_like, shape (P,), optional
        The actor's prior, if different from the helper's.

    Returns
    -------
    VoaDetails
    """
    gamma, beta_h, beta_a, g0 = _prepare(belief, grasp_scores, actor_belief)
    s = _check_similarity(np.asarray(S), gamma.shape[0])
    if s.ndim != 2:
        raise ValueError(f"S must be 2-D (P, P), got shape {s.shape}")
    prod = _scaled_products(s, beta_a, gamma)
    g, deg, evidence = _chosen_from_products(prod, g0)
    rows = np.arange(gamma.shape[0])
    score = gamma[rows, g]
    without = float(beta_h @ gamma[:, g0])
    with_help = float(score @ beta_h)
    safe = np.where(deg, 1.0, evidence)
    conf = np.where(deg, float(beta_a @ gamma[:, g0]), prod[rows, g] / safe)
    return VoaDetails(
        voa=with_help - without,
        no_help_grasp=g0,
        chosen_grasp=g.astype(np.int64),
        degenerate=deg,
        expected_without_help=without,
        expected_with_help=with_help,
        score_with_help=score,
        posterior_confidence=conf,
    )


def value_of_assistance(
    belief: ArrayLike,
    grasp_scores: ArrayLike,
    S: ArrayLike,
    *,
    actor_belief: ArrayLike | None = None,
) -> float:
    """VOA of one sensor configuration, the paper's Eq. voasimple.

    Deterministic predicted observation, shared belief (unless ``actor_belief`` is given),
    degenerate updates keep the prior.

    Parameters
    ----------
    belief : array_like, shape (P,)
        Pose belief (helper's, and actor's by default).
    grasp_scores : array_like, shape (P, G)
        Success probabilities in [0, 1].
    S : array_like, shape (P, P)
        ``S[k, j] = omega(O_hat(p_j), O_hat(p_k))``, finite, >= 0.
    actor_belief : array_like, shape (P,), optional
        The actor's prior belief if it differs from the helper's.

    Returns
    -------
    float
        Expected gain in success probability (may be negative, see module notes).

    Raises
    ------
    ValueError
        On shape mismatches, NaN/inf, negative weights or similarities.
    """
    return voa_details(belief, grasp_scores, S, actor_belief=actor_belief).voa


def _find_readonly_mmap(arr: NDArray[Any]) -> mmap.mmap | None:
    """The read-only ``mmap`` behind a numpy memmap (or a view of one), else None."""
    a: Any = arr
    while a is not None:
        mm = getattr(a, "_mmap", None)
        if isinstance(mm, mmap.mmap):
            return mm if getattr(a, "mode", None) == "r" else None
        a = getattr(a, "base", None)
    return None


def _release_mapped_pages(block: NDArray[Any]) -> None:
    """Drop the pages of a processed chunk of a read-only memmap from this process (madvise).

    The file stays in the page cache (no re-read cost if needed again), but the pages stop
    counting towards the resident set size, so streaming a multi-GB memmap keeps RSS bounded.
    Best effort: silently does nothing where madvise is unavailable.
    """
    mm = _find_readonly_mmap(block)
    if mm is None or not hasattr(mm, "madvise") or not block.flags.c_contiguous:
        return
    try:
        base = np.frombuffer(mm, dtype=np.uint8).ctypes.data
        start = block.ctypes.data - base
        end = start + block.nbytes
        page = mmap.PAGESIZE
        lo = (start // page) * page
        hi = min(len(mm), -(-end // page) * page)
        if 0 <= lo < hi:
            mm.madvise(mmap.MADV_DONTNEED, lo, hi - lo)
    except (ValueError, OSError, AttributeError):
        return


def _iter_chunks(S_stack: Any, n: int, chunk: int) -> Iterator[NDArray[Any]]:
    if isinstance(S_stack, np.ndarray):  # includes np.memmap
        if S_stack.ndim != 3:
            raise ValueError(f"S_stack must be (X, {n}, {n}), got shape {S_stack.shape}")
        for start in range(0, S_stack.shape[0], chunk):
            block = S_stack[start : start + chunk]
            yield block
            _release_mapped_pages(block)
        return
    if not isinstance(S_stack, Iterable):
        raise ValueError("S_stack must be an (X, P, P) array or an iterable of (P, P) matrices")
    buf: list[NDArray[Any]] = []
    for i, mat in enumerate(S_stack):
        a = np.asarray(mat)
        if a.shape != (n, n):
            raise ValueError(f"matrix {i} of S_stack must be 2-D ({n}, {n}), got {a.shape}")
        buf.append(a)
        if len(buf) >= chunk:
            yield np.stack(buf) if chunk > 1 else buf[0][None]
            buf = []
    if buf:
        yield np.stack(buf)


def voa_all(
    belief: ArrayLike,
    grasp_scores: ArrayLike,
    S_stack: Any,
    *,
    actor_belief: ArrayLike | None = None,
    max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES,
) -> NDArray[np.float64]:
    """VOA of many sensor configurations, chunked so memory stays bounded.

    Parameters
    ----------
    belief : array_like, shape (P,)
    grasp_scores : array_like, shape (P, G)
    S_stack : ndarray (X, P, P), numpy.memmap, or iterable of (P, P) array_like
        Similarity matrices, one per configuration. An ``ndarray``/``memmap`` is sliced in
        chunks of configurations; an iterable (e.g. a generator) is consumed lazily, so only one
        chunk is in memory at once. Any float or bool dtype (converted to float64 per chunk).
    actor_belief : array_like, shape (P,), optional
        The actor's prior if it differs from the helper's.
    max_chunk_bytes : int
        Working-memory budget per chunk in bytes (float64 copy of the chunk); at least one
        configuration is processed at a time whatever the budget.

    Returns
    -------
    ndarray, shape (X,), float64
        Equal (to rounding) to :func:`value_of_assistance` per configuration.

    Raises
    ------
    ValueError
        On bad shapes (any matrix not (P, P)), NaN/inf or negative entries.
    """
    gamma, beta_h, beta_a, g0 = _prepare(belief, grasp_scores, actor_belief)
    n = gamma.shape[0]
    if max_chunk_bytes <= 0:
        raise ValueError("max_chunk_bytes must be positive")
    per_cfg = 8 * n * (2 * n + 2 * (gamma.shape[1] + 1))  # the chunk, its joint, products
    chunk = max(1, int(max_chunk_bytes // per_cfg))
    out: list[NDArray[np.float64]] = []
    for block in _iter_chunks(S_stack, n, chunk):
        s = _check_similarity(block, n, name="S_stack")
        # One GEMM for the whole chunk: (c * P, P) @ (P, G + 1), on row-scaled joints.
        prod = _scaled_products(s, beta_a, gamma)
        g, _, _ = _chosen_from_products(prod, g0)
        out.append(_voa_from_chosen(gamma, beta_h, g, g0))
        del s, prod, block  # free this chunk before the next one is read
    if not out:
        return np.zeros(0)
    return np.concatenate(out)


def voa_reference_loop(
    belief: ArrayLike,
    grasp_scores: ArrayLike,
    S_stack: ArrayLike,
    *,
    actor_belief: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Literal pure-Python transcription of the paper's Algorithm 2 (ComputeVOA per config).

    For tests and benchmarks only (slow: Python loops over configurations, poses, hypotheses and
    grasps). Algorithm 2 with the deterministic predicted observation ``O_hat(p, x)``, its
    similarity row ``S[k, :]`` as the likelihood of Eq. (belief update), and the score taken at
    the true pose as in Eq. voasimple; the "Mean" over sampled poses is the helper-belief
    weighted mean. Ties and degenerate updates follow the module conventions.

    Parameters
    ----------
    belief : array_like, shape (P,)
        Helper belief (and actor's unless ``actor_belief`` is given).
    grasp_scores : array_like, shape (P, G)
    S_stack : array_like, shape (X, P, P) or (P, P)
    actor_belief : array_like, shape (P,), optional

    Returns
    -------
    ndarray, shape (X,), float64
    """
    gamma_arr, beta_h_arr, beta_a_arr, _ = _prepare(belief, grasp_scores, actor_belief)
    s_arr = np.asarray(S_stack)
    if s_arr.ndim == 2:
        s_arr = s_arr[None]
    s_arr = _check_similarity(s_arr, gamma_arr.shape[0], name="S_stack")
    if s_arr.ndim != 3:
        raise ValueError(f"S_stack must be (X, P, P), got {s_arr.shape}")
    gamma = gamma_arr.tolist()
    beta_h = beta_h_arr.tolist()
    beta_a = beta_a_arr.tolist()
    n_p = len(gamma)
    n_g = len(gamma[0])

    def grasp_argmax(b: list[float]) -> int:
        best, q_max = 0, -math.inf
        qs = []
        for g in range(n_g):
            q = 0.0
            for p in range(n_p):
                q += b[p] * gamma[p][g]
            qs.append(q)
            if q > q_max:
                q_max = q
        for g in range(n_g):  # lowest index within TIE_ATOL of the maximum
            if qs[g] >= q_max - TIE_ATOL:
                best = g
                break
        return best

    def update_belief(b: list[float], lik: list[float]) -> list[float]:
        q = 0.0
        for p in range(n_p):
            q += b[p] * lik[p]
        if q <= 0.0:
            return list(b)  # degenerate: keep the prior
        return [lik[p] * b[p] / q for p in range(n_p)]

    g_no_help = grasp_argmax(beta_a)
    mean_no_help = 0.0
    for p in range(n_p):
        mean_no_help += beta_h[p] * gamma[p][g_no_help]
    result = []
    for s_x in s_arr.tolist():
        total = 0.0
        for k in range(n_p):  # true pose p_k, predicted observation O_hat(p_k, x)
            posterior = update_belief(beta_a, s_x[k])
            g_help = grasp_argmax(posterior)
            total += beta_h[k] * gamma[k][g_help]
        result.append(total - mean_no_help)
    return np.asarray(result, dtype=np.float64)


@dataclass(frozen=True)
class GeneralVoaResult:
    """Monte Carlo estimate of the general VOA.

    Attributes
    ----------
    voa : float
        Estimate of ``E_{p~beta_h} E_{o~P_h(.|p)} [Gamma[p, g(o)]] - E_{p~beta_h} Gamma[p, g0]``.
    stderr : float
        Standard error of the estimate (stratified over poses); NaN with ``n_samples = 1``
        (one sample per pose gives no variance estimate).
    n_samples : int
        Observations drawn per pose with positive helper weight.
    degenerate_fraction : float
        Helper-weighted fraction of sampled observations whose actor update was degenerate.
    """

    voa: float
    stderr: float
    n_samples: int
    degenerate_fraction: float


def value_of_assistance_general(
    helper_belief: ArrayLike,
    actor_belief: ArrayLike,
    grasp_scores: ArrayLike,
    sample_observation: Callable[[NDArray[np.int64], np.random.Generator], Any],
    actor_likelihood: Callable[[Any], ArrayLike],
    n_samples: int = 64,
    seed: int | np.random.Generator | None = None,
    *,
    max_batch: int = 4096,
    log_likelihood: bool = False,
) -> GeneralVoaResult:
    """General VOA (paper's Definition of VOA): different beliefs, stochastic observations.

    ``VOA = E_{p ~ beta_h}[ E_{o ~ P_h(.|p, x)}[ Gamma(g_max(tau_a(beta_a, o)), p) ]
    - Gamma(g_max(beta_a), p) ]``. The outer expectation is exact (a sum over poses with
    positive helper weight); the inner one is Monte Carlo with ``n_samples`` observations per
    pose drawn from the helper's model (stratified sampling).

    Parameters
    ----------
    helper_belief : array_like, shape (P,)
    actor_belief : array_like, shape (P,)
    grasp_scores : array_like, shape (P, G)
    sample_observation : callable ``(true_pose_idx (m,) int64, rng) -> observations``
        Draws one observation per entry from the helper's model ``P_h(o | p, x)``; returns an
        array-like whose first axis has length ``m`` (e.g. ``(m, 360)`` lidar scans).
    actor_likelihood : callable ``(observations) -> (m, P)``
        The actor's (unnormalised) likelihood ``P_a(o_i | p_j, x)``, finite and >= 0, e.g.
        ``lambda o: sim.matrix(o, predicted)``; with ``log_likelihood=True`` its natural log
        (``-inf`` allowed), e.g. ``lambda o: sim.log_matrix(o, predicted)``.
    n_samples : int
        Observations per pose, >= 1.
    seed : int or numpy.random.Generator, optional
        Seeds the generator passed to ``sample_observation``.
    max_batch : int
        Maximum number of observations sampled and scored per call (bounds memory).
    log_likelihood : bool
        ``actor_likelihood`` returns log-likelihoods ``L``; the posterior rows are
        ``softmax_j(L[i, j] + log beta_a(j))``, shifted by the row maximum over the poses with
        ``beta_a(j) > 0`` only (:func:`voa_core.belief.scaled_joint`), so likelihoods that would
        underflow in linear space (tau3 with a small sigma) still update the belief, also when
        a row peaks at a pose the actor has ruled out.

    Returns
    -------
    GeneralVoaResult

    Raises
    ------
    ValueError
        On bad beliefs/scores, a callable returning the wrong shape, NaN/inf or negative
        likelihoods.
    """
    gamma = _as_scores(grasp_scores)
    n = gamma.shape[0]
    beta_h = as_belief(helper_belief, n, name="helper_belief")
    beta_a = as_belief(actor_belief, n, name="actor_belief")
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)):
        raise ValueError(f"n_samples must be a positive integer, got {n_samples!r}")
    if n_samples < 1 or max_batch < 1:
        raise ValueError("n_samples and max_batch must be >= 1")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    e0 = beta_a @ gamma
    g0 = int(_argmax_tol(e0[None, :], 1.0)[0])
    # Log path: the rows are already joint (likelihood x prior) weights, so no prior factor.
    m_joint = np.column_stack([gamma, np.ones(n)])
    poses = np.flatnonzero(beta_h > 0).astype(np.int64)
    true_idx = np.repeat(poses, int(n_samples))
    gains = np.empty(true_idx.shape[0])
    degs = np.empty(true_idx.shape[0])
    for start in range(0, true_idx.shape[0], int(max_batch)):
        idx = true_idx[start : start + int(max_batch)]
        obs = sample_observation(idx, rng)
        if len(obs) != idx.shape[0]:
            raise ValueError(
                f"sample_observation returned {len(obs)} observations for {idx.shape[0]} poses"
            )
        raw = np.asarray(actor_likelihood(obs))
        if raw.shape != (idx.shape[0], n):
            raise ValueError(
                f"actor_likelihood must return shape ({idx.shape[0]}, {n}), got {raw.shape}"
            )
        if log_likelihood:
            prod = scaled_joint(beta_a, raw) @ m_joint
        else:
            lik = _as_likelihood(raw, name="actor_likelihood output")
            prod = _scaled_products(lik, beta_a, gamma)
        g, deg, _ = _chosen_from_products(prod, g0)
        gains[start : start + idx.shape[0]] = gamma[idx, g] - gamma[idx, g0]
        degs[start : start + idx.shape[0]] = deg
    per_pose = gains.reshape(poses.shape[0], int(n_samples))
    w = beta_h[poses]
    mean = per_pose.mean(axis=1)
    voa = float(w @ mean)
    if n_samples > 1:
        var = per_pose.var(axis=1, ddof=1)
        stderr = float(math.sqrt(float((w**2) @ (var / float(n_samples)))))
    else:
        stderr = math.nan
    return GeneralVoaResult(
        voa=voa,
        stderr=stderr,
        n_samples=int(n_samples),
        degenerate_fraction=float(w @ degs.reshape(per_pose.shape).mean(axis=1)),
    )


def max_voa_configuration(voa_values: ArrayLike) -> int:
    """``x* = argmax_x VOA_x``, the lowest index among values within :data:`TIE_ATOL` of the
    maximum: the one rule for ``x*`` wherever delta, delta* or the advantage are reported
    (:mod:`voa_core.metrics`, :mod:`voa_core.evaluation`), whether or not ``VOA(x*)`` beats the
    sensing cost. Whether the helper assists is a separate decision
    (:func:`choose_assistance`), which applies this same rule to the net VOA ``VOA - cost``,
    as :func:`voa_core.sequential.next_observation` and :func:`voa_core.sequential.choose_pair`
    do (one tie rule for every ``argmax`` over configurations, and over actors).

    The tolerance makes configurations with equal VOA up to summation order (matrix products of
    different configurations round differently) tie, so the lowest index wins.

    Parameters
    ----------
    voa_values : array_like, shape (X,)
        VOA per configuration (finite), X >= 1.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        On NaN/inf, a non-1-D or an empty input.
    """
    v = np.asarray(voa_values, dtype=np.float64)
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"voa_values must be a non-empty 1-D array (X,), got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("voa_values must be finite")
    return int(_argmax_tol(v[None, :], 1.0)[0])


def choose_assistance(voa_values: ArrayLike, cost: ArrayLike = 0.0) -> int | None:
    """Pick the sensor configuration to apply (Algorithm 2's outer loop, with a sensing cost).

    Parameters
    ----------
    voa_values : array_like, shape (X,)
        VOA per configuration (finite).
    cost : float or array_like, shape (X,)
        Sensing cost per configuration in the same units (success probability); default 0.

    Returns
    -------
    int or None
        ``x = max_voa_configuration(voa - cost)`` (:func:`max_voa_configuration`: the lowest
        index within :data:`TIE_ATOL` of the maximal net VOA), or None when its net VOA is not
        positive (then the helper does not assist), including ``X = 0``.

    Raises
    ------
    ValueError
        On NaN/inf, a non-1-D input or a cost of the wrong shape.
    """
    v = np.asarray(voa_values, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"voa_values must be 1-D (X,), got shape {v.shape}")
    c = np.asarray(cost, dtype=np.float64)
    if c.ndim != 0 and c.shape != v.shape:
        raise ValueError(f"cost must be a scalar or shape {v.shape}, got {c.shape}")
    if not np.all(np.isfinite(v)) or not np.all(np.isfinite(c)):
        raise ValueError("voa_values and cost must be finite")
    if v.size == 0:
        return None
    net = np.broadcast_to(v - c, v.shape)
    best = max_voa_configuration(net)
    return best if net[best] > 0.0 else None
