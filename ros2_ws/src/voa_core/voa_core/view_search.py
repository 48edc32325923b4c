"""Views beyond the fixed candidate set: search the reachable sensor poses for the best VOA
(issue #23).

What is optimised
-----------------
For a sensor pose ``x`` the objective is ``VOA(x) - cost(x) + prior(x)``:

* ``VOA(x)`` is the paper's Eq. voasimple (:func:`voa_core.voa.voa_all`) with the similarity
  matrix ``S_x[k, j] = omega(O_hat(p_j, x), O_hat(p_k, x))`` of the given likelihood (any
  :func:`voa_core.similarity.get` object; ``log_space=True`` builds it from ``log_matrix``
  with :func:`voa_core.belief.scaled_likelihood`). The observations ``O_hat(., x)`` are
  predicted on demand (:class:`PredictedVoa`) for the poses that carry belief weight (the
  helper's or the actor's; the others change no term of the VOA), and ``VOA(x)`` and ``S_x``
  are cached per pose;
* ``cost(x)``: a constant, a :class:`voa_core.sensing_cost.TravelCost` from the sensor's
  current pose, or any callable of the poses;
* ``prior(x)``: a soft term of the view space, 0 for the lidar; for the camera arm
  ``centring_weight * V(x)``, the visibility score of :mod:`voa_core.sensor_configs` (1 for a
  centred point of interest, 0 at ``r_ref`` pixels or when it is not in view). It only ranks;
  it never filters.

Search spaces (:mod:`voa_core.view_limits` for the limits)
----------------------------------------------------------
* :class:`LidarViewSpace`: the laser position ``(x, y)`` in the mover's reachable area at the
  beam height, the laser facing the point of interest (the LDS-01 sees 360 degrees, so the yaw
  is irrelevant); with a blocked mount sector the yaw is a third parameter.
* :class:`ArmViewSpace`: the helper arm's six joint angles (within its joint limits and
  ``[-pi, pi]``), camera pose ``base_pose @ FK(q) @ camera_offset``.

Safety
------
Every candidate is checked with the space's ``feasible`` -- the same checks as
:meth:`LidarArea.check_pose` / :meth:`ArmViewLimits.check_joints`, which a mover calls to
refuse a commanded pose -- *before* it is scored; an infeasible sample is redrawn, never
scored, never returned. The fixed configurations are checked too (an infeasible one is
reported, not used).

Search (:func:`search_view`)
----------------------------
Seeded (``numpy.random.default_rng(seed)``) and deterministic for a given evaluation budget:

1. initial spread: the feasible fixed configurations (their VOA given as ``fixed_values``,
   e.g. the helper's ``voa_all`` on the artifact's stored stack, or predicted), then
   ``n_seed`` (at most half the budget) feasible samples drawn uniformly from the space's box
   (rejection sampling; the camera arm draws 8 per seed and keeps those that see the point of
   interest best, a sampling heuristic only);
2. refinement, a multi-start local search: from the ``n_starts`` best candidates of the
   spread that lie ``min_separation`` apart, a (1 + lambda) evolution strategy each (Gaussian
   steps around its centre; a better sample moves the centre and widens the step by 1.25, an
   equal one -- VOA is piecewise constant, the grasp choices are discrete -- moves it and
   narrows by 0.85, a worse batch narrows by 0.6); the starts share ``population`` feasible
   samples per iteration, scored in one batch (one ray-casting call);
3. a compass (pattern) search around the best candidate with the last 15 % of the budget,
   halving its step after every unsuccessful sweep;
4. with ``exact_objective`` (the search ranked on a cheaper surrogate: the coarse depth
   model, or the VOA over a subsample of the poses, ``PredictedVoa(subsample=m)``, which the
   lidar search with the per-beam likelihood uses by default): the best ``n_exact``
   candidates and the surrogate-scored fixed ones are re-scored exactly, and the result is
   chosen on the exact values.

It stops at ``max_evaluations`` distinct predicted candidates or after ``time_budget`` seconds
(checked between batches; a time budget makes the result depend on the machine). The best
candidate is the first one scored within :data:`~voa_core.voa.TIE_ATOL` of the maximal
objective; the fixed configurations are scored first, so the result's objective is never below
the best feasible fixed configuration's, and with no cost and no prior its VOA is at least the
best fixed VOA.

Entry points
------------
``search_lidar_view(model, similarity, belief, area, ...)``,
``search_depth_view(model, similarity, belief, limits, ...)`` on an artifact
(:class:`voa_core.artifact.ObjectModel`), both -> :class:`ViewSearchResult`;
``predicted_observations(model, sensor_pose)``: the observations the actor's likelihood needs
for a searched pose (similarity-input form, all poses). :func:`search_view` takes any space and
any objective ``f(poses (n, 4, 4), params (n, d)) -> voa (n,)`` (or ``(voa, stderr)``).
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from . import similarity as _similarity
from .belief import as_belief, scaled_likelihood
from .depth_image import CameraIntrinsics, scale_intrinsics
from .lidar_prediction import LDS01, LidarModel
from .sensing_cost import TravelCost
from .sensor_configs import look_at_yaw_pose, project_points
from .stable_poses import rotation_z
from .ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD
from .view_limits import ArmViewLimits, Capsule, Disc, LidarArea
from .view_prediction import (
    RayCaster,
    _depth_hits,
    blocked_beams,
    downsample_hits,
    predict_depth_culled,
    predict_lidar_culled,
)
from .voa import TIE_ATOL, voa_all

__all__ = [
    "BEAM_SUBSAMPLE",
    "ArmViewSpace",
    "LidarViewSpace",
    "PredictedVoa",
    "ViewSearchResult",
    "ViewSpace",
    "arm_limits_from_model",
    "lidar_area_from_model",
    "view_limits_from_model",
    "blocked_beams",
    "predict_lidar_culled",
    "predicted_observations",
    "search_depth_view",
    "search_lidar_view",
    "search_view",
]

Objective = Callable[[NDArray[np.float64], NDArray[np.float64]], Any]

#: Poses of the surrogate a lidar search with the per-beam likelihood ranks on by default
#: (:func:`search_lidar_view`; ``bench/view_search_bench.py``: ~5 ms per evaluation at 96
#: poses against ~30 ms exact at 256).
BEAM_SUBSAMPLE = 96


# -- search spaces ---------------------------------------------------------------------------
class ViewSpace(ABC):
    """A box-bounded parameter space of sensor poses with a feasibility test.

    ``lower`` / ``upper`` (d,) bound the sampling box; ``periodic`` (d,) marks angles that wrap
    to ``(-pi, pi]`` instead of being clipped.
    """

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    periodic: NDArray[np.bool_]

    @property
    def dim(self) -> int:
        """Number of parameters d."""
        return int(self.lower.shape[0])

    @abstractmethod
    def feasible(self, params: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which parameter vectors (n, d) pass every limit check."""

    @abstractmethod
    def check(self, params: ArrayLike) -> None:
        """Raise :class:`~voa_core.view_limits.ViewLimitError` for an infeasible (d,) vector."""

    @abstractmethod
    def poses(self, params: NDArray[np.float64]) -> NDArray[np.float64]:
        """Sensor poses (n, 4, 4) (sensor -> world) of parameter vectors (n, d)."""

    def prior(self, params: NDArray[np.float64]) -> NDArray[np.float64]:
        """Soft prior term (n,) added to the objective (default 0)."""
        return np.zeros(params.shape[0])

    #: Feasible draws per initial seed; the best by :meth:`seed_score` are kept (1: uniform).
    seed_oversample: int = 1

    def seed_score(self, params: NDArray[np.float64]) -> NDArray[np.float64]:
        """Ranks oversampled initial seeds (n,) (higher first); only a sampling heuristic."""
        return np.zeros(np.asarray(params).shape[0])

    def normalise(self, params: NDArray[np.float64]) -> NDArray[np.float64]:
        """Wrap periodic parameters to (-pi, pi], clip the others to the box."""
        p = np.array(params, dtype=np.float64)
        wrapped = np.pi - np.mod(np.pi - p, 2.0 * np.pi)
        return np.where(self.periodic, wrapped, np.clip(p, self.lower, self.upper))


