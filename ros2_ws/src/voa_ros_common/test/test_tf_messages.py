"""voa_ros_common.tf's message builders (no ROS nodes): transforms, arm bases, joint states."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from voa_core import names
from voa_core.transforms import position_quaternion_to_matrix, yaw_matrix
from voa_ros_common.tf import (
    ACTOR_PREFIX,
    CAMERA_ARM_PREFIX,
    UR_JOINT_NAMES,
    arm_base_transforms,
    joint_state_msg,
    placement_matrix,
    transform_msg,
)


def _matrix(t) -> np.ndarray:
    tr, r = t.transform.translation, t.transform.rotation
    return position_quaternion_to_matrix([tr.x, tr.y, tr.z], [r.x, r.y, r.z, r.w])


def test_transform_msg_round_trips_the_matrix() -> None:
    m = yaw_matrix(0.3, -0.2, 0.5, 1.1)
    m[:3, :3] = m[:3, :3] @ yaw_matrix(0, 0, 0, 0.4)[:3, :3].T
    t = transform_msg("world", "laser", m, Time(sec=3, nanosec=7))
    assert (t.header.frame_id, t.child_frame_id) == ("world", "laser")
    assert (t.header.stamp.sec, t.header.stamp.nanosec) == (3, 7)
    np.testing.assert_allclose(_matrix(t), m, atol=1e-12)


@pytest.mark.parametrize(
    ("parent", "child"), [("world", "world"), ("", "laser"), ("/world", "laser")]
)
def test_transform_msg_refuses_bad_frames(parent: str, child: str) -> None:
    with pytest.raises(ValueError, match="frame"):
        transform_msg(parent, child, np.eye(4), Time())


def test_transform_msg_refuses_a_non_finite_matrix() -> None:
    m = np.eye(4)
    m[0, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        transform_msg("world", "laser", m, Time())


def test_arm_base_frames_compose_to_the_placement() -> None:
    base = placement_matrix(0.0, -0.45, 0.0, math.pi / 2)
    np.testing.assert_allclose(base, yaw_matrix(0.0, -0.45, 0.0, math.pi / 2), atol=1e-12)
    for prefix, frame in (
        (ACTOR_PREFIX, names.ACTOR_BASE_FRAME),
        (CAMERA_ARM_PREFIX, names.CAMERA_ARM_BASE_FRAME),
    ):
        world_link, link_base = arm_base_transforms(base, prefix, Time())
        assert (world_link.header.frame_id, world_link.child_frame_id) == ("world", frame)
        assert (link_base.header.frame_id, link_base.child_frame_id) == (frame, f"{prefix}base")
        np.testing.assert_allclose(_matrix(world_link) @ _matrix(link_base), base, atol=1e-12)
        # ur_description: base is base_link turned by pi about z.
        np.testing.assert_allclose(_matrix(link_base), np.diag([-1.0, -1, 1, 1]), atol=1e-12)


def test_joint_state_names_and_positions() -> None:
    q = [0.1, -1.5, 1.4, -1.2, -1.6, 0.2]
    msg = joint_state_msg(q, CAMERA_ARM_PREFIX, Time(sec=1))
    assert list(msg.name) == [f"camera_arm_{n}" for n in UR_JOINT_NAMES]
    assert UR_JOINT_NAMES[0] == "shoulder_pan_joint" and UR_JOINT_NAMES[-1] == "wrist_3_joint"
    assert list(msg.position) == q
    assert list(joint_state_msg(q, ACTOR_PREFIX, Time()).name) == list(UR_JOINT_NAMES)
    with pytest.raises(ValueError, match="six"):
        joint_state_msg(q[:5], "", Time())
    with pytest.raises(ValueError, match="six"):
        joint_state_msg([*q[:5], math.nan], "", Time())
