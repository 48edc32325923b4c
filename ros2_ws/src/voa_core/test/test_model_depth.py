"""Depth prediction: a plane at known distance, z-depth convention, backend agreement."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from voa_core.depth_image import CameraIntrinsics, downsample_depth
from voa_core.depth_prediction import pixel_rays, predict_depth
from voa_core.objects import builtin_mesh
from voa_core.sensor_configs import optical_look_at
from voa_core.stable_poses import compute_stable_poses, rotation_z

INTR = CameraIntrinsics(fx=200.0, fy=210.0, cx=79.5, cy=59.5, width=160, height=120)


def _plane() -> trimesh.Trimesh:
    return trimesh.creation.box([4.0, 4.0, 0.01])  # top face at z = 0.005


def test_plane_at_known_distance() -> None:
    cam = np.eye(4)
    cam[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking down
    cam[2, 3] = 0.755
    d = predict_depth(_plane(), np.eye(4)[None], cam[None], INTR)
    assert d.shape == (1, 1, 120, 160) and d.dtype == np.float32
    # z-depth, not ray length: the same everywhere for a fronto-parallel plane.
    np.testing.assert_allclose(d[0, 0], 0.75, atol=1e-6)


def test_tilted_plane_depth_and_empty() -> None:
    cam = optical_look_at([0.0, -0.5, 0.5], [0.0, 0.0, 0.005])
    d = predict_depth(_plane(), np.eye(4)[None], cam[None], INTR)[0, 0]
    rays = pixel_rays(INTR)
    dw = rays @ cam[:3, :3].T  # world direction per pixel, optical z component 1
    t = (0.005 - cam[2, 3]) / dw[..., 2]
    expect = np.where(t > 0, t, 0.0)
    np.testing.assert_allclose(d, expect, atol=1e-6)
    away = optical_look_at([0.0, 0.0, 0.5], [0.0, 0.0, 1.0], up=(0.0, 1.0, 0.0))
    assert np.all(predict_depth(_plane(), np.eye(4)[None], away[None], INTR) == 0)


def test_downsample_valid_aware() -> None:
    img = np.zeros((4, 4), np.float32)
    img[:2, :2] = [[1.0, 2.0], [3.0, 0.0]]  # 3 of 4 valid -> mean 2
    img[2:, 2:] = [[5.0, 0.0], [0.0, 0.0]]  # 1 of 4 -> invalid
    out = downsample_depth(img, 2)
    np.testing.assert_allclose(out, [[2.0, 0.0], [0.0, 0.0]])
    assert downsample_depth(np.ones((2, 3, 9, 8)), 4).shape == (2, 3, 2, 2)
    with pytest.raises(ValueError):
        downsample_depth(img, 0)


def test_backends_agree() -> None:
    pytest.importorskip("pyrender")
    mesh = builtin_mesh("spray_flask")
    st = compute_stable_poses(mesh)
    obj = rotation_z([0.3, 1.2]) @ st.transforms[[0, 1]]
    obj[:, :2, 3] += [0.02, -0.01]
    cams = np.stack(
        [
            optical_look_at([0.35, 0.1, 0.35], [0, 0, 0.03]),
            optical_look_at([-0.1, -0.3, 0.4], [0, 0, 0.03]),
        ]
    )
    intr = CameraIntrinsics(fx=300.0, fy=310.0, cx=150.3, cy=121.7, width=320, height=240)
    a = predict_depth(mesh, obj, cams, intr, backend="raycast")
    try:
        b = predict_depth(mesh, obj, cams, intr, backend="pyrender")
    except Exception as exc:  # no usable OpenGL platform on this machine
        pytest.skip(f"pyrender offscreen rendering unavailable: {exc}")
    sil_a, sil_b = a > 0, b > 0
    assert sil_a.sum() > 5000
    assert np.mean(sil_a != sil_b) < 0.005
    both = sil_a & sil_b
    err = np.abs(a - b)[both]
    # Object pixels within 1 mm (a handful of depth-edge pixels may flip between surfaces).
    assert np.mean(err <= 1e-3) >= 0.999
    assert np.median(err) < 1e-4


def test_culling_changes_nothing() -> None:
    mesh = builtin_mesh("mug")
    st = compute_stable_poses(mesh)
    obj = rotation_z([0.0, 2.0, -1.0]) @ st.transforms[[0, 2, 3]]
    cams = np.stack(
        [
            optical_look_at([0.3, 0.1, 0.3], [0, 0, 0.04]),
            optical_look_at([0.0, 0.0, 0.2], [0, 0, 0.0], up=(0, 1, 0)),
        ]
    )
    a = predict_depth(mesh, obj, cams, INTR, cull=True)
    b = predict_depth(mesh, obj, cams, INTR, cull=False, chunk_rays=5000)
    np.testing.assert_array_equal(a, b)
    assert np.count_nonzero(a) > 1000
