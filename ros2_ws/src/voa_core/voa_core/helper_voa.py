"""General VOA with the helper's own model (issue #15, ``helper_model: own``).

The paper's definition, with the helper's belief ``beta_h`` and stochastic sensor model
``P_h`` and the actor's belief ``beta_a`` and update ``tau_a``::

    VOA_x = E_{p ~ beta_h}[ E_{o ~ P_h(.|p, x)}[ Gamma(g_max(tau_a(beta_a, o, x)), p) ]
                            - Gamma(g_max(beta_a), p) ]

``tau_a`` is the actor's Bayes update with its own likelihood ``omega_a(o, O_hat_a(p_j, x))``:
the actor's :class:`~voa_core.similarity.Similarity` object applied to the sampled observation
against the actor's predicted observations, ``sim.matrix(o, O_hat_a[x])`` row by row, exactly
what ``voa_actor.belief_tracker.ActorBelief.update`` computes. ``P_h`` is a
:class:`voa_core.sensor_noise.StochasticSensorModel` around the helper's predicted observations
``O_hat_h`` (by default the actor's, i.e. the artifact's).

API
---
``OwnModelVoa(grasp_scores, actor_predicted, actor_similarity, noise, *, helper_predicted=None,
deterministic_likelihood=None, min_measured_fraction=DEFAULT_MIN_MEASURED_FRACTION,
actor_min_measured_fraction=DEFAULT_MIN_MEASURED_FRACTION, max_redraws=20, log_space=False)``;
build once per artifact (belief-independent work is done here), then per decision:

* ``.estimate(helper_belief, actor_belief=None, n_samples=32, seed=None,
  control_variate="fitted") -> HelperVoaEstimate`` with ``.voa`` (X,) and ``.stderr`` (X,) (and
  diagnostics, see the class);
* ``.helper_update(helper_belief, observation, x) -> voa_core.belief.BayesResult``: the
  helper's own posterior after a real observation from configuration ``x`` (its own model's
  likelihood, :meth:`StochasticSensorModel.update_similarity`, in log space).

``own_model_voa_loop(...)``: a literal pure-Python transcription (loops over configurations,
poses, samples and hypotheses, stratified: ``n_samples`` draws per pose), for tests and
benchmarks.

Estimator (seeded)
------------------
A control variate: the deterministic gain ``c_x(p) = Gamma(p, g_det) - Gamma(p, g0)``, with
``g_det`` the actor's grasp after the noise-free observation ``O_hat_h(p, x)`` (``g0`` if the
actor would reject that observation, below), is computed for every pose exactly (one matrix
product per configuration, as :func:`voa_core.voa.voa_all`). Then ``n_samples`` pairs
``(p_i, o_i)``, ``p_i ~ beta_h`` i.i.d., ``o_i ~ P_h(.|p_i, x)``, with ``Y_i = gain_x(p_i, o_i)``
and ``C_i = c_x(p_i)`` (whose mean ``mu_x = sum_p beta_h(p) c_x(p)`` is known exactly), give::

    VOA_x = mean_i [Y_i - b_x (C_i - mu_x)]

``control_variate`` chooses ``b_x``:

* ``"fitted"`` (default): the variance-optimal coefficient ``b = cov(Y, C) / var(C)``, fitted on
  the same samples with two-fold *cross-fitting*: the samples are split in halves, each half is
  corrected with the coefficient fitted on the other half (0 where ``C`` is constant there).
  A sample's coefficient is then independent of that sample, so each term has expectation
  ``E[Y]``: no ``O(1/n)`` bias from fitting ``b`` on the data it corrects. Per configuration
  the estimate of smallest sample standard error among the cross-fitted one, ``b = 1`` and
  plain Monte Carlo (``b = 0``) of the same samples is reported. Plain Monte Carlo is the
  fallback where the control variate does not pay: ``b = 1`` is not always a good coefficient
  (when the noise decides the actor's grasp almost independently of ``c``,
  ``var(Y - C) = var(Y) + var(C) - 2 cov`` exceeds ``var(Y)``), and an estimated ``b`` can
  miss too. ``b = 1`` stays a candidate because where the noise changes the grasp in only a few
  samples, a fitted coefficient is noisy while 1 is nearly optimal (``Y - C`` is 0 for every
  other sample). This choice between unbiased estimators looks at their sample variances, so
  it is not exactly unbiased; the bias is below the Monte Carlo error wherever we measured it
  (the tests, over hundreds of seeds; the mug artifact, 200 seeds against 20,000 samples).
  With ``n_samples < 4`` there are no halves of two samples to fit on and ``b = 1`` (the
  classical control variate).
* ``"unit"``: ``b = 1``, ``VOA_x = mu_x + mean_i (Y_i - C_i)`` (the estimator before issue #21).
* ``"none"``: ``b = 0``, plain Monte Carlo.

``stderr_x = std_i(Y_i - b_i (C_i - mu_x), ddof=1) / sqrt(n_samples)`` (NaN for
``n_samples = 1``). With ``b`` near 1 only the correction is random, and it is 0 for every sample
whose noise does not change the actor's grasp, so a few dozen samples per configuration give a
standard error far below that of plain Monte Carlo with the same samples. With a noise-free
model the estimate is the deterministic VOA (paper's Eq. voasimple when the beliefs are shared
and the actor accepts every predicted observation) with ``stderr = 0``.
Seeding: ``numpy.random.SeedSequence(seed)`` is split into one stream for the pose draws
(shared by all configurations: common random numbers, so differences between configurations
are estimated with less noise) and one per configuration for its observations.

Delivered observations: the helper sends only a lidar scan that passes the measured-beam rule
(:mod:`voa_core.scan_coverage`, ``min_measured_fraction``; ``None`` = no rule) and takes the
next scan otherwise, so a draw that fails is redrawn, up to ``max_redraws`` times; a sample
still without a usable scan is *undelivered*: the actor grasps on its prior (gain 0).

Rejected observations: a delivered observation is then checked as the actor checks it on
receipt (``voa_actor.belief_tracker.ActorBelief.validate``): a lidar scan needs at least
``actor_min_measured_fraction`` of the object beams measured (the actor's own threshold, which
need not be the helper's) and one beam with a range (finite, > 0); a depth image one valid
pixel. A rejected observation is no observation: the actor keeps its prior and grasps ``g0``
(gain 0), for the samples and for the control variate (a pose whose noise-free ``O_hat_h(p, x)``
the actor would reject, e.g. an object out of the sensor's view, has ``c_x(p) = 0``).

Beams: only the beams on which some predicted scan (helper's or actor's) holds a finite,
nonzero range are compared. Elsewhere every prediction and every draw is no-return or NaN, and
such a beam contributes nothing to any lidar similarity (module rules of
:mod:`voa_core.similarity`), so leaving it out changes no likelihood (a test checks equality).

Cost per decision: ``O(|X| |P|^2 |G|)`` for the control variate (the paper's; in float32 when
the model is noisy, see ``_control_variate``) plus ``O(|X| n_samples |P| (B' + |G|))`` for the
samples, ``B'`` the object beams.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .belief import BayesResult, _as_likelihood, as_belief, bayes_update_log, scaled_joint
from .scan_coverage import DEFAULT_MIN_MEASURED_FRACTION, object_beams, scan_coverage
from .sensor_noise import StochasticSensorModel
from .similarity import LidarSimilarity, Similarity
from .voa import _argmax_tol, _as_scores, _check_similarity, _chosen_from_products

__all__ = ["CONTROL_VARIATES", "HelperVoaEstimate", "OwnModelVoa", "own_model_voa_loop"]

#: Working memory of one chunk of configurations in the control-variate product, bytes.
_CHUNK_BYTES = 64 * 2**20

#: Coefficient rules of the control variate (module docstring): fitted, 1, 0.
CONTROL_VARIATES = ("fitted", "unit", "none")

#: Below this mean squared deviation (gain units^2) the control variate counts as constant in a
#: half and its fitted coefficient is 0: the mean of equal floats is not always exactly equal to
#: them, and a ratio of two rounding errors is no coefficient.
_VAR_FLOOR = 1e-24


@dataclass(frozen=True)
class HelperVoaEstimate:
    """Monte Carlo estimate of the general VOA of every configuration.

    Attributes
    ----------
    voa : ndarray, shape (X,), float64
        Estimate (success-probability units; may be negative: reported, never clipped).
    stderr : ndarray, shape (X,), float64
        Standard error of ``voa`` (0 for a noise-free model, NaN with ``n_samples = 1``).
    deterministic_voa : ndarray, shape (X,), float64
        The control variate ``sum_p beta_h(p) c_x(p)``: the VOA if the helper expected the
        noise-free ``O_hat_h`` (with shared beliefs and ``O_hat_h = O_hat_a``, Eq. voasimple;
        computed in float32 when the model is noisy, so a float32 near-tie may pick another
        grasp than :func:`voa_core.voa.voa_all` would).
    n_samples : int
        Samples ``(p, o)`` per configuration.
    degenerate_fraction : ndarray, shape (X,), float64
        Fraction of accepted samples whose actor update was degenerate (prior kept).
    undelivered_fraction : ndarray, shape (X,), float64
        Fraction of samples without a usable scan after ``max_redraws`` redraws.
    rejected_fraction : ndarray, shape (X,), float64
        Fraction of samples delivered but rejected by the actor's validation (no
        observation: gain 0).
    redraws : ndarray, shape (X,), int64
        Draws rejected by the measured-beam rule.
    no_help_grasp : int
        ``g0 = g_max(beta_a)``.
    expected_without_help : float
        ``sum_p beta_h(p) Gamma(p, g0)``.
    elapsed : float
        Wall time of the estimate [s].
    cv_coefficient : ndarray, shape (X,), float64
        The control variate's coefficient ``b_x`` used (module docstring; ``"fitted"``: the mean
        of the two halves' coefficients where the cross-fitted estimate was chosen, else 1 or 0
        (plain Monte Carlo); 0 for a noise-free model, which draws nothing).
    """

    voa: NDArray[np.float64]
    stderr: NDArray[np.float64]
    deterministic_voa: NDArray[np.float64]
    n_samples: int
    degenerate_fraction: NDArray[np.float64]
    undelivered_fraction: NDArray[np.float64]
    redraws: NDArray[np.int64]
    no_help_grasp: int
    expected_without_help: float
    elapsed: float
    rejected_fraction: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    cv_coefficient: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))


def _relevant_beams(*predicted: NDArray[Any]) -> NDArray[np.bool_]:
    """Beams (B,) on which any of the ``(P, B)`` predictions has a finite nonzero range."""
    keep: NDArray[np.bool_] | None = None
    for pred in predicted:
        a = np.asarray(pred)
        k = np.any(np.isfinite(a) & (a != 0.0), axis=0)
        keep = k if keep is None else keep | k
    assert keep is not None
    return keep


def _restricted_similarity(sim: Similarity, cols: NDArray[np.bool_]) -> Similarity:
    """``sim`` acting on the beams ``cols`` only (an explicit beam mask is cut to them)."""
    if isinstance(sim, LidarSimilarity) and isinstance(sim.beam_mask, np.ndarray):
        out = copy.copy(sim)
        out.beam_mask = sim.beam_mask[cols].copy()
        return out
    return sim


def _block(
    s: Any, rows: NDArray[np.intp], cols: NDArray[np.intp], n: int, dtype: Any = np.float64
) -> NDArray[Any]:
    """``s[:, rows][:, :, cols]`` of a ``(c, n, n)`` stack, C-contiguous in ``dtype`` (an index
    that is everything is skipped)."""
    a = np.asarray(s)
    if rows.size < n:
        a = a[:, rows]
    if cols.size < n:
        a = a[:, :, cols]
    return np.ascontiguousarray(a, dtype=dtype)


def _check_n_samples(n_samples: int) -> int:
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)):
        raise ValueError(f"n_samples must be a positive integer, got {n_samples!r}")
    if n_samples < 1:
        raise ValueError(f"n_samples must be >= 1, got {n_samples}")
    return int(n_samples)


def _fit_coefficient(y: NDArray[np.float64], c: NDArray[np.float64]) -> NDArray[np.float64]:
    """Least-squares coefficient ``cov(y, c) / var(c)`` per row of ``(X, m)`` samples; 0 where
    ``c`` is constant (below :data:`_VAR_FLOOR`)."""
    dc = c - c.mean(axis=1, keepdims=True)
    dy = y - y.mean(axis=1, keepdims=True)
    var = np.einsum("xi,xi->x", dc, dc)
    cov = np.einsum("xi,xi->x", dc, dy)
    ok = var > _VAR_FLOOR * c.shape[1]
    return np.where(ok, cov / np.where(ok, var, 1.0), 0.0)


def _combine(
    y: NDArray[np.float64], c: NDArray[np.float64], mu: NDArray[np.float64], rule: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Control-variate estimate of ``E[y]`` per configuration (module docstring, Estimator).

    Parameters
    ----------
    y, c : ndarray, shape (X, n)
        Sampled gains and the control variate at the same samples (gain units).
    mu : ndarray, shape (X,)
        Exact mean of the control variate.
    rule : {"fitted", "unit", "none"}

    Returns
    -------
    voa, stderr, coefficient : ndarray, shape (X,)
        ``coefficient``: the ``b`` used (fitted: the mean of the two halves' coefficients where
        the cross-fitted estimate was chosen, else 1 or 0).
    """
    n_x, n = y.shape
    dev = c - mu[:, None]

    def with_coefficient(b_per_sample: NDArray[np.float64]) -> tuple[NDArray[Any], NDArray[Any]]:
        r = y - b_per_sample * dev
        se = r.std(axis=1, ddof=1) / math.sqrt(n) if n > 1 else np.full(n_x, np.nan)
        return r.mean(axis=1), se

    if rule == "none":
        v, se = with_coefficient(np.zeros((n_x, 1)))
        return v, se, np.zeros(n_x)
    if rule == "unit" or n < 4:
        v, se = with_coefficient(np.ones((n_x, 1)))
        return v, se, np.ones(n_x)
    h = n // 2
    b_first = _fit_coefficient(y[:, :h], c[:, :h])
    b_second = _fit_coefficient(y[:, h:], c[:, h:])
    # Cross-fitting: each half is corrected with the other half's coefficient.
    b = np.concatenate(
        [np.repeat(b_second[:, None], h, axis=1), np.repeat(b_first[:, None], n - h, axis=1)],
        axis=1,
    )
    # Candidates: cross-fitted, 1 and 0 (plain Monte Carlo); per configuration the one of
    # smallest sample standard error. Coefficient 1 stays a candidate because a fitted
    # coefficient is itself noisy when the noise changes the grasp in only a few samples (then
    # 1 is nearly optimal and exact: y - c is 0 for every other sample).
    cands = [with_coefficient(b), with_coefficient(np.ones((n_x, 1)))]
    cands.append(with_coefficient(np.zeros((n_x, 1))))
    v_all = np.stack([c[0] for c in cands])
    se_all = np.stack([c[1] for c in cands])
    best = np.argmin(se_all, axis=0)  # first minimum: fitted, then 1, then 0 on ties
    cols = np.arange(n_x)
    coefs = np.stack([0.5 * (b_first + b_second), np.ones(n_x), np.zeros(n_x)])
    return v_all[best, cols], se_all[best, cols], coefs[best, cols]


