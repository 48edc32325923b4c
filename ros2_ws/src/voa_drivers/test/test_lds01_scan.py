"""LDS-01 revolution -> scan: official angles and beam order, REP 117 range values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voa_drivers.lds01.protocol import Revolution
from voa_drivers.lds01.scan import map_ranges_rep117, revolution_to_scan


def _rev(ranges_mm: np.ndarray, *, received: np.ndarray | None = None, rpm: float = 300.0):
    return Revolution(
        ranges_mm=ranges_mm.astype(np.uint16),
        intensities=(np.arange(360) + 1).astype(np.uint16),
        received=np.ones(360, bool) if received is None else received,
        rpm=rpm,
        packets_received=60 if received is None else int(received.sum()) // 6,
        first_beam_time=1234.5,
    )


def test_official_angles_order_and_timing() -> None:
    ranges = np.full(360, 1000)
    ranges[0] = 500  # device beam 0
    ranges[90] = 2000  # device beam 90
    scan = revolution_to_scan(_rev(ranges), range_min=0.12, range_max=3.5)
    assert scan.angle_min == 0.0
    assert scan.angle_increment == pytest.approx(2 * math.pi / 360)
    assert scan.angle_max == pytest.approx(2 * math.pi - 2 * math.pi / 360)
    assert scan.ranges.shape == (360,) and scan.ranges.dtype == np.float32
    assert scan.intensities.dtype == np.float32
    assert scan.ranges[359] == pytest.approx(0.5)  # ranges[359 - i]
    assert scan.ranges[359 - 90] == pytest.approx(2.0)
    assert scan.intensities[359] == 1.0 and scan.intensities[0] == 360.0
    assert scan.time_increment == pytest.approx(1.0 / (6 * 300.0))
    assert scan.scan_time == pytest.approx(0.2)
    assert scan.stamp == 1234.5
    assert scan.range_min == 0.12 and scan.range_max == 3.5


def test_rep117_values_differ_from_official_zero() -> None:
    dev = np.array([0, 50, 119, 120, 1000, 3500, 3501, 65535], dtype=np.uint16)
    out = map_ranges_rep117(dev, np.ones(dev.size, bool), 0.12, 3.5)
    expected = [np.inf, -np.inf, -np.inf, 0.12, 1.0, 3.5, np.inf, np.inf]
    np.testing.assert_allclose(out, np.array(expected, np.float32))
    missing = map_ranges_rep117(dev, np.zeros(dev.size, bool), 0.12, 3.5)
    assert np.isnan(missing).all()


def test_missing_packets_give_nan_ranges_and_zero_intensity() -> None:
    received = np.ones(360, bool)
    received[60:66] = False  # packet 10
    scan = revolution_to_scan(_rev(np.full(360, 1000), received=received))
    nan_idx = np.flatnonzero(np.isnan(scan.ranges))
    np.testing.assert_array_equal(nan_idx, 359 - np.arange(65, 59, -1))
    assert (scan.intensities[nan_idx] == 0).all()
    assert np.isfinite(np.delete(scan.ranges, nan_idx)).all()


def test_bad_inputs_raise() -> None:
    rev = _rev(np.full(360, 1000))
    with pytest.raises(ValueError, match="range_min"):
        revolution_to_scan(rev, range_min=4.0, range_max=3.5)
    with pytest.raises(ValueError, match="rpm"):
        revolution_to_scan(_rev(np.full(360, 1000), rpm=0.0))
    no_time = Revolution(
        rev.ranges_mm, rev.intensities, rev.received, 300.0, 60, first_beam_time=None
    )
    with pytest.raises(ValueError, match="first_beam_time"):
        revolution_to_scan(no_time)
    assert revolution_to_scan(no_time, stamp=5.0).stamp == 5.0
    with pytest.raises(ValueError, match="shape"):
        map_ranges_rep117(np.zeros(3, np.uint16), np.ones(4, bool), 0.1, 1.0)
