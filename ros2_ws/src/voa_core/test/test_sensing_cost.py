"""Tests of voa_core.sensing_cost: travel cost from the sensor's current pose (issue #15)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from voa_core.sensing_cost import TravelCost, pose_distance, rotation_angle
from voa_core.sensor_configs import lidar_ring
from voa_core.voa import choose_assistance


def pose(xyz: tuple[float, float, float], rotvec: tuple[float, float, float]) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    t[:3, 3] = xyz
    return t


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.3, 1.5, 3.0, math.pi - 1e-7, math.pi])
def test_rotation_angle_about_any_axis(angle: float) -> None:
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    r = Rotation.from_rotvec(angle * axis).as_matrix()
    assert float(rotation_angle(r)) == pytest.approx(angle, abs=1e-12)


def test_pose_distance_broadcasts() -> None:
    a = pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    b = np.stack([pose((3.0, 4.0, 0.0), (0.0, 0.0, 0.5)), pose((0, 0, 1.0), (0.2, 0, 0))])
    d, ang = pose_distance(a[None], b)
    np.testing.assert_allclose(d, [5.0, 1.0])
    np.testing.assert_allclose(ang, [0.5, 0.2], atol=1e-12)
    # The angle is of the relative rotation, whatever the common rotation of both poses.
    c = pose((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    e = c.copy()
    e[:3, :3] = c[:3, :3] @ Rotation.from_rotvec([0.0, 0.0, 0.7]).as_matrix()
    assert float(pose_distance(c, e)[1]) == pytest.approx(0.7, abs=1e-12)


def test_cost_formula_and_unknown_pose() -> None:
    ring = lidar_ring((0.0, 0.0), 0.5, 0.1, n=4)  # east, north, west, south, facing the POI
    cost = TravelCost(base=0.02, per_metre=0.1, per_radian=0.01)
    c = cost.costs(ring, ring[0])
    # From east: north is 0.5 sqrt 2 m and a quarter turn away, west 1 m and a half turn.
    expected = [0.02, 0.02 + 0.1 * 0.5 * math.sqrt(2) + 0.01 * math.pi / 2]
    expected += [0.02 + 0.1 * 1.0 + 0.01 * math.pi, expected[1]]
    np.testing.assert_allclose(c, expected, atol=1e-12)
    np.testing.assert_array_equal(cost.costs(ring, None), np.full(4, 0.02))
    assert TravelCost(base=0.1).is_constant and not cost.is_constant


def test_travel_cost_changes_the_choice() -> None:
    """VOA 0.20 west, 0.18 east; the sensor is east: with travel cost it stays east."""
    ring = lidar_ring((0.0, 0.0), 0.5, 0.1, n=4)
    voa = np.array([0.18, 0.05, 0.20, 0.05])
    assert choose_assistance(voa, TravelCost(base=0.01).costs(ring, ring[0])) == 2
    travel = TravelCost(base=0.01, per_metre=0.05).costs(ring, ring[0])
    assert choose_assistance(voa, travel) == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"base": math.inf}, "base"),
        ({"per_metre": -1.0}, "per_metre"),
        ({"per_radian": math.nan}, "per_radian"),
    ],
)
def test_bad_parameters_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TravelCost(**kwargs)


def test_bad_poses_rejected() -> None:
    cost = TravelCost(per_metre=1.0)
    with pytest.raises(ValueError, match="config_poses"):
        cost.costs(np.eye(4), np.eye(4))
    with pytest.raises(ValueError, match="current_pose"):
        cost.costs(np.eye(4)[None], np.eye(3))
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        cost.costs(bad[None], np.eye(4))
