"""The depth_camera node in-process with rclpy: validation, republishing, rejection counters.

Runs only inside the private network namespace (``make pytest`` / scripts/netns_run.sh).
"""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from voa_helper.depth_camera_node import DepthCameraNode
from voa_ros_common.conversions import depth_to_image_msg
from voa_ros_common.qos import QOS_SENSOR

pytestmark = pytest.mark.ros

TIMEOUT_OUTPUT_S = 10.0  # output image + camera info after publishing the input
K = [500.0, 0.0, 31.5, 0.0, 510.0, 23.5, 0.0, 0.0, 1.0]


@pytest.fixture
def context() -> Iterator[rclpy.Context]:
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _info(width: int = 64, height: int = 48) -> CameraInfo:
    msg = CameraInfo(width=width, height=height, distortion_model="plumb_bob")
    msg.header.frame_id = "cam_optical"
    msg.k = np.array(K)
    msg.d = [0.1, -0.05, 0.0, 0.0, 0.0]
    msg.p = np.array([500.0, 0, 31.5, 0, 0, 510.0, 23.5, 0, 0, 0, 1, 0])
    msg.r = np.eye(3).reshape(-1)
    return msg


def _mm_image(mm: np.ndarray, stamp_sec: int = 42) -> Image:
    msg = Image(height=mm.shape[0], width=mm.shape[1], encoding="16UC1", is_bigendian=0)
    msg.header.stamp.sec = stamp_sec
    msg.header.frame_id = "cam_optical"
    msg.step = 2 * mm.shape[1]
    msg.data = mm.astype("<u2").tobytes()
    return msg