class LidarViewSpace(ViewSpace):
    """Laser positions in a :class:`~voa_core.view_limits.LidarArea` (module docstring).

    Parameters
    ----------
    area : LidarArea
    poi_xy : (2,) float
        Point of interest (world x-y, m): the laser's +x faces it unless the yaw is searched.
    search_yaw : bool, optional
        Search the yaw as a third parameter (default: when the area has a ``blocked_sector``).
    """

    def __init__(self, area: LidarArea, poi_xy: ArrayLike, *, search_yaw: bool | None = None):
        self.area = area
        self.poi_xy = np.asarray(poi_xy, dtype=np.float64).reshape(-1)[:2].copy()
        self.search_yaw = area.blocked_sector is not None if search_yaw is None else search_yaw
        b = area.bounds
        lo, hi = list(b[0]), list(b[1])
        if self.search_yaw:
            lo.append(-np.pi)
            hi.append(np.pi)
        self.lower = np.array(lo)
        self.upper = np.array(hi)
        self.periodic = np.array([False, False] + ([True] if self.search_yaw else []))

    def feasible(self, params: NDArray[np.float64]) -> NDArray[np.bool_]:
        p = np.asarray(params, dtype=np.float64).reshape(-1, self.dim)
        return self.area.feasible(p[:, :2]) & np.all(np.isfinite(p), axis=1)

    def check(self, params: ArrayLike) -> None:
        self.area.check_pose(self.poses(np.asarray(params, dtype=np.float64).reshape(1, -1))[0])

    def poses(self, params: NDArray[np.float64]) -> NDArray[np.float64]:
        p = np.asarray(params, dtype=np.float64).reshape(-1, self.dim)
        pos = np.column_stack([p[:, :2], np.full(p.shape[0], self.area.height)])
        if not self.search_yaw:
            tgt = np.column_stack([np.broadcast_to(self.poi_xy, (p.shape[0], 2)), pos[:, 2]])
            return look_at_yaw_pose(pos, tgt)
        t = rotation_z(p[:, 2])
        t[:, :3, 3] = pos
        return np.asarray(t)

    def params_of(self, poses: ArrayLike) -> NDArray[np.float64]:
        """Parameters (n, d) of laser poses (n, 4, 4) (x, y and, when searched, the yaw)."""
        t = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        cols = [t[:, 0, 3], t[:, 1, 3]]
        if self.search_yaw:
            cols.append(np.arctan2(t[:, 1, 0], t[:, 0, 0]))
        return np.column_stack(cols)


