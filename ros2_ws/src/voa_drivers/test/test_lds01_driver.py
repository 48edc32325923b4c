"""Lds01Driver on the real serial code path: a pseudo-terminal fed with encoded packets.

The driver opens a symlink to the pty slave (as it would open a udev symlink such as
/dev/ttyLDS), so "the device disappears" is closing the pty and removing the link, and "it comes
back" is a new pty behind the same link. The same stream assertions also run on pyserial's
``loop://`` transport.
"""

from __future__ import annotations

import logging
import os
import pty
import select
import threading
import time
import tty
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import serial

from voa_drivers.errors import DriverInitError, DriverOperationError
from voa_drivers.lds01.driver import DriverState, Lds01Driver
from voa_drivers.lds01.protocol import encode_packet, packets_for_revolution

TIMEOUT_SCAN_S = 3.0  # longest wait for one scan
TIMEOUT_MASTER_BYTES_S = 2.0  # longest wait for the driver's command bytes
RNG_SEED = 7


class FakeLds:
    """A pty pair standing in for the lidar; the driver opens ``link``."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)  # no echo / line discipline before the driver configures it
        if link.is_symlink():
            link.unlink()
        link.symlink_to(os.ttyname(self.slave))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            _, w, _ = select.select([], [self.master], [], 1.0)
            if not w:
                raise TimeoutError("pty master not writable: is the driver reading?")
            n = os.write(self.master, view[:512])
            view = view[n:]

    def stream(self, data: bytes, repeat: bool = False, chunk: int = 420) -> None:
        """Write ``data`` from a thread (the pty buffer is smaller than a few revolutions)."""

        def run() -> None:
            while not self._stop.is_set():
                for i in range(0, len(data), chunk):
                    if self._stop.is_set():
                        return
                    try:
                        self.write(data[i : i + chunk])
                    except (OSError, TimeoutError):
                        return
                    time.sleep(0.002)
                if not repeat:
                    return

        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()

    def read_commands(self, want: bytes, timeout: float = TIMEOUT_MASTER_BYTES_S) -> bytes:
        """Read what the driver wrote until ``want`` appears (fails naming what it waited for)."""
        got = b""
        deadline = time.monotonic() + timeout
        while want not in got:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"driver never wrote {want!r} (got {got!r})")
            r, _, _ = select.select([self.master], [], [], left)
            if r:
                try:
                    got += os.read(self.master, 1024)
                except OSError:
                    break
        return got

    def stop_stream(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            assert not self._thread.is_alive()
        self._stop.clear()
        self._thread = None

    def unplug(self) -> None:
        self.stop_stream()
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.link.is_symlink():
            self.link.unlink()


@pytest.fixture
def link(tmp_path: Path) -> Path:
    return tmp_path / "ttyLDS"


@pytest.fixture
def device(link: Path):
    dev = FakeLds(link)
    yield dev
    dev.unplug()


def _ranges(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(200, 3400, 360)


def _read_scans(drv: Lds01Driver, n: int, timeout: float = TIMEOUT_SCAN_S) -> list:
    scans = []
    deadline = time.monotonic() + timeout * n
    while len(scans) < n:
        if time.monotonic() > deadline:
            raise AssertionError(f"waited for {n} scans, got {len(scans)}: {drv.stats()}")
        s = drv.read(timeout=0.2)
        if s is not None:
            scans.append(s)
    return scans


def test_good_stream_scans_motor_start_and_stop(device: FakeLds, link: Path) -> None:
    ranges = _ranges(RNG_SEED)
    drv = Lds01Driver(str(link))
    try:
        assert b"b" in device.read_commands(b"b")
        t_before = drv.now()
        device.stream(packets_for_revolution(300.0, ranges) * 3)
        scans = _read_scans(drv, 3)
        for scan in scans:
            np.testing.assert_allclose(scan.ranges, (ranges[::-1] * 1e-3).astype(np.float32))
            assert scan.packets_received == 60
            assert scan.scan_time == pytest.approx(0.2)
            assert t_before - 0.5 < scan.stamp < drv.now()
        assert scans[0].stamp < scans[1].stamp < scans[2].stamp
        stats = drv.stats()
        assert stats.state is DriverState.STREAMING
        assert stats.revolutions_complete == 3 and stats.packets_ok == 180
        assert stats.bytes_read == 3 * 2520
    finally:
        drv.close()
    assert b"e" in device.read_commands(b"e")
    drv.close()  # idempotent
    assert drv.state is DriverState.CLOSED
    with pytest.raises(DriverOperationError, match="after close"):
        drv.read(timeout=0.0)


def test_corrupted_truncated_wrong_index_zero_rpm(device: FakeLds, link: Path) -> None:
    r1, r2 = _ranges(1), _ranges(2)
    rev1 = packets_for_revolution(300.0, r1)
    rev2 = bytearray(packets_for_revolution(300.0, r2))
    rev2[10 * 42] = 0x00  # packet 10 loses its sync byte
    bad_index = bytearray(encode_packet(3, 300.0, [1000] * 6))
    bad_index[1] = 0x9F
    junk = (
        b"\x00\xfa\x13garbage\xfa"
        + bytes(bad_index)
        + encode_packet(4, 0.0, [800] * 6)  # motor stopped
        + encode_packet(7, 300.0, [900] * 6)[:30]  # truncated, followed by rev2's packet 0
    )
    with Lds01Driver(str(link), max_missing_packets=3) as drv:
        device.stream(rev1 + junk + bytes(rev2) + rev1)
        s1, s2, s3 = _read_scans(drv, 3)
        np.testing.assert_allclose(s1.ranges, r1[::-1] * 1e-3, rtol=1e-6)
        assert s2.packets_received == 59
        nan = np.isnan(s2.ranges)
        np.testing.assert_array_equal(np.flatnonzero(nan), np.arange(359 - 65, 359 - 59))
        np.testing.assert_allclose(s2.ranges[~nan], (r2[::-1] * 1e-3)[~nan], rtol=1e-6)
        assert s3.packets_received == 60
        stats = drv.stats()
        assert stats.rejects["bad_index"] >= 1
        assert stats.rejects["motor_stopped"] == 1
        assert stats.rejects["no_following_sync"] >= 1
        assert stats.rejects["garbage"] > 0
        assert stats.revolutions_complete == 2 and stats.revolutions_incomplete == 1


def test_zero_rpm_stream_reports_motor_stopped_once(
    device: FakeLds, link: Path, caplog: pytest.LogCaptureFixture
) -> None:
    stopped = packets_for_revolution(0.0, np.full(360, 1000))
    with caplog.at_level(logging.INFO, logger="voa_drivers.lds01.driver"):
        with Lds01Driver(str(link), stall_timeout_s=0.3) as drv:
            device.stream(stopped, repeat=True)
            deadline = time.monotonic() + TIMEOUT_SCAN_S
            while drv.stats().rejects["motor_stopped"] < 120:
                assert time.monotonic() < deadline, "waited for 120 zero-rpm packets"
                assert drv.read(timeout=0.1) is None
            assert drv.state is DriverState.MOTOR_STOPPED
            assert drv.read(timeout=0.4) is None
            # the motor start was re-sent (once per stall period) after the initial one
            got = device.read_commands(b"b")
            deadline = time.monotonic() + TIMEOUT_MASTER_BYTES_S
            while got.count(b"b") < 2 and time.monotonic() < deadline:
                drv.read(timeout=0.1)
                got += device.read_commands(b"b")
            assert got.count(b"b") >= 2, f"motor start not re-sent: {got!r}"
    recs = [r for r in caplog.records if "-> motor_stopped" in r.getMessage()]
    assert len(recs) == 1 and recs[0].levelno == logging.ERROR


def test_silence_gives_no_data_state_and_motor_kick(device: FakeLds, link: Path) -> None:
    with Lds01Driver(str(link), stall_timeout_s=0.2) as drv:
        device.read_commands(b"b")
        t0 = time.monotonic()
        assert drv.read(timeout=0.5) is None
        assert 0.45 <= time.monotonic() - t0 < 3.0  # waited the timeout (generous upper bound)
        assert drv.state is DriverState.NO_DATA
        assert b"b" in device.read_commands(b"b")


def test_device_disappears_and_comes_back(link: Path, caplog: pytest.LogCaptureFixture) -> None:
    ranges = _ranges(3)
    rev = packets_for_revolution(300.0, ranges)
    dev = FakeLds(link)
    with caplog.at_level(logging.DEBUG, logger="voa_drivers.lds01.driver"):
        drv = Lds01Driver(str(link), reconnect_initial_s=0.05, reconnect_max_s=0.2)
        try:
            dev.stream(rev * 2)
            _read_scans(drv, 2)
            dev.unplug()
            # several failed reopen attempts while the device is gone
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                assert drv.read(timeout=0.1) is None
            assert drv.state is DriverState.DISCONNECTED
            failed = [r for r in caplog.records if "reopen of" in r.getMessage()]
            assert len(failed) >= 3
            dev = FakeLds(link)  # plugged back in (same udev link, new tty)
            dev.stream(rev * 2, repeat=True)
            (scan,) = _read_scans(drv, 1)
            np.testing.assert_allclose(scan.ranges, ranges[::-1] * 1e-3, rtol=1e-6)
            assert b"b" in dev.read_commands(b"b")
            stats = drv.stats()
            assert stats.disconnects == 1 and stats.reconnects == 1
            assert drv.state is DriverState.STREAMING
        finally:
            drv.close()
            dev.unplug()
    changes = [r.getMessage() for r in caplog.records if r.levelno >= logging.INFO]
    assert sum("-> disconnected" in m for m in changes) == 1
    assert sum("disconnected -> connected" in m for m in changes) == 1


def test_missing_port_raises_init_error_from_cause(tmp_path: Path) -> None:
    with pytest.raises(DriverInitError, match="cannot open") as info:
        Lds01Driver(str(tmp_path / "nope"))
    assert isinstance(info.value.__cause__, (serial.SerialException, OSError))


def test_a_second_driver_on_the_same_port_cannot_open_it(device: FakeLds, link: Path) -> None:
    """The port is locked exclusively (#26 finding 5: a standalone lds01_driver and the
    launch's own on one port would share the byte stream and both lose packets)."""
    first = Lds01Driver(str(link))
    try:
        with pytest.raises(DriverInitError, match="cannot open") as info:
            Lds01Driver(str(link))
        assert "lock" in str(info.value.__cause__).lower()
    finally:
        first.close()
    Lds01Driver(str(link)).close()  # free again once the first one closed it


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="port"):
        Lds01Driver("")
    with pytest.raises(ValueError, match="range_min"):
        Lds01Driver("loop://", range_min=2.0, range_max=1.0)
    with pytest.raises(ValueError, match="timeout"):
        with Lds01Driver("loop://") as drv:
            drv.read(timeout=-1.0)


