"""2FG7 XML-RPC client against the simulated Compute Box (voa_sim_bridge) on loopback."""

from __future__ import annotations

import socket

import pytest

from voa_drivers.errors import ConnectionFailed, DriverTimeout, GripperError, LimitViolation
from voa_drivers.twofg7 import TwoFG7Client
from voa_drivers.ur import urscript
from voa_sim_bridge.twofg7_server import SimulatedTwoFG7
from voa_sim_bridge.ur_controller import KinematicGripperBackend

pytestmark = pytest.mark.timeout(30)


def _device(object_width_mm: float | None = 30.0) -> SimulatedTwoFG7:
    """A simulated 2FG7 (open, 39 mm) with an object of that width between its fingers."""
    width = None if object_width_mm is None else object_width_mm / 1000.0
    return SimulatedTwoFG7(KinematicGripperBackend(object_width=width), port=0)


def _calls(dev: SimulatedTwoFG7) -> list[tuple]:
    """Received XML-RPC calls as ``(method, *args)``."""
    return [(name, *args) for name, args in list(dev.calls)]


def test_grip_on_object_succeeds_and_empty_close_fails():
    with _device(object_width_mm=30.0) as dev, TwoFG7Client("127.0.0.1", dev.port) as g:
        assert g.model is not None and g.model.source == "device"
        assert (g.model.min_width_mm, g.model.max_width_mm) == (1.0, 39.0)
        res = g.grip(10.0, 40, 50)
        assert res is not None and res.success and res.grip_detected
        assert res.width_mm == pytest.approx(30.0)
        assert ("twofg_grip_external", 0, 10.0, 40, 50) in _calls(dev)
        assert g.release() == pytest.approx(39.0)
        dev.gripper.object_width = None
        res = g.grip(1.0, 20, 100)
        assert res is not None and not res.success and not res.grip_detected
        assert res.width_mm == pytest.approx(1.0)


def test_detected_grip_at_closed_width_is_not_success():
    with _device(object_width_mm=1.5) as dev, TwoFG7Client("127.0.0.1", dev.port) as g:
        res = g.grip(1.0, 40, 50)
        assert res is not None and res.grip_detected and not res.success  # 1.5 <= 1.0 + 1.0


@pytest.mark.parametrize(
    ("width", "force", "speed", "match"),
    [
        (0.5, 40, 50, "width"),
        (40.0, 40, 50, "width"),
        (30.0, 19, 50, "force"),
        (30.0, 141, 50, "force"),
        (30.0, 40, 9, "speed"),
        (30.0, 40, 101, "speed"),
        (float("nan"), 40, 50, "finite"),
        (30.0, True, 50, "finite"),
    ],
)
def test_values_validated_against_the_model(width, force, speed, match):
    with _device() as dev, TwoFG7Client("127.0.0.1", dev.port) as g:
        with pytest.raises(LimitViolation, match=match):
            g.grip(width, force, speed)
        with pytest.raises(LimitViolation, match=match):
            g.urscript_calls(width, force, speed)
        assert not [c for c in _calls(dev) if c[0] == "twofg_grip_external"]


def test_fallback_range_when_device_does_not_report():
    with _device() as dev:
        dev.fail_calls("twofg_get_min_external_width", "twofg_get_max_external_width")
        with TwoFG7Client("127.0.0.1", dev.port, fallback_width_range_mm=(2.0, 60.0)) as g:
            assert g.model is not None and g.model.source == "fallback"
            with pytest.raises(LimitViolation, match="width"):
                g.grip(65.0)


def test_not_connected_busy_timeout_and_unreachable():
    with _device() as dev:
        dev.set_device_connected(False)
        with pytest.raises(GripperError, match="no 2FG device"):
            TwoFG7Client("127.0.0.1", dev.port).connect()
    with _device() as dev, TwoFG7Client("127.0.0.1", dev.port) as g:
        dev.jam_busy()
        with pytest.raises(DriverTimeout, match="still busy after 0.3 s"):
            g.grip(20.0, timeout=0.3)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ConnectionFailed, match="unreachable"):
        TwoFG7Client("127.0.0.1", port, timeout=0.5).connect()
    with pytest.raises(ValueError):
        TwoFG7Client("127.0.0.1", tool_index=3)


def test_urscript_calls_embed_validated_values():
    with _device() as dev:
        with TwoFG7Client("127.0.0.1", dev.port, script_host="192.168.1.1") as g:
            prog = urscript.URScriptProgram("voa_grip")
            prog.extend(g.urscript_calls(25.0, 60, 40))
            lines = prog.build().splitlines()
        assert lines[1] == f'  twofg = rpc_factory("xmlrpc", "http://192.168.1.1:{dev.port}")'
        assert lines[2] == "  twofg.twofg_grip_external(0, 25.00000000, 60, 40)"
        assert lines[4] == "  while twofg.twofg_get_busy(0):"
        with TwoFG7Client("127.0.0.1", dev.port, script_host="cb.local") as g:
            with pytest.raises(ValueError, match="IPv4"):
                g.urscript_calls(25.0)
