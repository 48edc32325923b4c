"""ROBOTIS LDS-01 (HLS-LFCD2) lidar: wire protocol, revolution assembly, scans, serial driver.

No ROS imports here; :mod:`voa_helper.lds01_node` is the ROS 2 adapter.
"""

from voa_core.laser_scan import LaserScanData

from .driver import CMD_START_MOTOR, CMD_STOP_MOTOR, DriverState, Lds01Driver, Lds01Stats
from .protocol import (
    BEAMS_PER_REVOLUTION,
    PACKET_LEN,
    PACKETS_PER_REVOLUTION,
    LdsPacket,
    LdsPacketParser,
    RejectReason,
    Revolution,
    RevolutionAssembler,
    encode_packet,
    lds_checksum,
    packets_for_revolution,
)
from .scan import map_ranges_rep117, revolution_to_scan

__all__ = [
    "BEAMS_PER_REVOLUTION",
    "CMD_START_MOTOR",
    "CMD_STOP_MOTOR",
    "PACKETS_PER_REVOLUTION",
    "PACKET_LEN",
    "DriverState",
    "LaserScanData",
    "Lds01Driver",
    "Lds01Stats",
    "LdsPacket",
    "LdsPacketParser",
    "RejectReason",
    "Revolution",
    "RevolutionAssembler",
    "encode_packet",
    "lds_checksum",
    "map_ranges_rep117",
    "packets_for_revolution",
    "revolution_to_scan",
]
