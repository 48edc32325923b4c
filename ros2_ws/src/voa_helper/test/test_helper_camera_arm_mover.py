"""The camera-arm sensor mover drives the helper UR5e (simulated controller, real driver)."""

from __future__ import annotations

import numpy as np
import pytest

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_drivers.ur.motion import URController
from voa_helper.sensor_movers import CameraArmMover
from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

HOME = np.array(UR5E_HOME_Q)


@pytest.fixture
def helper_arm():
    with SimulatedURController(
        KinematicArmBackend(HOME),
        script_port=0,
        rtde_port=0,
        dashboard_port=0,
        realtime_factor=4.0,
    ) as ctl:
        drv = URController(
            "127.0.0.1",
            script_port=ctl.script_port,
            rtde_port=ctl.rtde_port,
            dashboard_port=ctl.dashboard_port,
            joint_speed=1.0,
        )
        drv.connect()
        try:
            yield ctl, drv
        finally:
            drv.close()


def test_moves_to_the_configuration_joints(helper_arm) -> None:
    ctl, drv = helper_arm
    configs = np.stack([HOME, HOME + np.array([0.3, 0.1, -0.2, 0.1, 0.0, 0.4])])
    mover = CameraArmMover(configs, drv)
    result = mover.move_to(1, np.eye(4), timeout=30.0)
    assert result.success, result.message
    assert np.allclose(ctl.state().actual_q, configs[1], atol=2e-3)


def test_refuses_unknown_configurations_and_reports_driver_faults(helper_arm) -> None:
    ctl, drv = helper_arm
    mover = CameraArmMover(np.stack([HOME]), drv)
    assert not mover.move_to(3, np.eye(4), timeout=5.0).success
    # A protective stop before the motion: the driver refuses, the mover reports it.
    ctl.trigger_protective_stop("test")
    q_before = ctl.state().actual_q.copy()
    result = mover.move_to(0, np.eye(4), timeout=5.0)
    assert not result.success and "camera arm" in result.message
    assert np.allclose(ctl.state().actual_q, q_before)
    with pytest.raises(ValueError):
        CameraArmMover(np.zeros((2, 5)), drv)