def _spin_until(executor, pred: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + TIMEOUT_OUTPUT_S
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        executor.spin_once(timeout_sec=0.05)


def test_validates_downsamples_and_counts_rejections(context) -> None:
    node = DepthCameraNode(
        context=context,
        parameter_overrides=[
            Parameter("input_image_topic", value="up/depth"),
            Parameter("input_camera_info_topic", value="up/info"),
            Parameter("output_image_topic", value="out/depth"),
            Parameter("output_camera_info_topic", value="out/info"),
            Parameter("downsample", value=2),
        ],
    )
    probe = rclpy.create_node("probe", context=context)
    img_pub = probe.create_publisher(Image, "up/depth", QOS_SENSOR)
    info_pub = probe.create_publisher(CameraInfo, "up/info", QOS_SENSOR)
    images: list[Image] = []
    infos: list[CameraInfo] = []
    probe.create_subscription(Image, "out/depth", images.append, QOS_SENSOR)
    probe.create_subscription(CameraInfo, "out/info", infos.append, QOS_SENSOR)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    mm = np.random.default_rng(5).integers(300, 1500, (48, 64)).astype(np.uint16)
    mm[:2, :2] = 0
    try:
        _spin_until(executor, lambda: node.count_subscribers("out/depth") > 0, "probe match")
        _spin_until(executor, lambda: img_pub.get_subscription_count() > 0, "node match")
        # no CameraInfo yet -> rejected
        _spin_until(
            executor,
            lambda: (img_pub.publish(_mm_image(mm)), node.rejections["no_camera_info"])[1] > 0,
            "the no_camera_info rejection",
        )
        _spin_until(
            executor,
            lambda: (info_pub.publish(_info()), node._info_intr is not None)[1],
            "the CameraInfo to arrive",
        )
        bad = _mm_image(mm)
        bad.encoding = "rgb8"
        small = _mm_image(mm[:24, :32])
        _spin_until(
            executor,
            lambda: (img_pub.publish(bad), node.rejections["encoding"])[1] > 0,
            "the encoding rejection",
        )
        _spin_until(
            executor,
            lambda: (img_pub.publish(small), node.rejections["camera_info_mismatch"])[1] > 0,
            "the size mismatch rejection",
        )
        _spin_until(
            executor,
            lambda: (img_pub.publish(_mm_image(mm)), len(images) > 0 and len(infos) > 0)[1],
            "the republished depth and camera info",
        )
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
    out = images[-1]
    assert (out.encoding, out.width, out.height, out.step) == ("32FC1", 32, 24, 128)
    assert out.header.stamp.sec == 42 and out.header.frame_id == "cam_optical"
    depth = np.frombuffer(bytes(out.data), dtype=np.float32).reshape(24, 32)
    blocks = (mm * 1e-3).reshape(24, 2, 32, 2).transpose(0, 2, 1, 3).reshape(24, 32, 4)
    expect = np.where(blocks > 0, blocks, np.inf).min(axis=2)
    # REP 118: an invalid output pixel (0 mm upstream) is NaN in 32FC1.
    expect[np.isinf(expect)] = np.nan
    np.testing.assert_allclose(depth, expect, rtol=1e-6)
    assert np.isnan(depth[0, 0])
    info = infos[-1]
    assert (info.width, info.height) == (32, 24)
    np.testing.assert_allclose(info.k, [250.0, 0, 15.5, 0, 255.0, 11.5, 0, 0, 1])
    assert list(info.d) == pytest.approx([0.1, -0.05, 0.0, 0.0, 0.0])
    assert node.published >= 1


def test_32fc1_passthrough_header_frame_override(context) -> None:
    node = DepthCameraNode(
        context=context,
        parameter_overrides=[
            Parameter("input_image_topic", value="up2/depth"),
            Parameter("input_camera_info_topic", value="up2/info"),
            Parameter("output_image_topic", value="out2/depth"),
            Parameter("frame_id", value="override_frame"),
        ],
    )
    probe = rclpy.create_node("probe2", context=context)
    img_pub = probe.create_publisher(Image, "up2/depth", QOS_SENSOR)
    info_pub = probe.create_publisher(CameraInfo, "up2/info", QOS_SENSOR)
    images: list[Image] = []
    probe.create_subscription(Image, "out2/depth", images.append, QOS_SENSOR)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    m = np.full((48, 64), 0.75, np.float32)
    m[3, 4] = np.nan
    src = depth_to_image_msg(m, Header(frame_id="cam_optical"))
    try:
        _spin_until(
            executor,
            lambda: (info_pub.publish(_info()), node._info_intr is not None)[1],
            "the CameraInfo to arrive",
        )
        _spin_until(
            executor,
            lambda: (img_pub.publish(src), len(images) > 0)[1],
            "the republished depth",
        )
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
    out = images[-1]
    assert out.header.frame_id == "override_frame"
    depth = np.frombuffer(bytes(out.data), dtype=np.float32).reshape(48, 64)
    assert np.isnan(depth[3, 4]) and depth[0, 0] == pytest.approx(0.75)


@pytest.mark.skipif(
    importlib.util.find_spec("pyrealsense2") is not None, reason="pyrealsense2 is installed"
)
def _run_depth_camera(*ros_args: str):
    """The console script as a user starts it (its own process: rclpy is initialised once per
    process, and this test process's context may already be in use)."""
    import subprocess
    import sys

    argv = [sys.executable, "-m", "voa_helper.depth_camera_node", "--ros-args", *ros_args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=60)


def test_realsense_mode_without_pyrealsense2_exits_nonzero() -> None:
    run = _run_depth_camera("-p", "mode:=realsense")
    assert run.returncode == 1
    assert "depth_camera cannot start" in run.stdout + run.stderr


def test_bad_mode_exits_nonzero() -> None:
    run = _run_depth_camera("-p", "mode:=bogus")
    assert run.returncode == 1
    assert "depth_camera cannot start" in run.stdout + run.stderr and "bogus" in run.stderr


# RealSense mode with a camera that delivers two frames and is then lost: a stand-in for
# RealSenseDepthSource (no device here), injected into that process only.
_LOST_CAMERA_NODE = """
import sys
import numpy as np
import voa_helper.depth_camera_node as node_module
from voa_core.depth_image import CameraIntrinsics
from voa_drivers.errors import DriverOperationError
from voa_drivers.realsense import DepthFrame


class LostCamera:
    def __init__(self, width, height, fps, serial_number=None):
        self.intr = CameraIntrinsics(width, height, 500.0, 500.0, width / 2, height / 2)
        self.frames = 0

    def read(self, timeout=1.0):
        self.frames += 1
        if self.frames > 2:
            raise DriverOperationError("RealSense: device disconnected")
        depth = np.full((self.intr.height, self.intr.width), 0.5, np.float32)
        return DepthFrame(depth, self.intr, 1.0e9 + self.frames, self.frames)

    def close(self):
        pass


node_module.RealSenseDepthSource = LostCamera
sys.exit(node_module.main())
"""


def test_a_lost_realsense_ends_the_node_with_an_error() -> None:
    import subprocess
    import sys

    argv = [sys.executable, "-c", _LOST_CAMERA_NODE, "--ros-args", "-p", "mode:=realsense"]
    argv += ["-p", "realsense_width:=64", "-p", "realsense_height:=48"]
    try:
        run = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"the node kept running without its camera: {exc.stdout!r}")
    out = run.stdout + run.stderr
    assert run.returncode == 2, out
    assert "RealSense reader died: DriverOperationError('RealSense: device disconnected')" in out
    assert "depth_camera failed" in out, out


