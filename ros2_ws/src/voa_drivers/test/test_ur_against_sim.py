"""The UR5e driver against the simulated controller of voa_sim_bridge (the grasp with the 2FG7:
``voa_actor/test/test_grasp_execution.py``).

The simulated controller is written independently from the same protocol facts; these tests
check that the two sides agree on the wire (RTDE handshake and types, script port, dashboard,
XML-RPC) and on the meaning of ``set_tcp`` (the reported ``actual_TCP_pose`` must be the model
TCP of the driver's safety limits).
"""

from __future__ import annotations

import numpy as np
import pytest

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_drivers.ur import MotionTimeouts, SafetyLimits, URController

sim_ur = pytest.importorskip("voa_sim_bridge.ur_controller")
sim_grip = pytest.importorskip("voa_sim_bridge.twofg7_server")

pytestmark = pytest.mark.timeout(60)
HOME = np.array(UR5E_HOME_Q)
LIMITS = SafetyLimits()


@pytest.fixture
def sim():
    ctl = sim_ur.SimulatedURController(
        script_port=0, rtde_port=0, dashboard_port=0, realtime_factor=2.0
    )
    with ctl:
        yield ctl


def _controller(ctl, **kw) -> URController:
    return URController(
        "127.0.0.1",
        rtde_port=ctl.rtde_port,
        script_port=ctl.script_port,
        dashboard_port=ctl.dashboard_port,
        limits=LIMITS,
        timeouts=MotionTimeouts(start=3.0),
        **kw,
    )


def test_movej_movel_and_dashboard_against_the_simulator(sim):
    with _controller(sim) as ur:
        st = ur.state()
        assert st.robot_mode == 7 and st.safety_mode == 1
        res = ur.movej(st.actual_q + 0.1)
        np.testing.assert_allclose(res.final_state.actual_q, st.actual_q + 0.1, atol=5e-3)
        target = res.final_state.actual_tcp_pose.copy()
        target[2] -= 0.03
        res = ur.movel(target)
        np.testing.assert_allclose(res.final_state.actual_tcp_pose[:3], target[:3], atol=2e-3)
        fs = res.final_state
        assert LIMITS.tcp_mismatch(fs.actual_q, fs.actual_tcp_pose) < 1e-3
        assert ur.dashboard is not None
        assert ur.dashboard.robotmode() == "RUNNING"
        assert ur.dashboard.program_state().state == "STOPPED"
