"""Candidate sensor configurations X of the helper.

Lidar (:func:`lidar_ring`): laser poses on a horizontal ring of radius ``distance`` around the
point of interest (POI, the drop point), beam plane at height ``height`` above the world origin
(the table surface, z = 0), each facing the POI: the laser's +x points at the POI, z up. The
default is the paper's four cardinal directions: the laser sits at azimuth 0, pi/2, pi, 3pi/2
(east, north, west, south of the POI in ``world``).

Depth camera on the helper UR5e (:func:`depth_camera_configs`): random joint vectors
q in (-pi, pi]^6 (seeded), T_world_camera = T_world_base @ FK(q) @ T_tool0_camera, with FK from
:mod:`voa_core.ur5e_kinematics` (UR's published UR5e DH parameters). The camera is the optical
frame (REP 103 optical: z forward, x right, y down). Default mount
(:data:`DEFAULT_CAMERA_OFFSET`): translation [-0.0075, -0.105, 0.0395] m in ``tool0`` (the
authors' RealSense offset, HARDWARE.md) and the *same orientation as tool0*, i.e. the camera
looks along the flange's z axis (out of the tool), x/y aligned with tool0's x/y. This is our
decision (the real bracket is not documented); it is a spec parameter.

A configuration is kept when

1. every joint frame origin of the arm and the camera are above the table
   (z > table_z + min_clearance; the arm cannot pass through the table);
2. the POI is in front of the camera and projects inside the image;
3. d_min <= D(x) <= D_max, D(x) = |camera centre - POI|.

Survivors are ranked by the paper's H(x) = (1 - D(x)/D_max) + V(x) with the visibility score
V(x) = max(0, 1 - r(x)/R_ref), r(x) the pixel distance between the POI's projection and the
principal point (cx, cy), R_ref a reference radius in pixels (default: half the smaller image
side). V is 1 for a centred POI and 0 at or beyond R_ref, so H is in [0, 2] and higher is
better. The top K by H are returned (stable sort: ties keep sampling order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .depth_image import CameraIntrinsics
from .ur5e_kinematics import forward_kinematics, forward_kinematics_all

__all__ = [
    "REALSENSE_D4XX_1280x720",
    "DEFAULT_CAMERA_OFFSET",
    "DepthConfigs",
    "lidar_ring",
    "look_at_yaw_pose",
    "optical_look_at",
    "depth_camera_configs",
    "project_points",
]


#: The authors' RealSense depth intrinsics (HARDWARE.md), 1280 x 720.
REALSENSE_D4XX_1280x720 = CameraIntrinsics(
    width=1280, height=720, fx=901.41, fy=901.41, cx=644.32, cy=362.86
)

#: tool0 -> camera optical frame (m): the authors' offset, orientation = tool0's.
DEFAULT_CAMERA_OFFSET: NDArray[np.float64] = np.array(
    [[1.0, 0.0, 0.0, -0.0075], [0.0, 1.0, 0.0, -0.105], [0.0, 0.0, 1.0, 0.0395], [0, 0, 0, 1.0]]
)
DEFAULT_CAMERA_OFFSET.setflags(write=False)


def look_at_yaw_pose(position: ArrayLike, target: ArrayLike) -> NDArray[np.float64]:
    """Pose (4, 4) at ``position`` with z up and +x pointing horizontally at ``target``."""
    pos = np.asarray(position, dtype=np.float64)
    tgt = np.asarray(target, dtype=np.float64)
    yaw = np.arctan2(tgt[..., 1] - pos[..., 1], tgt[..., 0] - pos[..., 0])
    t = np.zeros(np.shape(yaw) + (4, 4))
    c, s = np.cos(yaw), np.sin(yaw)
    t[..., 0, 0], t[..., 0, 1], t[..., 1, 0], t[..., 1, 1] = c, -s, s, c
    t[..., 2, 2] = t[..., 3, 3] = 1.0
    t[..., :3, 3] = pos
    return t


def optical_look_at(
    position: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)
) -> NDArray[np.float64]:
    """Optical frame -> world (4, 4) of a camera at ``position`` looking at ``target``.

    z points at the target, x = z cross up (image right), y = z cross x (image down). ``up``
    must not be parallel to the viewing direction.
    """
    pos = np.asarray(position, dtype=np.float64).reshape(3)
    z = np.asarray(target, dtype=np.float64).reshape(3) - pos
    if np.linalg.norm(z) == 0:
        raise ValueError("position and target coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("up is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, y, z, pos
    return t


def lidar_ring(
    poi_xy: ArrayLike,
    distance: float,
    height: float,
    n: int = 4,
    start_angle: float = 0.0,
) -> NDArray[np.float64]:
    """Laser poses on a ring around the POI, facing it.

    Parameters
    ----------
    poi_xy
        (2,) point of interest in ``world``, m.
    distance
        Ring radius, m (> 0).
    height
        Beam plane height above the table (world z), m.
    n
        Number of configurations; azimuths ``start_angle + 2 pi k / n`` (k = 0..n-1).
    start_angle
        First azimuth, rad.

    Returns
    -------
    (n, 4, 4) float64 laser -> world transforms.
    """
    poi = np.asarray(poi_xy, dtype=np.float64).reshape(2)
    if not distance > 0:
        raise ValueError(f"distance must be > 0, got {distance}")
    if int(n) < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    az = start_angle + 2.0 * np.pi * np.arange(int(n)) / int(n)
    pos = np.stack(
        [poi[0] + distance * np.cos(az), poi[1] + distance * np.sin(az), np.full(int(n), height)],
        axis=-1,
    )
    target = np.concatenate([np.broadcast_to(poi, (int(n), 2)), pos[:, 2:]], axis=-1)
    return look_at_yaw_pose(pos, target)


def project_points(
    intrinsics: CameraIntrinsics, camera_poses: ArrayLike, points_world: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Project world points into cameras.

    Parameters
    ----------
    camera_poses
        (..., 4, 4) optical frame -> world.
    points_world
        (..., 3) world points (broadcast against the poses' batch shape).

    Returns
    -------
    uv : (..., 2) pixel coordinates (NaN behind the camera)
    z : (...,) depth along the optical axis (m)
    """
    t = np.asarray(camera_poses, dtype=np.float64)
    pw = np.asarray(points_world, dtype=np.float64)
    rel = pw - t[..., :3, 3]
    pc = np.einsum("...ji,...j->...i", t[..., :3, :3], rel)  # R^T (p - o)
    z = pc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(z > 0, intrinsics.fx * pc[..., 0] / z + intrinsics.cx, np.nan)
        v = np.where(z > 0, intrinsics.fy * pc[..., 1] / z + intrinsics.cy, np.nan)
    return np.stack([u, v], axis=-1), z


