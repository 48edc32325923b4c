"""ROS 2 node ``depth_camera``: validated REP 118 depth in metres plus matching intrinsics.

Mode ``topic`` (default): subscribes to an upstream depth image (16UC1 millimetres or 32FC1
metres) and its CameraInfo, and republishes 32FC1 metres (NaN = invalid, REP 118; an upstream
0 mm, NaN or negative pixel is invalid) with a CameraInfo whose
intrinsics match the (optionally downsampled) image; the header (stamp, frame) is the upstream
image's. Frames with a wrong encoding, an inconsistent size / step, no CameraInfo yet, or a
CameraInfo for another size are dropped, counted per reason (:attr:`DepthCameraNode.rejections`)
and logged at most once per ``reject_log_period`` seconds.

Mode ``realsense``: reads a RealSense directly through ``pyrealsense2``; if the package or a
device is missing the node logs an error and the process exits with status 1. If the reader
thread dies later (the device is lost, any error) the node logs it and exits with status 2
(:class:`voa_ros_common.reader_thread.ReaderThread`), for a launch ``respawn`` to restart it.

Diagnostics: ``/diagnostics`` every second, status ``"depth_camera: depth"`` (hardware id: the
input topic or ``realsense:<serial>``): frames published, rejections by reason, the age of the
last frame; OK while frames flow, WARN without a frame for ``stale_after`` s (or none yet) or
with rejections in the last period, ERROR when the RealSense reader died.
"""

from __future__ import annotations

import collections
import sys
import threading
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from voa_core import names
from voa_core.depth_image import (
    CameraIntrinsics,
    DepthImageError,
    DepthRejectReason,
    DownsampleMethod,
    check_intrinsics_match,
    downsample_depth,
    scale_intrinsics,
)
from voa_drivers.errors import DriverOperationError, VoaDriverError
from voa_drivers.realsense import RealSenseDepthSource
from voa_ros_common.conversions import (
    camera_info_msg_from_intrinsics,
    depth_from_image_msg,
    depth_to_image_msg,
    intrinsics_from_camera_info_msg,
    time_msg_from_seconds,
)
from voa_ros_common.diagnostics import DiagnosticsPublisher, Level, Status
from voa_ros_common.node_runner import run_node
from voa_ros_common.parameters import ParameterSpec, above, at_least, declare_parameters
from voa_ros_common.qos import QOS_SENSOR
from voa_ros_common.reader_thread import ReaderThread

REALSENSE_READ_TIMEOUT_S = 1.0  # one frame wait in RealSense mode
JOIN_TIMEOUT_S = 3.0  # wait for the RealSense reader thread at shutdown
MODES = ("topic", "realsense")

#: The depth camera node's parameters (docs/parameters.md is generated from this table).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("mode", str, "topic", description="source", choices=MODES),
    ParameterSpec(
        "input_image_topic",
        str,
        names.DEPTH_CAMERA_INPUT_IMAGE_TOPIC,
        description="topic mode: upstream REP 118 depth Image",
    ),
    ParameterSpec(
        "input_camera_info_topic",
        str,
        names.DEPTH_CAMERA_INPUT_INFO_TOPIC,
        description="topic mode: upstream CameraInfo",
    ),
    ParameterSpec(
        "output_image_topic", str, names.DEPTH_IMAGE_TOPIC, description="32FC1 depth (m) output"
    ),
    ParameterSpec(
        "output_camera_info_topic", str, names.CAMERA_INFO_TOPIC, description="CameraInfo output"
    ),
    ParameterSpec("downsample", int, 1, "pixels", at_least(1), "block size, 1 = off"),
    ParameterSpec(
        "downsample_method",
        str,
        DownsampleMethod.MIN_VALID.value,
        description="block reduction (voa_core.depth_image.DownsampleMethod)",
        choices=tuple(m.value for m in DownsampleMethod),
    ),
    ParameterSpec("frame_id", str, "", description="output frame; '' keeps the upstream one"),
    ParameterSpec(
        "reject_log_period", float, 5.0, "s", at_least(0.0), "minimum time between rejection logs"
    ),
    ParameterSpec("realsense_width", int, 1280, "pixels", at_least(1), "RealSense depth width"),
    ParameterSpec("realsense_height", int, 720, "pixels", at_least(1), "RealSense depth height"),
    ParameterSpec("realsense_fps", int, 30, "Hz", at_least(1), "RealSense frame rate"),
    ParameterSpec("realsense_serial", str, "", description="RealSense serial number, '' = first"),
    ParameterSpec(
        "stale_after", float, 2.0, "s", above(0.0), "diagnostics WARN without a frame this long"
    ),
)


