"""geometry_msgs <-> (4, 4) numpy transforms, shared by the VOA nodes."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from voa_core.transforms import matrix_to_position_quaternion, position_quaternion_to_matrix

__all__ = ["matrix_to_pose_msg", "pose_msg_to_matrix"]


def matrix_to_pose_msg(t: NDArray[np.float64]) -> Any:
    """(4, 4) world transform -> ``geometry_msgs/Pose``."""
    from geometry_msgs.msg import Pose

    p, q = matrix_to_position_quaternion(t)
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in p)
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (
        float(v) for v in q
    )
    return msg


def pose_msg_to_matrix(msg: Any) -> NDArray[np.float64]:
    """``geometry_msgs/Pose`` -> (4, 4); ``ValueError`` on a non-finite or zero quaternion."""
    p, o = msg.position, msg.orientation
    return position_quaternion_to_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
