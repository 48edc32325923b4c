"""Sensor configurations: lidar ring, UR5e camera configurations, intrinsics."""

from __future__ import annotations

import numpy as np
import pytest

from voa_core.depth_image import CameraIntrinsics
from voa_core.sensor_configs import (
    DEFAULT_CAMERA_OFFSET,
    REALSENSE_D4XX_1280x720,
    depth_camera_configs,
    lidar_ring,
    optical_look_at,
    project_points,
)
from voa_core.ur5e_kinematics import forward_kinematics, forward_kinematics_all


def test_lidar_ring_cardinal_facing_poi() -> None:
    poi = np.array([0.5, -0.1])
    t = lidar_ring(poi, 0.4, 0.03)
    assert t.shape == (4, 4, 4)
    np.testing.assert_allclose(
        t[:, :2, 3] - poi, [[0.4, 0], [0, 0.4], [-0.4, 0], [0, -0.4]], atol=1e-12
    )
    np.testing.assert_allclose(t[:, 2, 3], 0.03)
    to_poi = (poi - t[:, :2, 3]) / 0.4
    np.testing.assert_allclose(t[:, :2, 0], to_poi, atol=1e-12)  # +x faces the POI
    np.testing.assert_allclose(t[:, :3, 2], np.tile([0, 0, 1.0], (4, 1)))
    np.testing.assert_allclose(
        t[:, :3, :3] @ np.swapaxes(t[:, :3, :3], 1, 2), np.tile(np.eye(3), (4, 1, 1)), atol=1e-12
    )
    with pytest.raises(ValueError):
        lidar_ring(poi, 0.0, 0.03)


def test_fk_known_poses() -> None:
    # Zero configuration: the value the controller reports.
    np.testing.assert_allclose(
        forward_kinematics(np.zeros(6))[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-4
    )
    # Upright: shoulder and wrist 1 at -pi/2 -> tool0 straight above the base.
    up = forward_kinematics(np.array([0, -np.pi / 2, 0, -np.pi / 2, 0, 0]))
    np.testing.assert_allclose(
        up[:3, 3], [0.0, -0.2329, 0.1625 + 0.425 + 0.3922 + 0.0997], atol=1e-4
    )


def test_depth_configs_checks_and_ranking() -> None:
    intr = REALSENSE_D4XX_1280x720.scaled(0.125)
    base = np.eye(4)
    base[:3, 3] = (0.5, -0.45, 0.0)
    poi = np.array([0.5, 0.0, 0.0])
    cfg = depth_camera_configs(poi, intr, k=5, n_samples=5000, seed=1, base_pose=base, d_max=0.9)
    assert cfg.joints.shape == (5, 6) and cfg.camera_poses.shape == (5, 4, 4)
    assert np.all(cfg.joints > -np.pi) and np.all(cfg.joints <= np.pi)
    np.testing.assert_allclose(
        cfg.camera_poses, base @ forward_kinematics(cfg.joints) @ DEFAULT_CAMERA_OFFSET, atol=1e-12
    )
    assert np.all(np.diff(cfg.scores) <= 0)  # best first
    dist = np.linalg.norm(cfg.camera_poses[:, :3, 3] - poi, axis=1)
    np.testing.assert_allclose(cfg.distances, dist)
    assert np.all((dist >= 0.2) & (dist <= 0.9))
    uv, z = project_points(intr, cfg.camera_poses, poi)
    assert np.all(z > 0)
    assert np.all(
        (uv[:, 0] > -0.5) & (uv[:, 0] < intr.width) & (uv[:, 1] > -0.5) & (uv[:, 1] < intr.height)
    )
    r = np.hypot(uv[:, 0] - intr.cx, uv[:, 1] - intr.cy)
    vis = np.clip(1 - r / (0.5 * min(intr.width, intr.height)), 0, 1)
    np.testing.assert_allclose(cfg.scores, 1 - dist / 0.9 + vis)
    frames = base @ forward_kinematics_all(cfg.joints)
    assert np.all(frames[..., 2, 3] > 0.05)
    again = depth_camera_configs(poi, intr, k=5, n_samples=5000, seed=1, base_pose=base, d_max=0.9)
    np.testing.assert_array_equal(cfg.joints, again.joints)


def test_depth_configs_impossible() -> None:
    intr = REALSENSE_D4XX_1280x720.scaled(0.125)
    far = np.eye(4)
    far[:3, 3] = (5.0, 5.0, 0.0)
    with pytest.raises(ValueError, match="see the point of interest"):
        depth_camera_configs([0.5, 0, 0], intr, k=3, n_samples=500, base_pose=far)


def test_intrinsics_and_projection() -> None:
    intr = CameraIntrinsics(width=640, height=480, fx=500, fy=400, cx=319.5, cy=239.5)
    s = intr.scaled(0.5)
    assert (s.width, s.height, s.fx) == (320, 240, 250)
    assert s.cx == pytest.approx(159.5)
    cam = optical_look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], up=(0.0, 1.0, 0.0))
    uv, z = project_points(intr, cam, np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]))
    np.testing.assert_allclose(z, [1.0, 1.0])
    np.testing.assert_allclose(uv[0], [319.5, 239.5])
    assert uv[1, 0] != pytest.approx(319.5)
    with pytest.raises(ValueError):
        CameraIntrinsics(width=10, height=10, fx=0, fy=1, cx=0, cy=0)
