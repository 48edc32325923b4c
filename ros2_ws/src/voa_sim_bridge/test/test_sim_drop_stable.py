"""Drop scenario: settling, classification against stable poses, exact placement."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from voa_core.objects import BUILTIN_OBJECTS, builtin_mesh
from voa_core.stable_poses import compute_stable_poses
from voa_sim_bridge.drop import (
    classify_pose,
    drop_object,
    place_object,
    pose_to_transform,
    rest_descriptor,
    settle,
)
from voa_sim_bridge.scene import build_world
from voa_sim_bridge.scene_object import ObjectSpec
from voa_sim_bridge.world_config import WorldConfig


def _world(mesh: trimesh.Trimesh):
    return build_world(
        WorldConfig(obj=ObjectSpec(mesh), arm=False, gripper=None, camera=None, lidar=False)
    )


def _l_bracket() -> trimesh.Trimesh:
    a = trimesh.creation.box([0.1, 0.03, 0.02])
    b = trimesh.creation.box(
        [0.02, 0.03, 0.08], transform=trimesh.transformations.translation_matrix([0.04, 0, 0.05])
    )
    return trimesh.boolean.union([a, b])


@pytest.mark.parametrize("object_id", sorted(BUILTIN_OBJECTS))
def test_drop_settles_into_a_listed_stable_pose_for_every_shipped_object(object_id: str) -> None:
    mesh = builtin_mesh(object_id)
    sp = compute_stable_poses(mesh)
    w = _world(mesh)
    for seed in range(3):
        r = drop_object(w, sp.transforms, drop_point=(0.05, -0.02), height=0.1, seed=seed)
        assert r.settled, f"{object_id} seed {seed} still moving after {r.sim_time:.2f} s"
        p = r.pose
        assert 0 <= p.category < len(sp)
        assert p.descriptor_error < 1e-3, (object_id, seed, p)
        assert abs(p.height_error) < 1e-3
        # it landed near the drop point (objects bounce and roll a little)
        assert math.hypot(p.x - 0.05, p.y + 0.02) < 0.3  # rounded bodies roll a little


def test_holder_category_5_rests_on_its_coacd_parts_and_tips_over_on_its_hull() -> None:
    """Issue 21: MuJoCo collides a mesh through its convex hull. Released 0.1 m above its
    stable pose 5, HOLDER tips over into category 3 on the hull, but rests in category 5 on
    the CoACD parts that sim_world and voa trial collide (and voa collect's drops now do):
    calibration drops on the hull rested in category 3 twice as often as the closed loop's."""
    from voa_sim_bridge.scene_object import convex_decomposition

    pytest.importorskip("coacd")
    mesh = builtin_mesh("endstop_holder")
    sp = compute_stable_poses(mesh)
    parts = convex_decomposition(mesh)

    def coacd_world():
        obj = ObjectSpec(mesh, collision="coacd", parts=parts)
        return build_world(WorldConfig(obj=obj, arm=False, gripper=None, camera=None, lidar=False))

    for yaw in (-0.12, 0.49, 0.72):
        rests = {}
        for name, w in (("hull", _world(mesh)), ("coacd", coacd_world())):
            t = place_object(w, sp.transforms, 5, yaw, 0.5, 0.0).copy()
            t[2, 3] += 0.1
            w.set_object_pose(t)
            settled, _ = settle(w)
            assert settled
            rests[name] = classify_pose(w.object_pose(), sp.transforms, mesh).category
        assert rests == {"hull": 3, "coacd": 5}, (yaw, rests)


def test_drop_is_seeded() -> None:
    mesh = _l_bracket()
    st, _ = trimesh.poses.compute_stable_poses(mesh)
    a = drop_object(_world(mesh), st, seed=5)
    b = drop_object(_world(mesh), st, seed=5)
    np.testing.assert_array_equal(a.initial_transform, b.initial_transform)
    np.testing.assert_array_equal(a.pose.as_array(), b.pose.as_array())
    c = drop_object(_world(mesh), st, seed=6)
    assert not np.array_equal(a.initial_transform, c.initial_transform)


@pytest.mark.parametrize("maker", ["box", "l_bracket"])
def test_primitives_settle_on_a_trimesh_stable_pose_within_a_degree(maker: str) -> None:
    mesh = trimesh.creation.box([0.08, 0.05, 0.03]) if maker == "box" else _l_bracket()
    st, _ = trimesh.poses.compute_stable_poses(mesh)
    w = _world(mesh)
    for seed in range(4):
        r = drop_object(w, st, seed=seed, height=0.12)
        assert r.settled
        assert r.pose.tilt_error < math.radians(1.0)
        # the classified pose reproduces the resting transform
        t = pose_to_transform(st, r.pose.category, r.pose.yaw, r.pose.x, r.pose.y)
        v_rest = trimesh.transform_points(mesh.vertices, r.pose.transform)
        v_pose = trimesh.transform_points(mesh.vertices, t)
        assert np.abs(v_rest - v_pose).max() < 2e-3


def test_place_object_then_classify_round_trip() -> None:
    mesh = _l_bracket()
    st, _ = trimesh.poses.compute_stable_poses(mesh)
    w = _world(mesh)
    for c, yaw, x, y in [(0, 0.3, 0.1, -0.05), (len(st) - 1, -2.5, -0.2, 0.15)]:
        t = place_object(w, st, c, yaw, x, y)
        np.testing.assert_allclose(w.object_pose(), t, atol=1e-12)
        p = classify_pose(w.object_pose(), st, mesh)
        assert p.category == c
        assert p.yaw == pytest.approx(yaw, abs=1e-9)
        assert (p.x, p.y) == pytest.approx((x, y), abs=1e-9)
        # and it stays there: a placed stable pose is at rest
        ok, _ = settle(w, max_time=1.0)
        assert ok
        p2 = classify_pose(w.object_pose(), st, mesh)
        assert p2.category == c and abs(p2.x - x) < 1e-3 and abs(p2.y - y) < 1e-3


def test_rest_descriptor_is_yaw_invariant_and_separates_faces() -> None:
    mesh = trimesh.creation.box([0.08, 0.05, 0.03])
    st, _ = trimesh.poses.compute_stable_poses(mesh)
    rz = trimesh.transformations.rotation_matrix(1.1, [0, 0, 1])[:3, :3]
    d0 = rest_descriptor(mesh, st[0][:3, :3])
    d1 = rest_descriptor(mesh, rz @ st[0][:3, :3])
    np.testing.assert_allclose(d0, d1, atol=1e-12)
    heights = rest_descriptor(mesh, st[:, :3, :3])[:, 1]
    assert sorted(np.round(heights, 6).tolist()) == [0.03, 0.03, 0.05, 0.05, 0.08, 0.08]


def test_bad_inputs() -> None:
    with pytest.raises(ValueError):
        classify_pose(np.eye(4), np.zeros((0, 4, 4)))
    with pytest.raises(ValueError):
        pose_to_transform(np.eye(4)[None], [1], [0.0], [0.0], [0.0])
    w = _world(trimesh.creation.box([0.05, 0.05, 0.05]))
    with pytest.raises(ValueError):
        drop_object(w, np.eye(4)[None], height=-1.0)
    with pytest.raises(ValueError):
        settle(w, lin_tol=0.0)
