"""Direct Intel RealSense depth source (optional ``pyrealsense2``, imported on first use).

The paper authors' depth code used a RealSense pipeline (1280x720 z16 at 30 fps); this class
reads such a camera without a vendor ROS driver. Frames come out in the same convention as
:func:`voa_core.depth_image.depth_to_metres`: ``(h, w) float32`` metres, 0 = invalid,
with intrinsics from the device (never from constants).
"""

from __future__ import annotations

import importlib
import threading
import time
from dataclasses import dataclass
from types import ModuleType, TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from voa_core.depth_image import CameraIntrinsics

from .errors import DriverInitError, DriverOperationError

__all__ = ["DepthFrame", "RealSenseDepthSource", "RealSenseUnavailableError"]

DEFAULT_WIDTH = 1280
DEFAULT_HEIGHT = 720
DEFAULT_FPS = 30


class RealSenseUnavailableError(DriverInitError):
    """pyrealsense2 is not installed, or no RealSense device is connected."""


@dataclass(frozen=True)
class DepthFrame:
    """One depth frame.

    Attributes
    ----------
    depth : numpy.ndarray
        (height, width) float32 depth along the optical axis [m], 0.0 = invalid.
    intrinsics : CameraIntrinsics
        Of this frame's stream.
    stamp : float
        Host time at which the frame was received [s since the Unix epoch] (the device's own
        timestamp may use a hardware clock domain, so it is not used).
    frame_number : int
        Device frame counter.
    """

    depth: NDArray[np.float32]
    intrinsics: CameraIntrinsics
    stamp: float
    frame_number: int


def _import_pyrealsense2() -> ModuleType:
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as exc:
        raise RealSenseUnavailableError(
            "RealSense mode needs the 'pyrealsense2' package (pip install pyrealsense2, or "
            "librealsense's Python bindings); it is not installed"
        ) from exc


class RealSenseDepthSource:
    """Reads z16 depth frames from a RealSense camera.

    Parameters
    ----------
    width, height : int
        Requested depth resolution [pixels].
    fps : int
        Requested frame rate [Hz].
    serial_number : str, optional
        Use this device; default the first one found.
    rs_module : module, optional
        A ``pyrealsense2``-compatible module (tests); default imports ``pyrealsense2``.

    Raises
    ------
    RealSenseUnavailableError
        If pyrealsense2 is missing or no (matching) device is connected.
    DriverInitError
        If the pipeline cannot be started with the requested stream.
    """

    def __init__(
        self,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        fps: int = DEFAULT_FPS,
        *,
        serial_number: str | None = None,
        rs_module: ModuleType | Any | None = None,
    ) -> None:
        if int(width) <= 0 or int(height) <= 0 or int(fps) <= 0:
            raise ValueError(f"width, height and fps must be positive: {width}, {height}, {fps}")
        rs = _import_pyrealsense2() if rs_module is None else rs_module
        self._rs = rs
        self._lock = threading.Lock()
        self._closed = False
        devices = list(rs.context().query_devices())
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        if not devices:
            raise RealSenseUnavailableError("pyrealsense2 found no RealSense device")
        if serial_number is not None and serial_number not in serials:
            raise RealSenseUnavailableError(
                f"no RealSense with serial {serial_number!r}; connected: {serials}"
            )
        self._pipeline = rs.pipeline()
        config = rs.config()
        if serial_number is not None:
            config.enable_device(serial_number)
        config.enable_stream(rs.stream.depth, int(width), int(height), rs.format.z16, int(fps))
        try:
            profile = self._pipeline.start(config)
            self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        except RuntimeError as exc:
            raise DriverInitError(
                f"cannot start RealSense depth stream {width}x{height}@{fps}: {exc}"
            ) from exc
        if not self._depth_scale > 0.0:
            self._pipeline.stop()
            raise DriverInitError(f"device reports depth scale {self._depth_scale}")

    @property
    def depth_scale(self) -> float:
        """Metres per z16 unit reported by the device (typically 0.001)."""
        return self._depth_scale

    def read(self, timeout: float = 1.0) -> DepthFrame | None:
        """Return the next depth frame, or None if none arrived within ``timeout`` [s].

        Raises
        ------
        DriverOperationError
            After ``close()`` or if the device fails.
        """
        if not timeout >= 0.0:
            raise ValueError(f"timeout must be >= 0, got {timeout!r}")
        with self._lock:
            if self._closed:
                raise DriverOperationError("RealSenseDepthSource.read() after close()")
            try:
                ok, frames = self._pipeline.try_wait_for_frames(int(round(timeout * 1000)))
            except RuntimeError as exc:
                raise DriverOperationError(f"RealSense read failed: {exc}") from exc
            stamp = time.time()
            if not ok:
                return None
            frame = frames.get_depth_frame()
            if not frame:
                return None
            raw = np.asanyarray(frame.get_data())
            vintr = frame.profile.as_video_stream_profile().get_intrinsics()
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise DriverOperationError(f"unexpected z16 frame {raw.dtype} {raw.shape}")
        intr = CameraIntrinsics(
            width=int(vintr.width),
            height=int(vintr.height),
            fx=float(vintr.fx),
            fy=float(vintr.fy),
            cx=float(vintr.ppx),
            cy=float(vintr.ppy),
        )
        if (intr.height, intr.width) != raw.shape:
            raise DriverOperationError(f"intrinsics {intr} do not match frame {raw.shape}")
        depth = (raw.astype(np.float32) * np.float32(self._depth_scale)).astype(np.float32)
        return DepthFrame(depth, intr, stamp, int(frame.get_frame_number()))

    def close(self) -> None:
        """Stop the pipeline. Safe to call more than once."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._pipeline.stop()
            except RuntimeError:
                pass

    def __enter__(self) -> RealSenseDepthSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
