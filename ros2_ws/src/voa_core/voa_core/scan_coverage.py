"""Is a real lidar scan usable? The measured-beam rule shared by the helper and the actor.

A LaserScan beam that is ``NaN`` was **not measured** (a lost LDS-01 packet, a beam the driver
could not read), unlike ``+inf`` (measured, no return). The similarities (tau1-tau3) leave NaN
beams out of the comparison on both sides, so a scan with a few lost beams still gives a valid
likelihood, but one that lost the beams where the object is gives none worth having.

Rule: for configuration ``x``, the *object beams* are those on which at least one pose's
predicted scan ``O_hat(p, x)`` has a return (within the similarity's ``[min_range,
max_range]`` and, for an explicit ``beam_mask``, inside it). The scan is usable when at least
``min_measured_fraction`` of the object beams are measured (not NaN). When no pose's prediction
sees the object on any beam, no object beam can be lost and the fraction is 1.

The helper checks a scan with this rule before it sends it (and takes the next scan if it
fails); the actor checks it again on receipt (a counted rejection if it fails).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .similarity import LidarSimilarity, Similarity, lidar_beams

__all__ = ["DEFAULT_MIN_MEASURED_FRACTION", "ScanCoverage", "object_beams", "scan_coverage"]

#: Default ``min_measured_fraction``: one lost LDS-01 packet (6 of 360 beams) can take at most
#: 6 object beams; 0.8 still accepts that for an object seen on 30 beams or more.
DEFAULT_MIN_MEASURED_FRACTION = 0.8


@dataclass(frozen=True)
class ScanCoverage:
    """How much of the object region a scan measured.

    Attributes
    ----------
    object_beams : int
        Beams on which some pose's predicted scan has a return.
    measured : int
        Object beams the scan measured (not NaN).
    lost : int
        NaN beams of the scan, object beams or not.
    min_measured_fraction : float
        The threshold the verdict used.
    """

    object_beams: int
    measured: int
    lost: int
    min_measured_fraction: float

    @property
    def fraction(self) -> float:
        """``measured / object_beams`` (1.0 when there is no object beam)."""
        return 1.0 if self.object_beams == 0 else self.measured / self.object_beams

    @property
    def usable(self) -> bool:
        """True when :attr:`fraction` >= ``min_measured_fraction``."""
        return self.fraction >= self.min_measured_fraction

    def describe(self) -> str:
        """One line for logs and rejections."""
        return (
            f"{self.measured} of {self.object_beams} object beams measured "
            f"({self.fraction:.0%}, need {self.min_measured_fraction:.0%}); "
            f"{self.lost} beams not measured (NaN)"
        )


def _limits(similarity: Similarity | None) -> tuple[float, float, NDArray[np.bool_] | None]:
    if isinstance(similarity, LidarSimilarity):
        mask = similarity.beam_mask if isinstance(similarity.beam_mask, np.ndarray) else None
        return similarity.min_range, similarity.max_range, mask
    return 0.0, math.inf, None


def object_beams(predicted: ArrayLike, similarity: Similarity | None = None) -> NDArray[np.bool_]:
    """Beams on which any pose's predicted scan has a return.

    Parameters
    ----------
    predicted : array_like, shape (P, B)
        ``O_hat(p, x)`` for every pose of one configuration, ranges in m (REP 117).
    similarity : LidarSimilarity, optional
        The update function: its ``min_range`` / ``max_range`` decide what a return is, and an
        explicit ``beam_mask`` limits the beams. Default: every finite nonzero range.

    Returns
    -------
    ndarray, shape (B,), bool
    """
    lo, hi, mask = _limits(similarity)
    _, has_return, _ = lidar_beams(predicted, min_range=lo, max_range=hi)
    beams = np.any(has_return, axis=0)
    return beams & mask if mask is not None and mask.shape == beams.shape else beams


def scan_coverage(
    ranges: ArrayLike,
    predicted: ArrayLike,
    similarity: Similarity | None = None,
    *,
    min_measured_fraction: float = DEFAULT_MIN_MEASURED_FRACTION,
) -> ScanCoverage:
    """Apply the module's rule to one real scan.

    Parameters
    ----------
    ranges : array_like, shape (B,)
        The real scan, m (REP 117; NaN = not measured).
    predicted : array_like, shape (P, B)
        ``O_hat(p, x)`` of the configuration the scan was taken from.
    similarity : LidarSimilarity, optional
        See :func:`object_beams`.
    min_measured_fraction : float
        Threshold in [0, 1].

    Returns
    -------
    ScanCoverage

    Raises
    ------
    ValueError
        Shapes that do not match, or a threshold outside [0, 1].
    """
    if not 0.0 <= float(min_measured_fraction) <= 1.0:
        raise ValueError(f"min_measured_fraction must be in [0, 1], got {min_measured_fraction}")
    r = np.asarray(ranges, dtype=np.float64)
    pred = np.asarray(predicted)
    if r.ndim != 1 or pred.ndim != 2 or pred.shape[1] != r.shape[0]:
        raise ValueError(f"need ranges (B,) and predicted (P, B), got {r.shape}, {pred.shape}")
    seen = object_beams(pred, similarity)
    lost = np.isnan(r)
    return ScanCoverage(
        object_beams=int(seen.sum()),
        measured=int((seen & ~lost).sum()),
        lost=int(lost.sum()),
        min_measured_fraction=float(min_measured_fraction),
    )
