"""ROS message <-> numpy / plain-data conversions shared by the VOA nodes.

Stamps (``builtin_interfaces/Time``), poses (``geometry_msgs/Pose`` <-> (4, 4) transforms),
laser scans (:class:`voa_core.laser_scan.LaserScanData`), depth images and CameraInfo (decoding
and intrinsics are :mod:`voa_core.depth_image`'s; this module only maps message fields). Every
function is vectorised (bytes / array copies, no per-element loops).
"""

from __future__ import annotations

import array
import math
import sys

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose
from numpy.typing import NDArray
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker

from voa_core.depth_image import (
    CameraIntrinsics,
    depth_to_metres,
    intrinsics_from_camera_info,
    to_rep118_32fc1,
)
from voa_core.laser_scan import LaserScanData
from voa_core.transforms import matrix_to_position_quaternion, position_quaternion_to_matrix

__all__ = [
    "camera_info_msg_from_intrinsics",
    "depth_from_image_msg",
    "depth_to_image_msg",
    "intrinsics_from_camera_info_msg",
    "laser_scan_from_msg",
    "laser_scan_to_msg",
    "matrix_to_pose_msg",
    "mesh_marker",
    "pose_msg_to_matrix",
    "time_msg_from_seconds",
    "time_msg_to_seconds",
]

NSEC_PER_SEC = 1_000_000_000


def time_msg_from_seconds(t: float) -> Time:
    """``builtin_interfaces/Time`` for ``t`` seconds since the epoch (t >= 0, rounded to 1 ns)."""
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"stamp must be finite and >= 0, got {t!r}")
    ns = round(t * NSEC_PER_SEC)
    return Time(sec=ns // NSEC_PER_SEC, nanosec=ns % NSEC_PER_SEC)


def time_msg_to_seconds(stamp: Time) -> float:
    """Seconds since the epoch of a ``builtin_interfaces/Time``."""
    return stamp.sec + stamp.nanosec * 1e-9


def matrix_to_pose_msg(t: NDArray[np.float64]) -> Pose:
    """(4, 4) homogeneous transform (m) -> ``geometry_msgs/Pose`` (unit quaternion x, y, z, w)."""
    p, q = matrix_to_position_quaternion(t)
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in p)
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (
        float(v) for v in q
    )
    return msg


def pose_msg_to_matrix(msg: Pose) -> NDArray[np.float64]:
    """``geometry_msgs/Pose`` -> (4, 4) transform (m).

    Raises
    ------
    ValueError
        A non-finite or zero quaternion.
    """
    p, o = msg.position, msg.orientation
    return position_quaternion_to_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])


