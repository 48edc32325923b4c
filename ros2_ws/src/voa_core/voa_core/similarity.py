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

Calibrated likelihoods (issue 21)
---------------------------------
Two proper measurement models, built by :func:`get` but listed by :func:`likelihood_names`, not
:func:`names` (which stays tau1-tau6, the defaults of specs and evaluations):

* ``lidar_beam_model`` (:class:`LidarBeamModel`): the per-beam mixture of *Probabilistic
  Robotics* ch. 6 (hit / short / max / random), with its own return probability on beams
  predicted to have none, raised to a correlation exponent ``alpha``;
* ``depth_pixel_model`` (:class:`DepthPixelModel`): a Gaussian + uniform residual on pixels
  valid in both images and probabilities of the valid / invalid mismatches, same exponent.

Both are **asymmetric**: the first argument is the real observation (its NaN beams are left out
for every pose), the second the predicted one. ``log_likelihood(real, predicted)`` is the model's
log density; ``log_matrix`` / ``matrix`` subtract a bound per real observation so that ``matrix``
is in [0, 1] like the other similarities (Bayes-equivalent). Their parameters are fitted from
real readings by :mod:`voa_core.likelihood_fit`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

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
    "DepthPixelModel",
    "DepthSimilarity",
    "DepthSsimStructure",
    "LidarEquivalence",
    "LidarBeamModel",
    "LidarExpNorm",
    "LidarGaussian",
    "LidarReadings",
    "LidarSimilarity",
    "Similarity",
    "depth_masks",
    "get",
    "likelihood_names",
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


# ---------------------------------------------------------------------------------------------
# Calibrated observation likelihoods (issue 21): proper per-beam / per-pixel measurement models.
# ---------------------------------------------------------------------------------------------

_SQRT_2PI = math.sqrt(2.0 * math.pi)
#: A likelihood component below ``2**-60`` times the smallest other (additive, > 0) component of
#: the same beam or pixel cannot change the float64 sum: such Gaussian terms are not evaluated.
_NEGLIGIBLE_LOG2 = 60.0


def _prob(value: float, name: str, *, open_low: bool = False) -> float:
    v = float(value)
    if not (math.isfinite(v) and (v > 0.0 if open_low else v >= 0.0) and v <= 1.0):
        raise ValueError(f"{name} must be in {'(0' if open_low else '[0'}, 1], got {value!r}")
    return v


