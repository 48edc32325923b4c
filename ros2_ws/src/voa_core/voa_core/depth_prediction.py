"""Predicted depth images O_hat(p, x) of the object for pinhole depth cameras.

Output: float32 depth in metres along the optical axis (z-depth, as a REP 118 depth image), 0
where no surface is seen. Camera poses are optical frame -> world (REP 103 optical: z forward,
x right, y down); pixel (u, v) has its centre at integer coordinates and sees the ray
((u - cx) / fx, (v - cy) / fy, 1) (OpenCV / CameraInfo convention).

Backends:

- ``'raycast'`` (default, no OpenGL): every pixel ray of every (configuration, pose) pair is
  moved into the object frame of its pose and cast through one embree BVH (trimesh), in chunks;
  the hit distance is recomputed in float64 from the hit triangle's plane. Because the ray's
  optical-frame z component is 1, the ray parameter *is* the z-depth. Only rays through the
  mesh's bounding sphere are cast (the others cannot hit), which matters for small objects in
  large images.
- ``'pyrender'``: OpenGL offscreen rendering (pyrender ``OffscreenRenderer``), one render per
  pair. ``PYOPENGL_PLATFORM`` must be chosen before PyOpenGL is imported: :func:`predict_depth`
  sets it to ``platform`` (default: the environment's value, else ``'egl'``) when unset. EGL
  runs on Mesa llvmpipe without a display; OSMesa needs Debian's ``libosmesa6``. pyrender's
  4x multisampling samples depth off the pixel centre; the backend compensates
  (:data:`PYRENDER_SAMPLE_OFFSET`) so both backends sample the same rays.

Optional downsampling for the similarity: :func:`voa_core.depth_image.downsample_depth` with
:data:`~voa_core.depth_image.SIMILARITY_DOWNSAMPLE` (the same rule is applied to real images).
"""

from __future__ import annotations

import os

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from .depth_image import CameraIntrinsics
from .lidar_prediction import cast_rays, make_intersector

__all__ = [
    "BACKENDS",
    "PYRENDER_SAMPLE_OFFSET",
    "pixel_rays",
    "predict_depth",
]

BACKENDS = ("raycast", "pyrender")

#: Where pyrender's depth is sampled inside a pixel, (du, dv) pixels from the centre, image axes
#: (u right, v down). pyrender renders into a 4x multisampled framebuffer and blits depth with
#: GL_NEAREST, which returns sample 0; in the standard 4x pattern (Mesa llvmpipe, measured)
#: sample 0 sits at (-0.125, +0.375). The pyrender backend shifts its principal point by this
#: amount so that its depth samples the same ray as the ray-casting backend.
PYRENDER_SAMPLE_OFFSET = (-0.125, 0.375)


