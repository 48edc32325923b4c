"""Drop scenario: drop the object, let it settle, classify its resting pose.

Pose convention (shared with ``voa_core``): a pose ``(c, yaw, x, y)`` is the object-to-world
transform ``T = Trans(x, y, 0) @ Rz(yaw) @ T_stable[c]`` where ``T_stable[c]`` (trimesh's stable
transform) rests the object on z = 0 with its centre of mass above the origin.

Classification of a resting transform ``T_rest``: the category is the stable pose whose
*up vector in the object frame* (``R_c^T e_z``) is closest in angle to the resting one
(``R_rest^T e_z``); ``yaw`` is the angle of ``R_rest @ R_c^T`` about z; ``(x, y)`` is what is
left of the translation, ``t_rest - Rz(yaw) t_c``. The residual tilt (angle between the two up
vectors) and height error tell how well the resting pose matches the listed one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from voa_sim_bridge.sim_world import SimWorld

__all__ = [
    "TruePose",
    "DropResult",
    "pose_to_transform",
    "classify_pose",
    "rest_descriptor",
    "place_object",
    "drop_object",
    "settle",
]


@dataclass(frozen=True)
class TruePose:
    """The ground-truth resting pose of the object (what ``/voa/sim/true_pose`` carries).

    Attributes
    ----------
    category : int
        Index into the model's stable transforms.
    yaw : float
        rad, wrapped to [-pi, pi).
    x, y : float
        m, ``world`` frame.
    tilt_error : float
        Angle (rad) between the resting up vector and the category's, both in the object frame.
    height_error : float
        m, resting z of the object origin minus the category's.
    descriptor_error : float
        m, largest difference of the yaw-invariant resting-shape descriptors
        (:func:`rest_descriptor`) between the resting pose and the category (NaN when the
        classification had no mesh).
    transform : (4, 4) float
        The resting ``world -> object`` transform itself.
    """

    category: int
    yaw: float
    x: float
    y: float
    tilt_error: float
    height_error: float
    transform: NDArray[np.float64]
    descriptor_error: float = float("nan")

    def as_array(self) -> NDArray[np.float64]:
        """(4,) ``[category, yaw, x, y]``, the ``PoseSet`` row layout."""
        return np.array([self.category, self.yaw, self.x, self.y], dtype=np.float64)


@dataclass(frozen=True)
class DropResult:
    """Outcome of :func:`drop_object`.

    Attributes
    ----------
    pose : TruePose
    settled : bool
        False if ``max_time`` ran out before the object came to rest.
    sim_time : float
        Simulated seconds from release to rest (or to ``max_time``).
    initial_transform : (4, 4) float
        The release pose.
    """

    pose: TruePose
    settled: bool
    sim_time: float
    initial_transform: NDArray[np.float64]


def _rz(yaw: NDArray[np.float64]) -> NDArray[np.float64]:
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros(yaw.shape + (4, 4))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    out[..., 3, 3] = 1.0
    return out


def _check_stable(stable: ArrayLike) -> NDArray[np.float64]:
    s = np.asarray(stable, dtype=np.float64)
    if s.ndim != 3 or s.shape[1:] != (4, 4) or s.shape[0] == 0:
        raise ValueError(f"stable transforms must have shape (k, 4, 4), k >= 1, got {s.shape}")
    return s


def pose_to_transform(
    stable: ArrayLike, category: ArrayLike, yaw: ArrayLike, x: ArrayLike, y: ArrayLike
) -> NDArray[np.float64]:
    """Object-to-world transforms of poses, vectorised.

    Parameters
    ----------
    stable : (k, 4, 4) float
        Stable transforms.
    category : (...,) int
    yaw, x, y : (...,) float
        rad, m, m.

    Returns
    -------
    (..., 4, 4) float
    """
    s = _check_stable(stable)
    c = np.asarray(category)
    if np.any(c < 0) or np.any(c >= s.shape[0]):
        raise ValueError(f"category out of range [0, {s.shape[0]})")
    t = _rz(np.asarray(yaw, dtype=np.float64)) @ s[c.astype(np.int64)]
    t[..., 0, 3] += np.asarray(x, dtype=np.float64)
    t[..., 1, 3] += np.asarray(y, dtype=np.float64)
    return t


def rest_descriptor(mesh: trimesh.Trimesh, rotations: ArrayLike) -> NDArray[np.float64]:
    """Yaw-invariant shape descriptors of the mesh resting in the given orientations.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Watertight object mesh (object frame, m).
    rotations : (..., 3, 3) float
        Object-to-world rotations.

    Returns
    -------
    (..., 6) float, metres
        Centre-of-mass height above the lowest point, z extent, and the radii of gyration
        ``sqrt(I / m)`` of: the two principal values of the horizontal inertia block (sorted),
        ``I_zz``, and the norm of ``(I_xz, I_yz)``. Two orientations that differ by a rotation
        about the world z axis have the same descriptor.
    """
    r = np.asarray(rotations, dtype=np.float64)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    com = np.asarray(mesh.center_mass, dtype=np.float64)
    mass = float(mesh.mass) if mesh.mass > 0 else 1.0
    inertia = np.asarray(mesh.moment_inertia, dtype=np.float64) / mass
    z = np.einsum("...j,vj->...v", r[..., 2, :], v)  # (..., V) heights of the vertices
    zc = np.einsum("...j,j->...", r[..., 2, :], com)
    iw = r @ inertia @ np.swapaxes(r, -1, -2)
    hb = iw[..., :2, :2]
    tr = hb[..., 0, 0] + hb[..., 1, 1]
    det = hb[..., 0, 0] * hb[..., 1, 1] - hb[..., 0, 1] ** 2
    disc = np.sqrt(np.maximum(tr**2 / 4 - det, 0.0))
    lo, hi = tr / 2 - disc, tr / 2 + disc
    off = np.hypot(iw[..., 0, 2], iw[..., 1, 2])
    return np.stack(
        [
            zc - z.min(axis=-1),
            z.max(axis=-1) - z.min(axis=-1),
            np.sqrt(np.maximum(lo, 0.0)),
            np.sqrt(np.maximum(hi, 0.0)),
            np.sqrt(np.maximum(iw[..., 2, 2], 0.0)),
            np.sqrt(off),
        ],
        axis=-1,
    )


def classify_pose(
    t_rest: ArrayLike,
    stable: ArrayLike,
    mesh: trimesh.Trimesh | None = None,
    descriptor_tol: float = 2e-3,
) -> TruePose:
    """Express a resting transform as the nearest stable pose ``(c, yaw, x, y)``.

    Without ``mesh`` the category is the one with the nearest object-frame up vector. With
    ``mesh`` the candidates are first restricted to the categories whose resting shape
    descriptor (:func:`rest_descriptor`) matches within ``descriptor_tol`` (m): this finds the
    right category also when near-duplicate resting faces were merged into one (a faceted
    cylinder on its side rests on any of its facets, with up vectors far from the
    representative's). ``yaw`` is the best-fitting rotation about z between ``R_rest`` and
    ``R_c`` (exact when the pose is the category's up to yaw).

    Parameters
    ----------
    t_rest : (4, 4) float
        ``world -> object`` transform of the object at rest.
    stable : (k, 4, 4) float
        The model's stable transforms.
    mesh : trimesh.Trimesh, optional
        The object mesh (for descriptor matching).
    """
    s = _check_stable(stable)
    t = np.asarray(t_rest, dtype=np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"t_rest must be (4, 4), got {t.shape}")
    up_rest = t[2, :3]  # R_rest^T e_z = third row of R_rest
    up_c = s[:, 2, :3]  # (k, 3)
    cos = np.clip(up_c @ up_rest, -1.0, 1.0)
    desc_err = np.zeros(s.shape[0])
    if mesh is not None:
        d_c = rest_descriptor(mesh, s[:, :3, :3])
        d_r = rest_descriptor(mesh, t[:3, :3])
        desc_err = np.abs(d_c - d_r[None, :]).max(axis=1)
        ok = desc_err <= descriptor_tol
        if np.any(ok):
            c = int(np.argmax(np.where(ok, cos, -np.inf)))
        else:
            c = int(np.argmin(desc_err))
    else:
        c = int(np.argmax(cos))
    m = t[:3, :3] @ s[c, :3, :3].T
    yaw = math.atan2(m[1, 0] - m[0, 1], m[0, 0] + m[1, 1])
    rz = _rz(np.array(yaw))[:3, :3]
    xy = t[:3, 3] - rz @ s[c, :3, 3]
    if mesh is not None:
        # with merged categories the object origin may sit elsewhere than the representative's:
        # place (x, y) so that the centre of mass matches, as in the representative.
        com = np.asarray(mesh.center_mass, dtype=np.float64)
        com_rest = t[:3, :3] @ com + t[:3, 3]
        com_c = rz @ (s[c, :3, :3] @ com + s[c, :3, 3])
        xy = com_rest - com_c
        xy[2] = t[2, 3] - s[c, 2, 3]
    yaw_w = (yaw + math.pi) % (2 * math.pi) - math.pi
    return TruePose(
        category=c,
        yaw=yaw_w,
        x=float(xy[0]),
        y=float(xy[1]),
        tilt_error=float(math.acos(cos[c])),
        height_error=float(xy[2]),
        transform=t.copy(),
        descriptor_error=float(desc_err[c]) if mesh is not None else float("nan"),
    )


def place_object(
    world: SimWorld, stable: ArrayLike, category: int, yaw: float, x: float, y: float
) -> NDArray[np.float64]:
    """Put the object exactly at pose ``(category, yaw, x, y)``, at rest; returns the (4, 4) T."""
    t = pose_to_transform(stable, category, yaw, x, y)
    world.set_object_pose(t)
    return t


def settle(
    world: SimWorld,
    *,
    lin_tol: float = 2e-3,
    ang_tol: float = 2e-2,
    window: float = 0.25,
    max_time: float = 6.0,
    check_every: int = 10,
) -> tuple[bool, float]:
    """Step until the object's speeds stay below tolerances for ``window`` seconds.

    Parameters
    ----------
    lin_tol : float
        m/s.
    ang_tol : float
        rad/s.
    window, max_time : float
        Simulated seconds.
    check_every : int
        Steps between velocity checks.

    Returns
    -------
    (settled, elapsed) : (bool, float)
        Whether it came to rest and the simulated time spent (s).
    """
    if lin_tol <= 0 or ang_tol <= 0 or window < 0 or max_time <= 0 or check_every < 1:
        raise ValueError("tolerances, window, max_time and check_every must be positive")
    dt = world.model.opt.timestep
    t0 = world.data.time
    quiet_since: float | None = None
    while world.data.time - t0 < max_time:
        world.step(check_every)
        v, w = world.object_velocity()
        now = world.data.time
        if v < lin_tol and w < ang_tol:
            if quiet_since is None:
                quiet_since = now
            if now - quiet_since >= window - 0.5 * dt:
                return True, now - t0
        else:
            quiet_since = None
    return False, world.data.time - t0


def drop_object(
    world: SimWorld,
    stable: ArrayLike,
    *,
    drop_point: tuple[float, float] = (0.0, 0.0),
    height: float = 0.15,
    seed: int | np.random.Generator | None = 0,
    max_time: float = 6.0,
    lin_tol: float = 2e-3,
    ang_tol: float = 2e-2,
    window: float = 0.25,
) -> DropResult:
    """Drop the object from ``height`` with a uniformly random orientation and classify its rest.

    The object's centre of mass starts above ``drop_point``; its lowest point starts ``height``
    metres above the table.

    Parameters
    ----------
    stable : (k, 4, 4) float
        The model's stable transforms.
    seed : int, Generator or None
        Orientation randomness.
    """
    s = _check_stable(stable)
    if height < 0:
        raise ValueError("height must be >= 0")
    if world.config.obj is None:
        raise ValueError("the world has no object")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    rot = Rotation.random(random_state=rng).as_matrix()
    mesh = world.config.obj.mesh
    com = np.asarray(mesh.center_mass, dtype=np.float64)
    verts = (np.asarray(mesh.vertices) - com) @ rot.T
    t0 = np.eye(4)
    t0[:3, :3] = rot
    # keep the COM above the drop point: translation = p_com - R com
    t0[:3, 3] = np.array([drop_point[0], drop_point[1], height - verts[:, 2].min()]) - rot @ com
    world.data.qvel[:] = 0.0
    world.set_object_pose(t0)
    settled, elapsed = settle(
        world, lin_tol=lin_tol, ang_tol=ang_tol, window=window, max_time=max_time
    )
    return DropResult(
        pose=classify_pose(world.object_pose(), s, mesh),
        settled=settled,
        sim_time=elapsed,
        initial_transform=t0,
    )
