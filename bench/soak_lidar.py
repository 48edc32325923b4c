"""An LDS-01 on a pseudo-terminal for the soak run: the simulated scan, on the device's wire.

The simulator's scans (``sim_world`` remapped off the graph's ``scan`` topic) are encoded as
LDS-01 revolutions (:func:`voa_drivers.lds01.protocol.packets_for_revolution`, 60 packets of
6 beams, device beam order, mm) and written to the master side of a pty; the real
``lds01_driver`` node reads the slave side through a stable link (as ``/dev/lds01`` in the lab)
and publishes the graph's ``scan``. Unplugging closes both ends of the pty and removes the link
(the driver's open port fails, as a pulled USB cable makes ``/dev/ttyUSB0`` vanish); replugging
opens a new pty behind the same link, so the driver must find the device again on its own.
"""

from __future__ import annotations

import errno
import os
import pty
import tty
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from voa_drivers.lds01.protocol import packets_for_revolution

__all__ = ["LDS01_RPM", "PtyLidar", "device_ranges_mm"]

#: Motor speed written in every packet (the LDS-01's nominal 300 rpm = 5 Hz, the sim's rate).
LDS01_RPM = 300.0
#: Largest range the device's 16-bit field holds (mm).
MAX_RANGE_MM = 0xFFFF


def device_ranges_mm(ranges_m: ArrayLike, range_min: float, range_max: float) -> np.ndarray:
    """REP 117 ranges of a 360-beam scan (beam i counter-clockwise, m) -> (360,) int device
    ranges in mm, in the device's clockwise order (the driver publishes ``ranges[359 - i]``).

    No return (+inf, NaN or beyond ``range_max``) becomes 0, what the device sends; a finite
    range below ``range_min`` (too close, -inf) is kept (at least 1 mm) so the driver maps it
    to -inf itself.
    """
    r = np.asarray(ranges_m, dtype=np.float64)
    if r.shape != (360,):
        raise ValueError(f"an LDS-01 revolution has 360 beams, got shape {r.shape}")
    mm = np.zeros(360, dtype=np.int64)
    finite = np.isfinite(r) & (r <= range_max)
    mm[finite] = np.clip(np.rint(r[finite] * 1000.0), 1, MAX_RANGE_MM).astype(np.int64)
    mm[np.isneginf(r)] = 1
    del range_min  # below range_min stays as measured: the driver's REP 117 rule applies
    return mm[::-1].copy()


class PtyLidar:
    """A pluggable LDS-01 behind ``link`` (a symlink to the pty's slave device).

    Parameters
    ----------
    link : path
        Where the driver's ``port`` parameter points (created on plug, removed on unplug).
    """

    def __init__(self, link: str | Path) -> None:
        self.link = Path(link)
        self._master: int | None = None
        self._slave: int | None = None
        self.revolutions_written = 0
        self.revolutions_dropped = 0  # written while unplugged, or the pty buffer was full
        self.plugs = 0
        self.unplugs = 0
        self.packets_lost = 0  # packets the twin lost (all beams NaN), not sent

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def plug(self) -> None:
        """A new pty behind ``link`` (the device appears again)."""
        if self.plugged:
            return
        master, slave = pty.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        tmp = self.link.with_name(self.link.name + ".new")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(os.ttyname(slave))
        tmp.replace(self.link)
        self.plugs += 1

    def unplug(self) -> None:
        """Remove the device: the link goes, both pty ends close (the driver's reads fail)."""
        if not self.plugged:
            return
        self.link.unlink(missing_ok=True)
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None
        self.unplugs += 1

    def write_scan(self, ranges_m: ArrayLike, range_min: float, range_max: float) -> bool:
        """Send one revolution; False when unplugged or the driver is not reading (full pty)."""
        if self._master is None:
            self.revolutions_dropped += 1
            return False
        data = packets_for_revolution(LDS01_RPM, device_ranges_mm(ranges_m, range_min, range_max))
        # a packet whose beams are all NaN (the twin's lost packet) is not sent at all, as a
        # packet lost on the serial link: the driver then reports its beams NaN itself
        lost = np.isnan(np.asarray(ranges_m, dtype=np.float64))[::-1].reshape(60, 6).all(axis=1)
        if lost.any():
            size = len(data) // 60
            data = b"".join(data[i * size : (i + 1) * size] for i in range(60) if not lost[i])
            self.packets_lost += int(lost.sum())
        try:
            n = os.write(self._master, data)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EIO):
                raise
            self.revolutions_dropped += 1
            return False
        if n < len(data):  # partial: the rest would split a packet; the driver resyncs
            self.revolutions_dropped += 1
            return False
        self.revolutions_written += 1
        return True

    def drain_commands(self) -> bytes:
        """Bytes the driver sent to the device (motor start ``b``, stop ``e``)."""
        if self._master is None:
            return b""
        out = b""
        while True:
            try:
                chunk = os.read(self._master, 1024)
            except OSError:
                return out
            if not chunk:
                return out
            out += chunk

    def close(self) -> None:
        self.unplug()
