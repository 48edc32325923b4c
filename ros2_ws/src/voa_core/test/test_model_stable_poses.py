"""Stable poses, near-duplicate merging and pose transforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from voa_core.objects import builtin_mesh
from voa_core.poses import PoseSet
from voa_core.stable_poses import (
    compute_stable_poses,
    override_probabilities,
    pose_transforms,
    rotation_z,
    stable_poses_from_transforms,
)


def _rested(mesh: trimesh.Trimesh, t: np.ndarray) -> trimesh.Trimesh:
    m = mesh.copy()
    m.apply_transform(t)
    return m


def test_box_six_faces() -> None:
    box = trimesh.creation.box([0.10, 0.06, 0.03])
    st = compute_stable_poses(box)
    assert len(st) == 6
    assert st.probabilities.sum() == pytest.approx(1.0)
    heights = sorted(round(float(t[2, 3]), 6) for t in st.transforms)
    # Each face pair rests the centre at half of an extent.
    assert heights == [0.015, 0.015, 0.03, 0.03, 0.05, 0.05]


def rectangle_solid_angle(p: float, q: float, d: float) -> float:
    """Solid angle (sr) of a p x q rectangle seen from a point on its normal through its
    centre, at distance d: Omega = 4 arctan(p q / (2 d sqrt(4 d^2 + p^2 + q^2))) (split the
    rectangle into four p/2 x q/2 corner rectangles, each subtending
    arctan((p/2)(q/2) / (d sqrt(d^2 + (p/2)^2 + (q/2)^2))))."""
    return 4.0 * math.atan(p * q / (2.0 * d * math.sqrt(4.0 * d * d + p * p + q * q)))


@pytest.mark.parametrize("extents", [(0.10, 0.06, 0.03), (0.05, 0.05, 0.05), (0.2, 0.02, 0.01)])
def test_box_face_probabilities_are_solid_angles(extents) -> None:
    """Quasi-static drop: a face's probability is the solid angle it subtends from the centre
    of mass over 4 pi. For a box resting on the face normal to axis k the COM is at height
    e_k / 2 and the face spans the other two extents."""
    e = list(extents)
    per_axis = []
    for k in range(3):
        p, q = (e[i] for i in range(3) if i != k)
        per_axis.append(rectangle_solid_angle(p, q, e[k] / 2) / (4 * math.pi))
    # The six faces cover the sphere (a check of the formula, independent of trimesh).
    assert 2 * sum(per_axis) == pytest.approx(1.0, abs=1e-12)
    expect = {round(e[k] / 2, 9): per_axis[k] for k in range(3)}  # equal heights: equal values
    st = compute_stable_poses(trimesh.creation.box(e), merge=False)
    assert len(st) == 6
    for t, prob in zip(st.transforms, st.probabilities, strict=True):
        assert prob == pytest.approx(expect[round(float(t[2, 3]), 9)], abs=1e-9)


def test_cylinder_ends_plus_one_side() -> None:
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48)
    st = compute_stable_poses(cyl)
    assert len(st) == 3
    assert st.probabilities.sum() == pytest.approx(1.0)
    up = st.transforms[:, 2, :3]  # world z in object frame
    side = np.abs(up[:, 2]) < 1e-6
    assert side.sum() == 1 and np.isclose(st.probabilities[side][0], st.probabilities.max())
    # The two end categories face opposite ways.
    ends = up[~side]
    assert np.allclose(np.abs(ends[:, 2]), 1.0) and ends[0, 2] * ends[1, 2] < 0


def test_unmerged_gives_facets() -> None:
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48)
    assert len(compute_stable_poses(cyl, merge=False)) > 10


def test_rest_transforms_canonical() -> None:
    mesh = builtin_mesh("endstop_holder")
    st = compute_stable_poses(mesh)
    for t in st.transforms:
        r = _rested(mesh, t)
        assert r.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(r.center_mass[:2], 0.0, atol=1e-12)


def test_min_probability_and_override() -> None:
    mesh = builtin_mesh("mug")
    st = compute_stable_poses(mesh, min_probability=0.05)
    assert np.all(st.probabilities >= 0.05 - 1e-12) and st.probabilities.sum() == pytest.approx(1)
    over = override_probabilities(st, np.arange(1, len(st) + 1))
    np.testing.assert_allclose(over.probabilities, np.arange(1, len(st) + 1) / over_sum(len(st)))
    with pytest.raises(ValueError, match="expected"):
        override_probabilities(st, [1.0])


def over_sum(n: int) -> float:
    return n * (n + 1) / 2


def test_user_transforms() -> None:
    box = trimesh.creation.box([0.1, 0.06, 0.03])
    st = stable_poses_from_transforms(box, [np.eye(4)], [1.0])
    assert len(st) == 1 and st.transforms[0, 2, 3] == pytest.approx(0.015)


def test_pose_transforms_formula() -> None:
    box = trimesh.creation.box([0.1, 0.06, 0.03])
    st = compute_stable_poses(box)
    rng = np.random.default_rng(3)
    n = 50
    ps = PoseSet.uniform(
        rng.integers(0, len(st), n),
        rng.uniform(-np.pi, np.pi, n),
        rng.normal(size=n),
        rng.normal(size=n),
    )
    t = pose_transforms(st.transforms, ps)
    for i in range(n):
        trans = np.eye(4)
        trans[:2, 3] = ps.x[i], ps.y[i]
        expect = trans @ rotation_z(ps.yaw[i]) @ st.transforms[ps.category[i]]
        np.testing.assert_allclose(t[i], expect, atol=1e-12)
    bad = PoseSet.uniform([7], [0.0], [0.0], [0.0])
    with pytest.raises(ValueError, match="categories"):
        pose_transforms(st.transforms, bad)
