"""Fast on-demand observation prediction for the view search (issue #23).

The view search predicts ``O_hat(p, x)`` for every pose with belief weight at every candidate
sensor pose, so the per-candidate cost is the decision time. These functions give the same
observations as :func:`voa_core.lidar_prediction.predict_lidar` and
:func:`voa_core.depth_prediction.predict_depth` (ray-cast backend) while casting fewer rays:

* :class:`RayCaster` keeps one embree intersector and the mesh's face normals and first
  vertices (trimesh re-hashes its arrays on every cached-property access), and recomputes the
  hit distance in float64 from the hit triangle's plane exactly as
  :func:`voa_core.lidar_prediction.cast_rays_with_faces` does (same operations, same values).
* :func:`predict_lidar_culled`: only the beams that pass through the mesh's bounding sphere
  are cast (the others cannot hit); for level lasers (the mobile lidar's) the beam window is
  computed per (laser, pose) from the sphere's bearing and angular half-width instead of
  testing every beam. Identical ranges.
* :func:`predict_depth_culled`: only the pixels inside the image rectangle of the projected
  bounding box of the mesh are cast (none when the box is entirely behind the camera, all
  pixels of a pair whose box straddles the camera plane). A ray that hits the mesh hits its
  box, whose projection lies inside that rectangle, so the images are identical to
  ``predict_depth``'s.
* :func:`downsample_hits`: the similarity input's block reduction
  (:data:`voa_core.depth_image.SIMILARITY_DOWNSAMPLE`, half-valid mean) computed from the hit
  list instead of the mostly empty full image. Same valid blocks; the block means agree with
  :func:`voa_core.depth_image.downsample_depth` to float32 rounding (that function sums in
  float32, this one in float64).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from .depth_image import CameraIntrinsics
from .lidar_prediction import LDS01, LidarModel, beam_angles, make_intersector

__all__ = [
    "RayCaster",
    "blocked_beams",
    "downsample_hits",
    "predict_depth_culled",
    "predict_lidar_culled",
]


class RayCaster:
    """First-hit ray parameters against one mesh (object frame), embree, float64 distances."""

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        self.mesh = mesh
        self.intersector = make_intersector(mesh, "embree")
        self.normals = np.array(mesh.face_normals, dtype=np.float64)
        self.v0 = np.array(mesh.vertices[mesh.faces[:, 0]], dtype=np.float64)
        centre = 0.5 * (mesh.bounds[0] + mesh.bounds[1])
        self.centre = np.asarray(centre, dtype=np.float64)
        #: Bounding-sphere radius around :attr:`centre`, inflated as ``predict_depth`` does.
        self.radius = float(np.linalg.norm(mesh.vertices - centre, axis=1).max()) * (1 + 1e-9)
        self.radius += 1e-9
        self.bounds = np.array(mesh.bounds, dtype=np.float64)

    def cast(self, origins: NDArray[np.float64], directions: NDArray[np.float64]) -> Any:
        """``t`` (N,) with the hit point ``o + t d``, ``inf`` where nothing is hit."""
        n = origins.shape[0]
        t = np.full(n, np.inf)
        if n == 0:
            return t
        tri = np.asarray(self.intersector.intersects_first(origins, directions), dtype=np.int64)
        hit = np.nonzero(tri >= 0)[0]
        if hit.size == 0:
            return t
        nrm = self.normals[tri[hit]]
        denom = np.einsum("ij,ij->i", nrm, directions[hit])
        num = np.einsum("ij,ij->i", nrm, self.v0[tri[hit]] - origins[hit])
        with np.errstate(divide="ignore", invalid="ignore"):
            th = num / denom
        t[hit] = np.where(np.isfinite(th) & (th >= 0), th, np.inf)
        return t


def blocked_beams(model: LidarModel, sector: tuple[float, float] | None) -> NDArray[np.bool_]:
    """Beams (n_beams,) inside the blocked laser-frame sector ``[start, end]`` (rad, ccw)."""
    if sector is None:
        return np.zeros(model.n_beams, dtype=bool)
    a0, a1 = sector
    span = (a1 - a0) % (2.0 * np.pi)
    rel = (beam_angles(model) - a0) % (2.0 * np.pi)
    return np.asarray(rel <= span + 1e-12)


def _level_beams(
    w: NDArray[np.float64], tx: NDArray[np.float64], model: LidarModel, radius: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """(config, pose, beam) of the beams of level lasers that can reach the bounding sphere
    (centre offsets ``w`` (X, P, 3) from the laser origins): those within the sphere's
    angular half-width ``asin(sqrt(R^2 - dz^2) / d_xy)`` of its bearing, one beam to spare on
    either side; every beam where the laser is inside the sphere's vertical cylinder."""
    n_x, n_p, n_b = w.shape[0], w.shape[1], model.n_beams
    # Bearing of the centre in each laser frame (rotation about z by the laser's yaw).
    yaw = np.arctan2(tx[:, 1, 0], tx[:, 0, 0])
    bearing = np.arctan2(w[..., 1], w[..., 0]) - yaw[:, None]
    dxy = np.hypot(w[..., 0], w[..., 1])
    r2 = radius**2 - w[..., 2] ** 2
    reach = r2 >= 0
    rin = np.sqrt(np.maximum(r2, 0.0))
    inside = reach & (dxy <= rin * (1 + 1e-9) + 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        half = np.where(inside, np.pi, np.arcsin(np.clip(rin / dxy, 0.0, 1.0)))
    inc = model.angle_increment
    lo = np.floor((bearing - half - model.angle_min) / inc).astype(np.int64) - 1
    hi = np.ceil((bearing + half - model.angle_min) / inc).astype(np.int64) + 1
    n = np.where(reach, np.minimum(hi - lo + 1, n_b), 0)
    n = np.where(inside, n_b, n)
    lo = np.where(inside, 0, lo)
    total = int(n.sum())
    flat = np.arange(n_x * n_p)
    kk = np.repeat(flat, n.reshape(-1))
    local = np.arange(total) - np.repeat(np.cumsum(n.reshape(-1)) - n.reshape(-1), n.reshape(-1))
    bb = (lo.reshape(-1)[kk] + local) % n_b
    xx, pp = np.divmod(kk, n_p)
    return xx, pp, bb


def predict_lidar_culled(
    mesh: trimesh.Trimesh,
    object_transforms: ArrayLike,
    laser_poses: ArrayLike,
    *,
    model: LidarModel = LDS01,
    table_z: float | None = None,
    blocked_sector: tuple[float, float] | None = None,
    caster: RayCaster | None = None,
) -> NDArray[np.float32]:
    """:func:`voa_core.lidar_prediction.predict_lidar` (embree) casting only the beams through
    the mesh's bounding sphere; beams in ``blocked_sector`` (laser frame) are ``+inf``.

    Returns
    -------
    (X, P, n_beams) float32, REP 117 as ``predict_lidar``.
    """
    tp = np.asarray(object_transforms, dtype=np.float64)
    tx = np.asarray(laser_poses, dtype=np.float64)
    if tp.ndim != 3 or tp.shape[1:] != (4, 4) or tx.ndim != 3 or tx.shape[1:] != (4, 4):
        raise ValueError("object_transforms must be (P, 4, 4) and laser_poses (X, 4, 4)")
    rc = RayCaster(mesh) if caster is None else caster
    ang = beam_angles(model)
    d_laser = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=-1)
    d_world = np.einsum("xij,bj->xbi", tx[:, :3, :3], d_laser)  # (X, B, 3) unit
    o_world = tx[:, :3, 3]
    n_x, n_p, n_b = tx.shape[0], tp.shape[0], model.n_beams
    c_world = tp[:, :3, :3] @ rc.centre + tp[:, :3, 3]  # (P, 3)
    w = c_world[None, :, :] - o_world[:, None, :]  # (X, P, 3)
    blocked = blocked_beams(model, blocked_sector)
    if np.all(np.abs(tx[:, 2, 2] - 1.0) < 1e-12):
        xx, pp, bb = _level_beams(w, tx, model, rc.radius)
        keep = ~blocked[bb]
        xx, pp, bb = xx[keep], pp[keep], bb[keep]
    else:  # a tilted laser: test every beam against the sphere
        wd = np.einsum("xpi,xbi->xpb", w, d_world)
        ww = np.einsum("xpi,xpi->xp", w, w)[..., None]
        cast = np.where(wd > 0, ww - wd**2, ww) <= rc.radius**2
        cast &= ~blocked[None, None, :]
        xx, pp, bb = np.nonzero(cast)
    t_hit = np.zeros(0)
    if xx.size:
        rot_t = np.swapaxes(tp[:, :3, :3], 1, 2)
        o_obj = np.einsum("pij,xpj->xpi", rot_t, o_world[:, None, :] - tp[None, :, :3, 3])
        dw = d_world[xx, bb]
        d_obj = (
            rot_t[pp, :, 0] * dw[:, 0:1]
            + rot_t[pp, :, 1] * dw[:, 1:2]
            + rot_t[pp, :, 2] * dw[:, 2:3]
        )
        t_hit = rc.cast(np.ascontiguousarray(o_obj[xx, pp]), np.ascontiguousarray(d_obj))
    horizontal = np.all(np.abs(d_world[:, :, 2]) < 1e-12)
    if table_z is None or horizontal:  # no table hit: fill in the cast beams only
        r = np.full((n_x, n_p, n_b), np.inf, dtype=np.float32)
        rh = t_hit.astype(np.float32)
        rh[rh > model.range_max] = np.inf
        rh[rh < model.range_min] = -np.inf
        r[xx, pp, bb] = rh
        return r
    t = np.full((n_x, n_p, n_b), np.inf)
    t[xx, pp, bb] = t_hit
    if table_z is not None:
        dz = d_world[:, :, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            tt = (table_z - o_world[:, 2:3]) / dz
        tt = np.where((dz < 0) & (tt >= 0), tt, np.inf)
        tt[:, blocked] = np.inf
        t = np.minimum(t, tt[:, None, :])
    r = t.astype(np.float32)
    r[r > model.range_max] = np.inf
    r[r < model.range_min] = -np.inf
    return r


def _depth_hits(
    rc: RayCaster,
    tp: NDArray[np.float64],
    tx: NDArray[np.float64],
    intr: CameraIntrinsics,
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Pair index (X * P), pixel index (H * W) and z-depth of every ray that hits."""
    w_img, h_img = intr.width, intr.height
    rot_t = np.swapaxes(tp[:, :3, :3], 1, 2)
    rot = np.einsum("pij,xjk->xpik", rot_t, tx[:, :3, :3]).reshape(-1, 3, 3)  # camera -> object
    org = np.einsum("pij,xpj->xpi", rot_t, tx[:, None, :3, 3] - tp[None, :, :3, 3]).reshape(-1, 3)
    k_pairs = rot.shape[0]
    # Bounding-box corners (object frame) in every camera frame: (K, 8, 3).
    lo, hi = rc.bounds
    corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])
                        for c in (lo[2], hi[2])])  # fmt: skip
    cc = np.einsum("kji,kmj->kmi", rot, corners[None, :, :] - org[:, None, :])
    front = np.all(cc[..., 2] > 1e-9, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intr.fx * cc[..., 0] / cc[..., 2] + intr.cx
        v = intr.fy * cc[..., 1] / cc[..., 2] + intr.cy
    eps = 1e-6
    u0 = np.where(front, np.ceil(np.min(u, axis=1) - eps), 0)
    u1 = np.where(front, np.floor(np.max(u, axis=1) + eps), w_img - 1)
    v0 = np.where(front, np.ceil(np.min(v, axis=1) - eps), 0)
    v1 = np.where(front, np.floor(np.max(v, axis=1) + eps), h_img - 1)
    u0 = np.clip(np.nan_to_num(u0, nan=0), 0, w_img).astype(np.int64)
    u1 = np.clip(np.nan_to_num(u1, nan=-1), -1, w_img - 1).astype(np.int64)
    v0 = np.clip(np.nan_to_num(v0, nan=0), 0, h_img).astype(np.int64)
    v1 = np.clip(np.nan_to_num(v1, nan=-1), -1, h_img - 1).astype(np.int64)
    behind = np.all(cc[..., 2] <= 0.0, axis=1)  # the whole box behind the camera: no ray
    nu = np.where(behind, 0, np.maximum(u1 - u0 + 1, 0))
    nv = np.where(behind, 0, np.maximum(v1 - v0 + 1, 0))
    n = nu * nv
    total = int(n.sum())
    empty = (np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0))
    if total == 0:
        return empty
    kk = np.repeat(np.arange(k_pairs), n)
    local = np.arange(total) - np.repeat(np.cumsum(n) - n, n)
    uu = u0[kk] + local % nu[kk]
    vv = v0[kk] + local // nu[kk]
    rr = vv * w_img + uu
    # Object-frame ray directions rot @ ((u - cx) / fx, (v - cy) / fy, 1), column by column.
    a = ((uu - intr.cx) / intr.fx)[:, None]
    b = ((vv - intr.cy) / intr.fy)[:, None]
    rk = rot[kk]
    d = rk[:, :, 0] * a + rk[:, :, 1] * b + rk[:, :, 2]
    t = rc.cast(np.ascontiguousarray(org[kk]), d)
    hit = np.isfinite(t)
    return kk[hit], rr[hit], t[hit]


def predict_depth_culled(
    mesh: trimesh.Trimesh,
    object_transforms: ArrayLike,
    camera_poses: ArrayLike,
    intrinsics: CameraIntrinsics,
    *,
    caster: RayCaster | None = None,
) -> NDArray[np.float32]:
    """:func:`voa_core.depth_prediction.predict_depth` (ray casting) with the tighter cull of
    the module docstring: (X, P, H, W) float32 z-depth, 0 = no surface; identical images."""
    tp = np.asarray(object_transforms, dtype=np.float64)
    tx = np.asarray(camera_poses, dtype=np.float64)
    if tp.ndim != 3 or tp.shape[1:] != (4, 4) or tx.ndim != 3 or tx.shape[1:] != (4, 4):
        raise ValueError("object_transforms must be (P, 4, 4) and camera_poses (X, 4, 4)")
    rc = RayCaster(mesh) if caster is None else caster
    kk, rr, t = _depth_hits(rc, tp, tx, intrinsics)
    out = np.zeros((tx.shape[0] * tp.shape[0], intrinsics.height * intrinsics.width), np.float32)
    out[kk, rr] = t.astype(np.float32)
    return out.reshape(tx.shape[0], tp.shape[0], intrinsics.height, intrinsics.width)


def downsample_hits(
    pair: NDArray[np.intp],
    pixel: NDArray[np.intp],
    depth: NDArray[np.float64],
    n_pairs: int,
    intrinsics: CameraIntrinsics,
    factor: int,
) -> NDArray[np.float32]:
    """Half-valid-mean block reduction (``factor``) of sparse hits: pair index, pixel index
    (row-major, full resolution) and depth (> 0). Returns (n_pairs, H // f, W // f) float32."""
    f = int(factor)
    w_img, h_img = intrinsics.width, intrinsics.height
    hb, wb = h_img // f, w_img // f
    v, u = np.divmod(pixel, w_img)
    inside = (v < hb * f) & (u < wb * f) & (depth > 0)
    d32 = depth[inside].astype(np.float32).astype(np.float64)
    block = (pair[inside] * hb + v[inside] // f) * wb + u[inside] // f
    size = n_pairs * hb * wb
    count = np.bincount(block, minlength=size)
    total = np.bincount(block, weights=d32, minlength=size)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = np.where(count * 2 >= f * f, total / np.maximum(count, 1), 0.0)
    return mean.astype(np.float32).reshape(n_pairs, hb, wb)
