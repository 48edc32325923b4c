"""The simulated sensors' ROS messages, encoded by the lab drivers' own conversions.

The stand-ins (``sim_world``, ``predicted_sensor``) publish exactly what the LDS-01 driver and
the depth camera node publish, because they go through the same encoders
(:mod:`voa_ros_common.conversions`): REP 117 LaserScans in the LDS-01 driver's angle convention,
REP 118 32FC1 depth with its CameraInfo.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from voa_core.depth_image import CameraIntrinsics
from voa_core.laser_scan import LaserScanData
from voa_core.names import LASER_FRAME
from voa_ros_common.conversions import (
    camera_info_msg_from_intrinsics,
    depth_to_image_msg,
    laser_scan_to_msg,
)

__all__ = ["depth_messages", "scan_message"]


def scan_message(
    ranges: ArrayLike,
    *,
    angle_min: float,
    range_min: float,
    range_max: float,
    scan_time: float,
    stamp: float,
    frame_id: str = LASER_FRAME,
    angle_increment: float | None = None,
) -> Any:
    """``sensor_msgs/LaserScan`` of one revolution.

    Parameters
    ----------
    ranges : (n,) float
        m, REP 117 (+inf no return, -inf too close), beam i at ``angle_min + i * increment``.
    scan_time : float
        s per revolution (the time increment is ``scan_time / n``).
    stamp : float
        s since the epoch of the first beam.
    angle_increment : float, optional
        rad; a full revolution over ``n`` beams by default.
    """
    r = np.asarray(ranges, dtype=np.float32)
    n = r.shape[0]
    inc = 2.0 * np.pi / n if angle_increment is None else float(angle_increment)
    data = LaserScanData(
        angle_min=float(angle_min),
        angle_max=float(angle_min + (n - 1) * inc),
        angle_increment=inc,
        time_increment=scan_time / n,
        scan_time=scan_time,
        range_min=float(range_min),
        range_max=float(range_max),
        ranges=r,
        intensities=np.zeros(n, dtype=np.float32),
        stamp=stamp,
        rpm=60.0 / scan_time,
        packets_received=0,
    )
    return laser_scan_to_msg(data, frame_id)


def depth_messages(
    depth: ArrayLike,
    intrinsics: Any,
    header: Any,
) -> tuple[Any, Any]:
    """``(Image 32FC1, CameraInfo)`` of a (h, w) depth image in m (0 = invalid).

    The message carries NaN where ``depth`` is invalid (REP 118, :func:`depth_to_image_msg`).

    ``intrinsics`` is any object with ``fx, fy, cx, cy`` in pixels of this image.
    """
    d = np.asarray(depth, dtype=np.float32)
    intr = CameraIntrinsics(
        width=int(d.shape[1]),
        height=int(d.shape[0]),
        fx=float(intrinsics.fx),
        fy=float(intrinsics.fy),
        cx=float(intrinsics.cx),
        cy=float(intrinsics.cy),
    )
    return depth_to_image_msg(d, header), camera_info_msg_from_intrinsics(intr, header)
