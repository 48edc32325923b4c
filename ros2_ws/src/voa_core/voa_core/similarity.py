"""Observation similarities omega(o, o') in [0, 1]: the six belief update functions tau1-tau6.

``get(name, **params)`` builds one; ``names()`` lists them. Every object has ``.name``,
``.sensor`` (``'lidar'`` or ``'depth'``), ``sim(a, b) -> float`` for one pair,
``sim.matrix(obs_a, obs_b) -> (n_a, n_b) float64`` for all pairs and
``sim.log_matrix(obs_a, obs_b)``, the same in natural-log space (``-inf`` for 0). In
``voa_core`` a configuration's similarity matrix is ``S = sim.matrix(predicted, predicted)``;
rows are observations, columns hypotheses: ``sim.matrix(observations, predicted)`` row ``i`` is
the (unnormalised) likelihood of observation ``i`` under every pose.

Symmetry: tau1-tau5 are symmetric (``sim(a, b) == sim(b, a)``), and so is tau6 with
``CONTOURS_MATCH_I1`` (default) or ``_I2``. tau6 with ``CONTOURS_MATCH_I3`` is **not**: OpenCV
divides by the first contour's Hu moments, so ``matrix(a, b) != matrix(b, a).T``.

Likelihoods in log space: a similarity that decays exponentially (tau2, tau3) underflows to 0 in
linear space far from the observation (tau3 with ``sigma = 0.02`` m and one one-sided beam:
``exp(-1250)``), which would make every pose "impossible". ``log_matrix`` computes the exponent
directly; :func:`voa_core.belief.bayes_update_log` normalises in log space (log-sum-exp), and
:func:`voa_core.belief.scaled_likelihood` turns log rows into linear rows scaled to a maximum of
1 (Bayes-equivalent) for the matrix API of :mod:`voa_core.voa`. An update is then degenerate only
when the similarity is exactly 0 for every pose (tau1's hard rule, or tau2/tau3 with
``'both_finite'`` and no beam in common).

Lidar (tau1-tau3)
-----------------
An observation is a 1-D array of ``B`` ranges in metres (``B = 360`` for the LDS-01); a batch is
``(n, B)``. Beam values (LaserScan, REP 117; :func:`lidar_beams`):

* finite in ``[min_range, max_range]``: a *return*;
* ``+inf`` (no return), ``-inf`` (too close) and finite values outside the limits: measured,
  *no return*;
* exactly ``0.0``: read as ``+inf`` (no return). The official ROBOTIS LDS-01 driver writes 0.0
  for "no echo", and no real return is at 0 m (the sensor itself is there), so this holds
  whatever ``min_range`` is;
* ``NaN``: **not measured** (a lost packet). A NaN beam is left out of the comparison of that
  pair on both sides, as if neither scan had the beam. Predicted scans ``O_hat`` never contain
  NaN, so in ``matrix(real, predicted)`` the beams left out of row ``i`` are exactly the NaN
  beams of real scan ``i``: every pose's likelihood for that observation uses the same beams.

Finite negative ranges are rejected. Defaults: ``min_range = 0`` and ``max_range = inf`` (no
truncation). The authors' lab code treated readings beyond 1 m as "no object": pass
``max_range=1.0`` to do the same (the predicted scans only contain the object, a real scan also
sees walls; cutting at the workspace radius makes both comparable).

``beam_mask`` decides which of the measured beams are compared:

* ``'either_finite'`` (default): beams where at least one scan has a return. A beam with a return
  in one scan and none in the other is a *mismatch*: it counts as an absolute difference of
  ``miss_penalty`` metres (default 1.0 m). Beams without return in both agree exactly and are
  skipped. So a scan that sees the object where the other sees nothing is never "equal" (tau1)
  and is penalised (tau2, tau3).
* ``'both_finite'``: only beams with a return in both scans are compared; mismatching beams are
  ignored (use when dropouts are pure noise). A pair with no beam in common while either scan
  has a return gets similarity 0 (nothing confirms them); two scans without any return get 1.
* a boolean array of shape ``(B,)``: only those beams are considered, then the
  ``'either_finite'`` rule applies within them.

Distances are Euclidean over the compared beams, in metres. tau2/tau3 use the Gram expansion
``|a|^2 + |b|^2 - 2 a.b`` in float64 (matrix products; rounding error ~1e-13 m^2 in the squared
distance), and squared distances below :data:`REFINE_BELOW_M2` are recomputed beam by beam, so
identical scans give exactly 1. tau1 screens pairs with the same expansion (a necessary
condition) and compares the surviving pairs beam by beam in float64 chunks of at most
:data:`CHUNK_BYTES`. Both scans are converted to float64 before any difference is taken, and a
beam difference within :data:`RANGE_ATOL` (1e-6 m) of the margin counts as inside it: float32
rounding of a range (at most 1.2e-7 m below 4 m, 4.8e-7 m below 16 m) is below the tolerance, so
a float32 and a float64 scan give the same 0/1 at the 8 mm boundary.

Depth (tau4-tau6)
-----------------
An observation is a 2-D ``(H, W)`` float array of depths in metres; a batch is ``(n, H, W)``.
A pixel is *valid* when finite and > 0 (0 or NaN = no depth); its mask is the object mask.
Invalid pixels are set to 0 m for tau4. Matrices are returned as float64.

* ``depth_ssim_structure`` (tau4): the SSIM structure term ``(sigma_ab + c) / (sigma_a sigma_b +
  c)``, ``c = (0.03 L)^2 / 2`` with ``L = data_range`` (default 1.0 m), clipped to [0, 1]. Two
  forms (``form=``):

  - ``'local'`` (default): Wang et al. (2004)'s local statistics, a Gaussian window (11 x 11,
    sigma 1.5 px, reflecting borders), the term averaged over the image. Where a window is flat
    in an image (e.g. the background, or an all-invalid image) the term is ``c / c = 1``
    whatever the other image shows: the structure term ignores luminance and contrast by
    design, so large empty backgrounds pull tau4 towards 1 (crop images to the object region
    to sharpen it).
  - ``'global'``: one window covering the whole image, ``sigma`` over all pixels, as the
    paper's appendix writes the formula. It is close to a correlation coefficient of the two
    depth images, so the flat background does not dominate it.

  ``'local'`` is the default because SSIM, which the paper cites for tau4, is defined with local
  windows, and every artifact built so far used it. Moments are computed in float64 on images
  centred by their mean, with rounding-level variances set to 0 (see
  :class:`DepthSsimStructure`): in float32, ``blur(a^2) - blur(a)^2`` leaves a false local
  standard deviation of ~3e-4 m on a flat surface at 1.4 m, comparable to ``c = 4.5e-4``.
* ``depth_iou`` (tau5): ``|A & B| / |A | B|`` of the valid masks. Two empty masks give **1.0**
  (identical observations "nothing visible" must be maximally similar, so a pose predicted to be
  invisible stays plausible after an empty image); one empty and one non-empty give 0.
* ``depth_contour`` (tau6): the largest external contour of each mask (``cv2.findContours``),
  ``d = cv2.matchShapes(ca, cb, CONTOURS_MATCH_I1)``, similarity ``exp(-k d)`` (default
  ``k = 1``). A mask whose largest contour encloses less than ``min_contour_area`` px^2 (default
  4) has no usable contour and is treated as empty: two such masks give 1, one gives 0.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CHUNK_BYTES",
    "RANGE_ATOL",
    "REFINE_BELOW_M2",
    "SSIM_FORMS",
    "DepthContour",
    "DepthIoU",
    "DepthSimilarity",
    "DepthSsimStructure",
    "LidarEquivalence",
    "LidarExpNorm",
    "LidarGaussian",
    "LidarSimilarity",
    "Similarity",
    "depth_masks",
    "get",
    "lidar_beams",
    "lidar_returns",
    "mask_iou_matrix",
    "names",
]

#: Working-memory budget (bytes) of one chunk of pairwise beam or pixel comparisons.
CHUNK_BYTES = 32 * 2**20
#: Absolute tolerance (m) on lidar range differences compared with a margin (compared in
#: float64): coarser than the float32 rounding of any range below 16 m, far below a margin.
RANGE_ATOL = 1e-6
#: Squared lidar distances (m^2) below this are recomputed beam by beam (exact), not by Gram.
REFINE_BELOW_M2 = 1e-4


class Similarity(ABC):
    """Base class: an observation similarity in [0, 1]."""

    name: ClassVar[str]
    sensor: ClassVar[str]

    @abstractmethod
    def matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """All pairwise similarities, ``(n_a, n_b)`` float64 in [0, 1]."""

    def log_matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """All pairwise ``log(omega)``, ``(n_a, n_b)`` float64 in ``[-inf, 0]``.

        The default takes the log of :meth:`matrix`; similarities defined by an exponent
        (tau2, tau3) compute it directly, so it does not underflow where ``omega`` does.
        """
        with np.errstate(divide="ignore"):
            return np.log(self.matrix(obs_a, obs_b))

    @abstractmethod
    def _single_ndim(self) -> int: ...

    def __call__(self, a: ArrayLike, b: ArrayLike) -> float:
        """Similarity of one pair of observations (float in [0, 1])."""
        aa, bb = np.asarray(a), np.asarray(b)
        nd = self._single_ndim()
        if aa.ndim != nd or bb.ndim != nd:
            raise ValueError(
                f"{self.name} compares {nd}-D observations, got shapes {aa.shape} and {bb.shape}"
            )
        return float(self.matrix(aa[None], bb[None])[0, 0])

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in sorted(vars(self).items()))
        return f"{type(self).__name__}({params})"


def _numeric(a: ArrayLike, name: str) -> NDArray[Any]:
    arr = np.asarray(a)
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    return arr


def lidar_beams(
    scans: ArrayLike, *, min_range: float = 0.0, max_range: float = math.inf
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    """Ranges, return mask and measured mask of a batch of lidar scans (module rules).

    Parameters
    ----------
    scans : array_like, shape (n, B)
        Ranges in metres (any float dtype; converted to float64). ``+inf``, ``-inf``, ``0.0``
        and finite values outside ``[min_range, max_range]``: measured, no return. ``NaN``: not
        measured.
    min_range, max_range : float
        Returns outside ``[min_range, max_range]`` count as no return (m).

    Returns
    -------
    ranges : ndarray, shape (n, B), float64
        Ranges in metres, 0 where there is no return.
    has_return : ndarray, shape (n, B), bool
    measured : ndarray, shape (n, B), bool
        False exactly for the NaN beams.

    Raises
    ------
    ValueError
        On a wrong dimension or finite negative ranges.
    """
    r = _numeric(scans, "scans").astype(np.float64)
    if r.ndim != 2:
        raise ValueError(f"lidar scans must have shape (n, B), got {r.shape}")
    fin = np.isfinite(r)
    if np.any(r[fin] < 0):
        raise ValueError("lidar ranges must be >= 0 (use inf/NaN for no return)")
    # 0.0 is the LDS-01 driver's "no echo", never a return.
    has = fin & (r != 0.0) & (r >= min_range) & (r <= max_range)
    return np.where(has, r, 0.0), has, ~np.isnan(r)


def lidar_returns(
    scans: ArrayLike, *, min_range: float = 0.0, max_range: float = math.inf
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Ranges and return mask of a batch of lidar scans (:func:`lidar_beams` without the
    measured mask; a NaN beam has no return).

    Parameters
    ----------
    scans : array_like, shape (n, B)
        Ranges in metres.
    min_range, max_range : float
        Returns outside ``[min_range, max_range]`` count as no return (m).

    Returns
    -------
    ranges : ndarray, shape (n, B), float64
        Ranges with 0 where there is no return.
    has_return : ndarray, shape (n, B), bool

    Raises
    ------
    ValueError
        On a wrong dimension or finite negative ranges.
    """
    r, has, _ = lidar_beams(scans, min_range=min_range, max_range=max_range)
    return r, has