def _loop_ports() -> tuple[list, Any]:
    """A pyserial ``serial_factory`` for loop:// and the list of the ports it opened."""
    ports: list = []

    def factory(url: str, **kw):
        ports.append(serial.serial_for_url(url, **kw))
        return ports[-1]

    return ports, factory


#: s from the first beam of a revolution to the arrival of its last byte, all 60 packets in one
#: chunk at 300 rpm: 60 * 42 bytes at 10 / 230400 s, plus the 5 beams after beam 0 in packet 0.
FIRST_BEAM_TO_LAST_BYTE_S = 60 * 42 * 10 / 230400 + 5 * 60 / (300 * 360)


def _scans_after_clock_steps(
    steps: tuple[float, ...], ranges: np.ndarray
) -> tuple[list[tuple[Any, float]], Any, float]:
    """One revolution on loop:// after each step of the stamp clock: ``[(scan, clock)]``, the
    driver's stats and its ``now()`` at the end."""
    ports, factory = _loop_ports()
    wall = [1.0e9]
    out = []
    with Lds01Driver("loop://", serial_factory=factory, wall_clock=lambda: wall[0]) as drv:
        (loop,) = ports
        for step in steps:
            wall[0] += step
            loop.write(packets_for_revolution(300.0, ranges))  # the loop holds 4096 bytes
            (scan,) = _read_scans(drv, 1)
            out.append((scan, wall[0]))
        return out, drv.stats(), drv.now()