class ArmViewSpace(ViewSpace):
    """Helper-arm joint vectors within :class:`~voa_core.view_limits.ArmViewLimits`.

    Parameters
    ----------
    limits : ArmViewLimits
    poi : (3,) float
        Point of interest (world, m) of the centring prior.
    intrinsics : CameraIntrinsics
        Image size and principal point of the centring prior.
    centring_weight : float
        Weight of the visibility score ``V(x)`` in [0, 1] added to the objective (0: off).
    r_ref : float, optional
        Reference radius of ``V`` in pixels (default half the smaller image side).
    lower, upper : (6,) float, optional
        Sampling box (rad); default the joint limits intersected with ``[-pi, pi]``.
    """

    def __init__(
        self,
        limits: ArmViewLimits,
        *,
        poi: ArrayLike,
        intrinsics: CameraIntrinsics,
        centring_weight: float = 0.0,
        r_ref: float | None = None,
        lower: ArrayLike | None = None,
        upper: ArrayLike | None = None,
    ) -> None:
        self.limits = limits
        self.poi = np.asarray(poi, dtype=np.float64).reshape(3).copy()
        self.intrinsics = intrinsics
        self.centring_weight = float(centring_weight)
        if not (math.isfinite(self.centring_weight) and self.centring_weight >= 0):
            raise ValueError(f"centring_weight must be >= 0, got {centring_weight!r}")
        self.r_ref = 0.5 * min(intrinsics.width, intrinsics.height) if r_ref is None else r_ref
        lo = np.maximum(limits.joint_lower, -np.pi) if lower is None else np.asarray(lower, float)
        hi = np.minimum(limits.joint_upper, np.pi) if upper is None else np.asarray(upper, float)
        if lo.shape != (6,) or hi.shape != (6,) or np.any(lo >= hi):
            raise ValueError("lower / upper must be (6,) with lower < upper")
        self.lower, self.upper = lo, hi
        self.periodic = np.zeros(6, dtype=bool)
        # Most joint vectors do not look at the table: draw 8 feasible ones per initial seed
        # and keep those that see the point of interest best (the objective is not changed).
        self.seed_oversample = 8

    def seed_score(self, params: NDArray[np.float64]) -> NDArray[np.float64]:
        """``V(x)`` of the initial draws: seeds that see the point of interest come first."""
        return self.visibility(np.asarray(params, dtype=np.float64).reshape(-1, 6))

    def feasible(self, params: NDArray[np.float64]) -> NDArray[np.bool_]:
        return self.limits.feasible(params)

    def check(self, params: ArrayLike) -> None:
        self.limits.check_joints(params)

    def poses(self, params: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.limits.camera_poses(np.asarray(params, dtype=np.float64).reshape(-1, 6))

    def visibility(self, params: NDArray[np.float64]) -> NDArray[np.float64]:
        """``V(x)`` (n,) in [0, 1]: 1 - (pixel distance of the POI from the principal point) /
        ``r_ref``, clipped; 0 when the POI is behind the camera or outside the image."""
        intr = self.intrinsics
        uv, z = project_points(intr, self.poses(params), self.poi)
        with np.errstate(invalid="ignore"):
            inside = (
                (z > 0)
                & (uv[:, 0] >= -0.5)
                & (uv[:, 0] <= intr.width - 0.5)
                & (uv[:, 1] >= -0.5)
                & (uv[:, 1] <= intr.height - 0.5)
            )
        r = np.hypot(uv[:, 0] - intr.cx, uv[:, 1] - intr.cy)
        return np.where(inside, np.clip(1.0 - r / self.r_ref, 0.0, 1.0), 0.0)

    def prior(self, params: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.centring_weight == 0.0:
            return np.zeros(np.asarray(params).reshape(-1, 6).shape[0])
        return self.centring_weight * self.visibility(params)


# -- prediction ------------------------------------------------------------------------------
def _predict(
    mesh: trimesh.Trimesh,
    tp: NDArray[np.float64],
    tx: NDArray[np.float64],
    *,
    sensor: str,
    lidar_model: LidarModel,
    table_z: float | None,
    blocked_sector: tuple[float, float] | None,
    intrinsics: CameraIntrinsics | None,
    downsample: int,
    caster: RayCaster | None = None,
    coarse: int = 0,
) -> NDArray[np.float32]:
    rc = RayCaster(mesh) if caster is None else caster
    if sensor == "lidar":
        return predict_lidar_culled(
            mesh,
            tp,
            tx,
            model=lidar_model,
            table_z=table_z,
            blocked_sector=blocked_sector,
            caster=rc,
        )
    assert intrinsics is not None
    if coarse > 0:  # one ray per block of (downsample * coarse)^2 pixels: a cheap surrogate
        factor = min(int(downsample) * int(coarse), intrinsics.width, intrinsics.height)
        return predict_depth_culled(mesh, tp, tx, scale_intrinsics(intrinsics, factor), caster=rc)
    if downsample <= 1:
        return predict_depth_culled(mesh, tp, tx, intrinsics, caster=rc)
    kk, rr, t = _depth_hits(rc, tp, tx, intrinsics)
    n_pairs = tx.shape[0] * tp.shape[0]
    small = downsample_hits(kk, rr, t, n_pairs, intrinsics, downsample)
    return small.reshape((tx.shape[0], tp.shape[0]) + small.shape[1:])


def _model_prediction(model: Any) -> dict[str, Any]:
    sens = model.spec.get("sensor", {}) if isinstance(model.spec, dict) else {}
    return {
        "sensor": model.sensor_type,
        "lidar_model": model.lidar or LDS01,
        "table_z": model.table_z if sens.get("table") else None,
        "intrinsics": model.intrinsics,
        "downsample": int(model.downsample),
    }


def _as_similarity(model: Any, similarity: Any) -> _similarity.Similarity:
    if isinstance(similarity, str):
        out: _similarity.Similarity = model.similarity_function(similarity)
        return out
    out2: _similarity.Similarity = similarity
    return out2


class PredictedVoa:
    """VOA of sensor poses from observations predicted on demand (module docstring).

    Call it as the objective of :func:`search_view`: ``f(poses (n, 4, 4), params=None) ->
    voa (n,)``; poses already scored come from the cache (``n_computed`` counts the poses
    actually predicted). ``similarity_matrix(pose)`` returns a cached pose's ``S_x`` over
    :attr:`support` (None when not cached).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    pose_transforms : (P, 4, 4) float
        Object -> world of the pose set.
    grasp_scores : (P, G) float
    belief : (P,) float
        The helper's belief (and the actor's unless ``actor_belief`` is given).
    similarity : Similarity
        The actor's likelihood (any :func:`voa_core.similarity.get` object).
    sensor : ``'lidar'`` or ``'depth'``
    lidar_model, table_z, blocked_sector
        Lidar prediction (:func:`predict_lidar_culled`).
    intrinsics, downsample
        Depth prediction (:func:`voa_core.depth_prediction.predict_depth`, then
        :func:`voa_core.depth_image.downsample_depth` when ``downsample > 1``).
    actor_belief : (P,) float, optional
    log_space : bool
        Build ``S`` from ``similarity.log_matrix`` (rows scaled over the actor's support).
    cache_size : int
        Poses whose VOA and ``S`` are kept (least recently used dropped first).
    coarse : int
        Depth only: one ray per block of ``(downsample * coarse)^2`` pixels (a surrogate).
    subsample : int
        ``m >= 1``: a surrogate on ``m`` poses of the support instead of all of them, drawn by
        systematic resampling (seed ``subsample_seed``) from the mean of the helper's and the
        actor's belief, each drawn pose weighted by its count times belief over that mean
        (so the VOA over the subsample is an estimate of the VOA over the support; with one
        belief the weights are the counts). ``S`` then costs ``(m / |U|)^2`` of the exact one
        (the per-beam lidar model: ~30 ms at |U| = 256, ~5 ms at m = 96). 0, or a support of at
        most ``m`` poses: exact. :meth:`exact` gives the objective on the whole support.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        pose_transforms: ArrayLike,
        grasp_scores: ArrayLike,
        belief: ArrayLike,
        similarity: _similarity.Similarity,
        *,
        sensor: str,
        lidar_model: LidarModel = LDS01,
        table_z: float | None = None,
        blocked_sector: tuple[float, float] | None = None,
        intrinsics: CameraIntrinsics | None = None,
        downsample: int = 1,
        actor_belief: ArrayLike | None = None,
        log_space: bool = False,
        cache_size: int = 256,
        coarse: int = 0,
        caster: RayCaster | None = None,
        subsample: int = 0,
        subsample_seed: int = 0,
    ) -> None:
        if sensor not in ("lidar", "depth"):
            raise ValueError(f"sensor must be 'lidar' or 'depth', got {sensor!r}")
        if sensor == "depth" and intrinsics is None:
            raise ValueError("a depth objective needs the camera intrinsics")
        self.mesh = mesh
        self.sensor = sensor
        self.tp = np.asarray(pose_transforms, dtype=np.float64)
        gamma = np.asarray(grasp_scores, dtype=np.float64)
        n = self.tp.shape[0]
        if gamma.ndim != 2 or gamma.shape[0] != n:
            raise ValueError(f"grasp_scores must be ({n}, G), got {gamma.shape}")
        beta_h = as_belief(belief, n, name="belief")
        beta_a = beta_h if actor_belief is None else as_belief(actor_belief, n, name="actor_belief")
        #: Poses with helper or actor weight, the only ones predicted (with ``subsample``:
        #: the drawn ones).
        self.support = np.flatnonzero((beta_h > 0) | (beta_a > 0))
        if int(subsample) < 0:
            raise ValueError(f"subsample must be >= 0, got {subsample!r}")
        self.subsample = int(subsample)
        self.subsample_seed = int(subsample_seed)
        #: True when the objective is the subsample surrogate (not the exact VOA).
        self.subsampled = 0 < self.subsample < self.support.size
        u = self.support
        self._gamma, self._beta_h, self._beta_a = gamma[u], beta_h[u], beta_a[u]
        drawn = (
            _systematic_subsample(beta_h, beta_a, self.subsample, self.subsample_seed)
            if self.subsampled
            else None
        )
        if drawn is not None:
            self.support, self._beta_h, self._beta_a = drawn
            self._gamma = gamma[self.support]
        self.subsampled = drawn is not None
        self._gamma_full, self._beta_h_full, self._beta_a_full = gamma, beta_h, beta_a
        self._exact: PredictedVoa | None = None
        self.similarity = similarity
        self.lidar_model = lidar_model
        self.table_z = table_z
        self.blocked_sector = blocked_sector
        self.intrinsics = intrinsics
        self.downsample = int(downsample)
        self.log_space = bool(log_space)
        self.cache_size = int(cache_size)
        self._cache: OrderedDict[bytes, tuple[float, NDArray[np.float64]]] = OrderedDict()
        self._caster = RayCaster(mesh) if caster is None else caster
        #: Depth only, ``coarse = k >= 1``: one ray per block of ``(downsample * k)^2``
        #: pixels at its centre instead of the similarity input's half-valid means of
        #: ``downsample^2`` pixels (a cheaper approximation for ranking; see :meth:`exact`).
        self.coarse = int(coarse) if sensor == "depth" else 0
        if self.coarse < 0:
            raise ValueError(f"coarse must be >= 0, got {coarse!r}")
        self.n_computed = 0

    @classmethod
    def from_model(
        cls,
        model: Any,
        similarity: Any,
        belief: ArrayLike,
        *,
        actor_belief: ArrayLike | None = None,
        log_space: bool = False,
        blocked_sector: tuple[float, float] | None = None,
        cache_size: int = 256,
        coarse: int = 0,
        subsample: int = 0,
        subsample_seed: int = 0,
    ) -> PredictedVoa:
        """The objective of an artifact (:class:`voa_core.artifact.ObjectModel`);
        ``similarity`` is an object or the name of one of the artifact's likelihoods."""
        return cls(
            model.mesh,
            model.pose_transforms,
            model.grasp_scores,
            belief,
            _as_similarity(model, similarity),
            blocked_sector=blocked_sector,
            actor_belief=actor_belief,
            log_space=log_space,
            cache_size=cache_size,
            coarse=coarse,
            subsample=subsample,
            subsample_seed=subsample_seed,
            **_model_prediction(model),
        )

    @staticmethod
    def _key(pose: NDArray[np.float64]) -> bytes:
        return bytes(np.round(pose, 12).tobytes())

    def predict(
        self, poses: ArrayLike, pose_index: NDArray[np.intp] | None = None
    ) -> NDArray[np.float32]:
        """Observations (n, |poses|, ...) in similarity-input form for sensor poses (n, 4, 4),
        for the object poses ``pose_index`` (default :attr:`support`)."""
        idx = self.support if pose_index is None else np.asarray(pose_index)
        return _predict(
            self.mesh,
            self.tp[idx],
            np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4),
            sensor=self.sensor,
            lidar_model=self.lidar_model,
            table_z=self.table_z,
            blocked_sector=self.blocked_sector,
            intrinsics=self.intrinsics,
            downsample=self.downsample,
            caster=self._caster,
            coarse=self.coarse,
        )

    def matrix(self, observations: NDArray[np.float32]) -> NDArray[np.float64]:
        """``S`` (|U|, |U|) of one pose's predicted observations over the support.

        For tau1-tau3 (:class:`~voa_core.similarity.LidarSimilarity`) only the beams with a
        return in some scan are compared: a beam without a return in both scans of a pair is
        skipped by those rules anyway, so ``S`` is the same. For tau5 (IoU) the images are
        cropped to the pixels valid in some image, which changes no count.
        """
        obs = observations
        if isinstance(self.similarity, _similarity.LidarSimilarity) and not isinstance(
            self.similarity.beam_mask, np.ndarray
        ):
            lo, hi = self.similarity.min_range, self.similarity.max_range
            ret = np.isfinite(obs) & (obs != 0) & (obs >= lo) & (obs <= hi)
            obs = np.ascontiguousarray(obs[:, np.any(ret, axis=0)])
            if obs.shape[1] == 0:
                obs = observations[:, :1]  # nothing seen from here: one empty beam
        if isinstance(self.similarity, _similarity.DepthIoU):
            # IoU counts valid pixels only: crop to the pixels valid in some image (exact).
            valid = np.isfinite(obs) & (obs > 0)
            rows, cols = np.any(valid, axis=(0, 2)), np.any(valid, axis=(0, 1))
            if rows.any():
                r0, r1 = np.flatnonzero(rows)[[0, -1]]
                c0, c1 = np.flatnonzero(cols)[[0, -1]]
                obs = np.ascontiguousarray(obs[:, r0 : r1 + 1, c0 : c1 + 1])
        if self.log_space:
            ll = self.similarity.log_matrix(obs, obs)
            return scaled_likelihood(ll, self._beta_a)
        return np.asarray(self.similarity.matrix(obs, obs), dtype=np.float64)

    def exact(self) -> PredictedVoa:
        """The same objective with the exact observation model on the whole support (itself
        when neither coarse nor subsampled); shares the ray caster."""
        if not self.coarse and not self.subsampled:
            return self
        if self._exact is None:
            self._exact = PredictedVoa(
                self.mesh, self.tp, self._gamma_full, self._beta_h_full, self.similarity,
                sensor=self.sensor, lidar_model=self.lidar_model, table_z=self.table_z,
                blocked_sector=self.blocked_sector, intrinsics=self.intrinsics,
                downsample=self.downsample, actor_belief=self._beta_a_full,
                log_space=self.log_space, cache_size=self.cache_size, caster=self._caster,
            )  # fmt: skip
        return self._exact

    def similarity_matrix(self, pose: ArrayLike) -> NDArray[np.float64] | None:
        """The cached ``S_x`` (|U|, |U|) of a scored pose (rows / columns :attr:`support`)."""
        hit = self._cache.get(self._key(np.asarray(pose, dtype=np.float64)))
        return None if hit is None else hit[1]

    def __call__(self, poses: ArrayLike, params: ArrayLike | None = None) -> NDArray[np.float64]:
        tx = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        out = np.empty(tx.shape[0])
        keys = [self._key(t) for t in tx]
        todo: dict[bytes, list[int]] = {}
        for i, k in enumerate(keys):
            if k in self._cache:
                self._cache.move_to_end(k)
                out[i] = self._cache[k][0]
            else:
                todo.setdefault(k, []).append(i)
        if todo:
            first = [v[0] for v in todo.values()]
            obs = self.predict(tx[first])
            mats = np.stack([self.matrix(o) for o in obs])
            voa = voa_all(self._beta_h, self._gamma, mats, actor_belief=self._beta_a)
            self.n_computed += len(first)
            for (k, rows), v, s in zip(todo.items(), voa, mats, strict=True):
                out[rows] = v
                self._cache[k] = (float(v), s)
                while len(self._cache) > self.cache_size:
                    self._cache.popitem(last=False)
        return out


def _systematic_subsample(
    beta_h: NDArray[np.float64], beta_a: NDArray[np.float64], m: int, seed: int
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]] | None:
    """``m`` draws by systematic resampling from ``q = (beta_h + beta_a) / 2`` (one uniform
    offset from ``default_rng(seed)``): the distinct drawn poses (ascending) and their helper
    and actor weights ``count * beta / q``, normalised; None when a belief has no weight on
    the drawn poses (then the objective stays exact)."""
    q = 0.5 * (beta_h + beta_a)
    c = np.cumsum(q)
    u = (np.random.default_rng(seed).random() + np.arange(m)) / m * c[-1]
    idx = np.minimum(np.searchsorted(c, u, side="right"), q.size - 1)
    sel, cnt = np.unique(idx, return_counts=True)
    wh, wa = cnt * beta_h[sel] / q[sel], cnt * beta_a[sel] / q[sel]
    if not (wh.sum() > 0 and wa.sum() > 0):
        return None
    return sel, wh / wh.sum(), wa / wa.sum()


