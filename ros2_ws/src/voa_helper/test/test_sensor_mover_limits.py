"""Movers take a searched view (issue #23: index -1 and the pose) and refuse one outside their
limits with a clear error before anything moves: the laser area (NoMover, the simulated mover,
the manual mover's prompt and RViz marker) and the camera arm through its joints or IK (the
real driver against the simulated UR controller)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from voa_core.sensor_configs import DEFAULT_CAMERA_OFFSET
from voa_core.stable_poses import rotation_z
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_core.view_limits import ArmViewLimits, Disc, LidarArea, ViewLimitError
from voa_helper.sensor_movers import (
    CameraArmMover,
    ManualMover,
    NoMover,
    SimulatedMover,
    check_view,
)

AREA = LidarArea(
    polygon=[[0.0, -0.5], [1.0, -0.5], [1.0, 0.5], [0.0, 0.5]],
    height=0.03,
    keep_out_discs=[Disc(np.array([0.5, 0.0]), 0.15)],
    footprint_radius=0.02,
)


def _laser(x: float, y: float, z: float = 0.03, yaw: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    t[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    t[:3, 3] = (x, y, z)
    return t


@pytest.mark.parametrize(
    "pose,limit",
    [
        (_laser(1.2, 0.0), "reachable_area"),
        (_laser(0.99, 0.0), "reachable_area"),  # inside, but the footprint crosses the edge
        (_laser(0.6, 0.05), "keep_out"),
        (_laser(0.2, 0.2, z=0.10), "beam_height"),
    ],
)
def test_a_searched_laser_pose_outside_the_area_is_refused(pose: np.ndarray, limit: str) -> None:
    mover = NoMover()
    mover.limits = AREA
    res = mover.move_to(-1, pose, 1.0)
    assert not res.success and res.message.startswith(f"refused: {limit}: ")
    assert mover.current_pose is None  # nothing moved
    ok = mover.move_to(-1, _laser(0.2, 0.3, yaw=1.0), 1.0)
    assert ok.success and np.allclose(mover.current_pose, _laser(0.2, 0.3, yaw=1.0))


def test_without_limits_a_searched_pose_is_refused_and_configurations_pass() -> None:
    mover = NoMover()
    res = mover.move_to(-1, _laser(0.2, 0.3), 1.0)
    assert not res.success and "refused: no_limits" in res.message
    # the artifact's configurations are not checked again
    assert mover.move_to(2, _laser(5.0, 5.0), 1.0).success


class _Future:
    def __init__(self, result: Any) -> None:
        self._result = result

    def add_done_callback(self, fn: Any) -> None:
        fn(self)

    def result(self) -> Any:
        return self._result

    def cancel(self) -> None:
        pass


class _Node:
    """The helper node's surface the movers use; the PlaceSensor client records requests."""

    def __init__(self) -> None:
        self.requests: list[Any] = []
        self.published: list[Any] = []
        self.lines: list[str] = []

    # SimulatedMover
    def create_client(self, srv_type: Any, service: str) -> Any:
        node = self

        class Client:
            def wait_for_service(self, timeout_sec: float) -> bool:
                return True

            def call_async(self, req: Any) -> _Future:
                node.requests.append(req)
                res = srv_type.Response()
                res.success = True
                res.reached.pose = req.target.pose
                return _Future(res)

        return Client()

    # ManualMover
    def create_service(self, srv: Any, name: str, cb: Any) -> None:
        pass

    def create_publisher(self, msg_type: Any, topic: str, qos: Any) -> Any:
        node = self

        class Pub:
            def publish(self, msg: Any) -> None:
                node.published.append((topic, msg))

        return Pub()

    def get_clock(self) -> Any:
        from rclpy.clock import Clock, ClockType

        return Clock(clock_type=ClockType.SYSTEM_TIME)

    def get_logger(self) -> Any:
        node = self

        class Log:
            def info(self, text: str) -> None:
                node.lines.append(text)

        return Log()

    def get_fully_qualified_name(self) -> str:
        return "/voa_helper"