@dataclass(frozen=True)
class DepthConfigs:
    """Selected camera configurations (K of them), best first.

    Attributes
    ----------
    joints : (K, 6) float64 helper-arm joint angles, rad, in (-pi, pi].
    camera_poses : (K, 4, 4) float64 optical frame -> world.
    scores : (K,) float64 H(x) in [0, 2].
    distances : (K,) float64 D(x), m.
    visibility : (K,) float64 V(x) in [0, 1].
    n_sampled : number of joint vectors drawn.
    n_feasible : how many passed the checks.
    """

    joints: NDArray[np.float64]
    camera_poses: NDArray[np.float64]
    scores: NDArray[np.float64]
    distances: NDArray[np.float64]
    visibility: NDArray[np.float64]
    n_sampled: int
    n_feasible: int


def depth_camera_configs(
    poi: ArrayLike,
    intrinsics: CameraIntrinsics,
    *,
    k: int = 6,
    n_samples: int = 20000,
    seed: int = 0,
    base_pose: ArrayLike | None = None,
    camera_offset: ArrayLike = DEFAULT_CAMERA_OFFSET,
    d_max: float = 1.0,
    d_min: float = 0.2,
    r_ref: float | None = None,
    table_z: float = 0.0,
    min_clearance: float = 0.05,
) -> DepthConfigs:
    """Sample, filter and rank helper-arm camera configurations (see the module docstring).

    Parameters
    ----------
    poi
        (3,) point of interest in ``world`` (m), e.g. the drop point on the table.
    intrinsics
        Camera intrinsics (the visibility test uses its image size).
    k
        Number of configurations to return.
    n_samples
        Joint vectors drawn uniformly from (-pi, pi]^6 with ``numpy.random.default_rng(seed)``.
    base_pose
        (4, 4) helper arm ``base`` -> world (default identity).
    camera_offset
        (4, 4) tool0 -> camera optical frame.
    d_max, d_min
        Accepted camera-POI distance range, m; ``d_max`` also normalises H.
    r_ref
        Reference radius of V, pixels (default ``min(width, height) / 2``).
    table_z, min_clearance
        Table height (world z) and the clearance every joint frame and the camera keep above it.

    Raises
    ------
    ValueError
        If fewer than ``k`` configurations pass the checks (raise ``n_samples`` or move the
        base).
    """
    poi_w = np.asarray(poi, dtype=np.float64).reshape(3)
    t_base = np.eye(4) if base_pose is None else np.asarray(base_pose, dtype=np.float64)
    t_cam = np.asarray(camera_offset, dtype=np.float64)
    if t_base.shape != (4, 4) or t_cam.shape != (4, 4):
        raise ValueError("base_pose and camera_offset must be (4, 4)")
    if not d_max > d_min >= 0:
        raise ValueError(f"need d_max > d_min >= 0, got d_max={d_max}, d_min={d_min}")
    if int(k) < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    rref = 0.5 * min(intrinsics.width, intrinsics.height) if r_ref is None else float(r_ref)
    rng = np.random.default_rng(seed)
    # (-pi, pi]: negate a draw from [-pi, pi).
    q = -rng.uniform(-np.pi, np.pi, size=(int(n_samples), 6))
    frames = t_base @ forward_kinematics_all(q)  # (N, 6, 4, 4)
    cams = t_base @ forward_kinematics(q) @ t_cam  # (N, 4, 4)
    above = np.all(frames[..., 2, 3] > table_z + min_clearance, axis=-1) & (
        cams[:, 2, 3] > table_z + min_clearance
    )
    uv, z = project_points(intrinsics, cams, poi_w)
    in_img = (
        (z > 0)
        & (uv[:, 0] >= -0.5)
        & (uv[:, 0] <= intrinsics.width - 0.5)
        & (uv[:, 1] >= -0.5)
        & (uv[:, 1] <= intrinsics.height - 0.5)
    )
    dist = np.linalg.norm(cams[:, :3, 3] - poi_w, axis=-1)
    ok = above & in_img & (dist >= d_min) & (dist <= d_max)
    idx = np.nonzero(ok)[0]
    if idx.size < int(k):
        raise ValueError(
            f"only {idx.size} of {n_samples} sampled arm configurations see the point of interest "
            f"within d_max={d_max} m (need k={k}); raise n_samples or move the arm base"
        )
    r = np.hypot(uv[idx, 0] - intrinsics.cx, uv[idx, 1] - intrinsics.cy)
    vis = np.clip(1.0 - r / rref, 0.0, 1.0)
    h = (1.0 - dist[idx] / d_max) + vis
    order = np.argsort(-h, kind="stable")[: int(k)]
    sel = idx[order]
    return DepthConfigs(
        joints=q[sel],
        camera_poses=cams[sel],
        scores=h[order],
        distances=dist[sel],
        visibility=vis[order],
        n_sampled=int(n_samples),
        n_feasible=int(idx.size),
    )
