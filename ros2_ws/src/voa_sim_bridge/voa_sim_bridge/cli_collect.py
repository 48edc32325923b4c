"""``voa collect ARTIFACT --out BAG [--backend mujoco|predicted] [--noise STD] [--seed S]``.

The paper's data protocol in simulation (every pose x every sensor configuration) into a
dataset bag (:mod:`voa_sim_bridge.collect`; the bag format is :mod:`voa_core.dataset`).

Registration: this package declares ``collect = voa_sim_bridge.cli_collect:add_parser`` in the
``voa_core.cli`` entry-point group; the same command runs as ``python -m
voa_sim_bridge.cli_collect ARTIFACT --out BAG``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from voa_sim_bridge import OBSERVATION_BACKENDS, TWIN_PROFILE_NAMES

__all__ = ["add_parser", "main", "run"]


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("artifact", help="object-model artifact directory (voa prepare)")
    p.add_argument("--out", required=True, help="dataset bag directory to create")
    p.add_argument(
        "--backend",
        choices=OBSERVATION_BACKENDS,
        default="mujoco",
        help="observation source: MuJoCo ray casting / rendering, or the artifact's predicted "
        "observations plus noise",
    )
    p.add_argument("--noise", type=float, default=0.0, help="Gaussian noise std of readings (m)")
    p.add_argument(
        "--placement-xy", type=float, default=0.0, help="object placement error std (m, mujoco)"
    )
    p.add_argument(
        "--placement-yaw", type=float, default=0.0, help="object placement error std (rad)"
    )
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    p.add_argument(
        "--profile",
        choices=TWIN_PROFILE_NAMES,
        default="ideal",
        help="the twin's imperfections (sensor, placement, mesh scale, calibration errors); "
        "'lab' matches the paper's lab Table I for HOLDER (docs/reproduction.md)",
    )
    p.add_argument(
        "--drops",
        type=int,
        default=0,
        help="also drop the object N times from the drop prior and read it where it rests "
        "from every configuration (off-grid readings for voa calibrate; mujoco only)",
    )
    p.add_argument(
        "--collision",
        choices=["auto", "hull", "coacd"],
        default="auto",
        help="the drops' contact geometry: auto (CoACD parts for a non-convex mesh, as "
        "sim_world and voa trial drop), the convex hull, or CoACD (needs coacd)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary line")
    p.set_defaults(func=run)


def add_parser(subparsers: Any) -> None:
    """Add the ``collect`` subcommand to a ``voa`` subparsers object."""
    p = subparsers.add_parser(
        "collect", help="simulate every pose x configuration into a dataset bag"
    )
    _configure(p)


def run(args: argparse.Namespace) -> int:
    """Handler of ``voa collect``; returns the exit code."""
    from voa_core.artifact import load_artifact
    from voa_sim_bridge.collect import collect_dataset

    t0 = time.perf_counter()
    model = load_artifact(args.artifact)
    if not math.isfinite(args.noise) or args.noise < 0:
        raise ValueError("--noise must be a finite value >= 0")
    if args.drops < 0:
        raise ValueError("--drops must be >= 0")
    out = collect_dataset(
        model,
        args.out,
        backend=args.backend,
        noise_std=args.noise,
        placement_xy=float(args.placement_xy),
        placement_yaw=float(args.placement_yaw),
        seed=args.seed,
        profile=args.profile,
        drops=int(args.drops),
        collision=args.collision,
        progress=not args.quiet,
    )
    if not args.quiet:
        print(
            f"wrote {out}: {model.object_id}/{model.sensor_type}, {model.n_poses} poses x "
            f"{model.n_configs} configurations ({args.backend}, twin profile {args.profile}) "
            f"in {time.perf_counter() - t0:.1f} s"
        )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry point (``python -m voa_sim_bridge.cli_collect``)."""
    p = argparse.ArgumentParser(prog="voa collect", description=__doc__.splitlines()[2])
    _configure(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except (ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"voa collect: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
