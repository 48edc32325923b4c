"""The lds01_driver node in-process with rclpy: pty-fed LDS-01 -> sensor_msgs/LaserScan.

Runs only inside the private network namespace (``make pytest`` / scripts/netns_run.sh), as
the ROS test rule requires.
"""

from __future__ import annotations

import math
import os
import pty
import select
import threading
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan

from voa_drivers.lds01.protocol import packets_for_revolution
from voa_helper.lds01_node import Lds01Node
from voa_ros_common.qos import QOS_SENSOR

pytestmark = pytest.mark.ros

TIMEOUT_SCAN_MSG_S = 10.0  # first LaserScan after the node started
TIMEOUT_MOTOR_STOP_S = 3.0  # the motor stop byte after destroy_node()


@pytest.fixture
def context() -> Iterator[rclpy.Context]:
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def pty_pair() -> Iterator[tuple[int, int]]:
    master, slave = pty.openpty()
    tty.setraw(slave)
    yield master, slave
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def test_node_publishes_rep117_scans_and_stops_motor(context, pty_pair, tmp_path: Path) -> None:
    master, slave = pty_pair
    link = tmp_path / "ttyLDS"
    link.symlink_to(os.ttyname(slave))
    ranges = np.random.default_rng(11).integers(200, 3000, 360)
    ranges[0] = 0  # no return on device beam 0
    ranges[1] = 50  # too close
    rev = packets_for_revolution(300.0, ranges)
    stop = threading.Event()

    def feed() -> None:
        while not stop.is_set():
            for i in range(0, len(rev), 420):
                _, w, _ = select.select([], [master], [], 0.2)
                if stop.is_set() or not w:
                    return
                os.write(master, rev[i : i + 420])
            time.sleep(0.05)

    node = Lds01Node(
        context=context,
        parameter_overrides=[
            Parameter("port", value=str(link)),
            Parameter("frame_id", value="lidar_link"),
            Parameter("topic", value="test_scan"),
        ],
    )
    probe = rclpy.create_node("probe", context=context)
    got: list[LaserScan] = []
    probe.create_subscription(LaserScan, "test_scan", got.append, QOS_SENSOR)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        deadline = time.monotonic() + TIMEOUT_SCAN_MSG_S
        while len(got) < 2:
            assert time.monotonic() < deadline, f"no LaserScan on test_scan: {node.driver.stats()}"
            executor.spin_once(timeout_sec=0.1)
    finally:
        stop.set()
        feeder.join(timeout=2.0)
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
    msg = got[-1]
    assert msg.header.frame_id == "lidar_link"
    assert len(msg.ranges) == 360 and len(msg.intensities) == 360
    assert msg.angle_min == 0.0
    assert msg.angle_increment == pytest.approx(2 * math.pi / 360)
    assert msg.range_min == pytest.approx(0.12) and msg.range_max == pytest.approx(3.5)
    assert msg.scan_time == pytest.approx(0.2, rel=1e-3)
    assert math.isinf(msg.ranges[359]) and msg.ranges[359] > 0  # no return -> +inf
    assert math.isinf(msg.ranges[358]) and msg.ranges[358] < 0  # too close -> -inf
    np.testing.assert_allclose(np.asarray(msg.ranges[:358]), ranges[:1:-1] * 1e-3, rtol=1e-6)
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    assert abs(stamp - time.time()) < 5.0
    # destroy_node() stopped the motor
    seen = b""
    deadline = time.monotonic() + TIMEOUT_MOTOR_STOP_S
    while b"e" not in seen and time.monotonic() < deadline:
        r, _, _ = select.select([master], [], [], 0.1)
        if r:
            try:
                seen += os.read(master, 1024)
            except OSError:
                break
    assert b"b" in seen  # the motor start (read here together with the stop)
    assert b"e" in seen, f"motor stop not sent: {seen!r}"


def test_main_exits_nonzero_on_missing_port(tmp_path: Path) -> None:
    import subprocess
    import sys

    # Its own process, as a user starts it: rclpy is initialised once per process.
    argv = [sys.executable, "-m", "voa_helper.lds01_node", "--ros-args"]
    argv += ["-p", f"port:={tmp_path / 'absent'}"]
    run = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert run.returncode == 1
    assert str(tmp_path / "absent") in run.stdout + run.stderr


# The node on a serial port whose read raises an error the driver does not handle (a bug in
# the driver or pyserial, not a lost port): injected into that process only.
_BROKEN_SERIAL_NODE = """
import sys
import serial

real_factory = serial.serial_for_url


class BrokenRead:
    def __init__(self, ser):
        self.__dict__["_ser"] = ser

    def __getattr__(self, name):
        return getattr(self._ser, name)

    def __setattr__(self, name, value):
        setattr(self._ser, name, value)

    def read(self, size=1):
        raise RuntimeError("injected reader fault")


serial.serial_for_url = lambda url, **kw: BrokenRead(real_factory(url, **kw))
from voa_helper.lds01_node import main

sys.exit(main())
"""


def test_a_dead_reader_thread_logs_an_error_and_exits_nonzero() -> None:
    import subprocess
    import sys

    argv = [sys.executable, "-c", _BROKEN_SERIAL_NODE, "--ros-args", "-p", "port:=loop://"]
    try:
        run = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"the node kept running with a dead reader thread: {exc.stdout!r}")
    out = run.stdout + run.stderr
    assert run.returncode == 2, out
    assert "LDS-01 reader died: RuntimeError('injected reader fault')" in out, out
    assert "lds01_driver failed" in out, out


