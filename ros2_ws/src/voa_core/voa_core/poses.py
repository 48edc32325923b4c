"""Pose sets and the drop prior of the paper's appendix A.

A pose ``p = (c, yaw, x, y)``: ``c`` indexes the object model's stable-pose categories (resting
faces), ``yaw`` is the rotation about the table normal in radians, ``(x, y)`` the position of the
object frame on the table plane in metres, in the ``world`` frame (REP 103, z up).

Drop prior (appendix A)::

    beta(c, yaw, x, y) = P(c) * vonMises(yaw; mu_yaw[c], kappa[c]) * N((x, y); mu[c], Sigma[c])

``mu[c]`` is the drop point, ``Sigma[c]`` (m^2) grows with drop height. The authors' code used
``kappa = 0.001`` (almost uniform yaw) and ``Sigma = 0.15 * I`` around the drop point
(:data:`AUTHORS_KAPPA`, :data:`AUTHORS_COV_XY`).

Defaults: ``kappa = 0.001`` (the authors' value) and ``Sigma = 1e-4 * I`` **m^2**
(:data:`DEFAULT_COV_XY`: 10 mm standard deviation per axis), one value for every function here,
:mod:`voa_core.pose_sets` and the spec files. ``0.15 * I`` read as m^2 is a standard deviation of
0.39 m per axis: most such poses would be off a lab table, inside the lidar ring (0.4 m radius)
or out of the camera's view, so it cannot be the default of a system that predicts
observations around the drop point. 10 mm is the spread of a low drop onto a point (the shipped
specs use 5 mm, ``2.5e-5`` m^2); pass :data:`AUTHORS_COV_XY` to reproduce the authors' prior.

Weights convention: a set *sampled from the prior itself* represents the prior by its empirical
distribution, so its weights are uniform (``1/n``). An explicit list of poses (e.g. hand-placed lab
poses, or samples from another proposal) is turned into the prior with
:func:`weight_by_drop_prior`, i.e. normalised importance weights ``density / proposal``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import i0e

__all__ = [
    "AUTHORS_COV_XY",
    "AUTHORS_KAPPA",
    "DEFAULT_COV_XY",
    "PoseSet",
    "drop_prior_density",
    "sample_drop_prior",
    "weight_by_drop_prior",
    "wrap_angle",
]

#: Von Mises concentration used by the authors' code (dimensionless, ~uniform yaw).
AUTHORS_KAPPA = 0.001
#: Position covariance used by the authors' code, m^2 (0.15 * identity).
AUTHORS_COV_XY: NDArray[np.float64] = 0.15 * np.eye(2)
AUTHORS_COV_XY.setflags(write=False)
#: Default position covariance of the drop prior, m^2 (10 mm std per axis; module docstring).
DEFAULT_COV_XY: NDArray[np.float64] = 1e-4 * np.eye(2)
DEFAULT_COV_XY.setflags(write=False)


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles (rad) to ``[-pi, pi)``.

    Parameters
    ----------
    angle : array_like of float
        Angles in radians, any shape.

    Returns
    -------
    ndarray of float64, same shape
    """
    a = np.asarray(angle, dtype=np.float64)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _frozen(a: NDArray[Any]) -> NDArray[Any]:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class PoseSet:
    """A finite weighted set of object poses on the table (a discrete pose belief).

    Attributes
    ----------
    category : ndarray, shape (n,), int64
        Index into the object model's stable-pose categories, >= 0.
    yaw : ndarray, shape (n,), float64
        Rotation about the table normal, rad (any value; not wrapped).
    x, y : ndarray, shape (n,), float64
        Position on the table plane, metres, ``world`` frame.
    weights : ndarray, shape (n,), float64
        Belief weights, normalised to sum to 1 in ``__post_init__``.

    Raises
    ------
    ValueError
        On unequal lengths, empty sets, non-1-D arrays, non-finite values, non-integral or
        negative categories, negative weights or a zero weight sum.

    Notes
    -----
    All arrays are stored as read-only copies, so a ``PoseSet`` is immutable.
    """

    category: NDArray[np.int64]
    yaw: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    weights: NDArray[np.float64] = field(default=None)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        cat_raw = np.asarray(self.category)
        if cat_raw.ndim != 1:
            raise ValueError(f"category must be 1-D, got shape {cat_raw.shape}")
        n = cat_raw.shape[0]
        if n == 0:
            raise ValueError("a PoseSet needs at least one pose")
        if cat_raw.dtype == np.bool_ or not np.issubdtype(cat_raw.dtype, np.number):
            raise ValueError(f"category must be integer, got dtype {cat_raw.dtype}")
        if not np.all(np.isfinite(cat_raw)):
            raise ValueError("category contains NaN or inf")
        if np.any(cat_raw != np.round(cat_raw)):
            raise ValueError("category must hold integral values")
        if np.any(cat_raw < 0):
            raise ValueError("category must be >= 0")
        cat = cat_raw.astype(np.int64)
        arrays = {}
        for name in ("yaw", "x", "y"):
            a = np.asarray(getattr(self, name))
            if a.dtype == np.bool_ or not np.issubdtype(a.dtype, np.number):
                raise ValueError(f"{name} must be numeric, got dtype {a.dtype}")
            a = a.astype(np.float64)
            if a.shape != (n,):
                raise ValueError(f"{name} has shape {a.shape}, expected ({n},)")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} contains NaN or inf")
            arrays[name] = a
        if self.weights is None:
            w = np.full(n, 1.0 / n)
        else:
            w = np.asarray(self.weights)
            if w.dtype == np.bool_ or not np.issubdtype(w.dtype, np.number):
                raise ValueError(f"weights must be numeric, got dtype {w.dtype}")
            w = w.astype(np.float64)
            if w.shape != (n,):
                raise ValueError(f"weights has shape {w.shape}, expected ({n},)")
            if not np.all(np.isfinite(w)):
                raise ValueError("weights contain NaN or inf")
            if np.any(w < 0):
                raise ValueError("weights must be >= 0")
            total = float(w.sum())
            if not total > 0:
                raise ValueError("weights sum to 0")
            w = w / total
        object.__setattr__(self, "category", _frozen(cat))
        for name, a in arrays.items():
            object.__setattr__(self, name, _frozen(a))
        object.__setattr__(self, "weights", _frozen(w))

    def __len__(self) -> int:
        return int(self.category.shape[0])

    def as_array(self) -> NDArray[np.float64]:
        """Poses as one array.

        Returns
        -------
        ndarray, shape (n, 4), float64
            Columns ``[category, yaw (rad), x (m), y (m)]``.
        """
        return np.column_stack([self.category.astype(np.float64), self.yaw, self.x, self.y])

    @classmethod
    def from_array(cls, arr: ArrayLike, weights: ArrayLike | None = None) -> PoseSet:
        """Build a pose set from an ``(n, 4)`` array ``[category, yaw, x, y]``.

        Parameters
        ----------
        arr : array_like, shape (n, 4)
            Category (integral values), yaw (rad), x (m), y (m).
        weights : array_like, shape (n,), optional
            Belief weights (normalised); uniform if omitted.

        Returns
        -------
        PoseSet
        """
        a = np.asarray(arr, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 4:
            raise ValueError(f"arr must have shape (n, 4), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("arr contains NaN or inf")
        cat = a[:, 0]
        if np.any(cat != np.round(cat)):
            raise ValueError("category column must hold integral values")
        w = None if weights is None else np.asarray(weights)
        return cls(cat.astype(np.int64), a[:, 1], a[:, 2], a[:, 3], w)  # type: ignore[arg-type]

    @classmethod
    def uniform(cls, category: ArrayLike, yaw: ArrayLike, x: ArrayLike, y: ArrayLike) -> PoseSet:
        """Pose set with uniform weights ``1/n``.

        Parameters
        ----------
        category : array_like of int, shape (n,)
        yaw : array_like of float, shape (n,), rad
        x, y : array_like of float, shape (n,), m

        Returns
        -------
        PoseSet
        """
        return cls(
            np.asarray(category),
            np.asarray(yaw),
            np.asarray(x),
            np.asarray(y),
            None,  # type: ignore[arg-type]
        )

    def with_weights(self, weights: ArrayLike) -> PoseSet:
        """Copy of this set with new weights (validated and normalised)."""
        return PoseSet(self.category, self.yaw, self.x, self.y, np.asarray(weights))


@dataclass(frozen=True)
class _PriorParams:
    probs: NDArray[np.float64]  # (C,)
    mu_xy: NDArray[np.float64]  # (C, 2)
    mu_yaw: NDArray[np.float64]  # (C,)
    kappa: NDArray[np.float64]  # (C,)
    cov: NDArray[np.float64]  # (C, 2, 2)
    chol: NDArray[np.float64]  # (C, 2, 2)


def _per_category(value: ArrayLike, n_cat: int, name: str) -> NDArray[np.float64]:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n_cat, float(a))
    if a.shape != (n_cat,):
        raise ValueError(f"{name} must be a scalar or shape ({n_cat},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _prior_params(
    category_probs: ArrayLike,
    drop_point_xy: ArrayLike,
    mu_yaw: ArrayLike,
    kappa: ArrayLike,
    cov_xy: ArrayLike,
) -> _PriorParams:
    probs = np.asarray(category_probs, dtype=np.float64)
    if probs.ndim != 1 or probs.size == 0:
        raise ValueError(f"category_probs must be a non-empty 1-D array, got shape {probs.shape}")
    if not np.all(np.isfinite(probs)) or np.any(probs < 0) or not probs.sum() > 0:
        raise ValueError("category_probs must be finite, >= 0, with a positive sum")
    probs = probs / probs.sum()
    n_cat = probs.shape[0]
    mu = np.asarray(drop_point_xy, dtype=np.float64)
    if mu.shape == (2,):
        mu = np.broadcast_to(mu, (n_cat, 2)).copy()
    if mu.shape != (n_cat, 2):
        raise ValueError(f"drop_point_xy must have shape (2,) or ({n_cat}, 2), got {mu.shape}")
    if not np.all(np.isfinite(mu)):
        raise ValueError("drop_point_xy contains NaN or inf")
    mu_yaw_a = _per_category(mu_yaw, n_cat, "mu_yaw")
    kappa_a = _per_category(kappa, n_cat, "kappa")
    if np.any(kappa_a < 0):
        raise ValueError("kappa must be >= 0")
    cov = np.asarray(cov_xy, dtype=np.float64)
    if cov.shape == (2, 2):
        cov = np.broadcast_to(cov, (n_cat, 2, 2)).copy()
    if cov.shape != (n_cat, 2, 2):
        raise ValueError(f"cov_xy must have shape (2, 2) or ({n_cat}, 2, 2), got {cov.shape}")
    if not np.all(np.isfinite(cov)):
        raise ValueError("cov_xy contains NaN or inf")
    if not np.allclose(cov, np.swapaxes(cov, 1, 2)):
        raise ValueError("cov_xy must be symmetric")
    try:
        chol = np.asarray(np.linalg.cholesky(cov), dtype=np.float64)
    except np.linalg.LinAlgError as exc:
        raise ValueError("cov_xy must be positive definite") from exc
    return _PriorParams(probs, mu, mu_yaw_a, kappa_a, cov, chol)


def sample_drop_prior(
    category_probs: ArrayLike,
    drop_point_xy: ArrayLike,
    n: int,
    *,
    mu_yaw: ArrayLike = 0.0,
    kappa: ArrayLike = AUTHORS_KAPPA,
    cov_xy: ArrayLike = DEFAULT_COV_XY,
    seed: int | np.random.Generator | None = None,
) -> PoseSet:
    """Sample ``n`` poses from the drop prior ``P(c) vonMises(yaw) N(xy)``.

    Parameters
    ----------
    category_probs : array_like, shape (C,)
        ``P(c)`` over the stable-pose categories (normalised here), e.g. the mesh's quasi-static
        stable-pose probabilities.
    drop_point_xy : array_like, shape (2,) or (C, 2)
        Mean position ``mu_c`` (m, world frame): the drop point, shared or per category.
    n : int
        Number of poses, >= 1.
    mu_yaw : float or array_like, shape (C,)
        Mean yaw per category, rad. Default 0.
    kappa : float or array_like, shape (C,)
        Von Mises concentration per category (>= 0; 0 is uniform yaw). Default 0.001, the
        authors' value.
    cov_xy : array_like, shape (2, 2) or (C, 2, 2)
        Position covariance, **m^2**, symmetric positive definite. Default
        :data:`DEFAULT_COV_XY` ``= 1e-4 * I`` m^2 (10 mm std per axis).
    seed : int or numpy.random.Generator, optional
        Seed for ``numpy.random.default_rng`` (or a generator to draw from).

    Returns
    -------
    PoseSet
        ``n`` poses with **uniform weights** (samples of the prior represent it by their
        empirical distribution). Yaw is wrapped to ``[-pi, pi)``.

    Raises
    ------
    ValueError
        On bad shapes, NaN/inf, negative probabilities or kappa, or a non-PD covariance.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    prm = _prior_params(category_probs, drop_point_xy, mu_yaw, kappa, cov_xy)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    cat = rng.choice(prm.probs.shape[0], size=int(n), p=prm.probs).astype(np.int64)
    yaw = wrap_angle(rng.vonmises(prm.mu_yaw[cat], prm.kappa[cat]))
    z = rng.standard_normal((int(n), 2))
    xy = prm.mu_xy[cat] + np.einsum("nij,nj->ni", prm.chol[cat], z)
    return PoseSet(cat, yaw, xy[:, 0], xy[:, 1], None)  # type: ignore[arg-type]


def drop_prior_density(
    pose_set: PoseSet,
    category_probs: ArrayLike,
    drop_point_xy: ArrayLike,
    *,
    mu_yaw: ArrayLike = 0.0,
    kappa: ArrayLike = AUTHORS_KAPPA,
    cov_xy: ArrayLike = DEFAULT_COV_XY,
) -> NDArray[np.float64]:
    """Drop-prior density at the poses of ``pose_set`` (its weights are ignored).

    The density is with respect to counting measure on ``c`` times Lebesgue measure on
    ``(yaw, x, y)``; units ``1 / (rad m^2)``. Parameters as in :func:`sample_drop_prior`.

    Returns
    -------
    ndarray, shape (n,), float64
        ``P(c) * vonMises(yaw; mu_yaw[c], kappa[c]) * N((x, y); mu[c], Sigma[c])``.

    Raises
    ------
    ValueError
        On bad parameters, or a category index outside ``range(C)``.
    """
    if not isinstance(pose_set, PoseSet):
        raise ValueError(f"pose_set must be a PoseSet, got {type(pose_set).__name__}")
    prm = _prior_params(category_probs, drop_point_xy, mu_yaw, kappa, cov_xy)
    cat = pose_set.category
    if np.any(cat >= prm.probs.shape[0]):
        raise ValueError(
            f"pose category {int(cat.max())} outside the {prm.probs.shape[0]} prior categories"
        )
    k = prm.kappa[cat]
    # vonMises pdf = exp(k cos(d)) / (2 pi I0(k)) = exp(k (cos(d) - 1)) / (2 pi i0e(k)).
    vm = np.exp(k * (np.cos(pose_set.yaw - prm.mu_yaw[cat]) - 1.0)) / (2.0 * np.pi * i0e(k))
    d = np.column_stack([pose_set.x, pose_set.y]) - prm.mu_xy[cat]
    # Solve L u = d per pose: Mahalanobis^2 = |u|^2, det = prod(diag L)^2.
    chol = prm.chol[cat]
    u0 = d[:, 0] / chol[:, 0, 0]
    u1 = (d[:, 1] - chol[:, 1, 0] * u0) / chol[:, 1, 1]
    sqrt_det = chol[:, 0, 0] * chol[:, 1, 1]
    gauss = np.exp(-0.5 * (u0 * u0 + u1 * u1)) / (2.0 * np.pi * sqrt_det)
    return prm.probs[cat] * vm * gauss


def weight_by_drop_prior(
    pose_set: PoseSet,
    category_probs: ArrayLike,
    drop_point_xy: ArrayLike,
    *,
    proposal_density: ArrayLike | None = None,
    mu_yaw: ArrayLike = 0.0,
    kappa: ArrayLike = AUTHORS_KAPPA,
    cov_xy: ArrayLike = DEFAULT_COV_XY,
) -> PoseSet:
    """Give an explicit pose list the drop prior as (importance) weights.

    Parameters
    ----------
    pose_set : PoseSet
        Poses (their weights are ignored).
    category_probs, drop_point_xy, mu_yaw, kappa, cov_xy
        Prior parameters as in :func:`sample_drop_prior`.
    proposal_density : array_like, shape (n,), optional
        Density the poses were drawn from (positive); weights become ``prior / proposal``.
        Omit for a hand-picked list (weights proportional to the prior density).

    Returns
    -------
    PoseSet
        Same poses, weights = normalised importance weights.

    Raises
    ------
    ValueError
        If every pose has zero prior density (underflow far from the drop point) or the proposal
        is invalid.
    """
    dens = drop_prior_density(
        pose_set, category_probs, drop_point_xy, mu_yaw=mu_yaw, kappa=kappa, cov_xy=cov_xy
    )
    if proposal_density is not None:
        q = np.asarray(proposal_density, dtype=np.float64)
        if q.shape != dens.shape or not np.all(np.isfinite(q)) or np.any(q <= 0):
            raise ValueError(f"proposal_density must be finite, > 0, with shape {dens.shape}")
        dens = dens / q
    if not dens.sum() > 0:
        raise ValueError("every pose has zero prior density; cannot weight by the prior")
    return pose_set.with_weights(dens)
