"""Which grasp scores an artifact uses: the spec's (analytic) ones, or MuJoCo's success rates.

An artifact holds one active score matrix ``grasp_scores`` (P, G), the one the actor, the
helper, ``voa trial`` and ``voa evaluate`` use (``load_artifact`` gives it as
``ObjectModel.grasp_scores``), and states where it comes from in ``model.yaml``
``grasp_scores.source``:

- ``analytic``: the spec's provider (``grasp_provider``; ``voa prepare``);
- ``mujoco``: MuJoCo grasp trials (``voa grasp-scores``), kept as counts per pair
  (:class:`MujocoScores`: successes ``s`` and attempts ``n``) with the spec's scores ``a`` as a
  Beta prior of strength ``K`` pseudo-attempts, so the stored score is the posterior mean

      Gamma[p, g] = (s + K a) / (n + K)          (a pair with n + K = 0 keeps a)

  ``K = 0`` is the plain success fraction (right for noise-free trials, which are deterministic:
  one attempt is the whole answer); ``K > 0`` shrinks few noisy attempts towards the analytic
  score instead of towards 0 or 1. :func:`fit_prior_strength` chooses ``K`` from the counts
  themselves (empirical Bayes: the beta-binomial marginal likelihood of every pair's attempts),
  which needs pairs with two attempts or more (``voa grasp-scores --prior-strength fit``).
  The prior mean is the analytic score itself, or (``prior_map``, :func:`fit_prior_map`;
  ``voa grasp-scores --prior-mean calibrated``) the analytic score mapped to the success rate
  the attempts show at that score, so that the shrinkage does not pull every pair towards a
  score that is biased as a whole.

The spec's scores stay in the artifact next to the counts, so the source can be switched back
and forth without running the trials again (``voa grasp-scores DIR --select analytic``).
:mod:`voa_core.artifact` stores and validates the section (version, sha256, counts against the
active matrix) and raises ``ArtifactError`` on any mismatch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "GRASP_SOURCES",
    "GRASP_SCORES_VERSION",
    "MujocoScores",
    "smoothed_scores",
    "PriorStrengthFit",
    "fit_prior_strength",
    "fit_prior_map",
    "calibrated_prior_mean",
    "brier_score",
    "calibration_table",
]

#: The sources ``model.yaml`` ``grasp_scores.source`` may name.
GRASP_SOURCES: tuple[str, ...] = ("analytic", "mujoco")
#: Version of the ``model.yaml`` ``grasp_scores`` section.
GRASP_SCORES_VERSION = 1


def smoothed_scores(
    successes: ArrayLike, trials: ArrayLike, prior: ArrayLike, strength: float
) -> NDArray[np.float64]:
    """Posterior-mean success rate ``(s + K a) / (n + K)`` per cell (``a`` where ``n + K = 0``).

    Parameters
    ----------
    successes, trials : (P, G) int
        Successful and all attempts per pair.
    prior : (P, G) float in [0, 1]
        The prior mean (the spec's analytic scores).
    strength : float
        ``K >= 0``, the prior's weight in attempts.
    """
    s = np.asarray(successes, dtype=np.float64)
    n = np.asarray(trials, dtype=np.float64)
    a = np.asarray(prior, dtype=np.float64)
    k = float(strength)
    den = n + k
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den > 0, (s + k * a) / np.where(den > 0, den, 1.0), a)
    return np.clip(out, 0.0, 1.0)


#: The prior mean is kept this far inside (0, 1) in :func:`fit_prior_strength`'s likelihood only
#: (the stored scores use the analytic score as it is): a Beta prior with mean exactly 0 or 1
#: gives a pair whose attempts contradict it zero likelihood at every ``K``, and the spec's
#: scores are 0 or 1 on most pairs (16-sample Monte Carlo).
PRIOR_MEAN_CLIP = 0.01


@dataclass(frozen=True)
class PriorStrengthFit:
    """The result of :func:`fit_prior_strength`.

    Attributes
    ----------
    strength : float
        The fitted ``K`` (pseudo-attempts), inside ``bounds``.
    log_likelihood : float
        Beta-binomial log-likelihood of all attempts at ``strength`` [nats].
    log_likelihood_by_strength : dict[float, float]
        The same at a few reference strengths (0.5, 1, 2, 4, 8), to show how flat it is.
    informative_pairs : int
        Pairs with at least two attempts (only these carry information about ``K``).
    at_bound : bool
        True when the maximum sits on a bound of the search (``K`` not identified inside it).
    """

    strength: float
    log_likelihood: float
    log_likelihood_by_strength: dict[float, float]
    informative_pairs: int
    at_bound: bool

    def as_dict(self) -> dict[str, Any]:
        """YAML-safe form (``model.yaml`` provenance)."""
        return {
            "method": "beta-binomial marginal likelihood",
            "strength": float(self.strength),
            "log_likelihood": float(self.log_likelihood),
            # string keys: YAML keeps them as written (model.yaml round trip)
            "log_likelihood_by_strength": {
                f"{float(k):g}": float(v) for k, v in self.log_likelihood_by_strength.items()
            },
            "informative_pairs": int(self.informative_pairs),
            "at_bound": bool(self.at_bound),
            "prior_mean_clip": PRIOR_MEAN_CLIP,
        }


def fit_prior_strength(
    successes: ArrayLike,
    trials: ArrayLike,
    prior: ArrayLike,
    *,
    bounds: tuple[float, float] = (1e-3, 1e3),
) -> PriorStrengthFit:
    """Fit the Beta prior's strength ``K`` by the marginal likelihood of the attempts.

    Each pair's success rate is modelled as ``Beta(K a, K (1 - a))`` around its analytic score
    ``a`` (clipped to ``[PRIOR_MEAN_CLIP, 1 - PRIOR_MEAN_CLIP]``), so its ``s`` of ``n``
    attempts are beta-binomial; ``K`` maximises the sum of their log-likelihoods (a bounded
    scalar search over ``log K``). A small ``K`` says the pairs' rates scatter far from the
    analytic scores (trust the counts), a large one that they stay close (trust the prior).
    That is the ``K`` under which ``(s + K a) / (n + K)`` is each pair's posterior-mean rate.

    Parameters
    ----------
    successes, trials : (P, G) int
        Per pair; pairs with ``n = 0`` carry nothing and ``n = 1`` nothing about ``K``.
    prior : (P, G) float in [0, 1]
        The analytic scores.
    bounds : (low, high)
        Search interval of ``K``, ``0 < low < high``.

    Raises
    ------
    ValueError
        For mismatched shapes, bad bounds, or when no pair has two attempts: one attempt per
        pair is Bernoulli(a) whatever ``K`` is, so ``K`` cannot be fitted from it.
    """
    from scipy.optimize import minimize_scalar
    from scipy.special import betaln

    s = np.asarray(successes, dtype=np.float64).reshape(-1)
    n = np.asarray(trials, dtype=np.float64).reshape(-1)
    a = np.asarray(prior, dtype=np.float64).reshape(-1)
    if not (s.shape == n.shape == a.shape):
        raise ValueError(f"successes {s.shape}, trials {n.shape} and prior {a.shape} differ")
    low, high = (float(b) for b in bounds)
    if not (0 < low < high and math.isfinite(high)):
        raise ValueError(f"bounds must satisfy 0 < low < high < inf, got {bounds!r}")
    informative = n >= 2
    n_informative = int(informative.sum())
    if n_informative == 0:
        raise ValueError(
            "no pose-grasp pair has two attempts or more: one attempt per pair says nothing "
            "about the prior strength (run --trials 2 or more, or give K)"
        )
    s, n = s[informative], n[informative]
    ac = np.clip(a[informative], PRIOR_MEAN_CLIP, 1.0 - PRIOR_MEAN_CLIP)

    def log_likelihood(k: float) -> float:
        # the binomial coefficient does not depend on K and is left out
        al, be = k * ac, k * (1.0 - ac)
        return float(np.sum(betaln(s + al, n - s + be) - betaln(al, be)))

    res = minimize_scalar(
        lambda log_k: -log_likelihood(math.exp(log_k)),
        bounds=(math.log(low), math.log(high)),
        method="bounded",
        options={"xatol": 1e-4},
    )
    k_hat = float(math.exp(float(res.x)))
    # a bounded search stops inside the interval: compare with the bounds themselves
    for edge in (low, high):
        if log_likelihood(edge) > log_likelihood(k_hat):
            k_hat = edge
    at_bound = min(abs(math.log(k_hat / low)), abs(math.log(k_hat / high))) < 1e-3
    return PriorStrengthFit(
        strength=k_hat,
        log_likelihood=log_likelihood(k_hat),
        log_likelihood_by_strength={k: log_likelihood(k) for k in (0.5, 1.0, 2.0, 4.0, 8.0)},
        informative_pairs=n_informative,
        at_bound=at_bound,
    )


def fit_prior_map(
    successes: ArrayLike, trials: ArrayLike, prior: ArrayLike
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The analytic score's calibration to MuJoCo's success rate: ``(levels, means)``.

    For each distinct analytic score ``a`` among the pairs that were attempted, the pooled
    success rate of their attempts; then the non-decreasing (isotonic) fit of those rates on
    ``a``, weighted by attempts (``scipy.optimize.isotonic_regression``), since a higher
    analytic score should not mean a lower success rate. The prior mean of a pair is
    ``numpy.interp(a, levels, means)`` (:meth:`MujocoScores.prior_mean`).

    Raises
    ------
    ValueError
        For mismatched shapes or when no pair was attempted.
    """
    from scipy.optimize import isotonic_regression

    s = np.asarray(successes, dtype=np.float64).reshape(-1)
    n = np.asarray(trials, dtype=np.float64).reshape(-1)
    a = np.asarray(prior, dtype=np.float64).reshape(-1)
    if not (s.shape == n.shape == a.shape):
        raise ValueError(f"successes {s.shape}, trials {n.shape} and prior {a.shape} differ")
    tried = n > 0
    if not tried.any():
        raise ValueError("no pose-grasp pair was attempted: nothing to calibrate the prior on")
    levels, inverse = np.unique(a[tried], return_inverse=True)
    succ = np.bincount(inverse, weights=s[tried], minlength=levels.size)
    att = np.bincount(inverse, weights=n[tried], minlength=levels.size)
    fit = isotonic_regression(succ / att, weights=att, increasing=True).x
    return tuple(float(v) for v in levels), tuple(float(np.clip(v, 0.0, 1.0)) for v in fit)


def calibrated_prior_mean(
    prior: ArrayLike, prior_map: tuple[tuple[float, ...], tuple[float, ...]] | None
) -> NDArray[np.float64]:
    """The Beta prior's mean of each pair: the analytic score ``prior`` itself (``prior_map``
    None), or :func:`fit_prior_map`'s calibration of it, interpolated between its levels."""
    a = np.asarray(prior, dtype=np.float64)
    if prior_map is None:
        return a
    levels, means = prior_map
    return np.interp(a, np.asarray(levels), np.asarray(means))


@dataclass(frozen=True)
class MujocoScores:
    """MuJoCo grasp-trial counts of an artifact and how they become scores.

    Attributes
    ----------
    successes, trials : (P, G) int64
        Per pair; ``0 <= successes <= trials``; ``trials`` may be 0 (pair not run: the prior).
    prior : (P, G) float64 in [0, 1]
        The spec's (analytic) scores: the Beta prior's mean and the ``analytic`` source.
    prior_strength : float
        ``K >= 0`` pseudo-attempts at the prior mean.
    prior_map : ((L,) levels, (L,) means) or None
        None: the prior mean is the analytic score; else :func:`fit_prior_map`'s calibration
        (levels strictly ascending, means non-decreasing, both in [0, 1]).
    params : dict
        The trial settings (protocol, trials, noise, seed, gripper, ...), YAML-safe.
    provenance : dict
        Where the counts come from (date, command), YAML-safe.
    """

    successes: NDArray[np.int64]
    trials: NDArray[np.int64]
    prior: NDArray[np.float64]
    prior_strength: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    prior_map: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    def __post_init__(self) -> None:
        s = np.asarray(self.successes)
        n = np.asarray(self.trials)
        a = np.asarray(self.prior, dtype=np.float64)
        if s.ndim != 2 or s.shape != n.shape or s.shape != a.shape:
            raise ValueError(
                f"successes {s.shape}, trials {n.shape} and prior {a.shape} must be one (P, G)"
            )
        for name, arr in (("successes", s), ("trials", n)):
            if arr.dtype.kind not in "iu":
                raise ValueError(f"{name} must be integers, got {arr.dtype}")
        if np.any(n < 0) or np.any(s < 0) or np.any(s > n):
            raise ValueError("need 0 <= successes <= trials in every cell")
        if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > 1):
            raise ValueError("prior scores must be in [0, 1]")
        k = self.prior_strength
        if isinstance(k, bool) or not (math.isfinite(float(k)) and float(k) >= 0):
            raise ValueError(f"prior_strength must be a finite number >= 0, got {k!r}")
        object.__setattr__(self, "successes", s.astype(np.int64))
        object.__setattr__(self, "trials", n.astype(np.int64))
        object.__setattr__(self, "prior", a)
        object.__setattr__(self, "prior_strength", float(k))
        if self.prior_map is not None:
            try:
                lv, mv = (np.asarray(v, dtype=np.float64) for v in self.prior_map)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"prior_map must be (levels, means): {exc}") from exc
            if lv.ndim != 1 or lv.shape != mv.shape or lv.size == 0:
                raise ValueError("prior_map needs as many means as levels, at least one")
            if not (np.all(np.isfinite(lv)) and np.all(np.isfinite(mv))):
                raise ValueError("prior_map values must be finite")
            if np.any(np.diff(lv) <= 0) or np.any(np.diff(mv) < 0):
                raise ValueError("prior_map levels must ascend and its means not descend")
            if lv.min() < 0 or lv.max() > 1 or mv.min() < 0 or mv.max() > 1:
                raise ValueError("prior_map levels and means must be in [0, 1]")
            object.__setattr__(self, "prior_map", (tuple(map(float, lv)), tuple(map(float, mv))))

    def prior_mean(self) -> NDArray[np.float64]:
        """(P, G) the Beta prior's mean: the analytic score, or its calibration (``prior_map``)."""
        return calibrated_prior_mean(self.prior, self.prior_map)

    def scores(self) -> NDArray[np.float64]:
        """The ``mujoco`` source's (P, G) score matrix (:func:`smoothed_scores`)."""
        return smoothed_scores(self.successes, self.trials, self.prior_mean(), self.prior_strength)

    def for_source(self, source: str) -> NDArray[np.float64]:
        """The score matrix of ``source`` (``analytic``: the prior; ``mujoco``: the counts')."""
        if source not in GRASP_SOURCES:
            raise ValueError(f"grasp score source must be one of {GRASP_SOURCES}, got {source!r}")
        return self.prior.copy() if source == "analytic" else self.scores()


