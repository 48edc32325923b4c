"""Simulated depth camera: intrinsics, z-depth values, invalid pixels, noise, renderer lifetime."""

from __future__ import annotations

import threading

import mujoco
import numpy as np
import pytest
import trimesh

from voa_core.depth_image import CameraIntrinsics
from voa_core.depth_prediction import predict_depth
from voa_core.objects import builtin_mesh
from voa_core.stable_poses import compute_stable_poses
from voa_sim_bridge.scene import build_world
from voa_sim_bridge.scene_object import ObjectSpec
from voa_sim_bridge.sim_sensors import SimDepthCamera
from voa_sim_bridge.world_config import WorldConfig

K = CameraIntrinsics(width=160, height=120, fx=150.0, fy=140.0, cx=70.0, cy=65.0)


def _looking_down(x: float, y: float, z: float) -> np.ndarray:
    """Optical frame above (x, y) at height z: optical z down, x along world x, y along -y."""
    t = np.diag([1.0, -1.0, -1.0, 1.0])
    t[:3, 3] = [x, y, z]
    return t


def _box_world(mesh: trimesh.Trimesh | None = None):
    if mesh is None:
        mesh = trimesh.creation.box([0.1, 0.06, 0.04])
        mesh.apply_translation([0, 0, 0.02])
    w = build_world(WorldConfig(obj=ObjectSpec(mesh), arm=False, gripper=None, camera=K))
    w.set_object_pose(np.eye(4))
    return w


def test_intrinsics_place_the_box_where_the_pinhole_model_says() -> None:
    w = _box_world()
    cx, cy, h = 0.013, 0.007, 0.6
    with SimDepthCamera(w, show_table=False) as cam:
        d = cam.render(_looking_down(cx, cy, h))
    assert d.shape == (K.height, K.width) and d.dtype == np.float32
    z = h - 0.04
    vs, us = np.nonzero(d > 0)
    # pixel centres inside the projected top face [x0, x1] x [y0, y1] (camera y = -world y)
    u0 = K.fx * (-0.05 - cx) / z + K.cx
    u1 = K.fx * (0.05 - cx) / z + K.cx
    v0 = K.fy * (-0.03 + cy) / z + K.cy
    v1 = K.fy * (0.03 + cy) / z + K.cy
    assert us.min() == int(np.ceil(u0 - 1e-9)) and us.max() == int(np.floor(u1))
    assert abs(vs.min() - v0) <= 1.0 and abs(vs.max() - v1) <= 1.0
    np.testing.assert_allclose(d[d > 0], z, atol=2e-4)


def test_background_is_zero_and_table_is_a_plane_at_camera_height() -> None:
    w = _box_world()
    with SimDepthCamera(w, show_table=True) as cam:
        d = cam.render(_looking_down(0.3, 0.3, 0.5))  # box out of view
    np.testing.assert_allclose(d, 0.5, atol=2e-4)
    with SimDepthCamera(w, show_table=False) as cam:
        d = cam.render(_looking_down(0.3, 0.3, 0.5))
    assert np.all(d == 0.0)


def test_depth_matches_ray_casting_on_a_mug() -> None:
    mesh = builtin_mesh("mug")
    w = _box_world(mesh)
    t = trimesh.transformations.rotation_matrix(2.4, [1, 0, 0])  # optical z looks down-ish
    t[:3, 3] = [0.0, 0.25, 0.3]
    with SimDepthCamera(w, show_table=False) as cam:
        d = cam.render(t)
    vs, us = np.nonzero(d > 0)
    assert len(us) > 200
    rng = np.random.default_rng(0)
    idx = rng.choice(len(us), size=60, replace=False)
    m, data = w.model, w.data
    geomid = np.zeros(1, np.int32)
    groups = np.array([1, 0, 0, 0, 0, 0], np.uint8)
    errs = []
    for k in idx:
        u, v = us[k], vs[k]
        ray_cam = np.array([(u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0])
        ray_w = t[:3, :3] @ ray_cam
        dist = mujoco.mj_ray(m, data, t[:3, 3], ray_w, groups, 1, -1, geomid)
        if dist < 0:
            continue  # silhouette pixel whose centre ray misses
        errs.append(abs(dist - d[v, u]))  # ray length with z-component 1 = z-depth
    errs_a = np.array(errs)
    assert len(errs_a) > 50
    assert np.median(errs_a) < 5e-4
    assert np.quantile(errs_a, 0.9) < 3e-3


def test_noise_is_seeded_and_keeps_invalid_pixels_zero() -> None:
    w = _box_world()
    pose = _looking_down(0.0, 0.0, 0.6)
    with SimDepthCamera(w, show_table=False) as c0:
        clean = c0.render(pose)
    with SimDepthCamera(w, noise_std=0.005, show_table=False, seed=4) as c1:
        a = c1.render(pose)
    with SimDepthCamera(w, noise_std=0.005, show_table=False, seed=4) as c2:
        b = c2.render(pose)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a == 0, clean == 0)
    diff = (a - clean)[clean > 0]
    assert 0.003 < diff.std() < 0.007


def test_renderer_lifetime_and_errors() -> None:
    w = _box_world()
    cam = SimDepthCamera(w)
    cam.close()
    cam.close()  # idempotent
    with pytest.raises(RuntimeError):
        cam.render()
    with pytest.raises(ValueError):
        SimDepthCamera(w, noise_std=-1.0)
    no_cam = build_world(WorldConfig(arm=False, gripper=None, camera=None))
    with pytest.raises(ValueError):
        SimDepthCamera(no_cam)


def test_renders_from_other_threads_like_a_ros_executor() -> None:
    w = _box_world()
    pose = _looking_down(0.0, 0.0, 0.6)
    results: list[object] = []
    with SimDepthCamera(w, show_table=False) as cam:
        ref = cam.render(pose)

        def work() -> None:
            try:
                results.append(cam.render())
            except Exception as exc:  # recorded and asserted below
                results.append(exc)

        for _ in range(3):
            th = threading.Thread(target=work)
            th.start()
            th.join()
        again = cam.render()
    assert len(results) == 3
    for r in results:
        assert isinstance(r, np.ndarray), r
        np.testing.assert_array_equal(r, ref)
    np.testing.assert_array_equal(again, ref)


def test_simulated_and_predicted_depth_agree() -> None:
    """MuJoCo rendering vs voa_core's ray-cast prediction of the same pose and camera."""
    mesh = builtin_mesh("mug")
    sp = compute_stable_poses(mesh)
    t_obj = sp.transforms[0].copy()
    t_obj[:2, 3] = [0.01, -0.02]
    cam_pose = trimesh.transformations.rotation_matrix(2.5, [1, 0, 0])
    cam_pose[:3, 3] = [0.0, 0.3, 0.35]
    pred = predict_depth(mesh, t_obj[None], cam_pose[None], K)[0, 0]
    w = build_world(WorldConfig(obj=ObjectSpec(mesh), arm=False, gripper=None, camera=K))
    w.set_object_pose(t_obj)
    with SimDepthCamera(w, show_table=False) as cam:
        sim = cam.render(cam_pose)
    both = (sim > 0) & (pred > 0)
    assert both.sum() > 300
    # measured here (EGL and OSMesa): identical silhouettes, max difference 3e-7 m
    assert ((sim > 0) != (pred > 0)).sum() <= 3
    err = np.abs(sim[both] - pred[both])
    assert np.median(err) < 1e-5
    assert err.max() < 1e-4