def test_loop_transport_and_stamps_following_a_wall_clock_step() -> None:
    """Same stream on pyserial's loop:// transport. The stamp is the first beam's time on the
    stamp clock read when the scan completes, so after a step of that clock (an NTP step, the
    ROS clock of the node) the next scans follow the new time, forward and back (#22)."""
    ranges = _ranges(4)
    # the clock stepped 1 h forward, then 2 h back
    out, stats, now = _scans_after_clock_steps((0.0, 3600.0, -7200.0), ranges)
    for scan, clock in out:
        np.testing.assert_allclose(scan.ranges, ranges[::-1] * 1e-3, rtol=1e-6)
        assert scan.scan_time == pytest.approx(0.2)
        # the first beam, ~0.11 s before the last byte arrived, on the clock as it is now
        age = clock - scan.stamp
        assert FIRST_BEAM_TO_LAST_BYTE_S - 1e-3 < age < FIRST_BEAM_TO_LAST_BYTE_S + 0.1, age
    stamps = [scan.stamp for scan, _ in out]
    assert now == out[-1][1]
    assert stamps[1] - stamps[0] == pytest.approx(3600.0, abs=0.1)
    assert stamps[2] - stamps[1] == pytest.approx(-7200.0, abs=0.1)
    assert stats.rejects["garbage"] == 1  # the looped-back motor start byte
    assert stats.stamps_corrected == 0