def mesh_marker(
    ns: str,
    marker_id: int,
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    pose: NDArray[np.float64],
    rgba: tuple[float, float, float, float],
    frame_id: str,
    stamp: Time,
) -> Marker:
    """A ``TRIANGLE_LIST`` marker of a triangle mesh at ``pose`` (RViz draws it without files).

    Parameters
    ----------
    vertices : ndarray, shape (V, 3)
        Mesh vertices in the object frame (m).
    faces : ndarray, shape (F, 3)
        Vertex indices of each triangle.
    pose : ndarray, shape (4, 4)
        Object -> ``frame_id`` transform (m).
    rgba : tuple of 4 floats in [0, 1]
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"mesh must be (V, 3) vertices and (F, 3) faces, got {v.shape}, {f.shape}")
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    m.ns = ns
    m.id = int(marker_id)
    m.type = Marker.TRIANGLE_LIST
    m.action = Marker.ADD
    m.pose = matrix_to_pose_msg(pose)
    m.scale.x = m.scale.y = m.scale.z = 1.0
    tri = v[f].reshape(-1, 3)
    m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in tri]
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    return m


def _f32_array(values: NDArray[np.floating]) -> array.array:
    out = array.array("f")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float32).tobytes())
    return out


def laser_scan_to_msg(scan: LaserScanData, frame_id: str) -> LaserScan:
    """Build a ``sensor_msgs/LaserScan`` (stamp = the scan's first-beam time).

    Parameters
    ----------
    scan : LaserScanData
        ranges / intensities (n,) float32 with REP 117 sentinels kept as is.
    frame_id : str
        The lidar's TF frame.
    """
    msg = LaserScan()
    msg.header = Header(stamp=time_msg_from_seconds(scan.stamp), frame_id=frame_id)
    msg.angle_min = float(scan.angle_min)
    msg.angle_max = float(scan.angle_max)
    msg.angle_increment = float(scan.angle_increment)
    msg.time_increment = float(scan.time_increment)
    msg.scan_time = float(scan.scan_time)
    msg.range_min = float(scan.range_min)
    msg.range_max = float(scan.range_max)
    msg.ranges = _f32_array(scan.ranges)
    msg.intensities = _f32_array(scan.intensities)
    return msg


def laser_scan_from_msg(msg: LaserScan) -> LaserScanData:
    """Inverse of :func:`laser_scan_to_msg` (rpm from scan_time; packets_received unknown = 0).

    Raises
    ------
    ValueError
        If ``angle_min``, ``angle_max`` or ``angle_increment`` is not finite (no beam direction
        can be computed from it).
    """
    for name in ("angle_min", "angle_max", "angle_increment"):
        if not math.isfinite(getattr(msg, name)):
            raise ValueError(f"LaserScan {name} is {getattr(msg, name)}, not a finite angle")
    ranges = np.frombuffer(memoryview(msg.ranges), dtype=np.float32).copy()
    inten = np.frombuffer(memoryview(msg.intensities), dtype=np.float32).copy()
    return LaserScanData(
        angle_min=msg.angle_min,
        angle_max=msg.angle_max,
        angle_increment=msg.angle_increment,
        time_increment=msg.time_increment,
        scan_time=msg.scan_time,
        range_min=msg.range_min,
        range_max=msg.range_max,
        ranges=ranges,
        intensities=inten,
        stamp=time_msg_to_seconds(msg.header.stamp),
        rpm=60.0 / msg.scan_time if msg.scan_time > 0 else 0.0,
        packets_received=0,
    )


def depth_from_image_msg(msg: Image) -> NDArray[np.float32]:
    """Validate a REP 118 depth ``sensor_msgs/Image``; (h, w) float32 metres, 0 = invalid.

    Raises
    ------
    DepthImageError
        See :func:`voa_core.depth_image.depth_to_metres`.
    """
    return depth_to_metres(
        msg.encoding, msg.width, msg.height, msg.step, msg.is_bigendian, memoryview(msg.data)
    )


def depth_to_image_msg(depth: NDArray[np.float32], header: Header) -> Image:
    """Encode (h, w) metres as a REP 118 32FC1 ``sensor_msgs/Image`` in host byte order.

    Invalid pixels (0, NaN, +-inf, negative in ``depth``) are NaN in the message (REP 118);
    :func:`depth_from_image_msg` decodes them back to 0.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ValueError(f"depth must be 2-d, got shape {d.shape}")
    d = np.ascontiguousarray(to_rep118_32fc1(d))
    msg = Image()
    msg.header = header
    msg.height, msg.width = int(d.shape[0]), int(d.shape[1])
    msg.encoding = "32FC1"
    msg.is_bigendian = int(sys.byteorder == "big")
    msg.step = 4 * msg.width
    msg.data = d.tobytes()
    return msg


def intrinsics_from_camera_info_msg(msg: CameraInfo) -> CameraIntrinsics:
    """Intrinsics of the image a ``sensor_msgs/CameraInfo`` describes (binning applied).

    Raises
    ------
    DepthImageError
        (CAMERA_INFO) for an uncalibrated or unsupported CameraInfo.
    """
    return intrinsics_from_camera_info(
        msg.width,
        msg.height,
        np.asarray(msg.k, dtype=np.float64),
        binning_x=msg.binning_x,
        binning_y=msg.binning_y,
        roi_width=msg.roi.width,
        roi_height=msg.roi.height,
        roi_x_offset=msg.roi.x_offset,
        roi_y_offset=msg.roi.y_offset,
    )


def camera_info_msg_from_intrinsics(
    intr: CameraIntrinsics, header: Header, source: CameraInfo | None = None
) -> CameraInfo:
    """CameraInfo for an image with intrinsics ``intr`` (e.g. after downsampling).

    Distortion (model and D, which act on normalised coordinates) and R are copied from
    ``source`` when given; K and the 3x3 part of P are set from ``intr`` (P's Tx, Ty are scaled
    with fx, fy); binning and ROI are cleared because ``intr`` already describes the published
    image.
    """
    msg = CameraInfo()
    msg.header = header
    msg.width, msg.height = intr.width, intr.height
    msg.k = intr.k_matrix().reshape(-1)
    p = np.zeros((3, 4))
    p[:, :3] = intr.k_matrix()
    if source is not None:
        msg.distortion_model = source.distortion_model
        msg.d = array.array("d", source.d)
        msg.r = np.asarray(source.r, dtype=np.float64)
        src_p = np.asarray(source.p, dtype=np.float64).reshape(3, 4)
        src_k = np.asarray(source.k, dtype=np.float64).reshape(3, 3)
        if src_k[0, 0] > 0 and src_k[1, 1] > 0:
            p[0, 3] = src_p[0, 3] * intr.fx / src_k[0, 0]
            p[1, 3] = src_p[1, 3] * intr.fy / src_k[1, 1]
    else:
        msg.distortion_model = "plumb_bob"
        msg.d = array.array("d", [0.0] * 5)
        msg.r = np.eye(3).reshape(-1)
    msg.p = p.reshape(-1)
    return msg
