"""ROS 2 node ``lds01_driver``: publishes the LDS-01 lidar as ``sensor_msgs/LaserScan``.

``ros2 run voa_helper lds01_driver --ros-args -p port:=/dev/ttyUSB0 -p frame_id:=laser``

A thin adapter around :class:`voa_drivers.lds01.Lds01Driver`: a reader thread calls
``driver.read()`` and publishes each revolution with sensor QoS (BEST_EFFORT). ``header.stamp``
is the time of the revolution's first beam on the node's ROS clock, mapped from the driver's
monotonic arrival times when the scan completes (so it follows a step of the system clock).
Angles and beam order are the official ``hls_lfcd_lds_driver``'s; range values follow REP 117
(+inf for no return, where the official driver publishes 0.0). See :mod:`voa_drivers.lds01.scan`.

The driver itself rides out a lost port (it reopens it with backoff). Anything else that ends
the reader thread (an unexpected error of the driver or of the serial layer) is logged as an
error and the process exits with code 2 (:class:`voa_ros_common.reader_thread.ReaderThread`):
a node that stays alive publishing nothing would hide the fault; a launch ``respawn`` restarts
an exited one.

Diagnostics: ``/diagnostics`` every second, status ``"lds01_driver: LDS-01"`` (hardware id: the
port): the driver state (OK streaming; WARN connected without data, no data, disconnected;
ERROR motor stopped or reader dead; STALE closed), the motor speed of the last revolution,
packets, rejections by reason (checksum among them), missing packets of the published
revolutions, complete / incomplete / dropped revolutions, queue overflows, reconnects, the
scans not published because the ROS clock was not running yet (sim time before the first
``/clock``: no stamp) and the age of the last scan.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import LaserScan

from voa_core import names
from voa_drivers.errors import DriverOperationError, VoaDriverError
from voa_drivers.lds01.driver import DriverState, Lds01Driver
from voa_drivers.lds01.protocol import PACKETS_PER_REVOLUTION
from voa_ros_common.conversions import laser_scan_to_msg
from voa_ros_common.diagnostics import DiagnosticsPublisher, Level, Status
from voa_ros_common.node_runner import run_node
from voa_ros_common.parameters import (
    ParameterSpec,
    above,
    at_least,
    between,
    declare_parameters,
)
from voa_ros_common.qos import QOS_SENSOR
from voa_ros_common.reader_thread import ReaderThread

READ_TIMEOUT_S = 0.5  # one driver.read() wait; bounds shutdown latency
JOIN_TIMEOUT_S = 2.0  # wait for the reader thread at shutdown

#: The LDS-01 driver node's parameters (docs/parameters.md is generated from this table).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("port", str, "/dev/ttyUSB0", description="serial device path or pyserial URL"),
    ParameterSpec("baud", int, 230400, "bit/s", at_least(1), "serial baud rate"),
    ParameterSpec("frame_id", str, names.LASER_FRAME, description="TF frame of the scans"),
    ParameterSpec("topic", str, names.SCAN_TOPIC, description="output topic (LaserScan)"),
    ParameterSpec("range_min", float, 0.12, "m", at_least(0.0), "minimum valid range"),
    ParameterSpec("range_max", float, 3.5, "m", above(0.0), "maximum valid range"),
    ParameterSpec(
        "checksum", bool, False, description="verify the packet checksum (unverified algorithm)"
    ),
    ParameterSpec(
        "max_missing_packets",
        int,
        6,
        "",
        between(0, PACKETS_PER_REVOLUTION - 2),
        "publish revolutions missing at most this many packets",
    ),
)


class RosLogHandler(logging.Handler):
    """Forwards Python ``logging`` records (the driver's) to a node's rclpy logger."""

    def __init__(self, node: Node) -> None:
        super().__init__()
        self._logger = node.get_logger()

    def emit(self, record: logging.LogRecord) -> None:
        msg = self.format(record)
        if record.levelno >= logging.ERROR:
            self._logger.error(msg)
        elif record.levelno >= logging.WARNING:
            self._logger.warning(msg)
        elif record.levelno >= logging.INFO:
            self._logger.info(msg)
        else:
            self._logger.debug(msg)


class Lds01Node(Node):
    """Publishes ``sensor_msgs/LaserScan`` from an LDS-01 on a serial port."""

    def __init__(self, **node_kwargs: Any) -> None:
        """Create the node; ``node_kwargs`` go to :class:`rclpy.node.Node` (e.g. overrides)."""
        super().__init__(names.LDS01_NODE, **node_kwargs)
        v = declare_parameters(self, PARAMETERS)
        self.port, self.baud, self.frame_id = v["port"], v["baud"], v["frame_id"]
        topic, range_min, range_max = v["topic"], v["range_min"], v["range_max"]
        checksum, max_missing = v["checksum"], v["max_missing_packets"]
        self._pylog = logging.getLogger(f"voa_helper.lds01_node.{id(self)}")
        self._pylog.propagate = False
        self._pylog.setLevel(logging.INFO)
        self._pylog.addHandler(RosLogHandler(self))
        self.driver = Lds01Driver(
            self.port,
            int(self.baud),
            checksum=bool(checksum),
            range_min=float(range_min),
            range_max=float(range_max),
            max_missing_packets=int(max_missing),
            logger=self._pylog,
            # header.stamp (the first beam) on this node's ROS clock, read for every scan: it
            # follows an NTP step of the system clock as the other nodes' stamps do (#22)
            wall_clock=self._ros_now,
        )
        self.publisher = self.create_publisher(LaserScan, topic, QOS_SENSOR)
        self.scans_published = 0
        self.scans_unstamped = 0  # not published: read before the ROS clock ran (sim time)
        self.missing_packets = 0  # over the published revolutions
        self.last_rpm = float("nan")
        self._last_scan_t: float | None = None  # monotonic [s]
        self.reader = ReaderThread(self, "LDS-01 reader", self._run)
        self.diagnostics = DiagnosticsPublisher(self)
        self.diagnostics.add("LDS-01", self.port, self.diagnostic_status)
        self.reader.start()
        self.get_logger().info(
            f"LDS-01 on {self.port} -> '{self.publisher.topic_name}' (frame '{self.frame_id}', "
            f"REP 117 ranges: +inf = no return, -inf = too close)"
        )

    def _ros_now(self) -> float:
        """The node's ROS clock [s since the epoch] (system time; sim time if enabled)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _run(self, stop: threading.Event) -> None:
        """Reader loop: publish every revolution until ``stop`` (an error ends the node)."""
        while not stop.is_set():
            try:
                scan = self.driver.read(timeout=READ_TIMEOUT_S)
            except DriverOperationError:
                if stop.is_set():
                    return  # closed by destroy_node
                raise
            if scan is None:
                continue
            if scan.stamp < 0.0:  # the ROS clock is not running yet (sim time, no /clock)
                self.scans_unstamped += 1
                continue
            try:
                self.publisher.publish(laser_scan_to_msg(scan, self.frame_id))
                self.scans_published += 1
                self.missing_packets += PACKETS_PER_REVOLUTION - scan.packets_received
                self.last_rpm = scan.rpm
                self._last_scan_t = time.monotonic()
            except Exception:
                if stop.is_set() or not self.context.ok():
                    return  # shutting down
                raise

    def diagnostic_status(self) -> Status:
        """The LDS-01's health for ``/diagnostics`` (see the module docstring)."""
        stats = self.driver.stats()
        age = None if self._last_scan_t is None else time.monotonic() - self._last_scan_t
        values: dict[str, object] = {
            "state": stats.state.value,
            "rpm": self.last_rpm,
            "scans_published": self.scans_published,
            "scans_unstamped": self.scans_unstamped,
            "seconds_since_last_scan": "never" if age is None else age,
            "packets_ok": stats.packets_ok,
            "checksum_rejects": stats.rejects.get("checksum", 0),
            "missing_packets": self.missing_packets,
            "revolutions_complete": stats.revolutions_complete,
            "revolutions_incomplete": stats.revolutions_incomplete,
            "revolutions_dropped": stats.revolutions_dropped,
            "scans_overflowed": stats.scans_overflowed,
            "stamps_corrected": stats.stamps_corrected,
            "disconnects": stats.disconnects,
            "reconnects": stats.reconnects,
            "bytes_read": stats.bytes_read,
        }
        values.update({f"rejects_{k}": n for k, n in sorted(stats.rejects.items())})
        if self.reader.failure is not None:
            return Status(Level.ERROR, f"reader thread died: {self.reader.failure!r}", values)
        level, message = {
            DriverState.STREAMING: (Level.OK, f"streaming at {self.last_rpm:.0f} rpm"),
            DriverState.CONNECTED: (Level.WARN, "port open, no valid packet yet"),
            DriverState.NO_DATA: (Level.WARN, "no valid packet (motor restart sent)"),
            DriverState.DISCONNECTED: (Level.WARN, "port lost, reopening"),
            DriverState.MOTOR_STOPPED: (Level.ERROR, "motor stopped (packets report 0 rpm)"),
            DriverState.CLOSED: (Level.STALE, "closed"),
        }[stats.state]
        return Status(level, message, values)

    def destroy_node(self) -> None:
        """Stop the reader, stop the motor and close the port, then destroy the node."""
        self.reader.stop(JOIN_TIMEOUT_S)
        ros_logging = self.context.ok()  # after an external shutdown rosout is gone
        if not ros_logging:
            for handler in list(self._pylog.handlers):
                self._pylog.removeHandler(handler)
        self.driver.close()
        if ros_logging:
            stats = self.driver.stats()
            self.get_logger().info(
                f"LDS-01 closed: {stats.scans_published} scans, {stats.revolutions_dropped} "
                f"revolutions dropped, rejects {stats.rejects}"
            )
        for handler in list(self._pylog.handlers):
            self._pylog.removeHandler(handler)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``lds01_driver``; returns the process exit code (1: cannot start)."""
    return run_node(
        Lds01Node,
        args=args,
        startup_errors=(VoaDriverError, ValueError),
        logger_name=names.LDS01_NODE,
    )


if __name__ == "__main__":
    sys.exit(main())
