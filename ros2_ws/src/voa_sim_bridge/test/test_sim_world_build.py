"""MuJoCo world builder: scene content, frames, grippers, UR5e kinematics vs UR's DH model."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
import trimesh

from voa_core.depth_image import CameraIntrinsics
from voa_core.ur5e_kinematics import forward_kinematics
from voa_sim_bridge.grippers import TwoFG7Params, tcp_offset
from voa_sim_bridge.mujoco_base import matrix_to_pos_quat, pos_quat_to_matrix
from voa_sim_bridge.scene import build_world
from voa_sim_bridge.scene_object import ObjectSpec, convex_decomposition
from voa_sim_bridge.world_config import SIM_DEPTH_CAMERA, WorldConfig


def _box() -> trimesh.Trimesh:
    return trimesh.creation.box([0.05, 0.04, 0.06])


def test_pos_quat_round_trip() -> None:
    rng = np.random.default_rng(1)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    t = pos_quat_to_matrix([0.1, -0.2, 0.3], q)
    pos, quat = matrix_to_pos_quat(t)
    np.testing.assert_allclose(pos, [0.1, -0.2, 0.3])
    np.testing.assert_allclose(pos_quat_to_matrix(pos, quat), t, atol=1e-12)
    with pytest.raises(ValueError):
        matrix_to_pos_quat(np.eye(3))


def test_table_surface_is_world_z0_and_object_rests_on_it() -> None:
    w = build_world(WorldConfig(obj=ObjectSpec(_box()), arm=False, gripper=None, camera=None))
    m = w.model
    top = w.model.geom_pos[w.table_geom][2] + m.geom_size[w.table_geom][2]
    assert abs(top) < 1e-12
    t = np.eye(4)
    t[2, 3] = 0.03  # box half height: bottom face on the table
    w.set_object_pose(t)
    w.step(250)
    np.testing.assert_allclose(w.object_pose()[:3, 3], [0, 0, 0.03], atol=2e-4)
    assert m.body_mass[w.object_body] == pytest.approx(0.15)


@pytest.mark.parametrize("kind", ["2f85", "2fg7"])
def test_arm_with_gripper_loads_offline_and_tcp_axes(kind: str) -> None:
    w = build_world(WorldConfig(obj=None, gripper=kind, camera=None, lidar=False))
    assert len(w.arm_joints) == 6 and np.all(w.arm_joints >= 0)
    assert w.gripper is not None
    # tcp z is the flange z (approach), tcp origin in front of the flange
    flange = np.eye(4)
    flange[:3, :3] = w.data.site_xmat[w.flange_site].reshape(3, 3)
    flange[:3, 3] = w.data.site_xpos[w.flange_site]
    rel = np.linalg.inv(flange) @ w.tcp_pose()
    np.testing.assert_allclose(rel[:3, 2], [0, 0, 1], atol=1e-9)
    assert 0.05 < rel[2, 3] < 0.2
    np.testing.assert_allclose(rel, tcp_offset(kind, w.config.twofg7), atol=1e-9)
    assert w.gripper.width() == pytest.approx(w.gripper.max_width, abs=2e-3)


@pytest.mark.parametrize("kind", ["2f85", "2fg7"])
def test_gripper_width_commands(kind: str) -> None:
    w = build_world(
        WorldConfig(obj=None, arm=False, gripper=kind, floating_gripper=True, camera=None)
    )
    g = w.gripper
    assert g is not None
    target = 0.02
    g.command_width(target)
    w.step(500)
    tol = 1e-4 if kind == "2fg7" else 3e-3  # 2F-85: linear map to its 0-255 control
    assert g.width() == pytest.approx(target, abs=tol)
    g.close()
    w.step(500)
    assert g.width() < g.min_width + 2e-3
    with pytest.raises(ValueError):
        g.command_width(float("nan"))


def test_floating_gripper_follows_mocap_target() -> None:
    w = build_world(
        WorldConfig(obj=None, arm=False, gripper="2fg7", floating_gripper=True, camera=None)
    )
    t = np.diag([1.0, -1.0, -1.0, 1.0])
    t[:3, 3] = [0.1, 0.2, 0.3]
    w.teleport_gripper(t)
    np.testing.assert_allclose(w.tcp_pose(), t, atol=1e-9)
    t2 = t.copy()
    t2[2, 3] = 0.25
    w.set_gripper_mocap_pose(t2)
    w.step(300)
    np.testing.assert_allclose(w.tcp_pose()[:3, 3], t2[:3, 3], atol=1e-3)


def test_twofg7_parameters_validate() -> None:
    with pytest.raises(ValueError):
        TwoFG7Params(min_width=0.05, max_width=0.04)
    w = build_world(
        WorldConfig(
            arm=False,
            gripper="2fg7",
            floating_gripper=True,
            camera=None,
            twofg7=TwoFG7Params(min_width=0.035, max_width=0.073),
        )
    )
    assert w.gripper is not None
    assert w.gripper.width() == pytest.approx(0.073, abs=1e-9)


def test_config_validation() -> None:
    with pytest.raises(ValueError):
        WorldConfig(gripper="robotiq3f")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        WorldConfig(gripper=None, floating_gripper=True)
    with pytest.raises(ValueError):
        ObjectSpec(_box(), mass=0.0)
    with pytest.raises(ValueError):
        dataclasses.replace(SIM_DEPTH_CAMERA, fx=-1.0)


def test_camera_fovy_from_fy_and_height() -> None:
    k = CameraIntrinsics(width=640, height=480, fx=500, fy=500, cx=320, cy=240)
    assert k.fovy_deg == pytest.approx(math.degrees(2 * math.atan(240 / 500)))


def test_mujoco_ur5e_matches_ur_dh_forward_kinematics() -> None:
    """attachment_site in the arm's base frame equals UR's DH tool0 at random joints."""
    x, y, z, yaw = 0.2, -0.4, 0.0, 0.7
    w = build_world(
        WorldConfig(arm=True, gripper=None, camera=None, lidar=False, arm_base=(x, y, z, yaw))
    )
    base = pos_quat_to_matrix([x, y, z], [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    rng = np.random.default_rng(7)
    for q in [np.zeros(6), *rng.uniform(-math.pi, math.pi, size=(20, 6))]:
        w.data.qpos[w.arm_qpos] = q
        mujoco.mj_kinematics(w.model, w.data)
        t = np.eye(4)
        t[:3, :3] = w.data.site_xmat[w.flange_site].reshape(3, 3)
        t[:3, 3] = w.data.site_xpos[w.flange_site]
        np.testing.assert_allclose(np.linalg.inv(base) @ t, forward_kinematics(q), atol=1e-9)


def test_menagerie_offsets_without_dh_patch_are_within_2mm() -> None:
    """Unpatched Menagerie model: same joint directions and zeros, offsets off by < 2 mm."""
    w = build_world(
        WorldConfig(
            arm=True, gripper=None, camera=None, lidar=False, arm_base=(0, 0, 0, 0), exact_dh=False
        )
    )
    rng = np.random.default_rng(3)
    errs = []
    for q in rng.uniform(-math.pi, math.pi, size=(20, 6)):
        w.data.qpos[w.arm_qpos] = q
        mujoco.mj_kinematics(w.model, w.data)
        fk = forward_kinematics(q)
        np.testing.assert_allclose(
            w.data.site_xmat[w.flange_site].reshape(3, 3), fk[:3, :3], atol=1e-9
        )
        errs.append(np.linalg.norm(w.data.site_xpos[w.flange_site] - fk[:3, 3]))
    assert 1e-4 < max(errs) < 2e-3


def test_convex_decomposition_reports_failure_instead_of_hanging() -> None:
    pytest.importorskip("coacd")
    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.04, height=0.03)
    with pytest.raises(ValueError, match="timed out"):
        convex_decomposition(mesh, timeout=0.05)  # the child cannot even start in 50 ms
