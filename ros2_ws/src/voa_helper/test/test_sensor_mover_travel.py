"""The movers report where the sensor is; the simulated one takes distance / speed to get there
(issue #15). No DDS: the simulator's PlaceSensor client is a stand-in."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import pytest

from voa_helper.sensor_movers import NoMover, SimulatedMover


class _Future:
    def __init__(self, result: Any) -> None:
        self._result = result

    def add_done_callback(self, fn: Any) -> None:
        fn(self)

    def result(self) -> Any:
        return self._result

    def cancel(self) -> None:
        pass


class _Client:
    """Answers PlaceSensor at once with the requested pose as the reached one."""

    def __init__(self, srv_type: Any) -> None:
        self.srv_type = srv_type
        self.calls: list[float] = []

    def wait_for_service(self, timeout_sec: float) -> bool:
        return True

    def call_async(self, req: Any) -> _Future:
        self.calls.append(time.monotonic())
        res = self.srv_type.Response()
        res.success = True
        res.reached.pose = req.target.pose
        return _Future(res)


class _Node:
    def __init__(self) -> None:
        self.client: _Client | None = None

    def create_client(self, srv_type: Any, service: str) -> _Client:
        self.client = _Client(srv_type)
        return self.client


def _pose(x: float, yaw: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    t[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    t[0, 3] = x
    return t


def test_simulated_mover_takes_distance_over_speed_and_reports_its_pose() -> None:
    node = _Node()
    mover = SimulatedMover(node, travel_speed=0.5, turn_speed=2.0)
    assert mover.current_pose is None and mover.travel_time(_pose(1.0)) == 0.0
    first = mover.move_to(0, _pose(0.0), 5.0)  # unknown start: placed at once
    assert first.success
    np.testing.assert_allclose(mover.current_pose, _pose(0.0), atol=1e-9)
    target = _pose(0.3, yaw=np.pi / 2)
    assert mover.travel_time(target) == pytest.approx(0.3 / 0.5 + (np.pi / 2) / 2.0, abs=1e-12)
    t0 = time.monotonic()
    res = mover.move_to(1, target, 5.0)
    took = time.monotonic() - t0
    assert res.success and took >= 0.6 + np.pi / 4 - 0.01
    np.testing.assert_allclose(mover.current_pose, target, atol=1e-9)
    # A move longer than its timeout fails at once, without calling the simulator.
    assert node.client is not None
    calls = len(node.client.calls)
    slow = mover.move_to(2, _pose(10.0), 1.0)
    assert not slow.success and "more than 1.0 s" in slow.message
    assert len(node.client.calls) == calls


def test_cancel_interrupts_a_simulated_drive() -> None:
    mover = SimulatedMover(_Node(), travel_speed=0.1)
    mover.current_pose = _pose(0.0)
    threading.Timer(0.2, mover.cancel).start()
    t0 = time.monotonic()
    res = mover.move_to(0, _pose(1.0), 30.0)  # 10 s of driving
    assert not res.success and "cancelled" in res.message
    assert time.monotonic() - t0 < 5.0


def test_every_mover_reports_the_pose_it_reached() -> None:
    mover = NoMover()
    assert mover.current_pose is None
    mover.move_to(3, _pose(0.7), 1.0)
    np.testing.assert_allclose(mover.current_pose, _pose(0.7))
