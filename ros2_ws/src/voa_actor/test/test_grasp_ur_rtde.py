"""A grasp through ur_rtde (RTDEControlArm for the arm, our 2FG7 client for the gripper) against
the simulated controller, which runs in a subprocess on the fixed ur_rtde ports of 127.0.0.1
(ur_rtde's constructors hold the GIL: an in-process controller would starve). Skipped when a
port is taken or ur_rtde is not installed.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from voa_actor.grasp_execution import GRASP_STEPS, GraspExecutor, GraspPlan
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_core.ur5e_kinematics import (
    forward_kinematics,
    matrix_to_pose_vector,
    pose_vector_to_matrix,
)
from voa_drivers.errors import LimitViolation
from voa_drivers.twofg7 import TwoFG7Client
from voa_drivers.ur import MotionTimeouts, SafetyLimits
from voa_drivers.ur.rtde_control_arm import RTDEControlArm

pytest.importorskip("rtde_control")
pytestmark = pytest.mark.timeout(120)
HOME = np.array(UR5E_HOME_Q)
PORTS = (30001, 30002, 30003, 30004, 29999)


def _free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _ephemeral() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _plan(width_mm: float = 5.0) -> GraspPlan:
    pre = HOME + np.array([0.2, 0.1, 0.1, -0.1, 0.0, 0.0])
    tcp = pose_vector_to_matrix(SafetyLimits().tcp_offset)
    at_pre = matrix_to_pose_vector(forward_kinematics(pre) @ tcp)
    approach, lift = at_pre.copy(), at_pre.copy()
    approach[2] -= 0.05
    lift[2] += 0.03
    return GraspPlan(pre, approach, lift, HOME, grip_width_mm=width_mm)


@pytest.fixture(scope="module")
def twin():
    if not all(_free(p) for p in PORTS):
        pytest.skip(f"one of {PORTS} on 127.0.0.1 is busy")
    grip_port = _ephemeral()
    proc = subprocess.Popen(
        [sys.executable, "-m", "voa_sim_bridge.ur_controller", "--gripper-port", str(grip_port),
         "--object-width", "0.03", "--realtime-factor", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        line = proc.stdout.readline()
        while line and "simulated UR5e" not in line:
            line = proc.stdout.readline()
        assert line, "the simulated controller did not start"
        yield grip_port
    finally:
        proc.terminate()
        proc.wait(20)
        proc.stdout.close()


def _arm() -> RTDEControlArm:
    return RTDEControlArm(
        "127.0.0.1",
        dashboard_port=29999,
        timeouts=MotionTimeouts(stale=1.0, start=3.0, reconnect=1.5),
        clock_drift=1.0,
    )


def test_a_grasp_through_ur_rtde_succeeds_step_by_step(twin):
    arm = _arm()
    arm.connect()
    gripper = TwoFG7Client("127.0.0.1", twin)
    gripper.connect()
    try:
        arm.movej(HOME, speed=1.0)
        res = GraspExecutor(arm, gripper).execute(_plan())
        assert res.success
        assert list(res.motions) == [s for s in GRASP_STEPS if s not in ("open", "close")]
        assert res.grip_after_close is not None
        assert res.grip_after_close.width_mm == pytest.approx(30)
        moves = [c.split()[0] for c in arm.commands if c.startswith("move")]
        assert moves == ["moveJ", "moveJ", "moveL", "moveL", "moveJ"]
        np.testing.assert_allclose(res.motions["retreat"].final_state.actual_q, HOME, atol=5e-3)
        # the limits are checked before any command, as with the URScript driver
        plan = _plan()
        low = plan.lift_pose.copy()
        low[2] = -0.5
        n = len(arm.commands)
        with pytest.raises(LimitViolation) as info:
            GraspExecutor(arm, gripper).execute(
                GraspPlan(plan.pre_grasp_q, plan.approach_pose, low, plan.retreat_q, 5.0)
            )
        assert info.value.step == "lift" and info.value.commands_sent == 0
        assert len(arm.commands) == n
    finally:
        gripper.close()
        arm.close()


def test_after_a_fault_stop_the_next_motion_uploads_the_program_again(twin):
    arm = _arm()
    arm.connect()
    try:
        arm.movej(HOME, speed=1.0)
        arm.dashboard.stop()  # what the driver sends after a fault: rtde_control ends
        time.sleep(0.3)
        res = arm.movej(HOME + 0.05, speed=1.0)
        np.testing.assert_allclose(res.final_state.actual_q, HOME + 0.05, atol=5e-3)
        assert "reuploadScript" in arm.commands
    finally:
        arm.close()
