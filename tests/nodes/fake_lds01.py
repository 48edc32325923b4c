"""An LDS-01 on a pty: ``python tests/nodes/fake_lds01.py LINK [--rpm 300]``.

Opens a pty pair, points the symlink ``LINK`` at its slave (as the udev rule points
``/dev/lds01`` at ``/dev/ttyUSB0``) and writes whole revolutions of the LDS-01 protocol
(``voa_drivers.lds01.protocol.packets_for_revolution``: 60 packets, 2520 bytes) in real time,
5 per second at 300 rpm, until SIGINT/SIGTERM; what the driver writes (motor start ``b`` /
stop ``e``) is read and dropped. Every beam reads ``--range-mm`` (default 2000 mm).
"""

from __future__ import annotations

import argparse
import os
import pty
import select
import signal
import sys
import threading
import time
import tty
from pathlib import Path


def main(argv: list[str]) -> int:
    import numpy as np

    from voa_drivers.lds01.protocol import packets_for_revolution

    ap = argparse.ArgumentParser()
    ap.add_argument("link")
    ap.add_argument("--rpm", type=float, default=300.0)
    ap.add_argument("--range-mm", type=int, default=2000)
    args = ap.parse_args(argv)
    master, slave = pty.openpty()
    tty.setraw(slave)
    link = Path(args.link)
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(os.ttyname(slave))
    done = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: done.set())
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    rev = packets_for_revolution(args.rpm, np.full(360, args.range_mm))
    period = 60.0 / args.rpm
    print(
        f"fake LDS-01 on {link} -> {os.ttyname(slave)}, {1 / period:.1f} revolutions/s", flush=True
    )
    t_next = time.monotonic()
    written = 0
    while not done.is_set():
        r, _, _ = select.select([master], [], [], 0)
        if r:
            os.read(master, 1024)  # the driver's motor commands
        view = memoryview(rev)
        # Spread one revolution over its period in 10 chunks (as the device streams it).
        for i in range(10):
            chunk = view[i * 252 : (i + 1) * 252]
            _, w, _ = select.select([], [master], [], 0.05)
            if w:
                try:
                    os.write(master, chunk)
                    written += len(chunk)
                except OSError:
                    pass
            t_next += period / 10
            time.sleep(max(0.0, t_next - time.monotonic()))
    link.unlink(missing_ok=True)
    print(f"fake LDS-01 stopped after {written} bytes", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