def _positive(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _safe_log(x: float) -> float:
    return math.log(x) if x > 0.0 else -math.inf


def _count_log(count: NDArray[np.float64], log_p: float) -> NDArray[np.float64]:
    """``count * log_p`` with ``0 * log(0) = 0`` (a category that never occurs costs nothing)."""
    if log_p == -math.inf:
        return np.where(count > 0.5, -np.inf, 0.0)
    return count * log_p


def _gauss_cut2(a_max: float, floor: float, sigma: float) -> float:
    """Squared residual (m^2) beyond which ``a_max exp(-d^2 / 2 sigma^2) < 2**-60 floor``
    (``inf`` when ``floor`` is 0: every Gaussian term must then be evaluated)."""
    if floor <= 0.0 or a_max <= 0.0:
        return math.inf
    return 2.0 * sigma**2 * max(0.0, math.log(a_max / floor) + _NEGLIGIBLE_LOG2 * math.log(2.0))


def _add_gauss(
    p: NDArray[np.float64],
    d: NDArray[np.float64],
    amp: NDArray[np.float64] | float,
    inv2s2: float,
    cut2: float,
) -> None:
    """``p += amp * exp(-d^2 inv2s2)`` in place, evaluated only where ``d^2 < cut2`` (the other
    terms are below float64 rounding of ``p``, see :func:`_gauss_cut2`). ``d`` is overwritten."""
    if not (p.flags.c_contiguous and d.flags.c_contiguous):
        raise ValueError("_add_gauss needs C-contiguous arrays")
    np.multiply(d, d, out=d)
    if math.isinf(cut2):
        g = np.exp(-inv2s2 * d)
        g *= amp
        p += g
        return
    idx = np.flatnonzero(d < cut2)
    if idx.size == 0:
        return
    pf, df = p.reshape(-1), d.reshape(-1)
    g = np.exp(-inv2s2 * df[idx])
    g *= amp if isinstance(amp, float) else np.broadcast_to(amp, p.shape).reshape(-1)[idx]
    pf[idx] += g


@dataclass(frozen=True)
class LidarReadings:
    """Real lidar scans sorted into the beam model's categories (:class:`LidarBeamModel`).

    Attributes
    ----------
    z : ndarray, shape (n, B), float64
        Range used for a return in metres: the reading clipped below at ``min_range``
        (``-inf`` and finite readings in ``(0, min_range)`` are *too close*, evaluated as a
        return at ``min_range``); for beams without return a limit (``min_range`` or
        ``max_range``), never used.
    ret : ndarray, shape (n, B), bool
        A return (finite in ``(0, max_range]``, or too close).
    no_return : ndarray, shape (n, B), bool
        Measured without return: ``+inf``, ``0.0`` (the LDS-01 "no echo") or beyond
        ``max_range``.
    measured : ndarray, shape (n, B), bool
        Not NaN (``ret | no_return``).
    """

    z: NDArray[np.float64]
    ret: NDArray[np.bool_]
    no_return: NDArray[np.bool_]
    measured: NDArray[np.bool_]


class LidarBeamModel(Similarity):
    """Per-beam lidar measurement model (Thrun, Burgard & Fox, *Probabilistic Robotics*, 6.3).

    For the real range ``z_i`` of beam ``i`` and the range ``zhat_i`` predicted for pose ``p_j``
    (both in metres, ``[min_range, max_range]``):

    * predicted return, real return::

          p(z | zhat) = w_hit N(z; zhat, sigma^2) / eta(zhat)
                      + w_short lambda exp(-lambda z) / (1 - exp(-lambda zhat)) [z < zhat]
                      + w_rand / (max_range - min_range)

      with ``eta(zhat) = Phi((max_range - zhat) / sigma) - Phi((min_range - zhat) / sigma)``
      (the hit normalised on ``[min_range, max_range]``; the short reading, an unexpected
      object in front, normalised on ``[0, zhat]`` as in the book);
    * predicted return, real no return: ``w_max``;
    * predicted no return (``zhat = +inf``), real return: ``p_return_when_none /
      (max_range - min_range)`` (a spurious return, uniform over the range);
    * predicted no return, real no return: ``1 - p_return_when_none``.

    ``w_hit + w_short + w_max + w_rand = 1``. A scan's log-likelihood is
    ``log p(o | p_j) = alpha * sum_i log p(z_i | zhat_ij)`` over the measured beams of the
    real scan, ``alpha`` in ``(0, 1]`` the correlation exponent (about the effective number of
    independent beams over the number of beams): beams of one scan are not independent (a
    shared pose offset, the object's surface), so ``alpha = 1`` is overconfident.

    Beam values (module rules, :class:`LidarReadings`): ``NaN`` = not measured, left out of the
    product; the mask is taken from the **real** scan only (the first argument), so every pose's
    likelihood of one observation uses the same beams. ``+inf``, ``0.0`` and finite readings
    beyond ``max_range``: no return. ``-inf`` (too close) and finite readings in ``(0,
    min_range)``: a return at ``min_range`` (decision: the reading says "something at or
    inside the minimum range", which is the hit / short / random density at ``min_range``; the
    short component's mass below ``min_range`` is not given its own category, so the model is a
    proper density only up to that rare event). The same rules apply to the predicted scans
    (second argument), which must not contain NaN.

    Parameters
    ----------
    sigma : float
        Hit standard deviation (m), > 0.
    w_hit, w_short, w_max, w_rand : float
        Mixture weights for predicted returns, >= 0, summing to 1 (within 1e-6).
    lambda_short : float
        Rate of the short-reading exponential (1/m), > 0.
    p_return_when_none : float
        Probability of a (uniform) return on a beam predicted to have none, in [0, 1].
    alpha : float
        Correlation exponent in (0, 1].
    min_range, max_range : float
        Sensor limits (m), ``0 < min_range < max_range < inf`` (LDS-01: 0.12 and 3.5 m). The
        names follow tau1-tau3 (``LaserScan.range_min`` / ``range_max``).

    Notes
    -----
    :meth:`log_likelihood` is ``alpha * sum_i log p(z_i | zhat_ij)`` (a log density in
    ``log(1/m)`` per return). :meth:`log_matrix` subtracts, for every real scan, a constant
    ``alpha * sum_i log c(z_i)`` with ``c(z_i) >= sup_zhat p(z_i | zhat)`` an upper bound that
    depends on the real reading only, so ``matrix = exp(log_matrix)`` is in [0, 1] like the
    other similarities (it can be stored as float32 and fed to :mod:`voa_core.voa`) while every
    posterior is unchanged (Bayes' rule cancels a factor per observation). The bound:
    ``c = max(p_return_when_none / R, w_hit / (sqrt(2 pi) sigma eta_min) + w_short lambda
    e^{-lambda z} / (1 - e^{-lambda z}) + w_rand / R)`` for a return (``R = max_range -
    min_range``, ``eta_min = Phi(R / sigma) - 1/2``) and ``max(w_max, 1 - p_return_when_none)``
    for no return.

    Cost: the pose-independent parts (normalisers, the categorical terms, which are matrix
    products of the 0/1 category masks over the beams some pose returns on) are computed once;
    the mixture of a real return and a predicted return is evaluated on the pairs where both
    return, in whichever loop takes fewer Python steps: scan by scan for few real scans (the
    actor's update, one scan against every pose), beam by beam for many, one ``(real scans
    returning on the beam, poses predicting a return on it)`` block per beam some pose returns
    on (an object covers a sector: ~30 of 360 LDS-01 beams; ~26 ms for 256 x 256 predicted
    LDS-01 scans of the mug, where the scan loop took 45 ms).
    """

    name: ClassVar[str] = "lidar_beam_model"
    sensor: ClassVar[str] = "lidar"

    def __init__(
        self,
        *,
        sigma: float = 0.02,
        w_hit: float = 0.85,
        w_short: float = 0.05,
        w_max: float = 0.05,
        w_rand: float = 0.05,
        lambda_short: float = 1.0,
        p_return_when_none: float = 0.02,
        alpha: float = 1.0,
        min_range: float = 0.12,
        max_range: float = 3.5,
    ) -> None:
        self.sigma = _positive(sigma, "sigma")
        self.w_hit = _prob(w_hit, "w_hit")
        self.w_short = _prob(w_short, "w_short")
        self.w_max = _prob(w_max, "w_max")
        self.w_rand = _prob(w_rand, "w_rand")
        total = self.w_hit + self.w_short + self.w_max + self.w_rand
        if abs(total - 1.0) > 1e-6:
            raise ValueError(f"w_hit + w_short + w_max + w_rand must be 1, got {total!r}")
        self.lambda_short = _positive(lambda_short, "lambda_short")
        self.p_return_when_none = _prob(p_return_when_none, "p_return_when_none")
        self.alpha = _prob(alpha, "alpha", open_low=True)
        lo, hi = float(min_range), float(max_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
            raise ValueError(
                f"need 0 < min_range < max_range < inf (metres), got {min_range!r}, {max_range!r}"
            )
        self.min_range, self.max_range = lo, hi

    def _single_ndim(self) -> int:
        return 1

    # -- beam categories ----------------------------------------------------------------------

    def readings(self, scans: ArrayLike, *, allow_nan: bool = True) -> LidarReadings:
        """Sort scans ``(n, B)`` (m) into the model's categories (see :class:`LidarReadings`).

        Raises
        ------
        ValueError
            On a wrong dimension, finite negative ranges, or NaN with ``allow_nan=False``.
        """
        r = _numeric(scans, "scans").astype(np.float64, copy=False)
        if r.ndim != 2:
            raise ValueError(f"lidar scans must have shape (n, B), got {r.shape}")
        # Fast screens (one reduction each), exact checks only when they fire: fmin ignores
        # NaN; a sum is NaN with a NaN entry (or with both +inf and -inf).
        if r.size and np.fmin.reduce(r, axis=None) < 0.0 and np.any((r < 0.0) & (r > -np.inf)):
            raise ValueError("lidar ranges must be >= 0 (use inf/NaN for no return)")
        with np.errstate(invalid="ignore"):
            total = float(r.sum()) if not allow_nan else 0.0
        if math.isnan(total) and np.isnan(r).any():
            raise ValueError("predicted scans must not contain NaN")
        measured = ~np.isnan(r)
        ret = (r != 0.0) & (r <= self.max_range)  # NaN compares False; -inf: too close, a return
        z = np.fmin(np.maximum(r, self.min_range), self.max_range)  # NaN -> max_range
        return LidarReadings(z=z, ret=ret, no_return=measured & ~ret, measured=measured)

    @property
    def _u_range(self) -> float:
        """Uniform density over the range, 1/m."""
        return 1.0 / (self.max_range - self.min_range)

    def hit_normaliser(
        self, zhat: ArrayLike, where: NDArray[np.bool_] | None = None
    ) -> NDArray[np.float64]:
        """``eta(zhat)``, the mass of ``N(zhat, sigma^2)`` in ``[min_range, max_range]``.

        Parameters
        ----------
        zhat : array_like
            Predicted ranges (m).
        where : ndarray of bool, same shape, optional
            Only these entries are evaluated (the others are 1).

        Returns
        -------
        ndarray, same shape, float64 in (0, 1]
            Evaluated with the normal CDF only within 10 sigma of a limit (beyond, the missing
            tail is below 1e-23 and ``eta`` is 1 in float64).
        """
        zh = np.asarray(zhat, dtype=np.float64)
        eta = np.ones(zh.shape)
        lo, hi = self.min_range + 10.0 * self.sigma, self.max_range - 10.0 * self.sigma
        near = (zh < lo) | (zh > hi)
        if where is not None:
            near &= where
        if near.any():
            zn = zh[near]
            eta[near] = (
                1.0
                - _ndtr((zn - self.max_range) / self.sigma)
                - _ndtr((self.min_range - zn) / self.sigma)
            )
        return eta

    def _short_scale(self, zhat: NDArray[np.float64]) -> NDArray[np.float64]:
        """``w_short lambda / (1 - exp(-lambda zhat))`` (1/m) for ``zhat >= min_range > 0``
        (``1 - exp`` is one ulp of 1 off, relative ``1e-16 / (lambda zhat)``; ``expm1`` is used
        when ``lambda min_range < 0.01``)."""
        x = -self.lambda_short * zhat
        if self.lambda_short * self.min_range < 0.01:
            den = -np.expm1(x)
        else:
            den = np.exp(x, out=x)
            np.subtract(1.0, den, out=den)
        return np.divide(self.w_short * self.lambda_short, den, out=den)

    def _predicted_terms(
        self, zhat: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64] | float, NDArray[np.float64]]:
        """Hit amplitude ``w_hit / (sqrt(2 pi) sigma eta)`` and short scale ``w_short lambda /
        (1 - exp(-lambda zhat))`` (both 1/m) of predicted returns ``zhat`` (m, any shape); the
        amplitude is a float when every ``eta`` is 1 (no prediction within 10 sigma of a
        limit)."""
        amp0 = self.w_hit / (_SQRT_2PI * self.sigma)
        lo, hi = self.min_range + 10.0 * self.sigma, self.max_range - 10.0 * self.sigma
        if zhat.size and zhat.min() >= lo and zhat.max() <= hi:  # eta = 1 (in float64)
            amp: NDArray[np.float64] | float = amp0
        else:
            amp = amp0 / self.hit_normaliser(zhat)
        short = self._short_scale(zhat) if self.w_short > 0.0 else np.zeros(zhat.shape)
        return amp, short

    # -- likelihoods --------------------------------------------------------------------------

    def beam_log_likelihood(self, real: ArrayLike, predicted: ArrayLike) -> NDArray[np.float64]:
        """``log p(z_i | zhat_i)`` of aligned pairs, beam by beam (no exponent).

        Parameters
        ----------
        real : array_like, shape (n, B)
            Real ranges (m).
        predicted : array_like, shape (n, B)
            Predicted ranges (m) of the pose each real scan is compared with (no NaN).

        Returns
        -------
        ndarray, shape (n, B), float64
            Natural log of the density (1/m) or probability of each beam; NaN for the beams
            the real scan did not measure.
        """
        rb = self.readings(real)
        pb = self.readings(predicted, allow_nan=False)
        if rb.z.shape != pb.z.shape:
            raise ValueError(f"real {rb.z.shape} and predicted {pb.z.shape} shapes differ")
        amp, short = self._predicted_terms(pb.z)
        z, zh = rb.z, pb.z
        p = self.w_rand * self._u_range + np.where(
            z < zh, short * np.exp(-self.lambda_short * z), 0
        )
        p += amp * np.exp(-((z - zh) ** 2) / (2.0 * self.sigma**2))
        p = np.where(pb.ret, p, self.p_return_when_none * self._u_range)
        p_no = np.where(pb.ret, self.w_max, 1.0 - self.p_return_when_none)
        out = np.full(z.shape, np.nan)
        with np.errstate(divide="ignore"):
            out[rb.ret] = np.log(p[rb.ret])
            out[rb.no_return] = np.log(p_no[rb.no_return])
        return out

    def log_likelihood(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """``alpha * sum_i log p(z_i | zhat_ij)`` for every real scan and every pose.

        Parameters
        ----------
        obs_a : array_like, shape (n_a, B)
            Real scans (m); their NaN beams are left out for every pose.
        obs_b : array_like, shape (n_b, B)
            Predicted scans (m), one per pose, no NaN.

        Returns
        -------
        ndarray, shape (n_a, n_b), float64
            Log-likelihood (``-inf`` where a beam has probability 0 under the pose).
        """
        ll, _ = self._log_lik_and_ref(obs_a, obs_b)
        return ll

    def log_matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """:meth:`log_likelihood` minus a per-real-scan bound, ``(n_a, n_b)`` float64 in
        ``[-inf, 0]`` (Bayes-equivalent to it; see the class notes)."""
        ll, ref = self._log_lik_and_ref(obs_a, obs_b)
        with np.errstate(invalid="ignore"):
            out = ll - ref[:, None]
        return np.minimum(out, 0.0)

    def matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """``exp(log_matrix)``, ``(n_a, n_b)`` float64 in [0, 1] (may underflow to 0: use
        :meth:`log_matrix` for Bayes updates)."""
        return np.exp(self.log_matrix(obs_a, obs_b))

    def reference_log_bound(self, real: ArrayLike) -> NDArray[np.float64]:
        """``log c(z_i)`` per beam ``(n, B)`` of real scans (NaN beams: 0), the pose-independent
        upper bound of :meth:`log_matrix`; ``-inf`` bounds (a category impossible under every
        pose) are replaced by 0 so the row stays ``-inf``, not NaN."""
        return self._ref_beams(self.readings(real))

    def _ref_beams(self, rb: LidarReadings) -> NDArray[np.float64]:
        u = self._u_range
        eta_min = float(_ndtr(np.array((self.max_range - self.min_range) / self.sigma))) - 0.5
        hit_max = self.w_hit / (_SQRT_2PI * self.sigma * eta_min)
        z = rb.z[rb.ret]  # the bound of a return, evaluated on the returns only
        short_max = np.zeros(z.shape)
        if self.w_short > 0.0:
            ez = np.exp(-self.lambda_short * z)
            short_max = self.w_short * self.lambda_short * ez / -np.expm1(-self.lambda_short * z)
        c_ret = np.maximum(self.p_return_when_none * u, hit_max + short_max + self.w_rand * u)
        c_no = max(self.w_max, 1.0 - self.p_return_when_none)
        out = np.zeros(rb.z.shape)
        with np.errstate(divide="ignore"):
            out[rb.ret] = np.log(c_ret)
            out[rb.no_return] = _safe_log(c_no)
        out[np.isneginf(out)] = 0.0
        return out

    def _log_lik_and_ref(
        self, obs_a: ArrayLike, obs_b: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        rb = self.readings(obs_a)
        pb = self.readings(obs_b, allow_nan=False)
        if rb.z.shape[1] != pb.z.shape[1]:
            raise ValueError(f"scans have {rb.z.shape[1]} and {pb.z.shape[1]} beams")
        n_a = rb.z.shape[0]
        # Categorical terms from counts: (real no return | real return) x predicted return in
        # one matrix product; "x predicted none" is the row total minus it.
        # Only beams some pose returns on add to ``both`` (integer counts: exact in any order).
        real_cat = np.concatenate([rb.no_return, rb.ret]).astype(np.float64)
        cols = np.flatnonzero(pb.ret.any(axis=0))
        both = real_cat[:, cols] @ pb.ret[:, cols].astype(np.float64).T  # (2 n_a, n_b)
        rest = real_cat.sum(axis=1)[:, None] - both
        ll = (
            _count_log(both[:n_a], _safe_log(self.w_max))
            + _count_log(rest[:n_a], _safe_log(1.0 - self.p_return_when_none))
            + _count_log(rest[n_a:], _safe_log(self.p_return_when_none * self._u_range))
        )
        # Real return x predicted return: the mixture, evaluated on the (pose, beam) entries
        # where the pose predicts a return (an object covers a sector: few), per real scan.
        flat, bounds, ii = _entries(pb.ret)
        if flat.size and rb.ret.any():
            zh = pb.z.reshape(-1)[flat]
            amp, short = self._predicted_terms(zh)
            ll += self._mixture(rb, bounds, ii, zh, amp, short)
        ref = self._ref_beams(rb).sum(axis=1)
        return self.alpha * ll, self.alpha * ref

    def _mixture(
        self,
        rb: LidarReadings,
        bounds: NDArray[np.intp],
        ii: NDArray[np.intp],
        zh: NDArray[np.float64],
        amp: NDArray[np.float64] | float,
        short: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """``sum_i log p(z_ki | zhat_ji)`` over the beams where real scan ``k`` and pose ``j``
        both have a return, ``(n_a, n_b)``. The predicted returns are entries in pose-major
        order (pose ``j``: ``bounds[j]:bounds[j + 1]``) on beams ``ii`` with ranges ``zh`` and
        terms ``amp``, ``short`` (1/m), see :func:`_entries`.

        Two evaluations of the same sums: scan by scan (:meth:`_mixture_by_scan`, one Python
        step per real scan: the actor's update, one scan against every pose) or beam by beam
        (:meth:`_mixture_by_beam`, one step per beam some pose returns on: the artifact's and
        the view search's many-against-many matrices). A scan step costs several beam steps,
        so the scan loop is taken while ``_BY_SCAN_STEPS`` times the scans is at most the beams:
        measured on 256 sector scans covering all 360 beams, 1 / 16 / 32 real scans took 1.8 /
        4.8 / 11.5 ms by scan against 4.5 / 11.0 / 25.1 ms by beam, 64 took 18.0 / 19.1 ms,
        128 and 256 took 39.6 / 72.3 ms by scan against 30.5 / 29.4 ms by beam."""
        n_a = rb.z.shape[0]
        if ii.size == 0 or n_a == 0:
            return np.zeros((n_a, bounds.shape[0] - 1))
        n_beams = int(np.count_nonzero(np.bincount(ii, minlength=rb.z.shape[1])))
        pe = _PredictedEntries(bounds, ii, zh, amp, short)
        if _BY_SCAN_STEPS * n_a <= n_beams:
            return self._mixture_by_scan(rb, pe)
        return self._mixture_by_beam(rb, pe)

    def _mixture_by_scan(self, rb: LidarReadings, pe: _PredictedEntries) -> NDArray[np.float64]:
        """:meth:`_mixture` one real scan at a time: the entries where scan ``k`` returns, one
        array per scan, summed per pose; the Gaussian only within the residual beyond which it
        is below float64 rounding of the other terms (:func:`_gauss_cut2`)."""
        bounds, ii, zh, amp, short = pe
        n_a, n_b = rb.z.shape[0], bounds.shape[0] - 1
        inv2s2 = 1.0 / (2.0 * self.sigma**2)
        u_rand = self.w_rand * self._u_range
        eta_min = float(_ndtr(np.array((self.max_range - self.min_range) / self.sigma))) - 0.5
        a_max = self.w_hit / (_SQRT_2PI * self.sigma * eta_min)  # >= every amp
        cut2 = _gauss_cut2(a_max, u_rand, self.sigma)
        ez_all = np.exp(-self.lambda_short * rb.z)
        mix = np.zeros((n_a, n_b))
        for k in range(n_a):
            if rb.ret[k].all() or (sel := rb.ret[k, ii]).all():  # every entry is a real return
                i_e, zh_e, amp_e, short_e, b_e = ii, zh, amp, short, bounds
            else:
                e = np.flatnonzero(sel)
                if e.size == 0:
                    continue
                i_e, zh_e, short_e = ii[e], zh[e], short[e]
                amp_e = amp if isinstance(amp, float) else amp[e]
                b_e = np.searchsorted(e, bounds)
            z = rb.z[k, i_e]
            if self.w_short > 0.0:
                p = short_e * ez_all[k, i_e]
                p *= z < zh_e
                p += u_rand
            else:
                p = np.full(z.shape, u_rand)
            _add_gauss(p, zh_e - z, amp_e, inv2s2, cut2)
            with np.errstate(divide="ignore"):
                np.log(p, out=p)
            mix[k] = _segment_sums(p, b_e)
        return mix

    def _mixture_by_beam(self, rb: LidarReadings, pe: _PredictedEntries) -> NDArray[np.float64]:
        """:meth:`_mixture` beam by beam: for beam ``i`` one block ``(real scans returning on
        i) x (poses predicting a return on i)``, added into the entries it covers; only beams
        some pose returns on are visited. Every block entry is the float64 expression of a
        per-pair evaluation, bit for bit (the Gaussian is evaluated on every pair: beyond the
        cut of :func:`_gauss_cut2` it is below half an ulp of the other terms and leaves the
        sum unchanged); only the order of the sum over beams is not fixed. ``ii`` non-empty."""
        bounds, ii, zh, amp, short = pe
        n_a, n_b = rb.z.shape[0], bounds.shape[0] - 1
        mix = np.zeros((n_a, n_b))
        flat = mix.reshape(-1)
        neg_inv2s2 = -1.0 / (2.0 * self.sigma**2)
        u_rand = self.w_rand * self._u_range
        pose = np.repeat(np.arange(n_b, dtype=np.intp), np.diff(bounds))
        order = np.argsort(ii, kind="stable")  # beam-major, poses ascending within a beam
        beams, starts = np.unique(ii[order], return_index=True)
        ends = np.append(starts[1:], order.size)
        scalar_amp = isinstance(amp, float)
        for b, s0, s1 in zip(beams.tolist(), starts.tolist(), ends.tolist(), strict=True):
            k = np.flatnonzero(rb.ret[:, b])
            if k.size == 0:
                continue
            e = order[s0:s1]
            j, z = pose[e], rb.z[k, b]
            d = zh[e] - z[:, None]  # zhat - z; > 0 exactly when z < zhat
            if self.w_short > 0.0:
                p = np.multiply.outer(np.exp(-self.lambda_short * z), short[e])
                p *= d > 0.0
                p += u_rand
            else:
                p = np.full(d.shape, u_rand)
            np.multiply(d, d, out=d)
            d *= neg_inv2s2
            np.exp(d, out=d)
            d *= amp if scalar_amp else amp[e]  # type: ignore[index]
            p += d
            with np.errstate(divide="ignore"):
                np.log(p, out=p)
            if k.size == n_a:
                mix[:, j] += p
            else:
                flat[(k * n_b)[:, None] + j] += p
        return mix


class _PredictedEntries(NamedTuple):
    """The predicted returns of :meth:`LidarBeamModel._mixture`, pose-major: pose ``j`` owns
    entries ``bounds[j]:bounds[j + 1]`` on beams ``ii`` with ranges ``zh`` (m) and the terms
    ``amp`` (1/m, or one float for every entry) and ``short`` (1/m)."""

    bounds: NDArray[np.intp]
    ii: NDArray[np.intp]
    zh: NDArray[np.float64]
    amp: NDArray[np.float64] | float
    short: NDArray[np.float64]


#: A scan step of :meth:`LidarBeamModel._mixture` costs about this many beam steps (the
#: crossover of the two loops, measured; see there).
_BY_SCAN_STEPS = 6


def _entries(
    mask: NDArray[np.bool_],
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """True entries of a 2-D mask ``(n, m)`` in row-major order: flat indices, row bounds
    ``(n + 1,)`` (row ``j`` is ``bounds[j]:bounds[j + 1]``) and column of each entry."""
    n, m = mask.shape
    flat = np.flatnonzero(mask)
    counts = mask.sum(axis=1)
    bounds = np.zeros(n + 1, dtype=np.intp)
    np.cumsum(counts, out=bounds[1:])
    cols = flat - np.repeat(np.arange(n, dtype=np.intp) * m, counts)
    return flat, bounds, cols


def _segment_sums(values: NDArray[np.float64], bounds: NDArray[np.intp]) -> NDArray[np.float64]:
    """Sums of ``values[bounds[j]:bounds[j + 1]]`` for every ``j`` (0 for empty segments)."""
    out = np.zeros(bounds.shape[0] - 1)
    nonempty = bounds[1:] > bounds[:-1]
    if nonempty.any():
        # Empty segments have no length, so consecutive non-empty starts delimit the segments.
        out[nonempty] = np.add.reduceat(values, bounds[:-1][nonempty])
    return out


def _ndtr(x: NDArray[np.float64]) -> NDArray[np.float64]:
    from scipy.special import ndtr

    return np.asarray(ndtr(x), dtype=np.float64)


class DepthPixelModel(DepthSimilarity):
    """Per-pixel depth measurement model on the (downsampled) depth images.

    For pixel ``i`` with real depth ``d_i`` and the depth ``dhat_i`` predicted for pose ``p_j``
    (metres; a pixel is valid when finite and > 0, the module's rule, so the object mask):

    * valid in both: ``(1 - p_dropout) [w_hit N(d - dhat; 0, sigma^2) + (1 - w_hit) / max_depth]``
      (a Gaussian residual and a uniform outlier on ``[0, max_depth]``, densities in 1/m);
    * valid in the prediction, invalid in the real image: ``p_dropout``;
    * invalid in the prediction, valid in the real image: ``p_spurious / max_depth``;
    * invalid in both: ``1 - p_spurious``.

    ``log p(o | p_j) = alpha * sum_i log p(d_i | dhat_ij)`` over all pixels, ``alpha`` in
    ``(0, 1]`` the correlation exponent (neighbouring pixels are strongly correlated; a fitted
    ``alpha`` is typically far below 1).

    Parameters
    ----------
    sigma : float
        Residual standard deviation (m), > 0.
    w_hit : float
        Weight of the Gaussian residual in [0, 1] (the rest is the uniform outlier).
    p_dropout : float
        P(real invalid | predicted valid), in [0, 1].
    p_spurious : float
        P(real valid | predicted invalid), in [0, 1].
    alpha : float
        Correlation exponent in (0, 1].
    max_depth : float
        Support (m) of the uniform densities, > 0 (the outlier density is ``1 / max_depth``
        whatever the depth: readings beyond it are not treated differently).

    Notes
    -----
    As for :class:`LidarBeamModel`, :meth:`log_likelihood` is the log density (``log(1/m)``
    per valid real pixel) and :meth:`log_matrix` subtracts a per-real-image bound ``alpha
    sum_i log c(d_i)``, ``c = max((1 - p_dropout)(w_hit / (sqrt(2 pi) sigma) + (1 - w_hit) /
    max_depth), p_spurious / max_depth)`` for a valid real pixel and ``max(p_dropout, 1 -
    p_spurious)`` for an invalid one, so ``matrix`` is in [0, 1] and Bayes-equivalent.
    """

    name: ClassVar[str] = "depth_pixel_model"

    def __init__(
        self,
        *,
        sigma: float = 0.01,
        w_hit: float = 0.9,
        p_dropout: float = 0.1,
        p_spurious: float = 0.02,
        alpha: float = 1.0,
        max_depth: float = 2.0,
    ) -> None:
        self.sigma = _positive(sigma, "sigma")
        self.w_hit = _prob(w_hit, "w_hit")
        self.p_dropout = _prob(p_dropout, "p_dropout")
        self.p_spurious = _prob(p_spurious, "p_spurious")
        self.alpha = _prob(alpha, "alpha", open_low=True)
        self.max_depth = _positive(max_depth, "max_depth")

    def _log_consts(self) -> tuple[float, float, float, float]:
        """log of: valid-both factor ``1 - p_dropout``, ``p_dropout``, ``p_spurious /
        max_depth`` (1/m), ``1 - p_spurious``."""
        return (
            _safe_log(1.0 - self.p_dropout),
            _safe_log(self.p_dropout),
            _safe_log(self.p_spurious / self.max_depth),
            _safe_log(1.0 - self.p_spurious),
        )

    def pixel_log_likelihood(self, real: ArrayLike, predicted: ArrayLike) -> NDArray[np.float64]:
        """``log p(d_i | dhat_i)`` of aligned image pairs, pixel by pixel (no exponent).

        Parameters
        ----------
        real, predicted : array_like, shape (n, H, W)
            Depth in metres, 0 / NaN = invalid.

        Returns
        -------
        ndarray, shape (n, H, W), float64
        """
        dr, vr = _depth64(real)
        dp, vp = _depth64(predicted)
        if dr.shape != dp.shape:
            raise ValueError(f"real {dr.shape} and predicted {dp.shape} shapes differ")
        l_vv, l_pv, l_rv, l_nn = self._log_consts()
        g = (
            self.w_hit
            / (_SQRT_2PI * self.sigma)
            * np.exp(-((dr - dp) ** 2) / (2.0 * self.sigma**2))
            + (1.0 - self.w_hit) / self.max_depth
        )
        with np.errstate(divide="ignore"):
            both = l_vv + np.log(g)
        return np.select([vr & vp, vp, vr], [both, l_pv, l_rv], default=l_nn)

    def log_likelihood(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """``alpha * sum_i log p(d_i | dhat_ij)``, ``(n_a, n_b)`` float64.

        Parameters
        ----------
        obs_a : array_like, shape (n_a, H, W)
            Real depth images (m).
        obs_b : array_like, shape (n_b, H, W)
            Predicted depth images (m), one per pose.
        """
        ll, _ = self._log_lik_and_ref(obs_a, obs_b)
        return ll

    def log_matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """:meth:`log_likelihood` minus a per-real-image bound, ``(n_a, n_b)`` in ``[-inf, 0]``."""
        ll, ref = self._log_lik_and_ref(obs_a, obs_b)
        with np.errstate(invalid="ignore"):
            out = ll - ref[:, None]
        return np.minimum(out, 0.0)

    def matrix(self, obs_a: ArrayLike, obs_b: ArrayLike) -> NDArray[np.float64]:
        """``exp(log_matrix)``, ``(n_a, n_b)`` float64 in [0, 1]."""
        return np.exp(self.log_matrix(obs_a, obs_b))

    def _ref_pixels(self, vr: NDArray[np.bool_]) -> NDArray[np.float64]:
        c_valid = max(
            (1.0 - self.p_dropout)
            * (self.w_hit / (_SQRT_2PI * self.sigma) + (1.0 - self.w_hit) / self.max_depth),
            self.p_spurious / self.max_depth,
        )
        c_inv = max(self.p_dropout, 1.0 - self.p_spurious)
        lv, li = _safe_log(c_valid), _safe_log(c_inv)
        out = np.where(vr, 0.0 if lv == -math.inf else lv, 0.0 if li == -math.inf else li)
        return out.reshape(vr.shape[0], vr.shape[1] * vr.shape[2])

    def _log_lik_and_ref(
        self, obs_a: ArrayLike, obs_b: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        dr, vr = _depth64(obs_a)
        dp, vp = _depth64(obs_b)
        self._pair_shapes(dr, dp)
        n_a, n_b = dr.shape[0], dp.shape[0]
        npx = dr.shape[1] * dr.shape[2]
        fr, vrf = dr.reshape(n_a, npx), vr.reshape(n_a, npx).astype(np.float64)
        fp, vpf = dp.reshape(n_b, npx), vp.reshape(n_b, npx).astype(np.float64)
        l_vv, l_pv, l_rv, l_nn = self._log_consts()
        n_vv = vrf @ vpf.T  # counts from one product and the row / column totals
        n_pv = vpf.sum(axis=1)[None, :] - n_vv
        n_rv = vrf.sum(axis=1)[:, None] - n_vv
        n_nn = vrf.shape[1] - n_vv - n_pv - n_rv
        ll = (
            _count_log(n_vv, l_vv)
            + _count_log(n_pv, l_pv)
            + _count_log(n_rv, l_rv)
            + _count_log(n_nn, l_nn)
        )
        # Residual mixture on the pixels valid in both, evaluated on the (pose, pixel) entries
        # where the prediction is valid (the object: few), per real image.
        a_hit = self.w_hit / (_SQRT_2PI * self.sigma)
        u = (1.0 - self.w_hit) / self.max_depth
        inv2s2 = 1.0 / (2.0 * self.sigma**2)
        cut2 = _gauss_cut2(a_hit, u, self.sigma)
        flat, bounds, ii = _entries(vp.reshape(n_b, npx))
        dh = fp.reshape(-1)[flat]
        vr_flat = vr.reshape(n_a, npx)
        mix = np.zeros((n_a, n_b))
        for k in range(n_a):
            e = np.flatnonzero(vr_flat[k, ii])
            if e.size == 0:
                continue
            p = np.full(e.shape, u)
            _add_gauss(p, dh[e] - fr[k, ii[e]], a_hit, inv2s2, cut2)
            with np.errstate(divide="ignore"):
                np.log(p, out=p)
            mix[k] = _segment_sums(p, np.searchsorted(e, bounds))
        ll += mix
        ref = self._ref_pixels(vr).sum(axis=1)
        return self.alpha * ll, self.alpha * ref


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


#: The calibrated observation likelihoods (issue 21), also built by :func:`get`. They are kept
#: out of :func:`names` (the paper's tau1-tau6), which specs and evaluations use as defaults.
_LIKELIHOOD_REGISTRY: dict[str, type[Similarity]] = {
    cls.name: cls for cls in (LidarBeamModel, DepthPixelModel)
}


def names() -> list[str]:
    """Valid similarity names, in the paper's order tau1..tau6."""
    return list(_REGISTRY)


def likelihood_names() -> list[str]:
    """Names of the calibrated likelihood models (``lidar_beam_model``, ``depth_pixel_model``),
    which :func:`get` also builds; not in :func:`names`, so no spec or evaluation computes them
    unless asked for by name."""
    return list(_LIKELIHOOD_REGISTRY)


def get(name: str, **params: Any) -> Similarity:
    """Build the similarity called ``name`` with keyword ``params``.

    Parameters
    ----------
    name : str
        One of :func:`names`: ``lidar_equivalence`` (tau1), ``lidar_exp_norm`` (tau2),
        ``lidar_gaussian`` (tau3), ``depth_ssim_structure`` (tau4), ``depth_iou`` (tau5),
        ``depth_contour`` (tau6); or one of :func:`likelihood_names`: ``lidar_beam_model``
        (:class:`LidarBeamModel`), ``depth_pixel_model`` (:class:`DepthPixelModel`), e.g. with
        the ``params`` of a :func:`voa_core.likelihood_fit.fit_lidar_beam_model` result.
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
        cls = _REGISTRY[name] if name in _REGISTRY else _LIKELIHOOD_REGISTRY[name]
    except (KeyError, TypeError):
        valid = ", ".join(names() + likelihood_names())
        raise KeyError(f"unknown similarity {name!r}; valid names: {valid}") from None
    return cls(**params)