def test_a_stamp_a_few_ms_before_its_predecessor_is_put_just_after_it() -> None:
    """Bursty arrival can put a revolution's first-beam estimate before the previous one's: the
    scan is stamped 1 us after it and counted; a step back beyond MAX_STAMP_REORDER_S is the
    clock's and is followed (the step test above)."""
    from voa_drivers.lds01.driver import MAX_STAMP_REORDER_S

    # 20 ms back (well above the read jitter of the age, well below the threshold), then twice
    # the threshold back
    out, stats, _ = _scans_after_clock_steps((0.0, -0.02, -2 * MAX_STAMP_REORDER_S), _ranges(6))
    stamps = [scan.stamp for scan, _ in out]
    assert stamps[1] == pytest.approx(stamps[0] + 1e-6, abs=1e-9)
    assert stamps[2] < stamps[1] - MAX_STAMP_REORDER_S
    assert stats.stamps_corrected == 1


def test_checksum_option_is_plumbed_through_the_driver() -> None:
    """checksum=True rejects packets whose (unverified-algorithm) checksum does not match."""
    ports, factory = _loop_ports()
    ranges = _ranges(5)
    rev = bytearray(packets_for_revolution(300.0, ranges))
    rev[20 * 42 + 40] ^= 0xFF  # packet 20's checksum field
    for checksum, expect_rejects, expect_packets in ((False, 0, 60), (True, 1, 59)):
        ports.clear()
        with Lds01Driver(
            "loop://", serial_factory=factory, checksum=checksum, max_missing_packets=1
        ) as drv:
            ports[0].write(bytes(rev))
            (scan,) = _read_scans(drv, 1)
            assert scan.packets_received == expect_packets
            assert drv.stats().rejects["checksum"] == expect_rejects
