"""LDS-01 revolution -> planar laser scan (plain data, no ROS), REP 117 range values.

Angles and beam order follow the official ROS 2 driver (``hls_lfcd_lds_driver``): angle_min 0,
angle_increment 2*pi/360, angle_max 2*pi - increment, and device beam i (packet i // 6, reading
i % 6) stored at ``ranges[359 - i]``. ``time_increment = 60 / (rpm * 360)`` s and
``scan_time = 60 / rpm`` s, from the revolution's mean rpm, and ``stamp`` is the estimated time
of device beam 0 (the revolution's first beam). Because the order is reversed, ``ranges[k]`` was
measured at about ``stamp + (359 - k) * time_increment`` (the official driver's convention too).

Range values (REP 117), **differing from the official driver, which publishes 0.0 for every
invalid reading**:

==============================================  =========
device reading                                  published
==============================================  =========
0 (no return)                                   +inf
nonzero, below ``range_min`` (too close)        -inf
above ``range_max``                             +inf
packet missing from the revolution              NaN
otherwise                                       metres
==============================================  =========

Intensities are the device's values as float32 (0.0 for beams of missing packets).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from voa_core.laser_scan import LaserScanData

from .protocol import BEAMS_PER_REVOLUTION, Revolution

__all__ = [
    "DEFAULT_RANGE_MAX",
    "DEFAULT_RANGE_MIN",
    "LaserScanData",
    "map_ranges_rep117",
    "revolution_to_scan",
]

DEFAULT_RANGE_MIN = 0.12  # [m], as the official driver
DEFAULT_RANGE_MAX = 3.5  # [m], as the official driver
ANGLE_INCREMENT = 2.0 * math.pi / BEAMS_PER_REVOLUTION


def map_ranges_rep117(
    ranges_mm: NDArray[np.uint16],
    received: NDArray[np.bool_],
    range_min: float,
    range_max: float,
) -> NDArray[np.float32]:
    """Convert device ranges to metres with REP 117 sentinels (device order kept).

    Parameters
    ----------
    ranges_mm : numpy.ndarray
        (n,) uint16 ranges [mm]; 0 = no return.
    received : numpy.ndarray
        (n,) bool, False for beams whose packet is missing (-> NaN).
    range_min, range_max : float
        Valid interval [m], 0 <= range_min < range_max.

    Returns
    -------
    numpy.ndarray
        (n,) float32 [m]: +inf for 0 or above range_max, -inf for nonzero below range_min, NaN
        where not received.
    """
    r = np.asarray(ranges_mm)
    rec = np.asarray(received, dtype=bool)
    if r.shape != rec.shape or r.ndim != 1:
        raise ValueError(f"ranges_mm and received must be equal 1-d shapes: {r.shape}, {rec.shape}")
    if not (math.isfinite(range_min) and math.isfinite(range_max) and 0 <= range_min < range_max):
        raise ValueError(f"need 0 <= range_min < range_max, got {range_min}, {range_max}")
    metres = r.astype(np.float64) * 1e-3
    out = metres.astype(np.float32)
    out[(r != 0) & (metres < range_min)] = -np.inf
    out[(r == 0) | (metres > range_max)] = np.inf
    out[~rec] = np.nan
    return out


def revolution_to_scan(
    rev: Revolution,
    *,
    range_min: float = DEFAULT_RANGE_MIN,
    range_max: float = DEFAULT_RANGE_MAX,
    stamp: float | None = None,
) -> LaserScanData:
    """Build the published scan from a revolution (official angles and order, REP 117 values).

    Parameters
    ----------
    rev : Revolution
        Assembled revolution in device beam order.
    range_min, range_max : float
        Valid range interval [m].
    stamp : float, optional
        Override for the first-beam time [s]; default ``rev.first_beam_time`` (which must then
        be set).

    Returns
    -------
    LaserScanData
        ``ranges[359 - i]`` holds device beam i.

    Raises
    ------
    ValueError
        If no stamp is available, the rpm is not positive or the range interval is invalid.
    """
    t0 = rev.first_beam_time if stamp is None else stamp
    if t0 is None:
        raise ValueError("revolution has no first_beam_time; pass stamp=")
    if not (math.isfinite(rev.rpm) and rev.rpm > 0):
        raise ValueError(f"revolution rpm must be positive, got {rev.rpm}")
    ranges_dev = map_ranges_rep117(rev.ranges_mm, rev.received, range_min, range_max)
    inten_dev = np.where(rev.received, rev.intensities, 0).astype(np.float32)
    time_increment = 60.0 / (rev.rpm * BEAMS_PER_REVOLUTION)
    return LaserScanData(
        angle_min=0.0,
        angle_max=2.0 * math.pi - ANGLE_INCREMENT,
        angle_increment=ANGLE_INCREMENT,
        time_increment=time_increment,
        scan_time=time_increment * BEAMS_PER_REVOLUTION,
        range_min=float(range_min),
        range_max=float(range_max),
        ranges=np.ascontiguousarray(ranges_dev[::-1]),
        intensities=np.ascontiguousarray(inten_dev[::-1]),
        stamp=float(t0),
        rpm=float(rev.rpm),
        packets_received=rev.packets_received,
    )
