"""Safety limits: joint limits, tool workspace box along paths, speed caps, TCP offset."""

from __future__ import annotations

import numpy as np
import pytest

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_core.ur5e_kinematics import (
    forward_kinematics,
    matrix_to_pose_vector,
    pose_vector_to_matrix,
)
from voa_drivers.ur import LimitViolation, SafetyLimits

HOME = np.array(UR5E_HOME_Q)


def test_defaults_and_parameters():
    lim = SafetyLimits()
    tcp = lim.check_movej(HOME, 0.5, 1.0)
    expected = (forward_kinematics(HOME) @ pose_vector_to_matrix(lim.tcp_offset))[:3, 3]
    np.testing.assert_allclose(tcp, expected)
    lim2 = SafetyLimits.from_parameters({"max_joint_speed": 0.3, "workspace_min": [-1, -1, -0.1]})
    assert lim2.max_joint_speed == 0.3
    with pytest.raises(ValueError, match="unknown safety parameters: colour"):
        SafetyLimits.from_parameters({"colour": 1})
    with pytest.raises(ValueError, match="below"):
        SafetyLimits(workspace_min=[0, 0, 0], workspace_max=[1, 1, 0])
    with pytest.raises(ValueError, match="hardware"):
        SafetyLimits(joint_upper=[7.0] * 6)
    with pytest.raises(ValueError, match="positive"):
        SafetyLimits(max_tool_speed=0.0)
    with pytest.raises(ValueError):
        lim.joint_lower[0] = 0.0  # read-only arrays


def test_joint_limits_and_speed_caps():
    lim = SafetyLimits(joint_lower=[-3.0] * 6, joint_upper=[3.0] * 6)
    with pytest.raises(LimitViolation, match="joint 2 target 3.1000"):
        lim.check_movej([0, -1.57, 3.1, -1.57, -1.57, 0], 0.5, 1.0)
    with pytest.raises(LimitViolation, match="speed 2 exceeds"):
        lim.check_movej(HOME, 2.0, 1.0)
    with pytest.raises(LimitViolation, match="acceleration 9 exceeds"):
        lim.check_movej(HOME, 0.5, 9.0)
    with pytest.raises(LimitViolation, match="positive"):
        lim.check_movej(HOME, -0.5, 1.0)
    with pytest.raises(LimitViolation, match="6 elements"):
        lim.check_movej([0, 0, 0], 0.5, 1.0)


def test_workspace_box_checks_the_whole_joint_path():
    lim = SafetyLimits(workspace_min=[-1.0, -1.0, 0.0], workspace_max=[1.0, 1.0, 0.8])
    # The arm stretched forward, then backward: both ends are inside the box, but the
    # joint-space path between them swings the arm up through z = 0.8.
    start = np.array([0.0, -0.2, 0.0, -1.3708, -1.5708, 0.0])
    end = np.array([0.0, -2.9416, 0.0, 1.3708, -1.5708, 0.0])
    lim.check_movej(start, 0.5, 1.0)
    lim.check_movej(end, 0.5, 1.0)  # target alone passes
    with pytest.raises(LimitViolation, match="at sample .* leaves the workspace box"):
        lim.check_movej(end, 0.5, 1.0, q_start=start)


def test_movel_target_and_flange_in_box():
    lim = SafetyLimits(workspace_min=[-0.9, -0.9, 0.1], workspace_max=[0.9, 0.9, 1.2])
    down = [0.0, np.pi, 0.0]  # tool z pointing down
    t_flange = lim.check_movel([0.4, 0.0, 0.3, *down], 0.1, 0.5)
    np.testing.assert_allclose(t_flange[:3, 3], [0.4, 0.0, 0.3 + lim.tcp_offset[2]], atol=1e-9)
    with pytest.raises(LimitViolation, match="TCP target"):
        lim.check_movel([0.4, 0.0, 0.05, *down], 0.1, 0.5)
    # TCP inside, but with the tool pointing up the flange ends below the box.
    with pytest.raises(LimitViolation, match="flange target"):
        lim.check_movel([0.4, 0.0, 0.2, 0.0, 0.0, 0.0], 0.1, 0.5)
    with pytest.raises(LimitViolation, match="speed"):
        lim.check_movel([0.4, 0.0, 0.3, *down], 1.0, 0.5)


def test_tcp_offset_checks():
    with pytest.raises(LimitViolation, match="exceeds"):
        SafetyLimits(tcp_offset=[0, 0, 0.5, 0, 0, 0])
    with pytest.raises(LimitViolation, match="finite"):
        SafetyLimits().check_tcp_offset([0, 0, np.inf, 0, 0, 0])
    lim = SafetyLimits()
    tcp = matrix_to_pose_vector(forward_kinematics(HOME) @ pose_vector_to_matrix(lim.tcp_offset))
    assert lim.tcp_mismatch(HOME, tcp) < 1e-9
    flange = matrix_to_pose_vector(forward_kinematics(HOME))
    assert lim.tcp_mismatch(HOME, flange) == pytest.approx(np.linalg.norm(lim.tcp_offset[:3]))