class OwnModelVoa:
    """The helper's own-model VOA over a fixed set of configurations (module docstring).

    Parameters
    ----------
    grasp_scores : array_like, shape (P, G)
        Success probabilities in [0, 1].
    actor_predicted : ndarray, shape (X, P, B) or (X, P, H, W)
        The actor's ``O_hat_a(p, x)``: lidar ranges [m] (REP 117) or depth images [m] in the
        form its similarity compares (an artifact's ``similarity_input()``).
    actor_similarity : voa_core.similarity.Similarity
        The actor's update function ``omega_a``.
    noise : voa_core.sensor_noise.StochasticSensorModel
        The helper's sensor model around ``O_hat_h``.
    helper_predicted : ndarray, same shape as ``actor_predicted``, optional
        The helper's ``O_hat_h``; default the actor's.
    deterministic_likelihood : array_like, shape (X, P, P), optional
        ``omega_a(O_hat_h(p_k, x), O_hat_a(p_j, x))`` at ``[x, k, j]`` (the artifact's
        similarity stack when ``O_hat_h = O_hat_a``); computed here when not given.
    min_measured_fraction : float or None
        The helper's measured-beam rule for lidar draws (None: every draw is delivered).
    actor_min_measured_fraction : float
        The actor's threshold in [0, 1] (``ActorBelief(min_measured_fraction=...)``): a
        delivered scan below it is rejected by the actor, i.e. no observation (module
        docstring). Default: the actor's default.
    max_redraws : int
        Redraws of a draw that fails the rule before the sample is undelivered, >= 0.
    log_space : bool
        Compute the actor's likelihood with ``log_matrix`` and update in log space
        (:func:`voa_core.belief.scaled_joint`: the row maximum over the poses the actor's belief
        supports; no underflow). Default False: ``matrix``, as the actor node does. Without a
        ``deterministic_likelihood`` the noise-free stack is then kept in log form too.

    Raises
    ------
    ValueError
        On shapes that do not match, a sensor the similarity does not take, or bad values.
    """

    def __init__(
        self,
        grasp_scores: ArrayLike,
        actor_predicted: ArrayLike,
        actor_similarity: Similarity,
        noise: StochasticSensorModel,
        *,
        helper_predicted: ArrayLike | None = None,
        deterministic_likelihood: ArrayLike | None = None,
        min_measured_fraction: float | None = DEFAULT_MIN_MEASURED_FRACTION,
        actor_min_measured_fraction: float = DEFAULT_MIN_MEASURED_FRACTION,
        max_redraws: int = 20,
        log_space: bool = False,
    ) -> None:
        self.grasp_scores = _as_scores(grasp_scores)
        n_p = self.grasp_scores.shape[0]
        a_pred = np.asarray(actor_predicted)
        h_pred = a_pred if helper_predicted is None else np.asarray(helper_predicted)
        want_nd = 3 if actor_similarity.sensor == "lidar" else 4
        if a_pred.ndim != want_nd or a_pred.shape[1] != n_p:
            raise ValueError(
                f"actor_predicted must be (X, {n_p}, ...) with {want_nd} dimensions for a "
                f"{actor_similarity.sensor} similarity, got {a_pred.shape}"
            )
        if h_pred.shape != a_pred.shape:
            raise ValueError(f"helper_predicted {h_pred.shape} != actor_predicted {a_pred.shape}")
        if min_measured_fraction is not None and not 0.0 <= float(min_measured_fraction) <= 1.0:
            raise ValueError(
                f"min_measured_fraction must be in [0, 1], got {min_measured_fraction}"
            )
        if not 0.0 <= float(actor_min_measured_fraction) <= 1.0:
            bad = actor_min_measured_fraction
            raise ValueError(f"actor_min_measured_fraction must be in [0, 1], got {bad}")
        if isinstance(max_redraws, bool) or int(max_redraws) != max_redraws or max_redraws < 0:
            raise ValueError(f"max_redraws must be an integer >= 0, got {max_redraws!r}")
        self.sensor = actor_similarity.sensor
        self.noise = noise
        self.actor_similarity = actor_similarity
        self.min_measured_fraction = (
            None if min_measured_fraction is None else float(min_measured_fraction)
        )
        self.actor_min_measured_fraction = float(actor_min_measured_fraction)
        self.max_redraws = int(max_redraws)
        self.log_space = bool(log_space)
        self.num_configs = int(a_pred.shape[0])
        self.num_poses = n_p
        self._full_actor = a_pred
        self._full_helper = h_pred
        # Per configuration: the predictions and the similarity on the beams that matter.
        self._actor: list[NDArray[Any]] = []
        self._helper: list[NDArray[Any]] = []
        self._sim: list[Similarity] = []
        self._object: list[NDArray[np.bool_] | None] = []
        self._cols: list[NDArray[np.bool_]] = []
        for x in range(self.num_configs):
            if self.sensor == "lidar":
                cols = _relevant_beams(a_pred[x], h_pred[x])
                self._cols.append(cols)
                self._actor.append(np.ascontiguousarray(a_pred[x][:, cols]))
                self._helper.append(np.ascontiguousarray(h_pred[x][:, cols]))
                self._sim.append(_restricted_similarity(actor_similarity, cols))
                self._object.append(object_beams(a_pred[x], actor_similarity)[cols])
            else:
                self._actor.append(np.asarray(a_pred[x]))
                self._helper.append(np.asarray(h_pred[x]))
                self._sim.append(actor_similarity)
                self._object.append(None)
        # The actor's verdict on every noise-free O_hat_h(p, x) (X, P): a rejected one is no
        # observation in the control variate too.
        self._det_ok = np.stack(
            [self._accepted(x, self._helper[x]) for x in range(self.num_configs)]
        )
        # Log form (log_space, computed here): scaled per decision over the supported poses.
        self._det_is_log = deterministic_likelihood is None and self.log_space
        if deterministic_likelihood is None:
            self._det: Any = np.stack(
                [self._likelihood(x, self._helper[x]) for x in range(self.num_configs)]
            )
        else:
            # A memmap stays a memmap (rows are read per decision), anything else an array.
            det: Any = (
                deterministic_likelihood
                if isinstance(deterministic_likelihood, np.ndarray)
                else np.asarray(deterministic_likelihood)
            )
            if tuple(det.shape) != (self.num_configs, n_p, n_p):
                raise ValueError(
                    f"deterministic_likelihood must be ({self.num_configs}, {n_p}, {n_p}), "
                    f"got {tuple(det.shape)}"
                )
            for x in range(self.num_configs):  # once here, not per decision
                _check_similarity(np.asarray(det[x]), n_p, "deterministic_likelihood")
            self._det = det
        self._det32: NDArray[np.float32] | None = None
        self._update_sim = noise.update_similarity(actor_similarity)

    # -- the actor's update, literally ------------------------------------------------------
    def _likelihood(
        self, x: int, observations: NDArray[Any], cols: NDArray[np.intp] | None = None
    ) -> NDArray[np.float64]:
        """The actor's likelihood rows ``(m, P or |cols|)`` of observations from config ``x``:
        natural-log rows (``-inf`` allowed) with ``log_space``, else linear rows."""
        pred = (
            self._actor[x] if cols is None or cols.size == self.num_poses else self._actor[x][cols]
        )
        sim = self._sim[x]
        if self.log_space:
            ll: NDArray[np.float64] = np.asarray(
                sim.log_matrix(observations, pred), dtype=np.float64
            )
            return ll
        return _as_likelihood(sim.matrix(observations, pred), name="actor likelihood")

    def _accepted(self, x: int, obs: NDArray[Any]) -> NDArray[np.bool_]:
        """The actor's content checks of ``ActorBelief.validate`` per observation ``(m,)``.

        Lidar: one beam with a range (finite, > 0) and at least ``actor_min_measured_fraction``
        of the object beams measured; depth: one valid pixel (finite, > 0). ``obs`` is ``(m,
        |cols_x|)`` lidar (the beams outside ``cols_x`` hold no range in any prediction, and
        noise never creates one, so the range check is the same on all beams) or ``(m, H, W)``.
        """
        a = np.asarray(obs)
        with np.errstate(invalid="ignore"):
            has_value = np.isfinite(a) & (a > 0)
        any_value = has_value.reshape(a.shape[0], -1).any(axis=1)
        seen = self._object[x]
        if seen is None:
            return np.asarray(any_value)
        n_seen = int(seen.sum())
        if n_seen == 0:  # no object beam: nothing can be lost (scan_coverage's fraction 1)
            return np.asarray(any_value)
        measured = (~np.isnan(a[:, seen])).sum(axis=1)
        return np.asarray(any_value & (measured / n_seen >= self.actor_min_measured_fraction))

    def _usable(self, x: int, obs: NDArray[Any]) -> NDArray[np.bool_]:
        """The measured-beam rule per draw ``(m,)`` (lidar with a rule; else all True)."""
        seen = self._object[x]
        if self.min_measured_fraction is None or seen is None:
            return np.ones(obs.shape[0], dtype=bool)
        n_seen = int(seen.sum())
        if n_seen == 0:
            return np.ones(obs.shape[0], dtype=bool)
        measured = (~np.isnan(obs[:, seen])).sum(axis=1)
        return np.asarray(measured / n_seen >= self.min_measured_fraction)

    def _draw(
        self, x: int, poses: NDArray[np.int64], rng: np.random.Generator
    ) -> tuple[NDArray[Any], NDArray[np.bool_], int]:
        """Delivered draws for true poses ``poses`` from config ``x``: (obs, delivered, redraws)."""
        src = self._helper[x]
        obs = self.noise.perturb(src[poses], rng, self.sensor)
        ok = self._usable(x, obs)
        redraws = 0
        for _ in range(self.max_redraws):
            bad = np.flatnonzero(~ok)
            if bad.size == 0:
                break
            redraws += int(bad.size)
            obs[bad] = self.noise.perturb(src[poses[bad]], rng, self.sensor)
            ok[bad] = self._usable(x, obs[bad])
        return obs, ok, redraws

    def _control_variate(
        self,
        rows: NDArray[np.intp],
        cols: NDArray[np.intp],
        beta_cols: NDArray[np.float64],
        g0: int,
        exact: bool,
    ) -> NDArray[np.float64]:
        """Noise-free gains ``c_x(p)`` (X, P) (0 for poses outside ``rows`` and for noise-free
        observations the actor would reject).

        One matrix product per chunk of configurations, ``(c |rows|, |cols|) @ (|cols|, G+1)``
        with ``beta_cols = beta_a[cols]`` (all positive). ``exact``: in float64 with the tie
        rule of :mod:`voa_core.voa` (the noise-free estimate *is* this value). Otherwise the
        product in float32, twice as fast: a control variate only has to be a fixed function of
        the pose, so a grasp chosen differently at a float32 near-tie changes the variance, not
        the expectation, of the estimate. A log stack is scaled in float64 first
        (:func:`voa_core.belief.scaled_joint` over ``cols``, the supported poses).
        """
        gamma = self.grasp_scores
        n_p = self.num_poses
        n_x = self.num_configs
        base = gamma[:, g0]
        gain = np.zeros((n_x, n_p))
        dtype = np.float64 if exact else np.float32
        if self._det_is_log:  # rows are joint weights already: no prior factor
            m = np.column_stack([gamma[cols], np.ones(cols.size)])
        else:
            m = np.column_stack([beta_cols[:, None] * gamma[cols], beta_cols])
        mm = m.astype(dtype)
        per_cfg = np.dtype(dtype).itemsize * rows.size * (cols.size + 2 * m.shape[1])
        chunk = max(1, _CHUNK_BYTES // max(1, per_cfg))
        src = self._det
        if not exact and not self._det_is_log and src.dtype != np.float32:
            if self._det32 is None:  # once: the stack does not depend on the beliefs
                self._det32 = np.asarray(src, dtype=np.float32)
            src = self._det32
        for start in range(0, n_x, chunk):
            block: NDArray[Any]
            if self._det_is_log:
                log_block = _block(src[start : start + chunk], rows, cols, n_p, np.float64)
                block = np.ascontiguousarray(scaled_joint(beta_cols, log_block), dtype=dtype)
            else:
                block = _block(src[start : start + chunk], rows, cols, n_p, dtype)
            c = block.shape[0]
            prod = (block.reshape(c * rows.size, cols.size) @ mm).reshape(c, rows.size, -1)
            if exact:
                g, _, _ = _chosen_from_products(prod, g0)
            else:  # first maximum, prior's grasp where the evidence is 0: one pass, no copy
                g = np.where(prod[..., -1] > 0.0, np.argmax(prod[..., :-1], axis=-1), g0)
            ok = self._det_ok[start : start + c][:, rows]
            gain[start : start + c, rows] = np.where(ok, gamma[rows, g] - base[rows], 0.0)
        return gain

    # -- the estimate ------------------------------------------------------------------------
    def estimate(
        self,
        helper_belief: ArrayLike,
        actor_belief: ArrayLike | None = None,
        n_samples: int = 32,
        seed: int | None = None,
        control_variate: str = "fitted",
    ) -> HelperVoaEstimate:
        """General VOA of every configuration (module docstring: estimator and seeding).

        Parameters
        ----------
        helper_belief : array_like, shape (P,)
            ``beta_h``: the helper's own belief (its prior or its posterior).
        actor_belief : array_like, shape (P,), optional
            ``beta_a``: the actor's current belief; default ``helper_belief``.
        n_samples : int
            Samples ``(p, o)`` per configuration, >= 1.
        seed : int, optional
            Seeds every draw (None: fresh entropy).
        control_variate : {"fitted", "unit", "none"}
            The control variate's coefficient (:data:`CONTROL_VARIATES`, module docstring).

        Returns
        -------
        HelperVoaEstimate
        """
        start = time.perf_counter()
        n = _check_n_samples(n_samples)
        if control_variate not in CONTROL_VARIATES:
            raise ValueError(
                f"control_variate must be one of {CONTROL_VARIATES}, got {control_variate!r}"
            )
        gamma = self.grasp_scores
        n_p = self.num_poses
        beta_h = as_belief(helper_belief, n_p, name="helper_belief")
        beta_a = (
            beta_h if actor_belief is None else as_belief(actor_belief, n_p, name="actor_belief")
        )
        g0 = int(_argmax_tol((beta_a @ gamma)[None, :], 1.0)[0])
        rows = np.flatnonzero(beta_h > 0)  # true poses that carry weight
        cols = np.flatnonzero(beta_a > 0)  # hypotheses that carry weight
        beta_cols = beta_a[cols]
        n_x = self.num_configs
        noisy = not self.noise.deterministic_for(self.sensor)
        gain_det = self._control_variate(rows, cols, beta_cols, g0, exact=not noisy)
        det_voa = gain_det @ beta_h
        base = gamma[:, g0]
        voa = det_voa.copy()
        stderr = np.zeros(n_x)
        deg_frac = np.zeros(n_x)
        undelivered = np.zeros(n_x)
        rejected = np.zeros(n_x)
        coef = np.zeros(n_x)
        redraws = np.zeros(n_x, dtype=np.int64)
        if noisy:
            streams = np.random.SeedSequence(seed).spawn(n_x + 1)
            poses = (
                np.random.Generator(np.random.PCG64(streams[0]))
                .choice(n_p, size=n, p=beta_h)
                .astype(np.int64)
            )
            lik = np.empty((n_x, n, cols.size))
            ok = np.empty((n_x, n), dtype=bool)
            accepted = np.empty((n_x, n), dtype=bool)
            for x in range(n_x):
                rng = np.random.Generator(np.random.PCG64(streams[x + 1]))
                obs, ok[x], redraws[x] = self._draw(x, poses, rng)
                accepted[x] = ok[x] & self._accepted(x, obs)
                rows_x = self._likelihood(x, obs, cols)
                lik[x] = scaled_joint(beta_cols, rows_x) if self.log_space else rows_x
            if self.log_space:  # joint weights: the prior is in the rows already
                m = np.column_stack([gamma[cols], np.ones(cols.size)])
            else:
                m = np.column_stack([beta_cols[:, None] * gamma[cols], beta_cols])
            # One batched product and argmax for all configurations: (X, n, |cols|) @ m.
            g, deg, _ = _chosen_from_products(np.matmul(lik, m), g0)
            g = np.where(accepted, g, g0)  # undelivered or rejected: no observation
            y = gamma[poses[None, :], g] - base[poses][None, :]
            c = gain_det[:, poses]
            voa, stderr, coef = _combine(y, c, det_voa, control_variate)
            deg_frac = (deg & accepted).sum(axis=1) / np.maximum(1, accepted.sum(axis=1))
            undelivered = 1.0 - ok.mean(axis=1)
            rejected = (ok & ~accepted).mean(axis=1)
        return HelperVoaEstimate(
            voa=voa,
            stderr=stderr,
            deterministic_voa=det_voa,
            n_samples=n,
            degenerate_fraction=deg_frac,
            undelivered_fraction=undelivered,
            redraws=redraws,
            no_help_grasp=g0,
            expected_without_help=float(beta_h @ base),
            elapsed=time.perf_counter() - start,
            rejected_fraction=rejected,
            cv_coefficient=coef,
        )

    def helper_update(
        self, helper_belief: ArrayLike, observation: ArrayLike, x: int
    ) -> BayesResult:
        """The helper's own posterior after a real observation from configuration ``x``.

        Parameters
        ----------
        helper_belief : array_like, shape (P,)
        observation : array_like, shape (B,) or (H, W)
            The observation the helper took (and sent), in the predicted form.
        x : int
            Configuration it was taken from.

        Returns
        -------
        voa_core.belief.BayesResult
            Log-space Bayes with the helper's likelihood
            (:meth:`StochasticSensorModel.update_similarity`) of ``O_hat_h(., x)``.
        """
        if isinstance(x, bool) or not 0 <= int(x) < self.num_configs:
            raise ValueError(f"configuration {x} not in [0, {self.num_configs})")
        obs = np.asarray(observation)[None]
        if self.sensor == "lidar":
            # Beams without a predicted range add the same term to every pose's log-likelihood
            # (a real return there is a mismatch for all of them alike): Bayes is unchanged.
            cols = self._cols[int(x)]
            sim = _restricted_similarity(self._update_sim, cols)
            ll = sim.log_matrix(obs[:, cols], self._helper[int(x)])[0]
        else:
            ll = self._update_sim.log_matrix(obs, self._full_helper[int(x)])[0]
        return bayes_update_log(as_belief(helper_belief, self.num_poses), ll)


def own_model_voa_loop(
    grasp_scores: ArrayLike,
    actor_predicted: ArrayLike,
    actor_similarity: Similarity,
    noise: StochasticSensorModel,
    helper_belief: ArrayLike,
    actor_belief: ArrayLike | None = None,
    n_samples: int = 32,
    seed: int | None = None,
    *,
    helper_predicted: ArrayLike | None = None,
    min_measured_fraction: float | None = DEFAULT_MIN_MEASURED_FRACTION,
    max_redraws: int = 20,
    actor_min_measured_fraction: float = DEFAULT_MIN_MEASURED_FRACTION,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Literal transcription of the general VOA, for tests and benchmarks (slow).

    For every configuration ``x`` and every pose ``p`` with ``beta_h(p) > 0``: ``n_samples``
    observations drawn one by one from ``noise`` around ``O_hat_h(p, x)`` (each redrawn while
    :func:`voa_core.scan_coverage.scan_coverage` rejects it, at most ``max_redraws`` times;
    still rejected: the actor keeps its prior); a delivered observation the actor's validation
    rejects (``scan_coverage`` with ``actor_min_measured_fraction``, or no range / no valid
    pixel at all) leaves the actor on its prior too; the actor's likelihood of each hypothesis ``j``
    by one call ``actor_similarity.matrix(o[None], O_hat_a(p_j, x)[None])`` on the full
    observation, Bayes' rule and ``g_max`` by sums over poses and grasps, the gain at the true
    pose. Stratified estimate over poses (no control variate)::

        VOA_x = sum_p beta_h(p) mean_s gain,  stderr_x = sqrt(sum_p beta_h(p)^2 var_s / n)

    Returns
    -------
    voa, stderr : ndarray, shape (X,), float64
    """
    gamma_a = _as_scores(grasp_scores)
    n_p, n_g = gamma_a.shape
    beta_h = as_belief(helper_belief, n_p, name="helper_belief").tolist()
    beta_a = (
        list(beta_h)
        if actor_belief is None
        else as_belief(actor_belief, n_p, name="actor_belief").tolist()
    )
    n = _check_n_samples(n_samples)
    a_pred = np.asarray(actor_predicted)
    h_pred = a_pred if helper_predicted is None else np.asarray(helper_predicted)
    gamma = gamma_a.tolist()
    rng = np.random.default_rng(seed)

    def g_max(b: list[float]) -> int:
        qs = [sum(b[p] * gamma[p][g] for p in range(n_p)) for g in range(n_g)]
        q_max = max(qs)
        return next(g for g in range(n_g) if qs[g] >= q_max - 1e-12)

    g0 = g_max(beta_a)
    voa, stderr = [], []
    for x in range(a_pred.shape[0]):
        total, var_total = 0.0, 0.0
        for p in range(n_p):
            if beta_h[p] <= 0.0:
                continue
            gains = []
            for _ in range(n):
                delivered = False
                for _attempt in range(max_redraws + 1):
                    o = noise.perturb(h_pred[x][p][None], rng, actor_similarity.sensor)[0]
                    if (
                        actor_similarity.sensor != "lidar"
                        or min_measured_fraction is None
                        or scan_coverage(
                            o,
                            a_pred[x],
                            actor_similarity,
                            min_measured_fraction=min_measured_fraction,
                        ).usable
                    ):
                        delivered = True
                        break
                g = g0
                if delivered:  # the actor's checks on receipt (ActorBelief.validate)
                    o32 = np.asarray(o, dtype=np.float32)
                    if not np.any(np.isfinite(o32) & (o32 > 0)):
                        delivered = False  # all_invalid
                    elif (
                        actor_similarity.sensor == "lidar"
                        and np.any(np.isnan(o32))
                        and not scan_coverage(
                            o32,
                            a_pred[x],
                            actor_similarity,
                            min_measured_fraction=actor_min_measured_fraction,
                        ).usable
                    ):
                        delivered = False  # too_few_measured
                if delivered:
                    lik = [
                        float(actor_similarity.matrix(o[None], a_pred[x][j][None])[0, 0])
                        for j in range(n_p)
                    ]
                    z = sum(lik[j] * beta_a[j] for j in range(n_p))
                    if z > 0.0:
                        g = g_max([lik[j] * beta_a[j] / z for j in range(n_p)])
                gains.append(gamma[p][g] - gamma[p][g0])
            mean = sum(gains) / n
            total += beta_h[p] * mean
            if n > 1:
                var = sum((v - mean) ** 2 for v in gains) / (n - 1)
                var_total += beta_h[p] ** 2 * var / n
        voa.append(total)
        stderr.append(math.sqrt(var_total) if n > 1 else math.nan)
    return np.asarray(voa, dtype=np.float64), np.asarray(stderr, dtype=np.float64)
