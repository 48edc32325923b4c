"""RealSense source: clear failure without pyrealsense2 / a device; plumbing against a fake."""

from __future__ import annotations

import importlib.util
import types

import numpy as np
import pytest

from voa_drivers.errors import DriverInitError, DriverOperationError
from voa_drivers.realsense import RealSenseDepthSource, RealSenseUnavailableError


@pytest.mark.skipif(
    importlib.util.find_spec("pyrealsense2") is not None, reason="pyrealsense2 is installed"
)
def test_missing_pyrealsense2_raises_clear_init_error() -> None:
    with pytest.raises(RealSenseUnavailableError, match="pyrealsense2") as info:
        RealSenseDepthSource()
    assert isinstance(info.value, DriverInitError)
    assert isinstance(info.value.__cause__, ImportError)


class _FakeRs:
    """The subset of the pyrealsense2 API the source uses, with recorded calls."""

    def __init__(self, devices: list[str], frames: list[np.ndarray | None]) -> None:
        self.devices = devices
        self.frames = frames
        self.calls: list[tuple] = []
        self.stream = types.SimpleNamespace(depth="depth")
        self.format = types.SimpleNamespace(z16="z16")
        self.camera_info = types.SimpleNamespace(serial_number="serial")
        fake = self

        class Device:
            def __init__(self, serial: str) -> None:
                self.serial = serial

            def get_info(self, key: str) -> str:
                assert key == "serial"
                return self.serial

        class Context:
            def query_devices(self):
                return [Device(s) for s in fake.devices]

        class Config:
            def enable_device(self, serial: str) -> None:
                fake.calls.append(("enable_device", serial))

            def enable_stream(self, *args) -> None:
                fake.calls.append(("enable_stream", *args))

        class Frame:
            def __init__(self, data: np.ndarray, n: int) -> None:
                self.data, self.n = data, n
                intr = types.SimpleNamespace(
                    width=data.shape[1],
                    height=data.shape[0],
                    fx=400.0,
                    fy=401.0,
                    ppx=31.5,
                    ppy=23.5,
                )
                vsp = types.SimpleNamespace(get_intrinsics=lambda: intr)
                self.profile = types.SimpleNamespace(as_video_stream_profile=lambda: vsp)

            def __bool__(self) -> bool:
                return True

            def get_data(self) -> np.ndarray:
                return self.data

            def get_frame_number(self) -> int:
                return self.n

        class Pipeline:
            def start(self, config):
                fake.calls.append(("start",))
                sensor = types.SimpleNamespace(get_depth_scale=lambda: 0.00025)
                device = types.SimpleNamespace(first_depth_sensor=lambda: sensor)
                return types.SimpleNamespace(get_device=lambda: device)

            def try_wait_for_frames(self, timeout_ms: int):
                fake.calls.append(("wait", timeout_ms))
                if not fake.frames:
                    return False, None
                data = fake.frames.pop(0)
                return True, types.SimpleNamespace(get_depth_frame=lambda: Frame(data, 7))

            def stop(self) -> None:
                fake.calls.append(("stop",))

        self.context, self.config, self.pipeline = Context, Config, Pipeline


def test_no_device_and_wrong_serial_are_unavailable() -> None:
    with pytest.raises(RealSenseUnavailableError, match="no RealSense device"):
        RealSenseDepthSource(rs_module=_FakeRs([], []))
    with pytest.raises(RealSenseUnavailableError, match="'B'"):
        RealSenseDepthSource(serial_number="B", rs_module=_FakeRs(["A"], []))


def test_frames_are_scaled_to_metres_with_device_intrinsics() -> None:
    z16 = np.array([[0, 4000], [8000, 65535]], dtype=np.uint16)
    rs = _FakeRs(["A"], [z16])
    with RealSenseDepthSource(64, 48, 15, serial_number="A", rs_module=rs) as src:
        assert ("enable_stream", "depth", 64, 48, "z16", 15) in rs.calls
        assert ("enable_device", "A") in rs.calls
        frame = src.read(timeout=0.5)
        assert frame is not None
        assert ("wait", 500) in rs.calls
        np.testing.assert_allclose(frame.depth, z16 * 0.00025, rtol=1e-6)
        assert frame.depth.dtype == np.float32 and frame.depth[0, 0] == 0.0
        assert (frame.intrinsics.fx, frame.intrinsics.cy) == (400.0, 23.5)
        assert frame.frame_number == 7
        assert src.read(timeout=0.01) is None  # timeout
    assert rs.calls.count(("stop",)) == 1
    src.close()
    assert rs.calls.count(("stop",)) == 1
    with pytest.raises(DriverOperationError, match="after close"):
        src.read()
