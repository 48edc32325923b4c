"""The helper's own stochastic sensor model: observations sampled around ``O_hat(p, x)``.

The paper's general VOA takes the expectation over the helper's *predicted observation
probability* ``P_h(o | p, x)``; a stochastic model "would sample from a Gaussian distribution
with this value as the mean and the specified error margins as the standard deviation". This
module is that model for both sensors (issue #15, ``helper_model: own``).

API
---
``StochasticSensorModel(range_noise_std=0.0, beam_dropout=0.0, depth_noise_std=0.0,
pixel_dropout=0.0, dropout_as="not_measured")`` (frozen dataclass, units below):

* ``.perturb(observations, rng, sensor=None) -> ndarray`` one noisy draw per observation, same
  shape, float32 metres (as a ``LaserScan`` or a 32FC1 image carries them).
* ``.sample(predicted, n, rng, sensor=None) -> ndarray`` ``n`` draws per predicted observation:
  lidar ``(M, B)`` -> ``(M, n, B)``; depth ``(M, H, W)`` -> ``(M, n, H, W)``.
* ``.deterministic`` True when every parameter is 0 (a draw is ``O_hat`` itself).
* ``.update_similarity(actor_similarity)`` the similarity that is this model's likelihood for
  the helper's own Bayes update (see the method).
* ``sensor_of(observations)``: ``'lidar'`` for a 2-D batch, ``'depth'`` for a 3-D batch.

Lidar draws (REP 117 beam values, as :mod:`voa_core.similarity` reads them)
---------------------------------------------------------------------------
* A beam of ``O_hat`` with a finite, nonzero range ``r`` (a return, or a finite range beyond
  a similarity's ``max_range``) becomes ``r + N(0, range_noise_std^2)``; a draw ``<= 0`` is
  ``-inf`` (measured, too close), never a negative range.
* ``+inf`` / ``-inf`` / ``0.0`` (no return) stay as they are: noise never creates a return.
* With probability ``beam_dropout`` each beam, independently and whatever it holds, is lost:
  ``NaN`` (not measured, ``dropout_as="not_measured"``, the LDS-01's lost packet) or ``+inf``
  (measured, no echo, ``dropout_as="no_return"``).

Because a ``NaN`` dropout hits every beam with the same probability whatever the pose, a lost
beam carries no information about the pose; the similarities leave it out on both sides, which
is exactly what Bayes' rule does with this model.

Depth draws
-----------
Depth images are ``(H, W)`` metres with 0 (or NaN) = invalid, in the form the similarity
compares (the artifact's ``similarity_input()``: already downsampled, so ``depth_noise_std`` is
the noise of a block mean). A valid pixel ``d`` becomes ``d + N(0, depth_noise_std^2)``; a draw
``<= 0`` and, with probability ``pixel_dropout``, any pixel become 0 (invalid). Invalid pixels
stay invalid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .similarity import LidarGaussian, LidarSimilarity, Similarity

__all__ = ["DROPOUT_KINDS", "StochasticSensorModel", "sensor_of"]

#: What a lost lidar beam reads as: ``"not_measured"`` = NaN, ``"no_return"`` = +inf.
DROPOUT_KINDS = ("not_measured", "no_return")


def sensor_of(observations: ArrayLike) -> str:
    """``'lidar'`` for a batch ``(m, B)`` of scans, ``'depth'`` for a batch ``(m, H, W)``.

    Raises
    ------
    ValueError
        For any other number of dimensions.
    """
    nd = np.ndim(observations)
    if nd == 2:
        return "lidar"
    if nd == 3:
        return "depth"
    raise ValueError(f"a batch of observations is (m, B) or (m, H, W), got {nd}-D")


def _check_prob(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return v


def _check_std(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0 (metres), got {value!r}")
    return v


@dataclass(frozen=True)
class StochasticSensorModel:
    """Noise around the predicted observation (see the module docstring for the rules).

    Attributes
    ----------
    range_noise_std : float
        Standard deviation of a lidar range [m], >= 0.
    beam_dropout : float
        Probability that a lidar beam is lost, in [0, 1].
    depth_noise_std : float
        Standard deviation of a valid depth pixel [m], >= 0.
    pixel_dropout : float
        Probability that a depth pixel is invalid (0), in [0, 1].
    dropout_as : {'not_measured', 'no_return'}
        What a lost lidar beam reads as: NaN (default) or +inf.
    """

    range_noise_std: float = 0.0
    beam_dropout: float = 0.0
    depth_noise_std: float = 0.0
    pixel_dropout: float = 0.0
    dropout_as: str = "not_measured"

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "range_noise_std", _check_std(self.range_noise_std, "range_noise_std")
        )
        object.__setattr__(
            self, "depth_noise_std", _check_std(self.depth_noise_std, "depth_noise_std")
        )
        object.__setattr__(self, "beam_dropout", _check_prob(self.beam_dropout, "beam_dropout"))
        object.__setattr__(self, "pixel_dropout", _check_prob(self.pixel_dropout, "pixel_dropout"))
        if self.dropout_as not in DROPOUT_KINDS:
            raise ValueError(f"dropout_as must be one of {DROPOUT_KINDS}, got {self.dropout_as!r}")

    @property
    def deterministic(self) -> bool:
        """True when a draw always equals ``O_hat`` (every noise parameter is 0)."""
        return (
            self.range_noise_std == 0.0
            and self.beam_dropout == 0.0
            and self.depth_noise_std == 0.0
            and self.pixel_dropout == 0.0
        )

    def deterministic_for(self, sensor: str) -> bool:
        """True when draws for ``sensor`` (``'lidar'`` / ``'depth'``) always equal ``O_hat``."""
        if sensor == "lidar":
            return self.range_noise_std == 0.0 and self.beam_dropout == 0.0
        if sensor == "depth":
            return self.depth_noise_std == 0.0 and self.pixel_dropout == 0.0
        raise ValueError(f"sensor must be 'lidar' or 'depth', got {sensor!r}")

    def perturb(
        self, observations: ArrayLike, rng: np.random.Generator, sensor: str | None = None
    ) -> NDArray[np.floating]:
        """One draw of ``P_h(. | p, x)`` around each predicted observation.

        Parameters
        ----------
        observations : array_like, shape (m, B) or (m, H, W)
            Predicted observations ``O_hat``: lidar ranges [m] (REP 117) or depth images [m],
            0 / NaN = invalid.
        rng : numpy.random.Generator
            Source of every random number (draws are reproducible from its seed).
        sensor : {'lidar', 'depth'}, optional
            Default :func:`sensor_of` the batch.

        Returns
        -------
        ndarray
            Same shape, float32 (as ``LaserScan`` / a 32FC1 image carry them) [m]; lidar with
            NaN / +inf / -inf per the module's rules, depth with 0 = invalid.
        """
        kind = sensor_of(observations) if sensor is None else sensor
        if kind == "lidar":
            return self._perturb_lidar(observations, rng)
        if kind == "depth":
            return self._perturb_depth(observations, rng)
        raise ValueError(f"sensor must be 'lidar' or 'depth', got {kind!r}")

    def sample(
        self,
        predicted: ArrayLike,
        n: int,
        rng: np.random.Generator,
        sensor: str | None = None,
    ) -> NDArray[np.floating]:
        """``n`` independent draws around each predicted observation.

        Parameters
        ----------
        predicted : array_like, shape (M, B) or (M, H, W)
            ``O_hat(p, x)`` of ``M`` poses of one configuration.
        n : int
            Draws per pose, >= 1.
        rng : numpy.random.Generator
        sensor : {'lidar', 'depth'}, optional
            Default :func:`sensor_of` ``predicted``.

        Returns
        -------
        ndarray, shape (M, n, B) or (M, n, H, W)
            ``out[k, s]`` is draw ``s`` for pose ``k`` (dtypes as :meth:`perturb`).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}")
        pred = np.asarray(predicted)
        kind = sensor_of(pred) if sensor is None else sensor
        rep = np.repeat(pred, int(n), axis=0)
        out = self.perturb(rep, rng, kind)
        return out.reshape((pred.shape[0], int(n)) + pred.shape[1:])

    def _perturb_lidar(self, observations: ArrayLike, rng: np.random.Generator) -> NDArray:
        r = np.array(observations, dtype=np.float64)  # a copy: drawn in place
        if r.ndim != 2:
            raise ValueError(f"lidar observations must be (m, B), got shape {r.shape}")
        if self.range_noise_std > 0.0:
            ranged = np.isfinite(r) & (r != 0.0)
            noise = rng.standard_normal(int(ranged.sum()))
            vals = r[ranged] + self.range_noise_std * noise
            vals[vals <= 0.0] = -np.inf
            r[ranged] = vals
        if self.beam_dropout > 0.0:
            lost = rng.random(r.shape) < self.beam_dropout
            r[lost] = np.nan if self.dropout_as == "not_measured" else np.inf
        return r.astype(np.float32)

    def _perturb_depth(self, observations: ArrayLike, rng: np.random.Generator) -> NDArray:
        d = np.array(observations, dtype=np.float32)
        if d.ndim != 3:
            raise ValueError(f"depth observations must be (m, H, W), got shape {d.shape}")
        valid = np.isfinite(d) & (d > 0)
        d[~valid] = 0.0
        if self.depth_noise_std > 0.0:
            noise = rng.standard_normal(int(valid.sum()), dtype=np.float32)
            vals = d[valid] + np.float32(self.depth_noise_std) * noise
            vals[vals <= 0.0] = 0.0
            d[valid] = vals
        if self.pixel_dropout > 0.0:
            d[rng.random(d.shape) < self.pixel_dropout] = 0.0
        return d

    def update_similarity(self, actor_similarity: Similarity) -> Similarity:
        """The similarity whose log is this model's log-likelihood, for the helper's own update.

        Lidar with ``range_noise_std > 0``: :class:`~voa_core.similarity.LidarGaussian` with
        ``sigma = range_noise_std`` and the actor's beam rules (``beam_mask``, range limits,
        ``miss_penalty``). On every pose whose returns match the observation's beam for beam
        this is the model's likelihood up to a pose-independent factor (Gaussian per return;
        NaN dropouts hit every pose alike; the ``(1 - beam_dropout)`` factors count the same
        beams for every such pose); a pose with a return where the observation has none (or
        the converse) is impossible under the model, and the Gaussian charges it
        ``miss_penalty`` per beam instead (a real scan also sees what the model does not).
        Otherwise (noise-free lidar, depth): the actor's similarity itself.

        Use it in log space (``log_matrix`` and :func:`voa_core.belief.bayes_update_log`): a
        small ``sigma`` underflows in linear space.
        """
        if (
            isinstance(actor_similarity, LidarSimilarity)
            and actor_similarity.sensor == "lidar"
            and self.range_noise_std > 0.0
        ):
            return LidarGaussian(
                sigma=self.range_noise_std,
                beam_mask=actor_similarity.beam_mask,
                miss_penalty=actor_similarity.miss_penalty,
                max_range=actor_similarity.max_range,
                min_range=actor_similarity.min_range,
            )
        return actor_similarity
