"""One deterministic, fully populated instance of every voa_interfaces message.

Both the publishing process and the test build them from here, so the test can compare
what crossed DDS with what was sent, field by field.
"""

from __future__ import annotations

import math
from typing import Any

from voa_core import names


def _header(stamp_sec: int, frame: str = names.WORLD_FRAME) -> Any:
    from std_msgs.msg import Header

    h = Header()
    h.stamp.sec = stamp_sec
    h.stamp.nanosec = 123456789
    h.frame_id = frame
    return h


def _pose(x: float, y: float, z: float) -> Any:
    from geometry_msgs.msg import Pose

    p = Pose()
    p.position.x, p.position.y, p.position.z = x, y, z
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = 0.0, 0.0, 0.6, 0.8
    return p


def _scan() -> Any:
    import numpy as np
    from sensor_msgs.msg import LaserScan

    def f32(v: float) -> float:
        # LaserScan scalars are float32 on the wire; build them exactly representable.
        return float(np.float32(v))

    s = LaserScan()
    s.header = _header(7, names.LASER_FRAME)
    s.angle_min = 0.0
    s.angle_increment = f32(2 * math.pi / 360)
    s.angle_max = f32(2 * math.pi - s.angle_increment)
    s.time_increment = f32(0.2 / 360)
    s.scan_time = f32(0.2)
    s.range_min = f32(0.12)
    s.range_max = 3.5
    s.ranges = [math.inf if i % 7 == 0 else 0.12 + i * 0.005 for i in range(360)]
    s.intensities = [float(i % 256) for i in range(360)]
    return s


def _depth() -> tuple[Any, Any]:
    import numpy as np
    from sensor_msgs.msg import CameraInfo, Image

    h, w = 6, 8
    depth = (np.arange(h * w, dtype=np.float32).reshape(h, w) * 0.01 + 0.4).astype("<f4")
    depth[0, 0] = 0.0
    img = Image()
    img.header = _header(8, names.DEPTH_OPTICAL_FRAME)
    img.height, img.width = h, w
    img.encoding = "32FC1"
    img.is_bigendian = 0
    img.step = w * 4
    img.data = depth.tobytes()
    info = CameraInfo()
    info.header = img.header
    info.height, info.width = h, w
    info.distortion_model = "plumb_bob"
    info.d = [0.0] * 5
    info.k = [5.0, 0.0, 4.0, 0.0, 5.0, 3.0, 0.0, 0.0, 1.0]
    info.p = [5.0, 0.0, 4.0, 0.0, 0.0, 5.0, 3.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    return img, info


def sample_messages() -> dict[str, Any]:
    """Map of message type name -> populated instance (every field non-default)."""
    from voa_interfaces.msg import (
        Assistance,
        Episode,
        GraspOutcome,
        PoseBelief,
        SensorChoice,
        TruePose,
    )

    ep = Episode()
    ep.header = _header(1)
    ep.episode_id = "mug-0001"
    ep.object_id = "mug"
    ep.drop_point.x, ep.drop_point.y, ep.drop_point.z = 0.45, -0.1, 0.0
    ep.drop_height = 0.25
    ep.seed = 4242

    pb = PoseBelief()
    pb.header = _header(2)
    pb.episode_id = "mug-0001"
    pb.object_id = "mug"
    pb.pose_set_id = "a3f5c0de"
    pb.weights = [0.1, 0.2, 0.3, 0.4]
    pb.source = "prior"

    sc = SensorChoice()
    sc.header = _header(3)
    sc.episode_id = "mug-0001"
    sc.object_id = "mug"
    sc.sensor_type = "lidar"
    sc.update_function = "lidar_exp_norm"
    sc.config_index = 2
    sc.sensor_pose = _pose(0.8, 0.0, 0.05)
    sc.voa = [0.0, 0.05, 0.31, -0.01]
    sc.expected_score_without_help = 0.42
    sc.expected_score_with_help = 0.73
    sc.sensing_cost = 0.01
    sc.assist = True
    sc.decision_time = 0.0042

    img, info = _depth()
    asl = Assistance()
    asl.header = _header(4)
    asl.episode_id = "mug-0001"
    asl.object_id = "mug"
    asl.sensor_type = "lidar"
    asl.config_index = 2
    asl.sensor_pose = _pose(0.8, 0.0, 0.05)
    asl.scan = _scan()
    asl.depth = img
    asl.camera_info = info

    go = GraspOutcome()
    go.header = _header(5)
    go.episode_id = "mug-0001"
    go.object_id = "mug"
    go.grasp_index = 3
    go.expected_score = 0.73
    go.assisted = True
    go.config_index = 2
    go.executed = True
    go.success = False
    go.reason = "no_grip_detected"
    go.belief = [0.0, 0.0, 1.0, 0.0]

    tp = TruePose()
    tp.header = _header(6)
    tp.episode_id = "mug-0001"
    tp.object_id = "mug"
    tp.category = 1
    tp.yaw = -2.5
    tp.x = 0.47
    tp.y = -0.12
    tp.pose = _pose(0.47, -0.12, 0.04)
    tp.nearest_pose_index = 17

    return {
        "Episode": ep,
        "PoseBelief": pb,
        "SensorChoice": sc,
        "Assistance": asl,
        "GraspOutcome": go,
        "TruePose": tp,
    }


def topic_for(type_name: str) -> str:
    return f"/voa_test/{type_name.lower()}"
