"""Turn a world-frame grasp of the artifact into a :class:`~voa_actor.grasp_execution.GraspPlan`.

A grasp is the gripper TCP pose in ``world`` (z = approach, y = closing; see
``voa_core.grasps``) and an opening width. The arm's ``base`` frame sits at ``base_in_world``;
the TCP is ``tcp_offset`` from ``tool0`` (a UR pose vector, as configured on the controller).
The plan approaches along the grasp's approach axis from ``approach_distance`` back, lifts by
``lift_height`` along world z and retreats to ``home_q``. Joint targets come from inverse
kinematics seeded at ``home_q``, so the arm stays on the home configuration's branch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_actor.grasp_execution import GraspPlan
from voa_core.ur5e_kinematics import (
    IKError,
    inverse_kinematics,
    matrix_to_pose_vector,
    pose_vector_to_matrix,
)

__all__ = ["GraspGeometry", "plan_drop", "plan_grasp"]


@dataclass(frozen=True)
class GraspGeometry:
    """Where the arm is and how it grasps (all SI units).

    Attributes
    ----------
    base_in_world : (4, 4) float
        Transform world -> arm base.
    tcp_offset : (6,) float
        TCP in ``tool0`` as a UR pose vector (m, axis-angle rad).
    home_q : (6,) float
        Start / retreat configuration (rad), also the IK seed.
    approach_distance : float
        Pre-grasp stand-off along the approach axis (m).
    lift_height : float
        Lift along world +z after closing (m); the paper's success needs >= 0.10 m.
    grip_force_n, grip_speed_pct : float
        2FG7 close command.
    close_margin_mm : float
        The fingers close towards ``width - margin`` so they press on the object.
    open_margin_mm : float
        Opening before the approach: ``width + margin`` (clipped by the gripper).
    """

    base_in_world: NDArray[np.float64]
    tcp_offset: NDArray[np.float64]
    home_q: NDArray[np.float64]
    approach_distance: float = 0.10
    lift_height: float = 0.15
    grip_force_n: float = 40.0
    grip_speed_pct: float = 50.0
    close_margin_mm: float = 10.0
    open_margin_mm: float = 15.0

    def __post_init__(self) -> None:
        base = np.asarray(self.base_in_world, dtype=np.float64)
        if base.shape != (4, 4) or not np.all(np.isfinite(base)):
            raise ValueError("base_in_world must be a finite (4, 4) transform")
        tcp = np.asarray(self.tcp_offset, dtype=np.float64)
        home = np.asarray(self.home_q, dtype=np.float64)
        if tcp.shape != (6,) or home.shape != (6,):
            raise ValueError("tcp_offset and home_q must have 6 values")
        if not (np.all(np.isfinite(tcp)) and np.all(np.isfinite(home))):
            raise ValueError("tcp_offset and home_q must be finite")
        if not (self.approach_distance > 0 and self.lift_height > 0):
            raise ValueError("approach_distance and lift_height must be positive")
        object.__setattr__(self, "base_in_world", base)
        object.__setattr__(self, "tcp_offset", tcp)
        object.__setattr__(self, "home_q", home)


def plan_grasp(grasp_pose_world: ArrayLike, width_m: float, geometry: GraspGeometry) -> GraspPlan:
    """Plan one grasp.

    Parameters
    ----------
    grasp_pose_world : (4, 4) float
        TCP pose of the grasp in world (z approach, y closing).
    width_m : float
        Object width between the contacts (m).
    geometry : GraspGeometry

    Returns
    -------
    GraspPlan
        Targets in the base frame; the driver checks them against its safety limits before
        anything is sent.

    Raises
    ------
    ValueError
        If a target is out of the arm's reach (no IK solution) or the input is malformed.
    """
    t_w_tcp = np.asarray(grasp_pose_world, dtype=np.float64)
    if t_w_tcp.shape != (4, 4) or not np.all(np.isfinite(t_w_tcp)):
        raise ValueError("grasp_pose_world must be a finite (4, 4) transform")
    if not (np.isfinite(width_m) and width_m >= 0):
        raise ValueError(f"width must be a non-negative number of metres, got {width_m}")
    t_base_w = np.linalg.inv(geometry.base_in_world)
    t_b_tcp = t_base_w @ t_w_tcp
    t_tcp_tool0 = np.linalg.inv(pose_vector_to_matrix(geometry.tcp_offset))

    pre = t_b_tcp.copy()
    pre[:3, 3] -= geometry.approach_distance * t_b_tcp[:3, 2]
    lift = t_b_tcp.copy()
    lift[:3, 3] += geometry.lift_height * t_base_w[:3, :3] @ np.array([0.0, 0.0, 1.0])
    try:
        pre_q = inverse_kinematics(pre @ t_tcp_tool0, geometry.home_q)
        # Reaching the grasp from the pre-grasp configuration must also be possible.
        inverse_kinematics(t_b_tcp @ t_tcp_tool0, pre_q)
        inverse_kinematics(lift @ t_tcp_tool0, pre_q)
    except IKError as exc:
        raise ValueError(f"grasp out of reach of the arm: {exc}") from exc
    width_mm = 1000.0 * float(width_m)
    return GraspPlan(
        pre_grasp_q=pre_q,
        approach_pose=matrix_to_pose_vector(t_b_tcp),
        lift_pose=matrix_to_pose_vector(lift),
        retreat_q=geometry.home_q,
        grip_width_mm=max(0.0, width_mm - geometry.close_margin_mm),
        grip_force_n=geometry.grip_force_n,
        grip_speed_pct=geometry.grip_speed_pct,
        open_width_mm=width_mm + geometry.open_margin_mm,
        object_width_mm=width_mm,
    )


def plan_drop(
    drop_point_world: ArrayLike, tcp_height: float, radius: float, geometry: GraspGeometry
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Where a still-held object is let go: the drop area and a configuration over it.

    Parameters
    ----------
    drop_point_world : (2,) float
        The episode's drop point, world x, y (m).
    tcp_height : float
        TCP height above the table (world z, m) when releasing: high enough for the held
        object to hang below the fingers.
    radius : float
        Radius of the drop area around the drop point (m).
    geometry : GraspGeometry

    Returns
    -------
    drop_area : (3,) float
        ``(x, y, radius)`` in the arm's base frame (m): the world disc seen from the base
        (``base_in_world`` turns about z only, so a disc stays a disc).
    drop_q : (6,) float
        Joints with the TCP over the drop point at ``tcp_height``, tool pointing down, the
        closest of four yaws to ``home_q`` (IK seeded there).

    Raises
    ------
    ValueError
        If no yaw reaches the point (out of reach) or the input is malformed.
    """
    xy = np.asarray(drop_point_world, dtype=np.float64).reshape(-1)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError("drop_point_world must be two finite numbers (m)")
    if not (np.isfinite(radius) and radius > 0 and np.isfinite(tcp_height) and tcp_height > 0):
        raise ValueError("radius and tcp_height must be positive (m)")
    t_base_w = np.linalg.inv(geometry.base_in_world)
    centre = (t_base_w @ np.r_[xy, 0.0, 1.0])[:2]
    t_tcp_tool0 = np.linalg.inv(pose_vector_to_matrix(geometry.tcp_offset))
    best: NDArray[np.float64] | None = None
    errors = []
    for yaw in (0.0, np.pi / 2, np.pi, -np.pi / 2):
        c, s_ = np.cos(yaw), np.sin(yaw)
        t_w = np.eye(4)
        t_w[:3, :3] = np.array([[c, s_, 0.0], [s_, -c, 0.0], [0.0, 0.0, -1.0]])  # tool z down
        t_w[:3, 3] = (xy[0], xy[1], tcp_height)
        try:
            q = inverse_kinematics(t_base_w @ t_w @ t_tcp_tool0, geometry.home_q)
        except IKError as exc:
            errors.append(str(exc))
            continue
        if best is None or np.max(np.abs(q - geometry.home_q)) < np.max(
            np.abs(best - geometry.home_q)
        ):
            best = q
    if best is None:
        raise ValueError(f"drop point out of reach of the arm: {errors[0] if errors else ''}")
    return np.r_[centre, float(radius)], best