def pixel_rays(intrinsics: CameraIntrinsics) -> NDArray[np.float64]:
    """Optical-frame ray directions (H, W, 3) with z = 1, one per pixel centre."""
    u = np.arange(intrinsics.width, dtype=np.float64)
    v = np.arange(intrinsics.height, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    return np.stack(
        [
            (uu - intrinsics.cx) / intrinsics.fx,
            (vv - intrinsics.cy) / intrinsics.fy,
            np.ones_like(uu),
        ],
        axis=-1,
    )


def _check(tp: NDArray[np.float64], tx: NDArray[np.float64]) -> None:
    if tp.ndim != 3 or tp.shape[1:] != (4, 4):
        raise ValueError(f"object_transforms must be (P, 4, 4), got {tp.shape}")
    if tx.ndim != 3 or tx.shape[1:] != (4, 4):
        raise ValueError(f"camera_poses must be (X, 4, 4), got {tx.shape}")


def _raycast(
    mesh: trimesh.Trimesh,
    tp: NDArray[np.float64],
    tx: NDArray[np.float64],
    intr: CameraIntrinsics,
    chunk_rays: int,
    cull: bool = True,
) -> NDArray[np.float32]:
    d_cam = pixel_rays(intr).reshape(-1, 3)  # (R, 3)
    n_x, n_p, n_r = tx.shape[0], tp.shape[0], d_cam.shape[0]
    out = np.zeros((n_x * n_p, n_r), dtype=np.float32)
    inter = make_intersector(mesh, "embree")
    rot_t = np.swapaxes(tp[:, :3, :3], 1, 2)  # (P, 3, 3)
    # Combined rotation camera -> object per pair: R_p^T R_x  (X, P, 3, 3).
    flat_rot = np.einsum("pij,xjk->xpik", rot_t, tx[:, :3, :3]).reshape(-1, 3, 3)
    flat_o = np.einsum("pij,xpj->xpi", rot_t, tx[:, None, :3, 3] - tp[None, :, :3, 3]).reshape(
        -1, 3
    )
    # Bounding sphere of the mesh (object frame) for culling rays that cannot hit.
    centre = 0.5 * (mesh.bounds[0] + mesh.bounds[1])
    radius = float(np.linalg.norm(mesh.vertices - centre, axis=1).max()) * (1 + 1e-9) + 1e-9
    dd = np.einsum("ri,ri->r", d_cam, d_cam)
    pairs_per_chunk = max(1, chunk_rays // n_r)
    for a in range(0, n_x * n_p, pairs_per_chunk):
        rot = flat_rot[a : a + pairs_per_chunk]
        org = flat_o[a : a + pairs_per_chunk]
        if cull:
            # Sphere centre seen from the camera, in the camera frame: (K, 3).
            c_cam = np.einsum("kji,kj->ki", rot, centre - org)
            wd = c_cam @ d_cam.T  # (K, R)
            ww = np.einsum("ki,ki->k", c_cam, c_cam)[:, None]
            dist2 = np.where(wd > 0, ww - wd**2 / dd[None, :], ww)
            kk, rr = np.nonzero(dist2 <= radius**2)
        else:
            kk, rr = np.divmod(np.arange(rot.shape[0] * n_r), n_r)
        if kk.size == 0:
            continue
        d = np.einsum("nij,nj->ni", rot[kk], d_cam[rr])
        t = cast_rays(mesh, org[kk], d, intersector=inter, chunk_rays=chunk_rays)
        out[a + kk, rr] = np.where(np.isfinite(t), t, 0.0).astype(np.float32)
    return out.reshape(n_x, n_p, intr.height, intr.width)


def _pyrender(
    mesh: trimesh.Trimesh,
    tp: NDArray[np.float64],
    tx: NDArray[np.float64],
    intr: CameraIntrinsics,
    platform: str | None,
    znear: float,
    zfar: float,
) -> NDArray[np.float32]:
    if "PYOPENGL_PLATFORM" not in os.environ:
        os.environ["PYOPENGL_PLATFORM"] = platform or "egl"
    import pyrender

    out = np.zeros((tx.shape[0], tp.shape[0], intr.height, intr.width), dtype=np.float32)
    # OpenGL camera looks along -z with y up: optical -> GL flips y and z.
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    renderer = pyrender.OffscreenRenderer(intr.width, intr.height)
    try:
        scene = pyrender.Scene(bg_color=[0, 0, 0, 0], ambient_light=[1.0, 1.0, 1.0])
        node = scene.add(pyrender.Mesh.from_trimesh(mesh, smooth=False), pose=np.eye(4))
        # pyrender's projection puts pixel centres at half-integer coordinates (+0.5) and its
        # depth comes from MSAA sample 0, off the centre by PYRENDER_SAMPLE_OFFSET.
        su, sv = PYRENDER_SAMPLE_OFFSET
        cam = pyrender.IntrinsicsCamera(
            fx=intr.fx,
            fy=intr.fy,
            cx=intr.cx + 0.5 + su,
            cy=intr.cy + 0.5 + sv,
            znear=znear,
            zfar=zfar,
        )
        cam_node = scene.add(cam, pose=np.eye(4))
        flags = pyrender.RenderFlags.DEPTH_ONLY
        for i in range(tx.shape[0]):
            scene.set_pose(cam_node, tx[i] @ flip)
            for j in range(tp.shape[0]):
                scene.set_pose(node, tp[j])
                depth = renderer.render(scene, flags=flags)
                out[i, j] = np.asarray(depth, dtype=np.float32)
    finally:
        renderer.delete()
    return out


def predict_depth(
    mesh: trimesh.Trimesh,
    object_transforms: ArrayLike,
    camera_poses: ArrayLike,
    intrinsics: CameraIntrinsics,
    *,
    backend: str = "raycast",
    chunk_rays: int = 1 << 20,
    cull: bool = True,
    platform: str | None = None,
    znear: float = 0.01,
    zfar: float = 10.0,
) -> NDArray[np.float32]:
    """Predicted depth images for every (configuration, pose) pair.

    Parameters
    ----------
    mesh
        Object mesh (metres, object frame).
    object_transforms
        (P, 4, 4) object -> world.
    camera_poses
        (X, 4, 4) optical frame -> world.
    intrinsics
        Pinhole intrinsics (image size H = height, W = width).
    backend
        ``'raycast'`` (embree, default) or ``'pyrender'``.
    chunk_rays
        Rays per ray-casting call (raycast backend).
    cull
        Raycast backend: cast only the pixel rays that pass through the mesh's bounding sphere
        (the result is the same; off only for testing).
    platform
        PyOpenGL platform for pyrender (``'egl'`` or ``'osmesa'``) if not set in the environment.
    znear, zfar
        Clip planes of the pyrender camera, m.

    Returns
    -------
    (X, P, H, W) float32 z-depth in metres, 0 = no surface.
    """
    tp = np.asarray(object_transforms, dtype=np.float64)
    tx = np.asarray(camera_poses, dtype=np.float64)
    _check(tp, tx)
    if backend == "raycast":
        return _raycast(mesh, tp, tx, intrinsics, chunk_rays, cull)
    if backend == "pyrender":
        return _pyrender(mesh, tp, tx, intrinsics, platform, znear, zfar)
    raise ValueError(f"backend: unknown depth backend {backend!r} (valid: {', '.join(BACKENDS)})")
