"""ur_rtde's control interface drives the MuJoCo UR5e (the twin's physics backend).

Same set-up as test_sim_ur_rtde_control.py (fixed ports 30001-30004 and 29999 on 127.0.0.1,
the ur_rtde client in a subprocess), with :class:`MuJoCoArmBackend` behind the controller: the
Menagerie servos track the controller's reference, so the final joints are those of the
commanded target within the backend's settling tolerance.
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import numpy as np
import pytest

try:
    import voa_sim_bridge  # noqa: F401
except ImportError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

pytest.importorskip("rtde_control")
pytest.importorskip("mujoco")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_sim_ur_rtde_control import Client, _ports_free

from voa_core.ur5e_constants import MENAGERIE_UR5E_HOME_Q
from voa_sim_bridge.mujoco_backend import SETTLE_TOL_RAD, MuJoCoArmBackend
from voa_sim_bridge.scene import build_world
from voa_sim_bridge.ur_controller import RuntimeState, SimulatedURController
from voa_sim_bridge.world_config import WorldConfig

pytestmark = pytest.mark.timeout(180)
HOME = np.array(MENAGERIE_UR5E_HOME_Q)


def test_ur_rtde_movej_movel_on_the_mujoco_arm():
    if not _ports_free():
        pytest.skip("a fixed ur_rtde port on 127.0.0.1 is busy")
    world = build_world(WorldConfig(gripper="2fg7", camera=None, lidar=False))
    arm = MuJoCoArmBackend(world, q0=HOME)
    ctl = SimulatedURController(
        arm,
        script_port=30002,
        rtde_port=30004,
        dashboard_port=29999,
        extra_script_ports=(30001, 30003),
    )
    with ctl:
        cl = Client()
        try:
            cl.new("c")
            cl.new("r")
            q_goal = HOME + np.array([0.2, -0.15, 0.1, 0.1, -0.1, 0.3])
            assert cl.call("c", "moveJ", q_goal, 0.8, 1.2) is True
            np.testing.assert_allclose(ctl.state().actual_q, q_goal, atol=2 * SETTLE_TOL_RAD)
            pose = np.array(cl.call("r", "getActualTCPPose"))
            target = pose + np.array([0.0, 0.04, -0.05, 0, 0, 0])
            assert cl.call("c", "moveL", target, 0.1, 0.5) is True
            np.testing.assert_allclose(ctl.state().actual_tcp_pose[:3], target[:3], atol=2e-3)
            assert ctl.program_state() == (RuntimeState.PLAYING, "rtde_control")
            cl.call("c", "stopScript")
        finally:
            cl.close()
    alive = [t.name for t in threading.enumerate() if t.name.startswith("ur-")]
    assert not alive, f"threads left after stop(): {alive}"
