"""A planar laser scan as plain data (no ROS): the fields of ``sensor_msgs/LaserScan``.

Shared by the LDS-01 driver (:mod:`voa_drivers.lds01`), the simulated lidar and the ROS
conversions, so a scan means the same thing wherever it is made. Range values follow REP 117:
finite metres for a return, ``+inf`` measured with no return, ``-inf`` too close, ``NaN`` not
measured (a lost packet).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["LaserScanData"]


@dataclass(frozen=True)
class LaserScanData:
    """A planar scan with the fields of ``sensor_msgs/LaserScan`` (frame: the lidar's frame).

    Attributes
    ----------
    angle_min, angle_max, angle_increment : float
        [rad], counter-clockwise about the frame's z axis.
    time_increment : float
        Time between beams [s].
    scan_time : float
        Time of one revolution [s].
    range_min, range_max : float
        Valid range interval [m].
    ranges : numpy.ndarray
        (360,) float32 [m], REP 117 sentinels (+inf no return / too far, -inf too close,
        NaN missing).
    intensities : numpy.ndarray
        (360,) float32, device units.
    stamp : float
        Time of the revolution's first beam [s since the Unix epoch].
    rpm : float
        Mean motor speed [rpm].
    packets_received : int
        Packets (of 60) the revolution was assembled from.
    """

    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: NDArray[np.float32]
    intensities: NDArray[np.float32]
    stamp: float
    rpm: float
    packets_received: int