def test_diagnostics_report_frames_and_rejections_by_reason(context) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    node = DepthCameraNode(
        context=context,
        parameter_overrides=[
            Parameter("input_image_topic", value="dg/depth"),
            Parameter("input_camera_info_topic", value="dg/info"),
            Parameter("output_image_topic", value="dg/out"),
            Parameter("output_camera_info_topic", value="dg/out_info"),
        ],
    )
    probe = rclpy.create_node("diag_probe", context=context)
    img_pub = probe.create_publisher(Image, "dg/depth", QOS_SENSOR)
    info_pub = probe.create_publisher(CameraInfo, "dg/info", QOS_SENSOR)
    arrays: list[DiagnosticArray] = []
    probe.create_subscription(DiagnosticArray, "/diagnostics", arrays.append, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    mm = np.full((48, 64), 800, np.uint16)

    def ours() -> list[DiagnosticStatus]:
        return [s for a in arrays for s in a.status if s.name == "depth_camera: depth"]

    def seen(level: bytes, message: str) -> bool:
        return any(s.level == level and message in s.message for s in ours())

    try:
        _spin_until(executor, lambda: len(ours()) > 0, "a first depth_camera diagnostic")
        first = ours()[-1]
        _spin_until(executor, lambda: img_pub.get_subscription_count() > 0, "node match")
        _spin_until(
            executor,
            lambda: (info_pub.publish(_info()), node._info_intr is not None)[1],
            "the CameraInfo to arrive",
        )
        bad = _mm_image(mm)
        bad.encoding = "rgb8"
        _spin_until(
            executor,
            lambda: (img_pub.publish(bad), seen(DiagnosticStatus.WARN, "input frames rejected"))[1],
            "a WARN diagnostic for the rejected frames",
        )
        # good frames only: the next full period without a rejection is OK
        _spin_until(
            executor,
            lambda: (img_pub.publish(_mm_image(mm)), seen(DiagnosticStatus.OK, "publishing"))[1],
            "an OK diagnostic while frames flow",
        )
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
    assert first.level == DiagnosticStatus.WARN and first.message == "no frame yet"
    last = ours()[-1]
    values = {kv.key: kv.value for kv in last.values}
    assert last.hardware_id == "dg/depth" and values["mode"] == "topic"
    assert int(values["published"]) >= 1 and int(values["rejected_encoding"]) >= 1
    by_reason = sum(int(v) for k, v in values.items() if k.startswith("rejected_"))
    assert values["rejected"] == str(by_reason) and values["rejected_no_camera_info"] == "0"
    assert float(values["seconds_since_last_frame"]) >= 0.0
