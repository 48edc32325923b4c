"""A gripper that may still hold the object opens only over the drop area (#22 part 2, item 3):
before, an episode opened the gripper at once, wherever the arm was, and a still-held object
fell there. Against the simulated UR5e and 2FG7 on loopback."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from voa_actor.actor_node import ActorNode
from voa_actor.grasp_execution import DROP_STEP, GraspExecutor, GraspPlan, GraspResult
from voa_actor.grasp_planning import GraspGeometry, plan_drop
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_core.ur5e_kinematics import (
    forward_kinematics,
    matrix_to_pose_vector,
    pose_vector_to_matrix,
)
from voa_drivers.errors import RobotNotReady
from voa_drivers.twofg7 import TwoFG7Client
from voa_drivers.ur import MotionTimeouts, SafetyLimits, URController
from voa_sim_bridge.twofg7_server import SimulatedTwoFG7
from voa_sim_bridge.ur_controller import (
    KinematicArmBackend,
    KinematicGripperBackend,
    SimulatedURController,
)

pytestmark = pytest.mark.timeout(60)
HOME = np.array(UR5E_HOME_Q)
TCP = pose_vector_to_matrix(SafetyLimits().tcp_offset)
#: World = base here; the drop point 0.5 m out along -x, 0.25 m from the home TCP.
GEOMETRY = GraspGeometry(base_in_world=np.eye(4), tcp_offset=SafetyLimits().tcp_offset, home_q=HOME)
DROP_XY = (-0.45, 0.10)
AREA, DROP_Q = plan_drop(DROP_XY, 0.30, 0.10, GEOMETRY)


def _plan(**kw) -> GraspPlan:
    pre = HOME + np.array([0.2, 0.1, 0.1, -0.1, 0.0, 0.0])
    at_pre = matrix_to_pose_vector(forward_kinematics(pre) @ TCP)
    approach, lift = at_pre.copy(), at_pre.copy()
    approach[2] -= 0.05
    lift[2] += 0.03
    return GraspPlan(pre, approach, lift, HOME, grip_width_mm=5.0, **kw)


def _cell(start_q: np.ndarray = HOME):
    sim = SimulatedURController(
        KinematicArmBackend(start_q), script_port=0, rtde_port=0, dashboard_port=0, dt=0.008,
        realtime_factor=8.0,
    )  # fmt: skip
    grip = SimulatedTwoFG7(KinematicGripperBackend(object_width=0.03), port=0)
    return sim, grip


class _Rig:
    def __init__(self, start_q: np.ndarray = HOME) -> None:
        self.sim, self.grip = _cell(start_q)

    def __enter__(self) -> _Rig:
        self.sim.start()
        self.grip.start()
        self.arm = URController(
            "127.0.0.1", rtde_port=self.sim.rtde_port, script_port=self.sim.script_port,
            dashboard_port=self.sim.dashboard_port, clock_drift=1.0,
            timeouts=MotionTimeouts(stale=1.0, start=1.5, reconnect=1.5),
        )  # fmt: skip
        self.arm.connect()
        self.gripper = TwoFG7Client("127.0.0.1", self.grip.port)
        self.gripper.connect()
        # Where the TCP was each time the gripper was told to open (base frame, m).
        self.tcp_at_open: list[np.ndarray] = []
        release = self.gripper.release

        def watched_release(*a, **k):
            self.tcp_at_open.append(self.sim.state().actual_tcp_pose[:3].copy())
            return release(*a, **k)

        self.gripper.release = watched_release  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: object) -> None:
        self.gripper.close()
        self.arm.close()
        self.grip.stop()
        self.sim.stop()

    def hold_the_object(self) -> None:
        assert self.gripper.grip(5.0, 40, 50).success  # closed on the 30 mm object


def _over(p: np.ndarray) -> bool:
    return bool(np.hypot(*(p[:2] - AREA[:2])) <= AREA[2])


def test_the_drop_pose_is_over_the_drop_point():
    t = forward_kinematics(DROP_Q) @ TCP
    np.testing.assert_allclose(t[:2, 3], DROP_XY, atol=1e-6)
    assert t[2, 3] == pytest.approx(0.30) and t[2, 2] == pytest.approx(-1.0)  # tool down
    np.testing.assert_allclose(AREA, [*DROP_XY, 0.10])
    assert not _over((forward_kinematics(HOME) @ TCP)[:3, 3])  # home is outside the area


def test_a_held_object_is_let_go_only_over_the_drop_area():
    with _Rig() as rig:
        rig.hold_the_object()
        res = GraspExecutor(rig.arm, rig.gripper).execute(_plan(drop_area=AREA, drop_q=DROP_Q))
        assert res.steps_completed[:3] == (DROP_STEP, "open", "pre_grasp")
        assert len(rig.tcp_at_open) == 1 and _over(rig.tcp_at_open[0])
        assert len(rig.sim.programs_received) == 5  # drop, pre-grasp, approach, lift, retreat


def test_the_caller_s_record_counts_when_the_gripper_reports_no_grip():
    with _Rig() as rig:
        res = GraspExecutor(rig.arm, rig.gripper).execute(
            _plan(drop_area=AREA, drop_q=DROP_Q), may_hold=True
        )
        assert res.steps_completed[:2] == (DROP_STEP, "open") and _over(rig.tcp_at_open[0])


def test_over_the_drop_area_already_it_opens_at_once():
    with _Rig(start_q=DROP_Q) as rig:
        rig.hold_the_object()
        res = GraspExecutor(rig.arm, rig.gripper).execute(_plan(drop_area=AREA, drop_q=DROP_Q))
        assert res.steps_completed[:2] == ("open", "pre_grasp")
        assert _over(rig.tcp_at_open[0]) and len(rig.sim.programs_received) == 4


def test_a_held_object_without_a_drop_area_is_not_let_go():
    with _Rig() as rig:
        rig.hold_the_object()
        with pytest.raises(RobotNotReady, match="may still hold the object") as info:
            GraspExecutor(rig.arm, rig.gripper).execute(_plan())
        assert info.value.step == "open" and info.value.commands_sent == 0
        assert rig.tcp_at_open == [] and rig.sim.programs_received == []
        assert rig.gripper.status().grip_detected  # still holding it


def test_an_empty_gripper_opens_where_the_arm_is():
    with _Rig() as rig:
        res = GraspExecutor(rig.arm, rig.gripper).execute(_plan(drop_area=AREA, drop_q=DROP_Q))
        assert res.steps_completed[:2] == ("open", "pre_grasp")  # no detour
        assert len(rig.sim.programs_received) == 4


class _Executor:
    """Records what the actor passes; the grasp closes (and so may hold) every time."""

    def __init__(self) -> None:
        self.calls: list[tuple[GraspPlan, bool]] = []

    def execute(self, plan: GraspPlan, may_hold: bool = False) -> GraspResult:
        self.calls.append((plan, may_hold))
        return GraspResult(False, None, None, {}, ("open", "pre_grasp", "approach", "close"), 4)


def test_the_actor_passes_its_record_and_the_episode_s_drop_area():
    pre = HOME + np.array([0.2, 0.1, 0.1, -0.1, 0.0, 0.0])
    grasp = forward_kinematics(pre) @ TCP
    grasp[2, 3] -= 0.10  # the grasp 0.1 m below the pre-grasp along the tool's z (down)
    ex = _Executor()
    log = SimpleNamespace(warning=lambda m: None, info=lambda m: None)
    node = SimpleNamespace(
        model=SimpleNamespace(grasps=SimpleNamespace(poses=[grasp], widths=[0.03])),
        geometry=GEOMETRY, _executor=ex, _ensure_connected=lambda: None, _may_hold=False,
        drop_area_radius=0.10, drop_release_height=0.30, get_logger=lambda: log,
    )  # fmt: skip
    ep = SimpleNamespace(episode_id="e", drop_point=SimpleNamespace(x=DROP_XY[0], y=DROP_XY[1]))
    ActorNode._attempt(node, ep, 0)
    ActorNode._attempt(node, ep, 0)
    (first, held_1), (second, held_2) = ex.calls
    assert (held_1, held_2) == (False, True)  # the first grasp closed: the second may hold
    np.testing.assert_allclose(second.drop_area, AREA)
    np.testing.assert_allclose(second.drop_q, DROP_Q)
