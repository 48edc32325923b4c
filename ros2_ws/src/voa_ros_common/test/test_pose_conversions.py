"""geometry_msgs/Pose <-> (4, 4) transforms (messages only, no DDS)."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import Pose

from voa_core.transforms import yaw_matrix
from voa_ros_common.conversions import matrix_to_pose_msg, pose_msg_to_matrix


def test_pose_roundtrip() -> None:
    tilt = np.eye(4)
    tilt[1:3, 1:3] = [[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]]  # 0.7 rad about x
    t = yaw_matrix(0.12, -0.05, 0.2, 0.3) @ tilt
    msg = matrix_to_pose_msg(t)
    assert isinstance(msg, Pose)
    assert (msg.position.x, msg.position.y, msg.position.z) == pytest.approx((0.12, -0.05, 0.2))
    q = (msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    np.testing.assert_allclose(pose_msg_to_matrix(msg), t, atol=1e-12)


def test_a_zero_quaternion_is_rejected() -> None:
    msg = Pose()
    msg.orientation.w = 0.0
    with pytest.raises(ValueError):
        pose_msg_to_matrix(msg)