class DepthCameraNode(Node):
    """Validates and republishes a depth stream (or reads a RealSense) as 32FC1 metres."""

    def __init__(self, **node_kwargs: Any) -> None:
        """Create the node; ``node_kwargs`` go to :class:`rclpy.node.Node` (e.g. overrides)."""
        super().__init__(names.DEPTH_CAMERA_NODE, **node_kwargs)
        v = declare_parameters(self, PARAMETERS)
        self.mode = v["mode"]
        in_image, in_info = v["input_image_topic"], v["input_camera_info_topic"]
        out_image, out_info = v["output_image_topic"], v["output_camera_info_topic"]
        self.downsample = v["downsample"]
        self.method = DownsampleMethod(v["downsample_method"])
        self.frame_id = v["frame_id"]
        self.reject_log_period = v["reject_log_period"]
        rs_width, rs_height = v["realsense_width"], v["realsense_height"]
        rs_fps, rs_serial = v["realsense_fps"], v["realsense_serial"]
        self.stale_after = v["stale_after"]
        self.rejections: collections.Counter[str] = collections.Counter()
        self.published = 0
        self._last_frame_t: float | None = None  # monotonic [s]
        self._rejections_reported = 0
        self._info_msg: CameraInfo | None = None
        self._info_intr: CameraIntrinsics | None = None
        self._lock = threading.Lock()
        self.image_pub = self.create_publisher(Image, out_image, QOS_SENSOR)
        self.info_pub = self.create_publisher(CameraInfo, out_info, QOS_SENSOR)
        self._source: RealSenseDepthSource | None = None
        self._reader: ReaderThread | None = None
        if self.mode == "topic":
            self.create_subscription(CameraInfo, in_info, self._on_info, QOS_SENSOR)
            self.create_subscription(Image, in_image, self._on_image, QOS_SENSOR)
            self.get_logger().info(
                f"depth_camera: '{in_image}' + '{in_info}' -> '{self.image_pub.topic_name}' + "
                f"'{self.info_pub.topic_name}' (downsample {self.downsample}, {self.method.value})"
            )
        else:
            self._source = RealSenseDepthSource(
                rs_width, rs_height, rs_fps, serial_number=rs_serial or None
            )
            if not self.frame_id:
                self.frame_id = names.DEPTH_OPTICAL_FRAME
            # A reader that dies (device lost, any error) ends the process with code 2.
            self._reader = ReaderThread(self, "RealSense reader", self._run_realsense)
            self._reader.start()
            self.get_logger().info(f"depth_camera: RealSense {rs_width}x{rs_height}@{rs_fps}")
        hardware = in_image if self.mode == "topic" else f"realsense:{rs_serial or 'first'}"
        self.diagnostics = DiagnosticsPublisher(self)
        self.diagnostics.add("depth", hardware, self.diagnostic_status)

    # --- topic mode ---------------------------------------------------------------------------
    def _on_info(self, msg: CameraInfo) -> None:
        try:
            intr = intrinsics_from_camera_info_msg(msg)
        except DepthImageError as exc:
            self._reject(exc)
            return
        with self._lock:
            self._info_msg, self._info_intr = msg, intr

    def _on_image(self, msg: Image) -> None:
        with self._lock:
            info_msg, intr = self._info_msg, self._info_intr
        try:
            if intr is None or info_msg is None:
                raise DepthImageError(
                    DepthRejectReason.NO_CAMERA_INFO, "no valid CameraInfo received yet"
                )
            check_intrinsics_match(intr, msg.width, msg.height)
            depth = depth_from_image_msg(msg)
        except DepthImageError as exc:
            self._reject(exc)
            return
        header = Header(stamp=msg.header.stamp, frame_id=self.frame_id or msg.header.frame_id)
        self._publish(depth, intr, header, info_msg)

    # --- RealSense mode -----------------------------------------------------------------------
    def _run_realsense(self, stop: threading.Event) -> None:
        """Reader loop until ``stop``; any error (``DriverOperationError``: the device was
        lost) ends it and with it the node (see :class:`ReaderThread`)."""
        assert self._source is not None
        while not stop.is_set():
            try:
                frame = self._source.read(timeout=REALSENSE_READ_TIMEOUT_S)
            except DriverOperationError:
                if stop.is_set():
                    return  # closed by destroy_node
                raise
            if frame is None:
                continue
            header = Header(stamp=time_msg_from_seconds(frame.stamp), frame_id=self.frame_id)
            try:
                self._publish(frame.depth, frame.intrinsics, header, None)
            except Exception:
                if stop.is_set() or not self.context.ok():
                    return
                raise

    # --- shared -------------------------------------------------------------------------------
    def _publish(
        self,
        depth: NDArray[np.float32],
        intr: CameraIntrinsics,
        header: Header,
        info: CameraInfo | None,
    ) -> None:
        """Downsample if configured, then publish the image and its CameraInfo (same header)."""
        if self.downsample > 1:
            try:
                depth = downsample_depth(depth, self.downsample, self.method)
                intr = scale_intrinsics(intr, self.downsample)
            except DepthImageError as exc:
                self._reject(exc)
                return
        self.image_pub.publish(depth_to_image_msg(depth, header))
        self.info_pub.publish(camera_info_msg_from_intrinsics(intr, header, info))
        self.published += 1
        self._last_frame_t = time.monotonic()

    def diagnostic_status(self) -> Status:
        """The depth stream's health for ``/diagnostics`` (see the module docstring)."""
        age = None if self._last_frame_t is None else time.monotonic() - self._last_frame_t
        rejected = sum(self.rejections.values())
        new_rejections, self._rejections_reported = rejected - self._rejections_reported, rejected
        values: dict[str, object] = {
            "mode": self.mode,
            "published": self.published,
            "seconds_since_last_frame": "never" if age is None else age,
            "rejected": rejected,
        }
        values.update({f"rejected_{r.value}": self.rejections[r.value] for r in DepthRejectReason})
        if self._reader is not None and self._reader.failure is not None:
            return Status(Level.ERROR, f"reader thread died: {self._reader.failure!r}", values)
        problems = []
        if age is None or age > self.stale_after:
            problems.append("no frame yet" if age is None else f"no frame for {age:.1f} s")
        if new_rejections:
            problems.append(f"{new_rejections} input frames rejected")
        if problems:
            return Status(Level.WARN, "; ".join(problems), values)
        return Status(Level.OK, "publishing", values)

    def _reject(self, exc: DepthImageError) -> None:
        self.rejections[exc.reason.value] += 1
        self.get_logger().warning(  # ``warn`` is the deprecated alias in Jazzy
            f"dropped depth input ({exc}); rejections so far: {dict(self.rejections)}",
            throttle_duration_sec=self.reject_log_period,
        )

    def destroy_node(self) -> None:
        """Stop the RealSense reader (if any) and destroy the node."""
        if self._reader is not None:
            self._reader.stop(JOIN_TIMEOUT_S)
        if self._source is not None:
            self._source.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``depth_camera``; returns the process exit code (1 on a device error)."""
    return run_node(
        DepthCameraNode,
        args=args,
        startup_errors=(VoaDriverError, ValueError),
        logger_name=names.DEPTH_CAMERA_NODE,
    )


if __name__ == "__main__":
    sys.exit(main())
