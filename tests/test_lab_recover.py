"""``voa lab recover`` and the device rows of ``voa lab check`` against the simulated UR5e and
2FG7 in this process (127.0.0.1, free ports; no ROS): #26 finding 7 (a wrong address shows up
in the pre-flight, not as a failed first grasp; the protective-stop recovery releases the
object, lifts and goes home, each step confirmed)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
import yaml

from voa_bringup import lab_operator
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_sim_bridge.twofg7_server import SimulatedTwoFG7
from voa_sim_bridge.ur_controller import (
    KinematicArmBackend,
    KinematicGripperBackend,
    SimulatedURController,
)

pytestmark = pytest.mark.timeout(120)
HOME = np.array(UR5E_HOME_Q)
LAB_YAML = Path(__file__).resolve().parents[1] / "ros2_ws/src/voa_bringup/config/lab.yaml"


def _session(tmp_path: Path, ports: dict[str, int]) -> dict:
    extra = tmp_path / "ports.yaml"
    extra.write_text(
        yaml.safe_dump({"/**/voa_actor": {"ros__parameters": {**ports, "rtde_clock_drift": 1.0}}})
    )
    return {
        "robot_ip": "127.0.0.1",
        "gripper_ip": "127.0.0.1",
        "parameter_files": [str(LAB_YAML), str(extra)],
    }


def test_check_fails_every_device_row_on_a_wrong_address(tmp_path: Path) -> None:
    # Ports nobody listens on: the refused connections are FAIL rows, never a traceback.
    session = _session(
        tmp_path, {"dashboard_port": 9, "rtde_port": 9, "script_port": 9, "gripper_port": 9}
    )
    rows, width = lab_operator._device_rows(session)
    names = {r.name: r for r in rows}
    assert not names["UR dashboard"].ok and not names["UR RTDE"].ok and not names["2FG7"].ok
    assert width is None
    assert "127.0.0.1" in names["UR dashboard"].detail


def test_check_passes_the_devices_of_a_running_cell(tmp_path: Path) -> None:
    sim = SimulatedURController(
        KinematicArmBackend(HOME), script_port=0, rtde_port=0, dashboard_port=0
    ).start()
    grip = SimulatedTwoFG7(KinematicGripperBackend(), port=0).start()
    try:
        ports = {"dashboard_port": sim.dashboard_port, "rtde_port": sim.rtde_port,
                 "script_port": sim.script_port, "gripper_port": grip.port}  # fmt: skip
        rows, width = lab_operator._device_rows(_session(tmp_path, ports))
    finally:
        grip.stop()
        sim.stop()
    assert all(r.ok for r in rows), lab_operator.format_table(rows)
    assert width == (1.0, 39.0)


def test_recover_after_a_protective_stop(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(lab_operator, "UNLOCK_DELAY_S", 0.6)
    start = HOME + np.array([0.3, 0.2, -0.2, 0.0, 0.0, 0.0])
    sim = SimulatedURController(
        KinematicArmBackend(start),
        script_port=0,
        rtde_port=0,
        dashboard_port=0,
        realtime_factor=4.0,
        unlock_delay=0.5,
    )
    grip = SimulatedTwoFG7(KinematicGripperBackend(object_width=0.02), port=0, drive_backend=False)
    sim.add_stepper(grip.step)
    sim.start()
    grip.start()
    try:
        ports = {"dashboard_port": sim.dashboard_port, "rtde_port": sim.rtde_port,
                 "script_port": sim.script_port, "gripper_port": grip.port}  # fmt: skip
        session = _session(tmp_path, ports)
        sim.trigger_protective_stop("collision in the test")
        args = argparse.Namespace(yes=True, lift=0.05)
        rc = lab_operator._recover(args, tmp_path, session)
        out = capsys.readouterr().out
        assert rc == 0, out
        assert "safety PROTECTIVE_STOP" in out
        for step in ("unlock", "open the gripper", "lift the tool 5 cm", "move home"):
            assert step in out, out
        opened = [a for n, a in list(grip.calls) if n == "twofg_grip_external"]
        assert opened and opened[0][1] == pytest.approx(39.0)  # opened to the maximum width
        assert np.allclose(sim.arm.joint_positions(), HOME, atol=0.01)  # home at the end
    finally:
        grip.stop()
        sim.stop()


def test_recover_asks_before_each_step(tmp_path: Path, monkeypatch, capsys) -> None:
    """Answering no to the first step stops the recovery: nothing is sent."""
    sim = SimulatedURController(
        KinematicArmBackend(HOME), script_port=0, rtde_port=0, dashboard_port=0, unlock_delay=0.1
    ).start()
    try:
        session = _session(tmp_path, {"dashboard_port": sim.dashboard_port})
        sim.trigger_protective_stop("test")
        monkeypatch.setattr("builtins.input", lambda *_: "n")
        rc = lab_operator._recover(argparse.Namespace(yes=False, lift=0.05), tmp_path, session)
        assert rc == 1 and sim.programs_received == []
    finally:
        sim.stop()


def test_recover_after_an_emergency_stop(tmp_path: Path, capsys) -> None:
    """Pressed: it says to release the button and sends nothing. Released (safety NORMAL, the
    arm powered off): it powers on, releases the brakes, and goes on to release, lift, home."""
    sim = SimulatedURController(
        KinematicArmBackend(HOME), script_port=0, rtde_port=0, dashboard_port=0,
        realtime_factor=4.0,
    )  # fmt: skip
    grip = SimulatedTwoFG7(KinematicGripperBackend(), port=0, drive_backend=False)
    sim.add_stepper(grip.step)
    sim.start()
    grip.start()
    try:
        ports = {"dashboard_port": sim.dashboard_port, "rtde_port": sim.rtde_port,
                 "script_port": sim.script_port, "gripper_port": grip.port}  # fmt: skip
        session = _session(tmp_path, ports)
        sim.emergency_stop("robot")
        args = argparse.Namespace(yes=True, lift=0.05)
        assert lab_operator._recover(args, tmp_path, session) == 1
        assert "release the emergency stop button" in capsys.readouterr().out
        assert sim.programs_received == []
        sim.release_emergency_stop()
        rc = lab_operator._recover(args, tmp_path, session)
        out = capsys.readouterr().out
        assert rc == 0, out
        assert "power on and release the brakes" in out and "recovered" in out
    finally:
        grip.stop()
        sim.stop()
