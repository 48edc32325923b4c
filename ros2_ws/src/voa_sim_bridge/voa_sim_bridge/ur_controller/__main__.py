"""Run a simulated UR5e controller (and optionally a simulated 2FG7) until interrupted.

Example::

    python -m voa_sim_bridge.ur_controller --script-port 30002 --rtde-port 30004 \\
        --dashboard-port 29999 --gripper-port 41414 --arm mujoco

Everything binds 127.0.0.1. The gripper is stepped by the controller's clock. URScript is also
served on ``--extra-script-ports`` (default 30001 and 30003, as on the controller, where ur_rtde's
control interface uploads its program), so ``ur_rtde`` clients work with their fixed ports.
``--arm mujoco`` drives the MuJoCo UR5e (and the 2FG7 fingers) of a table world instead of the
kinematic arm.
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading

import numpy as np

from ..twofg7_server import SimulatedTwoFG7
from .arm_backend import ArmBackend, GripperBackend, KinematicArmBackend, KinematicGripperBackend
from .controller import SimulatedURController


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--script-port", type=int, default=30002)
    ap.add_argument(
        "--extra-script-ports",
        type=int,
        nargs="*",
        default=[30001, 30003],
        help="more URScript ports (none: pass the flag without values)",
    )
    ap.add_argument("--arm", choices=("kinematic", "mujoco"), default="kinematic")
    ap.add_argument("--rtde-port", type=int, default=30004)
    ap.add_argument("--dashboard-port", type=int, default=29999)
    ap.add_argument("--gripper-port", type=int, default=41414, help="-1: no 2FG7 server")
    ap.add_argument("--realtime-factor", type=float, default=1.0)
    ap.add_argument("--unlock-delay", type=float, default=5.0, help="s before unlock works")
    ap.add_argument("--q0", type=float, nargs=6, default=None, help="initial joints (rad)")
    ap.add_argument("--object-width", type=float, default=None, help="object between fingers (m)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    q0 = None if args.q0 is None else np.array(args.q0)
    gripper: GripperBackend
    if args.arm == "mujoco":
        from ..mujoco_backend import MuJoCoArmBackend, MuJoCoGripperBackend
        from ..scene import build_world
        from ..world_config import WorldConfig

        world = build_world(WorldConfig(gripper="2fg7", camera=None, lidar=False))
        arm: ArmBackend = MuJoCoArmBackend(world, q0=q0)
        gripper = MuJoCoGripperBackend(world)
    else:
        arm = KinematicArmBackend(q0)
        gripper = KinematicGripperBackend(object_width=args.object_width)
    ctl = SimulatedURController(
        arm,
        script_port=args.script_port,
        extra_script_ports=tuple(args.extra_script_ports),
        rtde_port=args.rtde_port,
        dashboard_port=args.dashboard_port,
        realtime_factor=args.realtime_factor,
        unlock_delay=args.unlock_delay,
    )
    fg = None
    if args.gripper_port >= 0:
        fg = SimulatedTwoFG7(
            gripper,
            port=args.gripper_port,
            drive_backend=False,
        )
        ctl.add_stepper(fg.step)
    done = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: done.set())
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    with ctl:
        if fg is not None:
            fg.start()
        print(
            f"simulated UR5e ({args.arm}): script {ctl.script_port} "
            f"(+{', '.join(str(s.port) for s in ctl.extra_script_servers) or 'none'}), "
            f"RTDE {ctl.rtde_port}, dashboard "
            f"{ctl.dashboard_port}" + (f"; 2FG7 XML-RPC {fg.port}" if fg else ""),
            flush=True,
        )
        try:
            done.wait()
        finally:
            if fg is not None:
                fg.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
