"""World grasp -> GraspPlan: the targets really put the TCP where the grasp says."""

from __future__ import annotations

import numpy as np
import pytest

from voa_actor.grasp_planning import GraspGeometry, plan_grasp
from voa_core.transforms import yaw_matrix
from voa_core.ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD, UR5E_HOME_Q
from voa_core.ur5e_kinematics import forward_kinematics, pose_vector_to_matrix

TCP = np.array([0.0, 0.0, 0.175, 0.0, 0.0, 0.0])


def _top_grasp(x: float, y: float, z: float) -> np.ndarray:
    # Approach (z) straight down, closing along world y.
    t = np.eye(4)
    t[:3, :3] = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    t[:3, 3] = [x, y, z]
    return t


def test_plan_reaches_the_grasp_and_lifts() -> None:
    geom = GraspGeometry(yaw_matrix(*DEFAULT_ACTOR_BASE_IN_WORLD), TCP, np.array(UR5E_HOME_Q))
    grasp = _top_grasp(0.5, 0.0, 0.04)
    plan = plan_grasp(grasp, 0.03, geom)
    base = geom.base_in_world
    # The approach pose is the grasp in the base frame.
    assert base @ pose_vector_to_matrix(plan.approach_pose) == pytest.approx(grasp, abs=1e-9)
    # The pre-grasp joints put the TCP 0.10 m back along the approach axis (above the object).
    tcp_pre = base @ forward_kinematics(plan.pre_grasp_q) @ pose_vector_to_matrix(TCP)
    assert tcp_pre[:3, 3] == pytest.approx([0.5, 0.0, 0.14], abs=1e-4)
    lift = base @ pose_vector_to_matrix(plan.lift_pose)
    assert lift[:3, 3] == pytest.approx([0.5, 0.0, 0.19], abs=1e-9)
    assert plan.grip_width_mm == pytest.approx(20.0)  # 30 mm - 10 mm squeeze
    assert plan.open_width_mm == pytest.approx(45.0)


def test_unreachable_and_malformed_grasps() -> None:
    geom = GraspGeometry(np.eye(4), TCP, np.array(UR5E_HOME_Q))
    with pytest.raises(ValueError, match="out of reach"):
        plan_grasp(_top_grasp(2.0, 0.0, 0.0), 0.03, geom)
    bad = _top_grasp(0.4, 0.0, 0.1)
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        plan_grasp(bad, 0.03, geom)
    with pytest.raises(ValueError, match="width"):
        plan_grasp(_top_grasp(0.4, 0.0, 0.1), -0.01, geom)
    with pytest.raises(ValueError):
        GraspGeometry(np.eye(3), TCP, np.zeros(6))
