"""Simulated LDS-01: beam order, REP 117 values, noise, and agreement with voa_core's prediction."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from voa_core.lidar_prediction import predict_lidar
from voa_core.objects import builtin_mesh
from voa_core.poses import PoseSet
from voa_core.stable_poses import compute_stable_poses, pose_transforms
from voa_sim_bridge.scene import build_world
from voa_sim_bridge.scene_object import ObjectSpec
from voa_sim_bridge.sim_sensors import LidarParams, SimLidar, lds01_beam_angles
from voa_sim_bridge.world_config import WorldConfig


def _laser(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    t = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
    t[:3, 3] = [x, y, z]
    return t


def _box_world(**kw):
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    w = build_world(WorldConfig(obj=ObjectSpec(box), arm=False, gripper=None, camera=None, **kw))
    t = np.eye(4)
    t[2, 3] = 0.05
    w.set_object_pose(t)
    return w


def test_beam_angles_follow_laserscan_convention() -> None:
    a = lds01_beam_angles()
    assert a.shape == (360,)
    assert a[0] == 0.0
    assert a[1] == pytest.approx(2 * math.pi / 360)
    assert a[-1] == pytest.approx(2 * math.pi - 2 * math.pi / 360)


def test_beam_i_is_counter_clockwise_from_laser_x() -> None:
    w = _box_world()
    lidar = SimLidar(w)
    # box centred at the world origin; the laser 0.5 m along -y looking along world +x:
    # the box is then at +90 deg (counter-clockwise, laser +y): beam 90 hits at 0.45 m.
    r = lidar.scan(_laser(0.0, -0.5, 0.05))
    assert r.dtype == np.float32 and r.shape == (360,)
    assert r[90] == pytest.approx(0.45, abs=1e-6)
    assert np.isinf(r[270]) and r[270] > 0
    hit = np.flatnonzero(np.isfinite(r))
    assert set(hit) <= set(range(70, 111))
    # rotating the laser by +30 deg moves the object to beam 60
    r2 = lidar.scan(_laser(0.0, -0.5, 0.05, math.radians(30)))
    assert r2[60] == pytest.approx(0.45, abs=1e-6)


def test_rep117_below_range_min_and_beyond_range_max() -> None:
    w = _box_world()
    lidar = SimLidar(w, LidarParams(range_max=1.0))
    near = lidar.scan(_laser(0.0, -0.1, 0.05))  # face 0.05 m away < 0.12
    assert np.isneginf(near[90])
    far = lidar.scan(_laser(0.0, -1.5, 0.05))  # 1.45 m > range_max 1.0
    assert np.all(np.isposinf(far))


def test_sensor_body_and_table_are_excluded_unless_asked() -> None:
    w = _box_world()
    t = _laser(0.0, -0.3, 0.1, 0.0)
    t[:3, :3] = trimesh.transformations.rotation_matrix(0.5, [1, 0, 0])[:3, :3]  # tilted
    only_object = SimLidar(w).scan(t)
    assert np.isfinite(only_object).sum() < 60
    assert not np.any(np.isneginf(only_object))  # the housing around the origin is not seen
    with_table = SimLidar(w, LidarParams(hit_table=True)).scan(t)
    assert np.isfinite(with_table).sum() > 60


def test_range_noise_is_seeded_and_has_the_requested_spread() -> None:
    w = _box_world()
    pose = _laser(0.0, -0.5, 0.05)
    clean = SimLidar(w).scan(pose)
    a = SimLidar(w, LidarParams(noise_std=0.01), seed=3).scan(pose)
    b = SimLidar(w, LidarParams(noise_std=0.01), seed=3).scan(pose)
    np.testing.assert_array_equal(a, b)
    hit = np.isfinite(clean)
    np.testing.assert_array_equal(np.isfinite(a), hit)
    d = a[hit] - clean[hit]
    assert 0.003 < d.std() < 0.02


def test_simulated_and_predicted_scans_agree_within_1mm_on_hit_beams() -> None:
    mesh = builtin_mesh("mug")
    sp = compute_stable_poses(mesh)
    poses = PoseSet.uniform([0, 1, 2], [0.3, -1.2, 2.0], [0.02, -0.03, 0.0], [0.01, 0.04, -0.05])
    t_obj = pose_transforms(sp.transforms, poses)
    lasers = np.stack([_laser(0.4, 0.1, 0.03, math.pi), _laser(-0.1, -0.35, 0.05, 1.4)])
    pred = predict_lidar(mesh, t_obj, lasers)  # (X, P, 360)
    w = build_world(WorldConfig(obj=ObjectSpec(mesh), arm=False, gripper=None, camera=None))
    lidar = SimLidar(w)
    n_hit = 0
    for p in range(len(poses)):
        w.set_object_pose(t_obj[p])
        for x in range(len(lasers)):
            sim = lidar.scan(lasers[x])
            both = np.isfinite(sim) & np.isfinite(pred[x, p])
            n_hit += int(both.sum())
            assert np.abs(sim[both] - pred[x, p][both]).max() < 1e-3
            # hit masks agree except possibly at grazing silhouette beams
            assert (np.isfinite(sim) != np.isfinite(pred[x, p])).sum() <= 2
    assert n_hit > 50


def test_lidar_needs_a_lidar() -> None:
    w = build_world(WorldConfig(arm=False, gripper=None, camera=None, lidar=False))
    with pytest.raises(ValueError):
        SimLidar(w)
    with pytest.raises(ValueError):
        LidarParams(range_min=2.0, range_max=1.0)