def brier_score(forecast: ArrayLike, outcome: ArrayLike) -> tuple[float, float]:
    """Brier score ``mean((f - y)^2)`` of forecasts against 0/1 outcomes, and that of the
    constant forecast at the mean outcome (the reference a score must beat). NaN when empty."""
    f = np.asarray(forecast, dtype=np.float64).reshape(-1)
    y = np.asarray(outcome, dtype=np.float64).reshape(-1)
    if f.shape != y.shape:
        raise ValueError(f"forecast {f.shape} and outcome {y.shape} differ")
    if f.size == 0:
        return math.nan, math.nan
    return float(np.mean((f - y) ** 2)), float(np.mean((y.mean() - y) ** 2))


def calibration_table(
    forecast: ArrayLike, outcome: ArrayLike, edges: ArrayLike
) -> list[dict[str, float]]:
    """Per forecast bin (right-open, the last closed): count, mean forecast, observed rate."""
    f = np.asarray(forecast, dtype=np.float64).reshape(-1)
    y = np.asarray(outcome, dtype=np.float64).reshape(-1)
    e = np.asarray(edges, dtype=np.float64)
    rows: list[dict[str, float]] = []
    for i in range(len(e) - 1):
        last = i == len(e) - 2
        sel = (f >= e[i]) & ((f <= e[i + 1]) if last else (f < e[i + 1]))
        n = int(sel.sum())
        rows.append(
            {
                "low": float(e[i]),
                "high": float(e[i + 1]),
                "n": n,
                "mean_forecast": float(f[sel].mean()) if n else math.nan,
                "rate": float(y[sel].mean()) if n else math.nan,
            }
        )
    return rows
