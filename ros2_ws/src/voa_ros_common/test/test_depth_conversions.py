"""Depth Image / CameraInfo message conversions (messages only, no DDS)."""

from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, Image, RegionOfInterest
from std_msgs.msg import Header

from voa_core.depth_image import DepthImageError, DepthRejectReason, scale_intrinsics
from voa_ros_common.conversions import (
    camera_info_msg_from_intrinsics,
    depth_from_image_msg,
    depth_to_image_msg,
    intrinsics_from_camera_info_msg,
)


def _info() -> CameraInfo:
    msg = CameraInfo(width=1280, height=720, distortion_model="plumb_bob")
    msg.k = np.array([901.41, 0.0, 644.32, 0.0, 901.41, 362.86, 0.0, 0.0, 1.0])
    msg.p = np.array([901.41, 0.0, 644.32, -45.07, 0.0, 901.41, 362.86, 0.0, 0.0, 0.0, 1.0, 0])
    msg.d = [0.01, 0.02, 0.0, 0.0, 0.003]
    msg.r = np.eye(3).reshape(-1)
    return msg


def test_image_roundtrip_32fc1() -> None:
    depth = np.random.default_rng(2).uniform(0.2, 3.0, (5, 7)).astype(np.float32)
    msg = depth_to_image_msg(depth, Header(frame_id="cam"))
    assert (msg.encoding, msg.width, msg.height, msg.step) == ("32FC1", 7, 5, 28)
    np.testing.assert_array_equal(depth_from_image_msg(msg), depth)
    with pytest.raises(ValueError, match="2-d"):
        depth_to_image_msg(np.zeros(3, np.float32), Header())


def test_image_msg_rejections_come_through() -> None:
    msg = Image(width=4, height=2, step=8, encoding="16UC1")
    msg.data = bytes(15)
    with pytest.raises(DepthImageError) as info:
        depth_from_image_msg(msg)
    assert info.value.reason is DepthRejectReason.SIZE


def test_camera_info_roundtrip_with_downsampling() -> None:
    src = _info()
    intr = intrinsics_from_camera_info_msg(src)
    assert (intr.fx, intr.cx, intr.cy) == (901.41, 644.32, 362.86)
    small = scale_intrinsics(intr, 4)
    out = camera_info_msg_from_intrinsics(small, Header(frame_id="cam"), src)
    assert (out.width, out.height) == (320, 180)
    assert out.header.frame_id == "cam"
    assert intrinsics_from_camera_info_msg(out) == small
    p = np.asarray(out.p).reshape(3, 4)
    np.testing.assert_allclose(p[:, :3], small.k_matrix())
    assert p[0, 3] == pytest.approx(-45.07 / 4)
    assert list(out.d) == pytest.approx(list(src.d))
    assert out.distortion_model == "plumb_bob"
    bare = camera_info_msg_from_intrinsics(small, Header(), None)
    assert list(bare.d) == [0.0] * 5


def test_camera_info_msg_rejections() -> None:
    msg = _info()
    msg.k = np.zeros(9)
    with pytest.raises(DepthImageError, match="uncalibrated"):
        intrinsics_from_camera_info_msg(msg)
    msg = _info()
    msg.roi = RegionOfInterest(x_offset=10, y_offset=0, width=100, height=100)
    with pytest.raises(DepthImageError, match="ROI"):
        intrinsics_from_camera_info_msg(msg)
    msg = _info()
    msg.binning_x = msg.binning_y = 2
    assert intrinsics_from_camera_info_msg(msg).width == 640