@dataclass(frozen=True)
class _Beams:
    """Prepared pair of lidar batches: ranges (0 where no return), float 0/1 return masks, and
    per pair the common returns and each side's returns on beams the other side measured."""

    ra: NDArray[np.float64]  # (n_a, B), m
    fa: NDArray[np.float64]  # (n_a, B)
    rb: NDArray[np.float64]  # (n_b, B), m
    fb: NDArray[np.float64]  # (n_b, B)
    common: NDArray[np.float64]  # (n_a, n_b)
    na: NDArray[np.float64]  # (n_a, n_b)
    nb: NDArray[np.float64]  # (n_a, n_b)


class LidarSimilarity(Similarity):
    """Common beam handling of tau1-tau3 (see the module docstring for the rules).

    Parameters
    ----------
    beam_mask : {'either_finite', 'both_finite'} or array_like of bool, shape (B,)
    miss_penalty : float
        Absolute difference (m) charged for a beam with a return in only one scan, >= 0.
    max_range, min_range : float
        Range limits (m) outside which a reading is no return.
    """

    sensor: ClassVar[str] = "lidar"

    def __init__(
        self,
        *,
        beam_mask: str | ArrayLike = "either_finite",
        miss_penalty: float = 1.0,
        max_range: float = math.inf,
        min_range: float = 0.0,
    ) -> None:
        if isinstance(beam_mask, str):
            if beam_mask not in ("either_finite", "both_finite"):
                raise ValueError(
                    f"beam_mask must be 'either_finite', 'both_finite' or a bool array, "
                    f"got {beam_mask!r}"
                )
            self.beam_mask: str | NDArray[np.bool_] = beam_mask
        else:
            m = np.asarray(beam_mask)
            if m.dtype != np.bool_ or m.ndim != 1:
                raise ValueError("an explicit beam_mask must be a 1-D boolean array (B,)")
            self.beam_mask = m.copy()
        if not (math.isfinite(miss_penalty) and miss_penalty >= 0):
            raise ValueError("miss_penalty must be finite and >= 0 (metres)")
        if math.isnan(max_range) or math.isnan(min_range) or not 0 <= min_range <= max_range:
            raise ValueError("need 0 <= min_range <= max_range")
        self.miss_penalty = float(miss_penalty)
        self.max_range = float(max_range)
        self.min_range = float(min_range)

    def _single_ndim(self) -> int:
        return 1

    def _prepare(self, obs_a: ArrayLike, obs_b: ArrayLike) -> _Beams:
        ra, fa, ma = lidar_beams(obs_a, min_range=self.min_range, max_range=self.max_range)
        rb, fb, mb = lidar_beams(obs_b, min_range=self.min_range, max_range=self.max_range)
        if ra.shape[1] != rb.shape[1]:
            raise ValueError(f"scans have {ra.shape[1]} and {rb.shape[1]} beams")
        if isinstance(self.beam_mask, np.ndarray):
            if self.beam_mask.shape != (ra.shape[1],):
                raise ValueError(
                    f"beam_mask has shape {self.beam_mask.shape}, scans have {ra.shape[1]} beams"
                )
            # Beams outside the mask are treated as not measured in either scan.
            fa &= self.beam_mask
            fb &= self.beam_mask
            ma &= self.beam_mask
            mb &= self.beam_mask
            ra = np.where(fa, ra, 0.0)
            rb = np.where(fb, rb, 0.0)
        fa64, fb64 = fa.astype(np.float64), fb.astype(np.float64)
        # A pair compares a beam only where both scans measured it, so the returns that count
        # for one scan depend on the other's measured mask: na[i, j] = returns of a_i on beams
        # measured in b_j (a return implies measured, so these are matrix products).
        common = fa64 @ fb64.T
        na = fa64 @ mb.astype(np.float64).T
        nb = ma.astype(np.float64) @ fb64.T
        return _Beams(ra, fa64, rb, fb64, common, na, nb)

    @property
    def _either(self) -> bool:
        return not (isinstance(self.beam_mask, str) and self.beam_mask == "both_finite")

    def squared_distance(
        self, obs_a: ArrayLike, obs_b: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Squared Euclidean distance over the compared beams, and the "no evidence" mask.

        Parameters
        ----------
        obs_a : array_like, shape (n_a, B)
        obs_b : array_like, shape (n_b, B)

        Returns
        -------
        d2 : ndarray, shape (n_a, n_b), float64, m^2
        no_evidence : ndarray, shape (n_a, n_b), bool
            ``'both_finite'`` pairs without a common return while either has one (similarity
            0 by the module's rule); all False for the other rules.
        """
        bm = self._prepare(obs_a, obs_b)
        ra, fa, rb, fb, common, na, nb = bm.ra, bm.fa, bm.rb, bm.fb, bm.common, bm.na, bm.nb
        d2 = np.maximum((ra * ra) @ fb.T + fa @ (rb * rb).T - 2.0 * (ra @ rb.T), 0.0)
        # The Gram expansion loses ~1e-15 * |r|^2 to cancellation, which sqrt() would turn into
        # ~1e-7 for near-identical scans: recompute the small distances beam by beam.
        ii, jj = np.nonzero(d2 < REFINE_BELOW_M2)
        step = max(1, CHUNK_BYTES // max(1, 24 * ra.shape[1]))
        for s in range(0, ii.shape[0], step):
            i, j = ii[s : s + step], jj[s : s + step]
            diff = ra[i] - rb[j]
            d2[i, j] = np.einsum("mb,mb->m", fa[i] * fb[j], diff * diff)
        if self._either:
            d2 = d2 + self.miss_penalty**2 * (na + nb - 2.0 * common)
            no_ev = np.zeros(d2.shape, dtype=bool)
        else:
            no_ev = (common < 0.5) & ((na + nb) > 0.5)
        return np.maximum(d2, 0.0), no_ev


class LidarEquivalence(LidarSimilarity):
    """tau1: 1 if every compared beam differs by at most ``margin`` metres, else 0.

    Parameters
    ----------
    margin : float
        Per-beam tolerance in metres, default 0.008 (8 mm, the paper's value).
    **kwargs
        Beam handling, see :class:`LidarSimilarity`. With ``'either_finite'`` a beam with a
        return in one scan only is a difference of ``miss_penalty`` (> margin by default), so
        the scans are not equivalent.

    Notes
    -----
    The margin rule is reflexive and symmetric but not transitive, so the induced "equivalence"
    is not a partition of the poses in general.
    """

    name: ClassVar[str] = "lidar_equivalence"

    def __init__(self, *, margin: float = 0.008, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError("margin must be finite and >= 0 (metres)")
        self.margin = float(margin)

    def matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """Pairwise tau1, ``(n_a, n_b)`` float64 of 0/1 (chunked over rows of ``obs_a``)."""
        bm = self._prepare(obs_a, obs_b)
        ra, fa, rb, fb, common, na, nb = bm.ra, bm.fa, bm.rb, bm.fb, bm.common, bm.na, bm.nb
        n_a, n_b, n_beams = ra.shape[0], rb.shape[0], ra.shape[1]
        lim = self.margin + RANGE_ATOL
        ok = np.ones((n_a, n_b), dtype=bool)
        fa_b, fb_b = fa.astype(bool), fb.astype(bool)
        if self._either:
            if self.miss_penalty > lim:
                ok &= (na + nb - 2.0 * common) < 0.5
        else:
            ok &= ~((common < 0.5) & ((na + nb) > 0.5))
        # Necessary condition (max |diff| <= lim => sum diff^2 <= lim^2 * common), from the cheap
        # Gram expansion: only the surviving candidate pairs are checked beam by beam.
        d2 = (ra * ra) @ fb.T + fa @ (rb * rb).T - 2.0 * (ra @ rb.T)
        ok &= d2 <= lim * lim * common + 1e-9
        ii, jj = np.nonzero(ok)
        step = max(1, CHUNK_BYTES // max(1, 18 * n_beams))
        for s in range(0, ii.shape[0], step):
            i, j = ii[s : s + step], jj[s : s + step]
            bad = ((np.abs(ra[i] - rb[j]) > lim) & fa_b[i] & fb_b[j]).any(axis=1)
            ok[i[bad], j[bad]] = False
        return ok.astype(np.float64)


class LidarExpNorm(LidarSimilarity):
    """tau2: ``exp(-||a - b||)``, Euclidean norm over the compared beams in metres."""

    name: ClassVar[str] = "lidar_exp_norm"

    def matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """Pairwise tau2, ``(n_a, n_b)`` float64 in (0, 1]."""
        return np.exp(self.log_matrix(obs_a, obs_b))

    def log_matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """Pairwise ``log(tau2) = -||a - b||``, ``(n_a, n_b)`` float64 (``-inf``: no evidence)."""
        d2, no_ev = self.squared_distance(obs_a, obs_b)
        out = -np.sqrt(d2)
        out[no_ev] = -np.inf
        return out


class LidarGaussian(LidarSimilarity):
    """tau3: ``exp(-||a - b||^2 / (2 sigma^2))`` (isotropic Gaussian, identity covariance).

    Parameters
    ----------
    sigma : float
        Standard deviation in metres, > 0; default 1.0 (the paper's identity covariance).
    **kwargs
        Beam handling, see :class:`LidarSimilarity`.
    """

    name: ClassVar[str] = "lidar_gaussian"

    def __init__(self, *, sigma: float = 1.0, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        if not (math.isfinite(sigma) and sigma > 0):
            raise ValueError("sigma must be finite and > 0 (metres)")
        self.sigma = float(sigma)

    def matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """Pairwise tau3, ``(n_a, n_b)`` float64 in [0, 1]."""
        return np.exp(self.log_matrix(obs_a, obs_b))

    def log_matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """Pairwise ``log(tau3) = -||a - b||^2 / (2 sigma^2)``, ``(n_a, n_b)`` float64.

        Finite wherever the pair has evidence (``-inf`` only for ``'both_finite'`` pairs
        without a common return), however small ``sigma``: use it for Bayes updates.
        """
        d2, no_ev = self.squared_distance(obs_a, obs_b)
        out = -d2 / (2.0 * self.sigma**2)
        out[no_ev] = -np.inf
        return out


def depth_masks(images: ArrayLike) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Depth batch with invalid pixels zeroed, and the valid (object) masks.

    Parameters
    ----------
    images : array_like, shape (n, H, W)
        Depth in metres; 0, negative-free; NaN/inf/0 = invalid.

    Returns
    -------
    depth : ndarray, shape (n, H, W), float32
        Depth with invalid pixels set to 0.
    valid : ndarray, shape (n, H, W), bool
        Finite and > 0.

    Raises
    ------
    ValueError
        On a wrong dimension, empty images or finite negative depths.
    """
    d, valid = _depth64(images)
    return d.astype(np.float32), valid


def _depth64(images: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`depth_masks` in float64 (no rounding of float64 input)."""
    d = _numeric(images, "depth images").astype(np.float64)
    if d.ndim != 3 or d.shape[1] == 0 or d.shape[2] == 0:
        raise ValueError(f"depth images must have shape (n, H, W), got {d.shape}")
    fin = np.isfinite(d)
    if np.any(d[fin] < 0):
        raise ValueError("depth values must be >= 0 (use 0 or NaN for invalid)")
    valid = fin & (d > 0)
    return np.where(valid, d, 0.0), valid


class DepthSimilarity(Similarity):
    """Common input handling of tau4-tau6 (depth images, see the module docstring)."""

    sensor: ClassVar[str] = "depth"

    def _single_ndim(self) -> int:
        return 2

    @staticmethod
    def _pair_shapes(a: NDArray[Any], b: NDArray[Any]) -> None:
        if a.shape[1:] != b.shape[1:]:
            raise ValueError(f"image sizes differ: {a.shape[1:]} vs {b.shape[1:]}")


#: Most channels one cv2.GaussianBlur call takes (OpenCV 5 Python bindings: 128).
_CV_MAX_CHANNELS = 128
#: Local variances at or below this fraction of the local mean square (m^2 / m^2) are float64
#: rounding of ``E[a^2] - E[a]^2`` (a few ulps of each of the 22 taps), not structure: set to 0.
_VAR_RTOL = 64 * float(np.finfo(np.float64).eps)

SSIM_FORMS = ("local", "global")


class DepthSsimStructure(DepthSimilarity):
    """tau4: SSIM structure term of two depth images, clipped to [0, 1].

    ``s = (sigma_ab + c) / (sigma_a sigma_b + c)`` with ``c = (0.03 L)^2 / 2`` (m^2).

    Parameters
    ----------
    data_range : float
        ``L`` in ``c = (0.03 L)^2 / 2``, metres (> 0); default 1.0.
    window : int
        Odd Gaussian window size in pixels, default 11 (``form='local'``).
    window_sigma : float
        Gaussian window standard deviation in pixels, default 1.5 (``form='local'``).
    form : {'local', 'global'}
        ``'local'`` (default): Wang et al.'s windowed statistics, the term averaged over the
        pixels. ``'global'``: standard deviations and covariance over the whole image, as the
        paper's appendix writes it. See the module docstring for the choice of default.

    Notes
    -----
    Numerics: each image is converted to float64 and centred by its mean (the term is
    invariant to adding a constant to an image: the normalised window preserves constants, also
    at the reflected borders), moments are ``blur(a^2) - blur(a)^2`` in float64, variances
    below :data:`_VAR_RTOL` times the local mean square are set to 0 (exactly flat windows stay
    flat) and covariances are clipped to ``[-sigma_a sigma_b, sigma_a sigma_b]``
    (Cauchy-Schwarz). The result agrees with a direct two-pass windowed sum to ~1e-12.
    """

    name: ClassVar[str] = "depth_ssim_structure"

    def __init__(
        self,
        *,
        data_range: float = 1.0,
        window: int = 11,
        window_sigma: float = 1.5,
        form: str = "local",
    ):
        if not (math.isfinite(data_range) and data_range > 0):
            raise ValueError("data_range must be finite and > 0 (metres)")
        if int(window) != window or window < 1 or window % 2 == 0:
            raise ValueError("window must be a positive odd integer")
        if not (math.isfinite(window_sigma) and window_sigma > 0):
            raise ValueError("window_sigma must be > 0")
        if form not in SSIM_FORMS:
            raise ValueError(f"form must be one of {SSIM_FORMS}, got {form!r}")
        self.data_range = float(data_range)
        self.window = int(window)
        self.window_sigma = float(window_sigma)
        self.form = str(form)

    @property
    def c(self) -> float:
        """Stabilising constant ``(0.03 L)^2 / 2`` in m^2."""
        return (0.03 * self.data_range) ** 2 / 2.0

    def _blur(self, stack: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gaussian-window mean of each image of an ``(H, W, m)`` float64 stack (same shape)."""
        k = (self.window, self.window)

        def blur(part: NDArray[np.float64]) -> NDArray[np.float64]:
            res = cv2.GaussianBlur(
                np.ascontiguousarray(part),
                k,
                self.window_sigma,
                sigmaY=self.window_sigma,
                borderType=cv2.BORDER_REFLECT,
            )
            return np.asarray(res, dtype=np.float64).reshape(part.shape)

        if stack.shape[2] <= _CV_MAX_CHANNELS:
            return blur(stack)
        out = np.empty_like(stack)
        for s in range(0, stack.shape[2], _CV_MAX_CHANNELS):
            out[:, :, s : s + _CV_MAX_CHANNELS] = blur(stack[:, :, s : s + _CV_MAX_CHANNELS])
        return out

    def _local_moments(
        self, stack: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Local mean and standard deviation (m) of a centred ``(H, W, m)`` stack."""
        mu = self._blur(stack)
        ex2 = self._blur(stack * stack)
        var = ex2 - mu * mu
        var[var <= _VAR_RTOL * ex2] = 0.0
        return mu, np.sqrt(var)

    @staticmethod
    def _centred(obs: ArrayLike) -> NDArray[np.float64]:
        d, _ = _depth64(obs)
        return d - d.mean(axis=(1, 2), keepdims=True)

    def matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """Pairwise tau4, ``(n_a, n_b)`` float64 in [0, 1]."""
        da, db = self._centred(obs_a), self._centred(obs_b)
        self._pair_shapes(da, db)
        if self.form == "global":
            return self._global(da, db)
        return self._local(da, db)

    def _global(self, da: NDArray[np.float64], db: NDArray[np.float64]) -> NDArray[np.float64]:
        fa = da.reshape(da.shape[0], -1)
        fb = db.reshape(db.shape[0], -1)
        npx = fa.shape[1]
        sd_a = np.sqrt(np.einsum("ij,ij->i", fa, fa) / npx)
        sd_b = np.sqrt(np.einsum("ij,ij->i", fb, fb) / npx)
        sab = sd_a[:, None] * sd_b[None, :]
        cov = np.clip((fa @ fb.T) / npx, -sab, sab)
        return np.clip((cov + self.c) / (sab + self.c), 0.0, 1.0)

    def _local(self, da: NDArray[np.float64], db: NDArray[np.float64]) -> NDArray[np.float64]:
        h, w = da.shape[1:]
        bstack = np.ascontiguousarray(np.moveaxis(db, 0, -1))  # (H, W, n_b)
        mu_b, sd_b = self._local_moments(bstack)
        astack = np.ascontiguousarray(np.moveaxis(da, 0, -1))
        mu_a_all, sd_a_all = self._local_moments(astack)
        c = self.c
        out = np.empty((da.shape[0], db.shape[0]))
        # ~5 float64 (H, W, step) temporaries per chunk of hypotheses.
        step = max(1, min(db.shape[0], CHUNK_BYTES // max(1, 40 * h * w)))
        for i in range(da.shape[0]):
            a = np.ascontiguousarray(astack[:, :, i : i + 1])
            mu_a, sd_a = mu_a_all[:, :, i : i + 1], sd_a_all[:, :, i : i + 1]
            for s in range(0, db.shape[0], step):
                sl = slice(s, s + step)
                # In place: this loop is the cost of tau4 (one blur per pair of images).
                cov = self._blur(a * bstack[:, :, sl])
                tmp = np.multiply(mu_a, mu_b[:, :, sl])
                cov -= tmp
                np.multiply(sd_a, sd_b[:, :, sl], out=tmp)
                np.minimum(cov, tmp, out=cov)
                tmp *= -1.0
                np.maximum(cov, tmp, out=cov)
                cov += c
                tmp -= c  # -(sd_a sd_b + c)
                cov /= tmp
                out[i, sl] = -cov.mean(axis=(0, 1))
        return np.clip(out, 0.0, 1.0)


class DepthIoU(DepthSimilarity):
    """tau5: intersection over union of the valid-pixel masks (two empty masks: 1.0)."""

    name: ClassVar[str] = "depth_iou"

    def matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """Pairwise tau5, ``(n_a, n_b)`` float64 in [0, 1] (one matrix product)."""
        _, ma = depth_masks(obs_a)
        _, mb = depth_masks(obs_b)
        self._pair_shapes(ma, mb)
        return mask_iou_matrix(ma, mb)


def mask_iou_matrix(ma: NDArray[np.bool_], mb: NDArray[np.bool_]) -> NDArray[np.float64]:
    """IoU of every pair of boolean masks ``(n_a, H, W)`` x ``(n_b, H, W)`` (empty-empty = 1)."""
    npx = ma.shape[1] * ma.shape[2]
    dt: type[np.floating[Any]] = np.float32 if npx < 2**24 else np.float64  # exact counts
    fa = ma.reshape(ma.shape[0], -1).astype(dt)
    fb = mb.reshape(mb.shape[0], -1).astype(dt)
    inter = (fa @ fb.T).astype(np.float64)
    union = fa.sum(axis=1, dtype=np.float64)[:, None] + fb.sum(axis=1, dtype=np.float64) - inter
    empty = union < 0.5
    out = np.where(empty, 1.0, inter / np.where(empty, 1.0, union))
    return np.clip(out, 0.0, 1.0)


class DepthContour(DepthSimilarity):
    """tau6: ``exp(-k * matchShapes(largest contour a, largest contour b))``.

    Parameters
    ----------
    k : float
        Decay rate (> 0) mapping the OpenCV shape distance to [0, 1]; default 1.0.
    method : int
        ``cv2.CONTOURS_MATCH_I1`` (default), ``_I2`` or ``_I3``. I1 and I2 are symmetric in the
        two contours; I3 (``max |m_a - m_b| / |m_a|`` over the log Hu moments) is not.
    min_contour_area : float
        Contours enclosing less area (px^2) count as no contour; default 4.
    """

    name: ClassVar[str] = "depth_contour"

    def __init__(
        self,
        *,
        k: float = 1.0,
        method: int = cv2.CONTOURS_MATCH_I1,
        min_contour_area: float = 4.0,
    ) -> None:
        if not (math.isfinite(k) and k > 0):
            raise ValueError("k must be finite and > 0")
        valid = (cv2.CONTOURS_MATCH_I1, cv2.CONTOURS_MATCH_I2, cv2.CONTOURS_MATCH_I3)
        if method not in valid:
            raise ValueError(f"method must be one of {valid}, got {method!r}")
        if not (math.isfinite(min_contour_area) and min_contour_area >= 0):
            raise ValueError("min_contour_area must be >= 0")
        self.k = float(k)
        self.method = int(method)
        self.min_contour_area = float(min_contour_area)

    def largest_contour(self, mask: NDArray[np.bool_]) -> NDArray[np.int32] | None:
        """Largest external contour ``(m, 1, 2)`` int32 of a 2-D mask, or None if unusable."""
        contours, _ = cv2.findContours(
            mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
        )
        if not contours:
            return None
        areas = [cv2.contourArea(c) for c in contours]
        best = int(np.argmax(areas))
        if areas[best] < self.min_contour_area or areas[best] <= 0:
            return None
        return np.asarray(contours[best], dtype=np.int32)

    def matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """Pairwise tau6, ``(n_a, n_b)`` float64 in [0, 1] (contours extracted once each)."""
        _, ma = depth_masks(obs_a)
        _, mb = depth_masks(obs_b)
        self._pair_shapes(ma, mb)
        ca = [self.largest_contour(m) for m in ma]
        cb = [self.largest_contour(m) for m in mb]
        out = np.zeros((len(ca), len(cb)))
        for i, a in enumerate(ca):
            for j, b in enumerate(cb):
                if a is None or b is None:
                    out[i, j] = 1.0 if (a is None and b is None) else 0.0
                    continue
                d = float(cv2.matchShapes(a, b, self.method, 0.0))
                out[i, j] = math.exp(-self.k * d) if math.isfinite(d) and d >= 0 else 0.0
        return out


_REGISTRY: dict[str, type[Similarity]] = {
    cls.name: cls
    for cls in (
        LidarEquivalence,
        LidarExpNorm,
        LidarGaussian,
        DepthSsimStructure,
        DepthIoU,
        DepthContour,
    )
}


def names() -> list[str]:
    """Valid similarity names, in the paper's order tau1..tau6."""
    return list(_REGISTRY)


def get(name: str, **params: Any) -> Similarity:
    """Build the similarity called ``name`` with keyword ``params``.

    Parameters
    ----------
    name : str
        One of :func:`names`: ``lidar_equivalence`` (tau1), ``lidar_exp_norm`` (tau2),
        ``lidar_gaussian`` (tau3), ``depth_ssim_structure`` (tau4), ``depth_iou`` (tau5),
        ``depth_contour`` (tau6).
    **params
        Constructor parameters of that class (e.g. ``margin=0.008``, ``sigma=1.0``,
        ``beam_mask='both_finite'``, ``max_range=1.0``, ``k=1.0``).

    Returns
    -------
    Similarity

    Raises
    ------
    KeyError
        For an unknown name (the message lists the valid ones).
    TypeError
        For a parameter the class does not take.
    ValueError
        For an invalid parameter value.
    """
    try:
        cls = _REGISTRY[name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown similarity {name!r}; valid names: {', '.join(names())}") from None
    return cls(**params)
