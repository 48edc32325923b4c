"""ROS 2 node ``lds01_driver``: publishes the LDS-01 lidar as ``sensor_msgs/LaserScan``.

``ros2 run voa_helper lds01_driver --ros-args -p port:=/dev/ttyUSB0 -p frame_id:=laser``

A thin adapter around :class:`voa_drivers.lds01.Lds01Driver`: a reader thread calls
``driver.read()`` and publishes each revolution with sensor QoS (BEST_EFFORT). Angles and beam
order are the official ``hls_lfcd_lds_driver``'s; range values follow REP 117 (+inf for no
return, where the official driver publishes 0.0). See :mod:`voa_drivers.lds01.scan`.

The driver itself rides out a lost port (it reopens it with backoff). Anything else that ends
the reader thread (an unexpected error of the driver or of the serial layer) is logged as an
error and the process exits with code 2 (:class:`voa_ros_common.reader_thread.ReaderThread`):
a node that stays alive publishing nothing would hide the fault; a launch ``respawn`` restarts
an exited one.
"""

from __future__ import annotations

import logging
import sys
import threading
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import LaserScan

from voa_core import names
from voa_drivers.errors import DriverOperationError, VoaDriverError
from voa_drivers.lds01.driver import Lds01Driver
from voa_ros_common.conversions import laser_scan_to_msg
from voa_ros_common.node_runner import run_node
from voa_ros_common.qos import QOS_SENSOR
from voa_ros_common.reader_thread import ReaderThread

READ_TIMEOUT_S = 0.5  # one driver.read() wait; bounds shutdown latency
JOIN_TIMEOUT_S = 2.0  # wait for the reader thread at shutdown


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
        self.port = self._param("port", "/dev/ttyUSB0", "serial device path or pyserial URL")
        self.baud = self._param("baud", 230400, "serial baud rate [bit/s]")
        self.frame_id = self._param("frame_id", names.LASER_FRAME, "TF frame of the scans")
        topic = self._param("topic", names.LDS01_SCAN_TOPIC, "output topic (sensor_msgs/LaserScan)")
        range_min = self._param("range_min", 0.12, "minimum valid range [m]")
        range_max = self._param("range_max", 3.5, "maximum valid range [m]")
        checksum = self._param(
            "checksum", False, "verify the packet checksum (unverified algorithm) [bool]"
        )
        max_missing = self._param(
            "max_missing_packets", 6, "publish revolutions missing at most this many packets"
        )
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
        )
        self.publisher = self.create_publisher(LaserScan, topic, QOS_SENSOR)
        self.scans_published = 0
        self.reader = ReaderThread(self, "LDS-01 reader", self._run)
        self.reader.start()
        self.get_logger().info(
            f"LDS-01 on {self.port} -> '{self.publisher.topic_name}' (frame '{self.frame_id}', "
            f"REP 117 ranges: +inf = no return, -inf = too close)"
        )

    def _param(self, name: str, default: Any, description: str) -> Any:
        self.declare_parameter(name, default, ParameterDescriptor(description=description))
        return self.get_parameter(name).value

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
            try:
                self.publisher.publish(laser_scan_to_msg(scan, self.frame_id))
                self.scans_published += 1
            except Exception:
                if stop.is_set() or not self.context.ok():
                    return  # shutting down
                raise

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
