"""LaserScanData <-> sensor_msgs/LaserScan and stamp conversions (messages only, no DDS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from voa_drivers.lds01.protocol import Revolution
from voa_drivers.lds01.scan import revolution_to_scan
from voa_ros_common.conversions import (
    laser_scan_from_msg,
    laser_scan_to_msg,
    time_msg_from_seconds,
    time_msg_to_seconds,
)


def test_time_roundtrip_and_rounding() -> None:
    t = time_msg_from_seconds(1765000000.123456789)
    assert isinstance(t, Time) and t.sec == 1765000000
    assert abs(t.nanosec - 123456789) <= 256  # float64 resolution at this magnitude
    assert time_msg_to_seconds(time_msg_from_seconds(2.9999999999)) == 3.0
    assert time_msg_from_seconds(0.0) == Time(sec=0, nanosec=0)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="stamp"):
            time_msg_from_seconds(bad)


def test_laser_scan_msg_keeps_sentinels_order_and_fields() -> None:
    ranges = np.full(360, 1500, np.uint16)
    ranges[0], ranges[1], ranges[2] = 0, 50, 4000
    received = np.ones(360, bool)
    received[6:12] = False
    rev = Revolution(ranges, np.arange(360, dtype=np.uint16), received, 295.0, 59, 1000.25)
    scan = revolution_to_scan(rev)
    msg = laser_scan_to_msg(scan, "laser")
    assert msg.header.frame_id == "laser"
    assert msg.header.stamp.sec == 1000 and msg.header.stamp.nanosec == 250_000_000
    assert len(msg.ranges) == 360
    assert msg.ranges[359] == math.inf and msg.ranges[358] == -math.inf
    assert msg.ranges[357] == math.inf
    assert all(math.isnan(msg.ranges[359 - i]) for i in range(6, 12))
    assert msg.time_increment == pytest.approx(60.0 / (295.0 * 360), rel=1e-6)
    back = laser_scan_from_msg(msg)
    np.testing.assert_array_equal(back.ranges, scan.ranges)
    np.testing.assert_array_equal(back.intensities, scan.intensities)
    assert back.stamp == pytest.approx(1000.25)
    assert back.rpm == pytest.approx(295.0, rel=1e-5)
    assert back.angle_increment == pytest.approx(scan.angle_increment)
