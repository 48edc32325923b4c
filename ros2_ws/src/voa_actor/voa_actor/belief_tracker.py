"""The actor's pose belief: prior, Bayes update on the helper's observation, grasp choice.

Plain Python (no ROS). The actor node converts messages to arrays and calls this class; every
observation is validated here before it can touch the belief, and a rejected observation
leaves the belief unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core.belief import BayesResult, as_belief, bayes_update
from voa_core.scan_coverage import DEFAULT_MIN_MEASURED_FRACTION, ScanCoverage, scan_coverage
from voa_core.similarity import Similarity
from voa_core.voa import best_grasp

__all__ = ["ActorBelief", "ObservationRejected", "RejectReason", "UpdateOutcome"]


class RejectReason(str, Enum):
    """Why an observation was not used (published in logs and counters)."""

    UNKNOWN_CONFIG = "unknown_config_index"
    WRONG_SENSOR = "wrong_sensor_type"
    WRONG_SHAPE = "wrong_shape"
    #: Too many of the beams that see the object were not measured (NaN, e.g. a lost packet):
    #: see :mod:`voa_core.scan_coverage`.
    TOO_FEW_MEASURED = "too_few_measured"
    ALL_INVALID = "all_invalid"
    WRONG_EPISODE = "wrong_episode"


class ObservationRejected(ValueError):
    """The observation cannot be used for an update; the belief was not changed."""

    def __init__(self, reason: RejectReason, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class UpdateOutcome:
    """What one accepted observation did to the belief.

    ``degenerate`` is True when no pose explains the observation at all (every likelihood 0):
    the belief is then the prior, unchanged, and the actor says so.
    """

    prior: NDArray[np.float64]
    posterior: NDArray[np.float64]
    likelihood: NDArray[np.float64]
    degenerate: bool
    log_evidence: float


class ActorBelief:
    """Belief over the artifact's pose set, updated with the actor's similarity function.

    Parameters
    ----------
    prior : array_like, shape (P,)
        The drop prior's weights over the pose set.
    grasp_scores : array_like, shape (P, G)
    predicted_observations : ndarray, shape (X, P, ...)
        ``O_hat(p, x)``: (X, P, 360) lidar ranges in m (+inf = no return), or (X, P, H, W)
        depth in m (0 = invalid).
    similarity : voa_core.similarity.Similarity
        The actor's update function ``omega``; ``likelihood[j] = omega(o, O_hat(p_j, x))``,
        the same orientation the artifact's similarity matrices use (row = observation).
        NaN beams of a scan (not measured) are left out of every pose's comparison alike.
    min_measured_fraction : float
        A lidar scan is used only when at least this fraction (in [0, 1]) of the beams on
        which any pose's ``O_hat`` sees the object are measured (not NaN); else it is rejected
        (``too_few_measured``). See :mod:`voa_core.scan_coverage`.
    """

    def __init__(
        self,
        prior: ArrayLike,
        grasp_scores: ArrayLike,
        predicted_observations: NDArray[np.floating],
        similarity: Similarity,
        *,
        min_measured_fraction: float = DEFAULT_MIN_MEASURED_FRACTION,
    ) -> None:
        if not 0.0 <= float(min_measured_fraction) <= 1.0:
            raise ValueError(
                f"min_measured_fraction must be in [0, 1], got {min_measured_fraction}"
            )
        self.min_measured_fraction = float(min_measured_fraction)
        self.prior = as_belief(prior, name="prior")
        self.grasp_scores = np.asarray(grasp_scores, dtype=np.float64)
        n = self.prior.shape[0]
        if self.grasp_scores.ndim != 2 or self.grasp_scores.shape[0] != n:
            raise ValueError(f"grasp_scores must be ({n}, G), got {self.grasp_scores.shape}")
        pred = predicted_observations
        if pred.ndim < 3 or pred.shape[1] != n:
            raise ValueError(f"predicted_observations must be (X, {n}, ...), got {pred.shape}")
        expected_ndim = 3 if similarity.sensor == "lidar" else 4
        if pred.ndim != expected_ndim:
            raise ValueError(
                f"a {similarity.sensor} similarity needs {expected_ndim}-D predicted "
                f"observations, got {pred.ndim}-D"
            )
        self.predicted = pred
        self.similarity = similarity
        self.belief = self.prior.copy()

    @property
    def num_configs(self) -> int:
        return int(self.predicted.shape[0])

    @property
    def observation_shape(self) -> tuple[int, ...]:
        return tuple(self.predicted.shape[2:])

    def reset(self, prior: ArrayLike | None = None) -> None:
        """Start an episode from ``prior`` (default: the drop prior)."""
        self.belief = self.prior.copy() if prior is None else as_belief(prior, self.prior.size)

    def validate(self, observation: ArrayLike, config_index: int, sensor: str) -> NDArray:
        """Check an observation; return it as float32 or raise :class:`ObservationRejected`."""
        if sensor != self.similarity.sensor:
            raise ObservationRejected(
                RejectReason.WRONG_SENSOR,
                f"got a {sensor!r} observation, the update function uses {self.similarity.sensor}",
            )
        if isinstance(config_index, bool) or not 0 <= int(config_index) < self.num_configs:
            raise ObservationRejected(
                RejectReason.UNKNOWN_CONFIG,
                f"configuration {config_index} not in [0, {self.num_configs})",
            )
        obs = np.asarray(observation, dtype=np.float32)
        if obs.shape != self.observation_shape:
            raise ObservationRejected(
                RejectReason.WRONG_SHAPE,
                f"observation shape {obs.shape}, the model predicts {self.observation_shape}",
            )
        if sensor == "lidar":
            if np.any(np.isnan(obs)):
                coverage = self.coverage(obs, int(config_index))
                if not coverage.usable:
                    raise ObservationRejected(RejectReason.TOO_FEW_MEASURED, coverage.describe())
            if not np.any(np.isfinite(obs) & (obs > 0)):
                raise ObservationRejected(RejectReason.ALL_INVALID, "no beam returned a range")
        else:
            valid = np.isfinite(obs) & (obs > 0)
            if not np.any(valid):
                raise ObservationRejected(RejectReason.ALL_INVALID, "no valid depth pixel")
            obs = np.where(valid, obs, 0.0).astype(np.float32)
        return obs

    def coverage(self, ranges: ArrayLike, config_index: int) -> ScanCoverage:
        """How many of configuration ``config_index``'s object beams the scan ``ranges`` (B,)
        measured (:func:`voa_core.scan_coverage.scan_coverage` with this actor's threshold)."""
        return scan_coverage(
            ranges,
            self.predicted[int(config_index)],
            self.similarity,
            min_measured_fraction=self.min_measured_fraction,
        )

    def likelihood(self, observation: ArrayLike, config_index: int, sensor: str) -> NDArray:
        """``omega(o, O_hat(p_j, x))`` for every pose j, shape (P,), after validation."""
        obs = self.validate(observation, config_index, sensor)
        return self.similarity.matrix(obs[None], self.predicted[int(config_index)])[0]

    def update(self, observation: ArrayLike, config_index: int, sensor: str) -> UpdateOutcome:
        """Bayes update with one observation; raises :class:`ObservationRejected` before any
        change to the belief if the observation is unusable."""
        lik = self.likelihood(observation, config_index, sensor)
        prior = self.belief.copy()
        result: BayesResult = bayes_update(prior, lik)
        self.belief = result.posterior
        return UpdateOutcome(
            prior=prior,
            posterior=result.posterior,
            likelihood=lik,
            degenerate=result.degenerate,
            log_evidence=result.log_evidence,
        )

    def update_at_view(
        self, observation: ArrayLike, predicted: NDArray[np.floating], sensor: str
    ) -> UpdateOutcome:
        """Bayes update with an observation from a searched view outside the artifact's
        configurations (issue #23): ``predicted`` (P, ...) is ``O_hat(p, x)`` of every pose at
        that view (:func:`voa_core.view_search.predicted_observations`), validated and compared
        exactly as a configuration's; raises :class:`ObservationRejected` before any change."""
        view = ActorBelief(
            self.belief,
            self.grasp_scores,
            np.asarray(predicted)[None],
            self.similarity,
            min_measured_fraction=self.min_measured_fraction,
        )
        out = view.update(observation, 0, sensor)
        self.belief = view.belief
        return out

    def choose_grasp(self) -> tuple[int, float]:
        """Grasp of maximal expected score under the current belief (lowest index on ties)."""
        return best_grasp(self.belief, self.grasp_scores)