# -- the search ------------------------------------------------------------------------------
@dataclass(frozen=True)
class ViewSearchResult:
    """Outcome of :func:`search_view`.

    Attributes
    ----------
    params : (d,) float
        The chosen parameters (laser x, y [, yaw]; or the arm's joints, rad).
    sensor_pose : (4, 4) float
        Its sensor pose (laser / camera optical frame -> world).
    voa : float
        Its VOA.
    objective : float
        ``voa - cost + prior`` of the chosen pose (what was maximised).
    stderr : float
        Standard error of ``voa`` when the objective is a Monte Carlo estimate, else NaN.
    n_evaluations : int
        Objective evaluations: candidates predicted and scored (surrogate and exact), the
        fixed configurations included unless their VOA was given (``fixed_values``).
    best_fixed_index : int or None
        The best feasible fixed configuration (by objective), None if none is feasible.
    best_fixed_voa, best_fixed_objective : float
        Its VOA and objective (NaN if none).
    fixed_voa : (X,) float
        VOA of every fixed configuration (NaN where infeasible, never scored).
    fixed_feasible : (X,) bool
    from_fixed : bool
        True when the chosen pose is a fixed configuration (nothing beat it).
    evaluated_params : (n, d) float
        Every scored candidate, in scoring order.
    evaluated_objective : (n,) float
    elapsed_s : float
    stopped_by : str
        ``'evaluations'``, ``'time'`` or ``'converged'`` (the compass step fell below
        ``min_step``).

    With ``exact_objective``, ``voa``, ``objective``, ``fixed_voa`` and the best fixed values
    are exact; ``evaluated_objective`` holds the surrogate values the search ranked on.
    """

    params: NDArray[np.float64]
    sensor_pose: NDArray[np.float64]
    voa: float
    objective: float
    stderr: float
    n_evaluations: int
    best_fixed_index: int | None
    best_fixed_voa: float
    best_fixed_objective: float
    fixed_voa: NDArray[np.float64]
    fixed_feasible: NDArray[np.bool_]
    from_fixed: bool
    evaluated_params: NDArray[np.float64]
    evaluated_objective: NDArray[np.float64]
    elapsed_s: float
    stopped_by: str


