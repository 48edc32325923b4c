"""The hand placement request (#26 finding 2): the helper's log names the pose to place the
sensor at (x, y, height, yaw), the service or command that confirms it and what a time-out
does; without a confirmation the mover gives up after its timeout."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from voa_helper.sensor_movers import ManualMover, placement_request


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, text: str) -> None:
        self.lines.append(text)


class _Publisher:
    def __init__(self) -> None:
        self.sent: list[Any] = []

    def publish(self, msg: Any) -> None:
        self.sent.append(msg)


class _Node:
    def __init__(self) -> None:
        self.logger = _Logger()
        self.services: list[tuple[Any, str]] = []

    def create_service(self, srv: Any, name: str, cb: Any) -> None:
        self.services.append((srv, name))

    def create_publisher(self, msg_type: Any, topic: str, qos: Any) -> Any:
        return _Publisher()

    def get_clock(self) -> Any:
        from rclpy.clock import Clock, ClockType

        return Clock(clock_type=ClockType.SYSTEM_TIME)

    def get_logger(self) -> _Logger:
        return self.logger

    def get_fully_qualified_name(self) -> str:
        return "/cell1/voa_helper"


def _pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    t = np.eye(4)
    t[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    t[:3, 3] = (x, y, z)
    return t


def test_the_request_names_position_height_yaw_service_and_timeout() -> None:
    text = placement_request(2, _pose(0.5, 0.4, 0.03, -math.pi / 2), 120.0, _Node())
    assert "x 0.500 m, y 0.400 m" in text and "height 0.030 m above the table" in text
    assert "yaw -90.0 deg" in text and "voa lab placed" in text
    assert "ros2 service call /cell1/voa_helper/sensor_placed std_srvs/srv/Trigger" in text
    assert "within 120 s, else the helper declines" in text


def test_without_confirmation_the_mover_gives_up_after_its_timeout() -> None:
    node = _Node()
    mover = ManualMover(node)
    result = mover.move_to(3, _pose(0.1, 0.2, 0.05, 0.0), 0.05)
    assert not result.success and "did not confirm within 0.05 s" in result.message
    assert node.logger.lines and "yaw +0.0 deg" in node.logger.lines[0]
