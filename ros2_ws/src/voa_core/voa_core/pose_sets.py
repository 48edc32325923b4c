"""Building the pose set P of a spec: sampled from the drop prior, or an explicit list.

Sampled (``mode: sampled``): :func:`voa_core.poses.sample_drop_prior` with the categories'
probabilities, the drop point, ``n``, ``seed``, ``mu_yaw``, ``kappa`` and ``cov_xy`` (m^2);
weights uniform (the samples represent the prior).

Explicit (``mode: explicit``): a list of poses ``{category, yaw, x, y}`` (e.g. the paper's 3-6
hand-placed lab poses). ``prior: uniform`` (default, the paper's lab runs) gives equal weights;
``prior: drop`` weights them by the drop-prior density with ``mu_yaw``, ``kappa`` and
``cov_xy`` (:func:`voa_core.poses.weight_by_drop_prior`); ``prior: given`` takes each pose's
``weight`` field (normalised). The prior parameters apply only to ``prior: drop``: passing them
with another prior is an error, not a silent no-op.

Defaults: ``mu_yaw = 0`` rad, ``kappa = 0.001``, ``cov_xy =``
:data:`voa_core.poses.DEFAULT_COV_XY` (``1e-4 * I`` m^2, 10 mm std per axis).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .poses import AUTHORS_KAPPA, DEFAULT_COV_XY, PoseSet, sample_drop_prior, weight_by_drop_prior

__all__ = ["sampled_pose_set", "explicit_pose_set"]


def _cov(cov_xy: ArrayLike) -> np.ndarray:
    c = np.asarray(cov_xy, dtype=np.float64)
    return c * np.eye(2) if c.ndim == 0 else c


def sampled_pose_set(
    category_probs: ArrayLike,
    drop_point_xy: ArrayLike,
    n: int,
    *,
    seed: int = 0,
    mu_yaw: float = 0.0,
    kappa: float = AUTHORS_KAPPA,
    cov_xy: ArrayLike = DEFAULT_COV_XY,
) -> PoseSet:
    """``n`` poses from the drop prior (see the module docstring), uniform weights.

    ``mu_yaw`` in rad; ``cov_xy`` is a (2, 2) covariance in m^2 or a scalar variance in m^2
    (isotropic).
    """
    return sample_drop_prior(
        category_probs,
        drop_point_xy,
        int(n),
        mu_yaw=mu_yaw,
        kappa=kappa,
        cov_xy=_cov(cov_xy),
        seed=int(seed),
    )


def explicit_pose_set(
    poses: Sequence[Mapping[str, Any]],
    n_categories: int,
    *,
    prior: str = "uniform",
    category_probs: ArrayLike | None = None,
    drop_point_xy: ArrayLike | None = None,
    mu_yaw: float | None = None,
    kappa: float | None = None,
    cov_xy: ArrayLike | None = None,
) -> PoseSet:
    """Pose set from a list of ``{category, yaw, x, y[, weight]}`` mappings (world, m / rad).

    Parameters
    ----------
    poses : sequence of mappings
        ``category`` (index < ``n_categories``), ``yaw`` (rad), ``x``, ``y`` (m); ``weight``
        only with ``prior='given'``.
    n_categories : int
        Number of stable-pose categories of the object.
    prior : {'uniform', 'given', 'drop'}
    category_probs : array_like, shape (C,), optional
        ``P(c)``; needed for ``prior='drop'``.
    drop_point_xy : array_like, shape (2,), optional
        Drop point (m); needed for ``prior='drop'``.
    mu_yaw, kappa, cov_xy : optional
        Drop-prior mean yaw (rad, default 0), von Mises concentration (default 0.001) and
        position covariance (m^2, (2, 2) or scalar; default ``1e-4 * I``). Only for
        ``prior='drop'``.

    Raises
    ------
    ValueError
        ``poses[i].<field>: ...`` for a missing or bad field, an unknown ``prior``, or a
        parameter (``mu_yaw``, ``kappa``, ``cov_xy``, a pose's ``weight``) that does not apply
        to ``prior``.
    """
    if prior not in ("uniform", "given", "drop"):
        raise ValueError(f"prior: unknown prior {prior!r} (valid: uniform, given, drop)")
    if prior != "drop":
        for key, val in (("mu_yaw", mu_yaw), ("kappa", kappa), ("cov_xy", cov_xy)):
            if val is not None:
                raise ValueError(f"{key}: only for prior 'drop' (prior is {prior!r})")
    if len(poses) == 0:
        raise ValueError("poses: the explicit pose list is empty")
    cols: dict[str, list[float]] = {"category": [], "yaw": [], "x": [], "y": [], "weight": []}
    for i, p in enumerate(poses):
        if not isinstance(p, Mapping):
            raise ValueError(f"poses[{i}]: expected a mapping with category, yaw, x, y")
        for k in ("category", "yaw", "x", "y"):
            if k not in p:
                raise ValueError(f"poses[{i}].{k}: missing")
            try:
                v = float(p[k])
            except (TypeError, ValueError):
                raise ValueError(f"poses[{i}].{k}: not a number: {p[k]!r}") from None
            if not np.isfinite(v):
                raise ValueError(f"poses[{i}].{k}: not finite")
            cols[k].append(v)
        c = cols["category"][-1]
        if c != int(c) or not 0 <= c < n_categories:
            raise ValueError(f"poses[{i}].category: {p['category']!r} not in [0, {n_categories})")
        if "weight" in p and prior != "given":
            raise ValueError(f"poses[{i}].weight: only for prior 'given' (prior is {prior!r})")
        cols["weight"].append(float(p.get("weight", 1.0)))
    ps = PoseSet.uniform(
        np.asarray(cols["category"], dtype=np.int64),
        np.asarray(cols["yaw"]),
        np.asarray(cols["x"]),
        np.asarray(cols["y"]),
    )
    if prior == "uniform":
        return ps
    if prior == "given":
        w = np.asarray(cols["weight"])
        if np.any(w < 0) or w.sum() <= 0:
            raise ValueError("poses[].weight: weights must be >= 0 and not all 0")
        return ps.with_weights(w / w.sum())
    if category_probs is None or drop_point_xy is None:
        raise ValueError("prior: 'drop' needs the category probabilities and the drop point")
    return weight_by_drop_prior(
        ps,
        category_probs,
        drop_point_xy,
        mu_yaw=0.0 if mu_yaw is None else mu_yaw,
        kappa=AUTHORS_KAPPA if kappa is None else kappa,
        cov_xy=DEFAULT_COV_XY if cov_xy is None else _cov(cov_xy),
    )
