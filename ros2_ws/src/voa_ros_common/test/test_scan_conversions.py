"""LaserScanData <-> sensor_msgs/LaserScan and stamp conversions (messages only, no DDS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from voa_core.laser_scan import LaserScanData
from voa_core.names import LASER_FRAME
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
    # What the LDS-01 driver makes of a revolution at 295 rpm (voa_drivers' test_lds01_scan):
    # beams in reverse device order, device beams 0 / 1 / 2 no return / too close / beyond
    # range_max, the packet of device beams 6..11 lost.
    ranges = np.full(360, 1.5, np.float32)
    ranges[359], ranges[358], ranges[357] = np.inf, -np.inf, np.inf
    ranges[359 - np.arange(6, 12)] = np.nan
    intensities = np.arange(360, dtype=np.float32)[::-1].copy()
    intensities[359 - np.arange(6, 12)] = 0.0
    scan_time = 60.0 / 295.0
    scan = LaserScanData(
        angle_min=0.0,
        angle_max=2 * math.pi - 2 * math.pi / 360,
        angle_increment=2 * math.pi / 360,
        time_increment=scan_time / 360,
        scan_time=scan_time,
        range_min=0.12,
        range_max=3.5,
        ranges=ranges,
        intensities=intensities,
        stamp=1000.25,
        rpm=295.0,
        packets_received=59,
    )
    msg = laser_scan_to_msg(scan, LASER_FRAME)
    assert msg.header.frame_id == LASER_FRAME
    assert msg.header.stamp.sec == 1000 and msg.header.stamp.nanosec == 250_000_000
    assert len(msg.ranges) == 360
    assert msg.ranges[359] == math.inf and msg.ranges[358] == -math.inf
    assert msg.ranges[357] == math.inf
    assert all(math.isnan(msg.ranges[359 - i]) for i in range(6, 12))
    assert msg.time_increment == pytest.approx(60.0 / (295.0 * 360), rel=1e-6)
    assert msg.scan_time == pytest.approx(scan_time, rel=1e-6)
    assert (msg.range_min, msg.range_max) == (pytest.approx(0.12), pytest.approx(3.5))
    assert msg.angle_max == pytest.approx(scan.angle_max) and msg.intensities[0] == 359.0
    back = laser_scan_from_msg(msg)
    np.testing.assert_array_equal(back.ranges, scan.ranges)
    np.testing.assert_array_equal(back.intensities, scan.intensities)
    assert back.stamp == pytest.approx(1000.25)
    assert back.rpm == pytest.approx(295.0, rel=1e-5)
    assert back.angle_increment == pytest.approx(scan.angle_increment)


@pytest.mark.parametrize("field", ["angle_min", "angle_max", "angle_increment"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_scan_with_non_finite_angles_is_refused(field: str, bad: float) -> None:
    from sensor_msgs.msg import LaserScan

    msg = LaserScan(angle_min=0.0, angle_max=6.27, angle_increment=0.0174, scan_time=0.2)
    setattr(msg, field, bad)
    with pytest.raises(ValueError, match=f"LaserScan {field} is .*not a finite angle"):
        laser_scan_from_msg(msg)
