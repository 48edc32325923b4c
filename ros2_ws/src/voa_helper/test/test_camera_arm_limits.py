"""The camera arm's TCP default is the camera frame; limits round-trip through parameters."""

from __future__ import annotations

import numpy as np
import pytest

from voa_core.sensor_configs import DEFAULT_CAMERA_OFFSET
from voa_core.ur5e_kinematics import pose_vector_to_matrix
from voa_drivers.ur.safety import PARAMETER_NAMES, SafetyLimits
from voa_helper.sensor_movers import camera_arm_tcp_offset


def test_the_camera_tcp_is_the_camera_frame_in_tool0() -> None:
    tcp = camera_arm_tcp_offset(DEFAULT_CAMERA_OFFSET)
    np.testing.assert_allclose(pose_vector_to_matrix(tcp), DEFAULT_CAMERA_OFFSET, atol=1e-12)
    assert not np.allclose(tcp, SafetyLimits().tcp_offset)  # not the gripper's default
    np.testing.assert_array_equal(camera_arm_tcp_offset(None), np.zeros(6))  # the flange
    with pytest.raises(ValueError, match="4, 4"):
        camera_arm_tcp_offset(np.eye(3))


def test_limits_round_trip_through_plain_parameters() -> None:
    limits = SafetyLimits(
        workspace_min=[-0.5, -0.4, 0.0],
        max_joint_speed=0.7,
        tcp_offset=camera_arm_tcp_offset(DEFAULT_CAMERA_OFFSET),
    )
    params = limits.as_parameters()
    assert set(params) == set(PARAMETER_NAMES)
    assert all(
        isinstance(v, float) or all(isinstance(x, float) for x in v) for v in params.values()
    )
    back = SafetyLimits.from_parameters(params)
    for name in PARAMETER_NAMES:
        np.testing.assert_array_equal(getattr(back, name), getattr(limits, name))