TIMEOUT_DIAGNOSTICS_S = 15.0  # a /diagnostics message counting an incomplete revolution


def test_diagnostics_report_rpm_packets_and_missing_packets(context, pty_pair, tmp_path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    master, slave = pty_pair
    link = tmp_path / "ttyLDS"
    link.symlink_to(os.ttyname(slave))
    ranges = np.random.default_rng(5).integers(200, 3000, 360)
    full = packets_for_revolution(300.0, ranges)
    # packets 10 and 11 (42 bytes each) lost: an incomplete revolution, still published
    partial = full[: 10 * 42] + full[12 * 42 :]
    stop = threading.Event()

    def feed() -> None:
        while not stop.is_set():
            for rev in (full, partial):
                _, w, _ = select.select([], [master], [], 0.2)
                if stop.is_set() or not w:
                    return
                os.write(master, rev)
                time.sleep(0.05)

    node = Lds01Node(
        context=context,
        parameter_overrides=[Parameter("port", value=str(link)), Parameter("topic", value="s")],
    )
    probe = rclpy.create_node("diag_probe", context=context)
    got: list[DiagnosticArray] = []
    probe.create_subscription(DiagnosticArray, "/diagnostics", got.append, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()

    def ours() -> dict[str, str] | None:
        for arr in reversed(got):
            for st in arr.status:
                if st.name == "lds01_driver: LDS-01":
                    return {"level": st.level, "message": st.message, "hw": st.hardware_id} | {
                        kv.key: kv.value for kv in st.values
                    }
        return None

    try:
        deadline = time.monotonic() + TIMEOUT_DIAGNOSTICS_S
        while True:
            st = ours()
            if st is not None and int(st["missing_packets"]) >= 2:
                break
            assert time.monotonic() < deadline, f"no diagnostics with a missing packet: {st}"
            executor.spin_once(timeout_sec=0.1)
    finally:
        stop.set()
        feeder.join(timeout=2.0)
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
    assert st["level"] == DiagnosticStatus.OK and st["message"] == "streaming at 300 rpm", st
    assert st["hw"] == str(link) and st["state"] == "streaming"
    assert float(st["rpm"]) == pytest.approx(300.0)
    assert int(st["packets_ok"]) >= 60 + 58 and st["checksum_rejects"] == "0"
    # every incomplete revolution lacked exactly packets 10 and 11 (the driver may have
    # assembled one more than the node published when the status was taken)
    missing = int(st["missing_packets"])
    assert missing % 2 == 0 and 2 <= missing <= 2 * int(st["revolutions_incomplete"])
    assert int(st["scans_published"]) >= 1 and float(st["seconds_since_last_scan"]) >= 0.0


def test_stamps_are_the_first_beam_on_the_nodes_ros_clock_after_a_step(
    context, pty_pair, tmp_path: Path
) -> None:
    """header.stamp comes from the node's ROS clock, read per scan (#22): with sim time, a step
    of /clock (as an NTP step of the system clock) moves the next scans' stamps with it."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    master, slave = pty_pair
    link = tmp_path / "ttyLDS"
    link.symlink_to(os.ttyname(slave))
    rev = packets_for_revolution(300.0, np.full(360, 1000))
    stop = threading.Event()

    def feed() -> None:
        while not stop.is_set():
            _, w, _ = select.select([], [master], [], 0.2)
            if not w:
                continue
            try:
                os.write(master, rev)
            except OSError:
                return
            time.sleep(0.05)

    node = Lds01Node(
        context=context,
        parameter_overrides=[
            Parameter("port", value=str(link)),
            Parameter("topic", value="test_scan"),
            Parameter("use_sim_time", value=True),
        ],
    )
    probe = rclpy.create_node("probe", context=context)
    got: list[LaserScan] = []
    probe.create_subscription(LaserScan, "test_scan", got.append, QOS_SENSOR)
    clock = probe.create_publisher(Clock, "/clock", 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    feeder = threading.Thread(target=feed, daemon=True)

    def stamps_near(t: float) -> None:
        """Publish /clock = t until a scan stamped within 1 s before t arrives."""
        deadline = time.monotonic() + TIMEOUT_SCAN_MSG_S
        while True:
            clock.publish(Clock(clock=Time(sec=int(t), nanosec=0)))
            executor.spin_once(timeout_sec=0.05)
            stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got]
            if any(t - 1.0 < s <= t for s in stamps):
                return
            assert time.monotonic() < deadline, f"no scan stamped near {t}: {stamps[-5:]}"

    try:
        deadline = time.monotonic() + TIMEOUT_SCAN_MSG_S
        while node.get_clock().now().nanoseconds == 0:  # the node's clock runs on /clock
            assert time.monotonic() < deadline, "the node never received /clock"
            clock.publish(Clock(clock=Time(sec=1000, nanosec=0)))
            executor.spin_once(timeout_sec=0.05)
        feeder.start()
        stamps_near(1000.0)
        got.clear()
        stamps_near(5000.0)  # the ROS clock stepped 4000 s forward
        got.clear()
        stamps_near(2000.0)  # and back
        assert node.reader.failure is None and node.scans_unstamped == 0
    finally:
        stop.set()
        feeder.join(timeout=2.0)
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