def test_the_simulated_mover_sends_a_searched_pose_only_inside_the_area() -> None:
    node = _Node()
    mover = SimulatedMover(node)
    mover.limits = AREA
    res = mover.move_to(-1, _laser(0.5, 0.1), 1.0)
    assert (
        not res.success and "refused: keep_out" in res.message and "keep-out disc 0" in res.message
    )
    assert node.requests == []  # the simulator was never asked
    res = mover.move_to(-1, _laser(0.3, -0.3), 1.0)
    assert res.success and len(node.requests) == 1
    req = node.requests[0]
    assert req.config_index == -1 and req.target.header.frame_id == "world"
    assert req.target.pose.position.x == pytest.approx(0.3)
    assert np.allclose(mover.current_pose, _laser(0.3, -0.3))


def test_the_manual_mover_prompts_with_the_searched_pose_and_a_marker() -> None:
    node = _Node()
    mover = ManualMover(node)
    mover.limits = AREA
    refused = mover.move_to(-1, _laser(1.5, 0.0), 1.0)
    assert not refused.success and "refused: reachable_area" in refused.message
    assert node.lines == [] and node.published == []  # no prompt for a refused pose
    res = mover.move_to(-1, _laser(0.25, 0.35), 0.05)  # nobody confirms
    assert not res.success and "did not confirm" in res.message
    assert "the searched view" in node.lines[0] and "x 0.250 m, y 0.350 m" in node.lines[0]
    topic, arr = node.published[0]
    assert topic == "voa/sensor_goal_marker"
    arrow, text = arr.markers
    assert arrow.header.frame_id == "world" and arrow.pose.position.y == pytest.approx(0.35)
    assert "searched view" in text.text


# -- the camera arm ---------------------------------------------------------------------------
HOME = np.array(UR5E_HOME_Q)


def _arm_limits() -> ArmViewLimits:
    base = rotation_z(np.pi / 2)
    base[:3, 3] = [0.5, -0.45, 0.0]
    return ArmViewLimits(base_pose=base, camera_offset=DEFAULT_CAMERA_OFFSET)


@pytest.fixture
def helper_arm():
    from voa_drivers.ur.motion import URController
    from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

    with SimulatedURController(
        KinematicArmBackend(HOME),
        script_port=0,
        rtde_port=0,
        dashboard_port=0,
        realtime_factor=8.0,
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


def test_the_camera_arm_reaches_a_searched_pose_by_joints_or_ik_and_refuses_outside(
    helper_arm,
) -> None:
    ctl, drv = helper_arm
    lim = _arm_limits()
    q_view = HOME + np.array([0.2, 0.1, -0.15, 0.1, 0.05, 0.2])
    assert lim.feasible(q_view[None])[0]
    pose = lim.camera_poses(q_view)
    mover = CameraArmMover(np.stack([HOME]), drv, limits=lim)
    # the search's joints, checked against the pose they must give
    wrong = mover.move_to(-1, pose, 30.0, joints=HOME)
    assert not wrong.success and wrong.message.startswith("refused: ik_consistency: ")
    assert np.allclose(ctl.state().actual_q, HOME, atol=1e-6)  # nothing moved
    res = mover.move_to(-1, pose, 30.0, joints=q_view)
    assert res.success, res.message
    assert np.allclose(ctl.state().actual_q, q_view, atol=2e-3)
    # no joints: IK from the arm's current joints, the same branch
    back = lim.camera_poses(HOME)
    res = mover.move_to(-1, back, 30.0)
    assert res.success, res.message
    assert np.allclose(lim.camera_poses(ctl.state().actual_q), back, atol=2e-3)
    # a camera pose below the table: refused by the limits before the driver sees it
    low = back.copy()
    low[2, 3] = -0.05
    q_before = ctl.state().actual_q.copy()
    refused = mover.move_to(-1, low, 30.0)
    assert not refused.success and refused.message.startswith("refused: ")
    assert np.allclose(ctl.state().actual_q, q_before, atol=1e-6)
    with pytest.raises(ViewLimitError) as exc:
        check_view(lim, low, None, HOME)
    assert exc.value.limit in ("ik", "table_clearance", "workspace_box")