def _cost_fn(
    cost: float | TravelCost | Callable[[NDArray[np.float64]], ArrayLike] | None,
    current_pose: ArrayLike | None,
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    if cost is None:
        return lambda poses: np.zeros(poses.shape[0])
    if isinstance(cost, TravelCost):
        return lambda poses: np.asarray(cost.costs(poses, current_pose), dtype=np.float64)
    if callable(cost):
        fn = cost
        return lambda poses: np.asarray(fn(poses), dtype=np.float64).reshape(poses.shape[0])
    c = float(cost)
    if not math.isfinite(c):
        raise ValueError(f"cost must be finite, got {cost!r}")
    return lambda poses: np.full(poses.shape[0], c)


class _Scorer:
    """Scores batches, keeps every scored candidate and the best one (first within TIE_ATOL)."""

    def __init__(
        self,
        space: ViewSpace,
        objective: Objective,
        cost: Callable[[NDArray[np.float64]], NDArray[np.float64]],
        max_evaluations: int,
        deadline: float | None,
    ) -> None:
        self.space, self.objective, self.cost = space, objective, cost
        self.max_evaluations, self.deadline = max_evaluations, deadline
        self.params: list[NDArray[np.float64]] = []
        self.values: list[float] = []
        self.voa: list[float] = []
        self.stderr: list[float] = []
        self.seen: set[bytes] = set()
        self.best = -1
        self.stopped_by = ""
        self.n_given = 0

    @property
    def left(self) -> int:
        return self.max_evaluations - (len(self.values) - self.n_given)

    def out_of_budget(self) -> bool:
        if self.left <= 0:
            self.stopped_by = self.stopped_by or "evaluations"
            return True
        if self.deadline is not None and time.monotonic() >= self.deadline:
            self.stopped_by = self.stopped_by or "time"
            return True
        return False

    def score(
        self, params: NDArray[np.float64], given: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Score feasible, not yet scored rows of ``params`` (n, d) within the budget; returns
        their objective values (NaN for rows not scored). ``given`` (n,): their VOA is known
        (the fixed set's, from a stored stack): not passed to the objective, not counted in
        the budget."""
        p = np.asarray(params, dtype=np.float64).reshape(-1, self.space.dim)
        out = np.full(p.shape[0], np.nan)
        if given is None and self.out_of_budget():
            return out
        # Safety first: nothing infeasible is ever passed to the objective.
        ok = self.space.feasible(p)
        rows: list[int] = []
        for i in (int(v) for v in np.flatnonzero(ok)):
            k = bytes(np.round(p[i], 12).tobytes())
            if k in self.seen or (given is None and len(rows) >= self.left):
                continue
            self.seen.add(k)
            rows.append(i)
        if not rows:
            return out
        sel = p[rows]
        poses = self.space.poses(sel)
        if given is not None:
            voa = np.asarray(given, dtype=np.float64).reshape(-1)[rows]
            se = np.full(len(rows), np.nan)
            self.n_given += len(rows)
        else:
            res = self.objective(poses, sel)
            if isinstance(res, tuple):
                voa, se = (np.asarray(r, dtype=np.float64).reshape(len(rows)) for r in res)
            else:
                voa = np.asarray(res, dtype=np.float64).reshape(len(rows))
                se = np.full(len(rows), np.nan)
        if not np.all(np.isfinite(voa)):
            raise ValueError("the objective returned a non-finite VOA")
        val = voa - self.cost(poses) + self.space.prior(sel)
        for j, i in enumerate(rows):
            self.params.append(sel[j])
            self.values.append(float(val[j]))
            self.voa.append(float(voa[j]))
            self.stderr.append(float(se[j]))
            if self.best < 0 or val[j] > self.values[self.best] + TIE_ATOL:
                self.best = len(self.values) - 1
            out[i] = val[j]
        return out


def _sample_feasible(
    space: ViewSpace,
    rng: np.random.Generator,
    n: int,
    draw: Callable[[int], NDArray[np.float64]],
    max_rounds: int,
) -> NDArray[np.float64]:
    """Up to ``n`` feasible samples of ``draw`` (rejection sampling, ``max_rounds`` batches)."""
    got: list[NDArray[np.float64]] = []
    count = 0
    for _ in range(max_rounds):
        if count >= n:
            break
        cand = space.normalise(draw(max(2 * n, 8)))
        ok = cand[space.feasible(cand)]
        got.append(ok)
        count += ok.shape[0]
    if not got:
        return np.zeros((0, space.dim))
    return np.concatenate(got)[:n]


def search_view(
    space: ViewSpace,
    objective: Objective,
    *,
    fixed_params: ArrayLike | None = None,
    fixed_values: ArrayLike | None = None,
    exact_objective: Objective | None = None,
    n_exact: int = 2,
    cost: float | TravelCost | Callable[[NDArray[np.float64]], ArrayLike] | None = None,
    current_pose: ArrayLike | None = None,
    n_seed: int = 16,
    population: int = 12,
    n_starts: int = 4,
    min_separation: float = 0.15,
    initial_sigma: float = 0.1,
    max_evaluations: int = 96,
    time_budget: float | None = None,
    seed: int = 0,
    min_step: float = 1e-3,
    max_rejection_rounds: int = 50,
) -> ViewSearchResult:
    """Maximise ``VOA - cost + prior`` over the feasible poses of ``space`` (module docstring).

    Parameters
    ----------
    space : ViewSpace
    objective : callable ``(poses (n, 4, 4), params (n, d)) -> voa (n,)`` or ``(voa, stderr)``
        E.g. a :class:`PredictedVoa`; called only with feasible candidates.
    fixed_params : (X, d) float, optional
        The fixed configurations, scored first (infeasible ones are skipped and reported).
    fixed_values : (X,) float, optional
        Their VOA when already known (the helper's ``voa_all`` on the artifact's stored
        similarity stack): then they are not predicted again and not counted in the budget.
    exact_objective : callable, optional
        The exact model when ``objective`` is a cheaper surrogate (e.g. a coarse
        :class:`PredictedVoa` and its :meth:`PredictedVoa.exact`): at the end the
        surrogate-scored fixed configurations and the ``n_exact`` best searched candidates are
        re-scored with it, and the result is the best of those and the fixed set by the exact
        objective (``evaluated_objective`` keeps the surrogate values).
    n_exact : int
    cost : float, TravelCost, callable ``poses (n, 4, 4) -> (n,)``, or None
        Sensing cost subtracted from the VOA (a TravelCost from ``current_pose``).
    n_seed : int
        Uniform feasible samples of the initial spread (at most half the budget left after
        the fixed set).
    population : int
        Candidates per local-search iteration, shared by the active starts.
    n_starts : int
        Local searches, started from the best candidates of the spread that lie at least
        ``min_separation`` apart (in units of the box side, max norm).
    min_separation : float
    initial_sigma : float
        Initial step of every local search (a standard deviation, box-side units).
    max_evaluations : int
        Budget of distinct scored candidates (fixed ones included).
    time_budget : float, optional
        Seconds; checked between batches.
    seed : int
        Seeds every random draw.
    min_step : float
        The compass search stops when its step (in units of the box side) falls below it.
    max_rejection_rounds : int
        Batches of rejection sampling per draw before giving up on a tiny feasible set.

    Raises
    ------
    ValueError
        When no feasible candidate is found (no feasible fixed configuration and no feasible
        sample): the reachable set is empty or too small to sample.
    """
    t0 = time.monotonic()
    if max_evaluations < 1 or population < 1 or n_seed < 0:
        raise ValueError("need max_evaluations >= 1, population >= 1 and n_seed >= 0")
    if n_starts < 1 or not initial_sigma > 0 or min_separation < 0:
        raise ValueError("need n_starts >= 1, initial_sigma > 0 and min_separation >= 0")
    rng = np.random.default_rng(seed)
    deadline = None if time_budget is None else t0 + float(time_budget)
    sc = _Scorer(space, objective, _cost_fn(cost, current_pose), int(max_evaluations), deadline)
    width = space.upper - space.lower

    # 1. initial spread: the fixed set, then seeded uniform samples.
    fixed = np.zeros((0, space.dim))
    if fixed_params is not None:
        fixed = np.asarray(fixed_params, dtype=np.float64).reshape(-1, space.dim)
    fixed_ok = space.feasible(fixed) if fixed.shape[0] else np.zeros(0, dtype=bool)
    given = None
    if fixed_values is not None:
        given = np.asarray(fixed_values, dtype=np.float64).reshape(-1)
        if given.shape != (fixed.shape[0],):
            raise ValueError(f"fixed_values must have shape ({fixed.shape[0]},)")
    fixed_val = sc.score(fixed, given) if fixed.shape[0] else np.zeros(0)
    fixed_voa = np.full(fixed.shape[0], np.nan)
    n_fixed_scored = len(sc.values)
    # Map the scored fixed rows to their VOA (duplicates of a scored row share its value).
    keys = [bytes(np.round(p, 12).tobytes()) for p in sc.params]
    for i in np.flatnonzero(fixed_ok):
        k = bytes(np.round(fixed[i], 12).tobytes())
        if k in keys:
            j = keys.index(k)
            fixed_voa[i], fixed_val[i] = sc.voa[j], sc.values[j]
    scored = fixed_ok & np.isfinite(fixed_voa)
    best_fixed = int(np.nanargmax(np.where(scored, fixed_val, np.nan))) if any(scored) else None
    n_seed = min(int(n_seed), max(1, sc.left // 2))  # keep half the budget for refinement
    if n_seed:
        draws = _sample_feasible(
            space,
            rng,
            n_seed * max(1, int(space.seed_oversample)),
            lambda m: space.lower + rng.random((m, space.dim)) * width,
            max_rejection_rounds,
        )
        if draws.shape[0] > n_seed:
            draws = draws[np.argsort(-space.seed_score(draws), kind="stable")[:n_seed]]
        sc.score(draws)
    if not sc.values:
        raise ValueError("no feasible candidate: the reachable set is empty or too small")

    # 2. multi-start local search (a (1 + lambda) evolution strategy per start) on 85 % of
    # the remaining budget: one population per iteration shared by the active starts and
    # scored in one batch.
    values = np.asarray(sc.values)
    order = np.argsort(-values, kind="stable")
    scale = np.where(width > 0, width, 1.0)
    starts: list[int] = []
    for oi in order:  # the best candidates at least min_separation apart (box units)
        p_i = sc.params[int(oi)] / scale
        if all(np.max(np.abs(p_i - sc.params[j] / scale)) >= min_separation for j in starts):
            starts.append(int(oi))
        if len(starts) >= n_starts:
            break
    centres = [sc.params[si].copy() for si in starts]
    cvals = [sc.values[si] for si in starts]
    sigmas = [width * initial_sigma for _ in starts]
    local_end = len(sc.values) + (17 * sc.left) // 20
    while not sc.out_of_budget() and len(sc.values) < local_end:
        active = [si for si, sg in enumerate(sigmas) if np.any(sg >= min_step * width)]
        if not active:
            break
        n_each = max(1, min(population, local_end - len(sc.values)) // len(active))
        batches, owners = [], []
        for si in active:
            c, sg = centres[si], sigmas[si]

            def gaussian(m: int, c: NDArray[np.float64] = c, sg: NDArray[np.float64] = sg) -> Any:
                return c + sg * rng.standard_normal((m, space.dim))

            bt = _sample_feasible(space, rng, n_each, gaussian, max_rejection_rounds)
            batches.append(bt)
            owners.extend([si] * bt.shape[0])
        if not owners:
            break
        vals = sc.score(np.concatenate(batches))
        pts = np.concatenate(batches)
        for si in active:
            mine = [r for r, o in enumerate(owners) if o == si and np.isfinite(vals[r])]
            if not mine:
                sigmas[si] = sigmas[si] * 0.6
                continue
            r = max(mine, key=lambda j: vals[j])
            if vals[r] > cvals[si] + TIE_ATOL:  # success: move and widen
                centres[si], cvals[si] = pts[r].copy(), float(vals[r])
                sigmas[si] = sigmas[si] * 1.25
            elif vals[r] >= cvals[si] - TIE_ATOL:  # a plateau: drift, narrow a little
                centres[si], sigmas[si] = pts[r].copy(), sigmas[si] * 0.85
            else:
                sigmas[si] = sigmas[si] * 0.6
        for si in active:
            sigmas[si] = np.minimum(sigmas[si], width / 2.0)
    std = sigmas[int(np.argmax(cvals))] if sigmas else width * initial_sigma

    # 3. compass search around the best with the rest of the budget.
    step = np.maximum(std, min_step * width)
    while not sc.out_of_budget():
        if np.all(step < min_step * width):
            sc.stopped_by = "converged"
            break
        centre = sc.params[sc.best]
        best_before = sc.best
        dirs = np.concatenate([np.diag(step), -np.diag(step)])
        sc.score(space.normalise(centre + dirs))
        if sc.best == best_before:
            step = step / 2.0
    if not sc.stopped_by:
        sc.stopped_by = "evaluations"

    b = sc.best
    n_exact_scored = 0
    exact_voa: dict[int, tuple[float, float, float]] = {}
    if exact_objective is not None:
        # Re-score with the exact model: the surrogate-scored fixed configurations and the
        # n_exact best searched candidates; the fixed ones given by value are exact already.
        pool = [] if given is not None else list(range(n_fixed_scored))
        ranked = np.argsort(-np.asarray(sc.values[n_fixed_scored:]), kind="stable")
        pool += [n_fixed_scored + int(j) for j in ranked[: max(0, int(n_exact))]]
        if pool:
            pp = np.asarray([sc.params[j] for j in pool])
            poses = space.poses(pp)
            res = exact_objective(poses, pp)
            ev, es = res if isinstance(res, tuple) else (res, np.full(len(pool), np.nan))
            ev = np.asarray(ev, dtype=np.float64).reshape(len(pool))
            es = np.asarray(es, dtype=np.float64).reshape(len(pool))
            ov = ev - sc.cost(poses) + space.prior(pp)
            n_exact_scored = len(pool)
            for j, v, e, o in zip(pool, ev, es, ov, strict=True):
                exact_voa[j] = (float(v), float(e), float(o))
        for j in range(n_fixed_scored):  # given fixed values are exact
            exact_voa.setdefault(j, (sc.voa[j], sc.stderr[j], sc.values[j]))
        order_x = sorted(exact_voa)  # fixed first: ties keep the fixed configuration
        b = order_x[0]
        for j in order_x[1:]:
            if exact_voa[j][2] > exact_voa[b][2] + TIE_ATOL:
                b = j
        for i in np.flatnonzero(np.isfinite(fixed_voa)):
            k = bytes(np.round(fixed[i], 12).tobytes())
            j = keys.index(k)
            fixed_voa[i], fixed_val[i] = exact_voa[j][0], exact_voa[j][2]
        scored = fixed_ok & np.isfinite(fixed_voa)
        best_fixed = int(np.nanargmax(np.where(scored, fixed_val, np.nan))) if any(scored) else None
        b_voa, b_se, b_obj = exact_voa[b]
    else:
        b_voa, b_se, b_obj = sc.voa[b], sc.stderr[b], sc.values[b]
    best_params = sc.params[b]
    bf_voa = float(fixed_voa[best_fixed]) if best_fixed is not None else math.nan
    bf_obj = float(fixed_val[best_fixed]) if best_fixed is not None else math.nan
    return ViewSearchResult(
        params=best_params.copy(),
        sensor_pose=space.poses(best_params[None])[0],
        voa=b_voa,
        objective=b_obj,
        stderr=b_se,
        n_evaluations=len(sc.values) - sc.n_given + n_exact_scored,
        best_fixed_index=best_fixed,
        best_fixed_voa=bf_voa,
        best_fixed_objective=bf_obj,
        fixed_voa=fixed_voa,
        fixed_feasible=np.asarray(fixed_ok, dtype=bool),
        from_fixed=b < n_fixed_scored,
        evaluated_params=np.asarray(sc.params),
        evaluated_objective=np.asarray(sc.values),
        elapsed_s=time.monotonic() - t0,
        stopped_by=sc.stopped_by,
    )


# -- artifact entry points -------------------------------------------------------------------
def arm_limits_from_model(model: Any, **overrides: Any) -> ArmViewLimits:
    """:class:`ArmViewLimits` of a depth artifact: the helper arm's base pose and camera mount
    from its spec (``sensor.arm``), its table; any field can be overridden (e.g. the
    ``camera_arm_safety`` box, keep-out volumes, ``q_start``)."""
    arm = model.spec["sensor"]["arm"]
    base = rotation_z(float(arm["base_yaw"]))
    base[:3, 3] = arm["base_xyz"]
    kw: dict[str, Any] = {
        "base_pose": base,
        "camera_offset": np.asarray(arm["camera_offset"], dtype=np.float64),
        "table_z": float(model.table_z),
    }
    kw.update(overrides)
    return ArmViewLimits(**kw)


#: Defaults of :func:`lidar_area_from_model`: the reachable square's half side and the drop
#: area's keep-out radius in units of the artifact's ring distance, the keep-out radius around
#: the actor arm's base (m) and the mobile base's footprint (m).
LIDAR_AREA_REACH = 1.25
LIDAR_AREA_DROP_KEEP_OUT = 0.5
LIDAR_AREA_ACTOR_KEEP_OUT_M = 0.2
LIDAR_AREA_FOOTPRINT_M = 0.05


def lidar_area_from_model(
    model: Any,
    *,
    reach: float = LIDAR_AREA_REACH,
    drop_keep_out: float = LIDAR_AREA_DROP_KEEP_OUT,
    actor_base_xy: ArrayLike | None = None,
    actor_keep_out: float = LIDAR_AREA_ACTOR_KEEP_OUT_M,
    footprint_radius: float = LIDAR_AREA_FOOTPRINT_M,
    **overrides: Any,
) -> LidarArea:
    """The default :class:`LidarArea` of a lidar artifact (the helper's and ``voa trial``'s
    when no area is configured): a square centred on the point of interest with half side
    ``reach * d`` (``d``: the spec's ``sensor.ring.distance``), at the ring's beam height,
    minus a disc of radius ``drop_keep_out * d`` around the point of interest (where the object
    falls and rolls) and one of ``actor_keep_out`` m around the actor arm's base
    (``actor_base_xy``, default :data:`~voa_core.ur5e_constants.DEFAULT_ACTOR_BASE_IN_WORLD`),
    each with the base's ``footprint_radius`` to spare. With the defaults every shipped ring
    configuration lies inside it. Any :class:`LidarArea` field can be overridden."""
    if model.sensor_type != "lidar":
        raise ValueError(f"lidar_area_from_model needs a lidar artifact, got {model.sensor_type!r}")
    ring = model.spec["sensor"]["ring"]
    d = float(ring["distance"])
    for name, v in (("reach", reach), ("drop_keep_out", drop_keep_out)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v!r}")
    cx, cy = float(model.poi[0]), float(model.poi[1])
    h = reach * d
    base = (
        np.asarray(DEFAULT_ACTOR_BASE_IN_WORLD[:2], dtype=np.float64)
        if actor_base_xy is None
        else np.asarray(actor_base_xy, dtype=np.float64).reshape(2)
    )
    discs = [Disc(np.array([cx, cy]), drop_keep_out * d)]
    if actor_keep_out > 0:
        discs.append(Disc(base, float(actor_keep_out)))
    kw: dict[str, Any] = {
        "polygon": [[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]],
        "height": float(ring["height"]),
        "keep_out_discs": discs,
        "footprint_radius": float(footprint_radius),
    }
    kw.update(overrides)
    return LidarArea(**kw)


#: The actor arm's volume the camera arm keeps out of by default (:func:`view_limits_from_model`):
#: a vertical capsule on the actor's base, this radius and height (m).
ACTOR_KEEP_OUT_RADIUS_M = 0.2
ACTOR_KEEP_OUT_HEIGHT_M = 0.9


def view_limits_from_model(
    model: Any, *, actor_base_xy: ArrayLike | None = None
) -> LidarArea | ArmViewLimits:
    """The default limits of an artifact's searched views, what the helper node, its movers and
    ``voa trial`` use unless configured otherwise: :func:`lidar_area_from_model` for a lidar;
    for the camera arm :func:`arm_limits_from_model` with the driver's default arm-safety box
    and a keep-out capsule around the actor arm (``actor_base_xy``, default
    :data:`~voa_core.ur5e_constants.DEFAULT_ACTOR_BASE_IN_WORLD`; radius
    :data:`ACTOR_KEEP_OUT_RADIUS_M`, up to :data:`ACTOR_KEEP_OUT_HEIGHT_M`)."""
    base = np.asarray(
        DEFAULT_ACTOR_BASE_IN_WORLD[:2] if actor_base_xy is None else actor_base_xy,
        dtype=np.float64,
    ).reshape(2)
    if model.sensor_type == "lidar":
        return lidar_area_from_model(model, actor_base_xy=base)
    z0 = float(model.table_z)
    keep = Capsule(
        np.array([base[0], base[1], z0]),
        np.array([base[0], base[1], z0 + ACTOR_KEEP_OUT_HEIGHT_M]),
        ACTOR_KEEP_OUT_RADIUS_M,
    )
    return arm_limits_from_model(model, keep_out=[keep])


def _stored_fixed_voa(
    model: Any, similarity: Any, belief: ArrayLike, actor_belief: ArrayLike | None, log: bool
) -> NDArray[np.float64] | None:
    """VOA of the fixed set from the artifact's stored stack (the helper's decision), when the
    likelihood is one of the artifact's matrices (by name) in linear space; else None."""
    if log or not isinstance(similarity, str) or similarity not in model.similarity:
        return None
    return voa_all(belief, model.grasp_scores, model.similarity[similarity],
                   actor_belief=actor_belief)  # fmt: skip


def search_lidar_view(
    model: Any,
    similarity: Any,
    belief: ArrayLike,
    area: LidarArea,
    *,
    actor_belief: ArrayLike | None = None,
    log_space: bool = False,
    search_yaw: bool | None = None,
    objective: PredictedVoa | None = None,
    use_stored_fixed: bool = True,
    subsample: int | None = None,
    **search: Any,
) -> ViewSearchResult:
    """Best laser pose in ``area`` for a lidar artifact (``model``), starting from its fixed
    configurations (``model.sensor_poses``).

    ``subsample = m`` (:class:`PredictedVoa`): the search ranks on the VOA over ``m`` poses
    drawn from the belief and re-scores its best ``n_exact`` (default 2) exactly, so the
    reported VOA is exact; 0 = exact throughout; None (default): :data:`BEAM_SUBSAMPLE` for
    the per-beam likelihood (:class:`~voa_core.similarity.LidarBeamModel`, ~30 ms per exact
    evaluation at 256 poses), 0 for the others (tau1-tau3 cost a few ms).

    ``similarity``: a Similarity or the name of an artifact likelihood; given by name (linear
    space) and with ``use_stored_fixed``, the fixed set's VOA is taken from the artifact's
    stored similarity stack (the helper's fixed-set decision, not predicted again). A blocked
    mount sector without an artifact stack for it: pass ``use_stored_fixed=False``.
    ``objective``: reuse a :class:`PredictedVoa` (its cache) built for the same belief.
    Other keywords go to :func:`search_view`."""
    if model.sensor_type != "lidar":
        raise ValueError(f"search_lidar_view needs a lidar artifact, got {model.sensor_type!r}")
    space = LidarViewSpace(area, model.poi[:2], search_yaw=search_yaw)
    if subsample is None:
        beam = isinstance(_as_similarity(model, similarity), _similarity.LidarBeamModel)
        subsample = BEAM_SUBSAMPLE if beam else 0
    fn = objective or PredictedVoa.from_model(
        model,
        similarity,
        belief,
        actor_belief=actor_belief,
        log_space=log_space,
        blocked_sector=area.blocked_sector,
        subsample=subsample,
    )
    fixed = space.params_of(model.sensor_poses)
    stored = (
        _stored_fixed_voa(model, similarity, belief, actor_belief, log_space)
        if use_stored_fixed and area.blocked_sector is None
        else None
    )
    exact = fn.exact() if fn.subsampled else None
    return search_view(
        space, fn, fixed_params=fixed, fixed_values=stored, exact_objective=exact, **search
    )


def search_depth_view(
    model: Any,
    similarity: Any,
    belief: ArrayLike,
    limits: ArmViewLimits | None = None,
    *,
    actor_belief: ArrayLike | None = None,
    log_space: bool = False,
    centring_weight: float = 0.0,
    coarse: int = 1,
    objective: PredictedVoa | None = None,
    use_stored_fixed: bool = True,
    **search: Any,
) -> ViewSearchResult:
    """Best helper-arm joint vector for a depth artifact, starting from its fixed
    configurations (``model.sensor_joints``); ``limits`` default
    :func:`arm_limits_from_model`. The result's ``params`` are the joints a ``movej`` takes.

    ``coarse = k`` (default 1; 0 = exact throughout): the search scores candidates on one ray
    per ``(downsample * k)^2`` pixels and re-scores the best ``n_exact`` (default 2) with the
    exact model (full-resolution images, half-valid-mean blocks), so the reported VOA is
    exact. ``use_stored_fixed``: as
    :func:`search_lidar_view`. Other keywords go to :func:`search_view`."""
    if model.sensor_type != "depth" or model.intrinsics is None:
        raise ValueError(f"search_depth_view needs a depth artifact, got {model.sensor_type!r}")
    lim = arm_limits_from_model(model) if limits is None else limits
    space = ArmViewSpace(
        lim, poi=model.poi, intrinsics=model.intrinsics, centring_weight=centring_weight
    )
    fn = objective or PredictedVoa.from_model(
        model, similarity, belief, actor_belief=actor_belief, log_space=log_space, coarse=coarse
    )
    fixed = None if model.sensor_joints is None else np.asarray(model.sensor_joints)
    stored = None
    if use_stored_fixed and fixed is not None:
        stored = _stored_fixed_voa(model, similarity, belief, actor_belief, log_space)
    exact = fn.exact() if fn.coarse else None
    return search_view(
        space, fn, fixed_params=fixed, fixed_values=stored, exact_objective=exact, **search
    )


def predicted_observations(
    model: Any, sensor_pose: ArrayLike, *, blocked_sector: tuple[float, float] | None = None
) -> NDArray[np.float32]:
    """``O_hat(p, x)`` for every pose of the artifact at one searched sensor pose (4, 4), in the
    form the similarity compares (depth: downsampled as the artifact's): (P, B) or (P, h, w).
    The actor's likelihood of a real observation from ``x`` is ``sim.matrix(o[None], this)``."""
    tx = np.asarray(sensor_pose, dtype=np.float64).reshape(1, 4, 4)
    tp = np.asarray(model.pose_transforms, dtype=np.float64)
    return _predict(model.mesh, tp, tx, blocked_sector=blocked_sector, **_model_prediction(model))[
        0
    ]
