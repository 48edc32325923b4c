"""What every MuJoCo scene module shares: ``mujoco`` itself, geom groups, pose conversions.

Import ``mujoco`` from here (``from voa_sim_bridge.mujoco_base import mujoco``), never
directly: MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, and this module chooses
the offscreen GL backend (:func:`select_gl_backend`) before that import.

Frames (REP 103, SI units)
--------------------------
``world``
    The table surface: the table top is the plane z = 0, z up. Object poses (category, yaw,
    x, y) are expressed in it.
object body frame
    The object's mesh frame (the frame of the trimesh vertices). Its pose in ``world`` is the
    object-to-world transform ``T = Trans(x, y, 0) @ Rz(yaw) @ T_stable[c]``.
``ur5e/base``
    The UR5e mounting frame, at ``WorldConfig.arm_base`` = (x, y, z, yaw) in ``world``
    (``T = Trans(x, y, z) @ Rz(yaw)``). It is the controller's ``base`` frame, and the arm's
    ``attachment_site`` is ``tool0`` (exactly, with ``exact_dh``; see
    :func:`voa_sim_bridge.scene.match_ur5e_dh`).
``tcp`` (gripper grasp frame)
    Origin midway between the fingertip pads, z along the approach direction (out of the
    flange), y along the closing direction (the fingers move along +-y). A grasp is a
    ``world -> tcp`` transform plus an opening width.
``laser``
    The helper lidar's frame (mocap body ``lidar``): beams lie in its xy plane.
``camera_depth_optical_frame``
    The depth camera's optical frame (mocap body ``depth_camera``): z forward, x right, y down.
    The MuJoCo camera inside it is turned by pi about x (MuJoCo cameras look along -z, y up).

Geom groups (used by ray casting and rendering filters)
-------------------------------------------------------
0 object (true triangles; contacts use its convex hull), 1 table, 2 robot and gripper visual
meshes, 3 robot and gripper collision geoms and convex-decomposition parts, 5 sensor bodies
(never hit by the sensors' own rays).
"""

from __future__ import annotations

import ctypes.util
import math
import os


def select_gl_backend() -> str | None:
    """Choose MuJoCo's offscreen GL backend before ``mujoco`` is imported.

    MuJoCo reads ``MUJOCO_GL`` once, when the ``mujoco`` package is imported. If the variable
    is unset, this sets it to ``egl`` when libEGL is installed, else ``osmesa`` when libOSMesa
    is installed (Debian: ``libegl1 libgl1-mesa-dri`` / ``libosmesa6``). An explicit setting
    is kept. Returns the value in force (None: nothing usable found; rendering will fail).
    """
    if not os.environ.get("MUJOCO_GL"):
        if ctypes.util.find_library("EGL"):
            os.environ["MUJOCO_GL"] = "egl"
        elif ctypes.util.find_library("OSMesa"):
            os.environ["MUJOCO_GL"] = "osmesa"
    return os.environ.get("MUJOCO_GL")


select_gl_backend()

import mujoco  # noqa: E402  (after the GL backend choice)
import numpy as np  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

__all__ = [
    "GROUP_OBJECT",
    "GROUP_TABLE",
    "GROUP_ROBOT_VISUAL",
    "GROUP_ROBOT_COLLISION",
    "GROUP_SENSOR",
    "matrix_to_pos_quat",
    "mujoco",
    "pos_quat_to_matrix",
    "rz_quat",
    "select_gl_backend",
]

GROUP_OBJECT = 0
GROUP_TABLE = 1
GROUP_ROBOT_VISUAL = 2
GROUP_ROBOT_COLLISION = 3
GROUP_SENSOR = 5


def pos_quat_to_matrix(pos: ArrayLike, quat: ArrayLike) -> NDArray[np.float64]:
    """Position (3,) m and unit quaternion (4,) ``w, x, y, z`` -> (4, 4) homogeneous transform."""
    t = np.eye(4)
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, dtype=np.float64))
    t[:3, :3] = rot.reshape(3, 3)
    t[:3, 3] = np.asarray(pos, dtype=np.float64)
    return t


def matrix_to_pos_quat(t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(4, 4) transform -> position (3,) m and unit quaternion (4,) ``w, x, y, z``."""
    m = np.asarray(t, dtype=np.float64)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise ValueError(f"expected a finite (4, 4) transform, got shape {m.shape}")
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(m[:3, :3]).reshape(9))
    return m[:3, 3].copy(), quat


def rz_quat(yaw: float) -> list[float]:
    """Unit quaternion ``w, x, y, z`` of a rotation by ``yaw`` (rad) about z."""
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
