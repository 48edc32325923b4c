"""``voa grasp-scores MODEL_DIR --trials N --noise STD [--workers W] [--scheduler A] [--seed S]``.

Runs every grasp of an object-model artifact on every pose in MuJoCo
(:mod:`voa_sim_bridge.grasp_trials`) and writes the (P, G) success-fraction matrix into the
artifact (``grasp_scores`` in ``arrays.npz``; ``grasp_provider`` in ``model.yaml`` records the
provider ``mujoco`` and its parameters).

Registration: ``voa_core.cli`` discovers commands through the ``voa_core.cli`` entry-point
group; this package declares ``grasp-scores = voa_sim_bridge.cli_grasp_scores:add_parser``.
Without the entry point the same command runs as ``python -m voa_sim_bridge.cli_grasp_scores
MODEL_DIR ...``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

__all__ = ["add_parser", "main", "run", "write_grasp_scores"]


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("model_dir", metavar="MODEL_DIR", help="object-model artifact directory")
    p.add_argument("--trials", type=int, default=100, help="attempts per pose-grasp pair")
    p.add_argument(
        "--noise", type=float, default=0.0, help="pose noise std (x, y in m; yaw in rad)"
    )
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    p.add_argument("--seed", type=int, default=0, help="root seed")
    p.add_argument(
        "--gripper",
        choices=["auto", "2f85", "2fg7"],
        default="auto",
        help="simulated gripper (auto: from the artifact's gripper model)",
    )
    p.add_argument("--mass", type=float, default=0.15, help="object mass (kg)")
    p.add_argument(
        "--collision",
        choices=["hull", "coacd"],
        default="hull",
        help="object contact geometry: convex hull, or a CoACD decomposition (needs coacd)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=run)


def add_parser(subparsers: Any) -> None:
    """Add the ``grasp-scores`` subcommand to a ``voa`` subparsers object."""
    p = subparsers.add_parser(
        "grasp-scores", help="grasp-score matrix by MuJoCo grasp trials, written into the artifact"
    )
    _configure(p)


def write_grasp_scores(
    model_dir: str | Path,
    *,
    trials: int = 100,
    noise: float = 0.0,
    workers: int = 1,
    scheduler: str | None = None,
    seed: int = 0,
    gripper: str = "auto",
    mass: float = 0.15,
    collision: str = "hull",
    progress: bool = False,
) -> str:
    """Run the MuJoCo grasp trials of an artifact and write the scores into it.

    Parameters
    ----------
    model_dir : path
        Object-model artifact directory (rewritten in place).
    trials : int
        Attempts per pose-grasp pair, >= 1.
    noise : float
        Pose noise std of the trials (x, y [m]; yaw [rad]), >= 0.
    workers : int
        Local worker processes, >= 1.
    scheduler : str or None
        Dask scheduler address (``tcp://host:port``) instead of local workers.
    seed : int
        Root seed.
    gripper : {"auto", "2f85", "2fg7"}
        Simulated gripper (auto: from the artifact's gripper model).
    mass : float
        Object mass [kg].
    collision : {"hull", "coacd"}
        Object contact geometry.
    progress : bool
        Progress bar.

    Returns
    -------
    str
        One summary line: what was written where, the mean score and the time taken.

    Raises
    ------
    ValueError
        For a parameter out of range.
    """
    from voa_core.artifact import load_artifact, save_artifact
    from voa_sim_bridge.grasp_trials import run_grasp_trials, trial_setup

    if trials < 1:
        raise ValueError("--trials must be >= 1")
    if noise < 0:
        raise ValueError("--noise must be >= 0")
    if workers < 1:
        raise ValueError("--workers must be >= 1")
    t0 = time.perf_counter()
    model = load_artifact(model_dir, mmap=False)
    trial_model, params = trial_setup(
        model.mesh,
        model.stable.transforms,
        model.pose_set.as_array(),
        model.grasps.poses,
        model.grasps.widths,
        model.gripper,
        gripper_choice=gripper,
        mass=mass,
        collision=collision,
    )
    gamma = run_grasp_trials(
        trial_model,
        trials,
        noise,
        workers,
        scheduler,
        seed=seed,
        params=params,
        progress=progress,
    )
    provider = {
        "provider": "mujoco",
        "params": {
            "trials": int(trials),
            "noise": float(noise),
            "seed": int(seed),
            "gripper": params.gripper,
            "mass": float(mass),
            "collision": collision,
        },
    }
    save_artifact(model_dir, replace(model, grasp_scores=gamma, grasp_provider=provider))
    return (
        f"wrote grasp scores {gamma.shape[0]} poses x {gamma.shape[1]} grasps "
        f"({trials} trials, noise {noise}, {params.gripper}) into "
        f"{model_dir} in {time.perf_counter() - t0:.1f} s; mean {gamma.mean():.3f}"
    )


def run(args: argparse.Namespace) -> int:
    """Handler of ``voa grasp-scores``: returns the exit code."""
    summary = write_grasp_scores(
        args.model_dir,
        trials=args.trials,
        noise=args.noise,
        workers=args.workers,
        scheduler=args.scheduler,
        seed=args.seed,
        gripper=args.gripper,
        mass=args.mass,
        collision=args.collision,
        progress=not args.quiet,
    )
    if not args.quiet:
        print(summary)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry point (``python -m voa_sim_bridge.cli_grasp_scores``)."""
    parser = argparse.ArgumentParser(
        prog="voa grasp-scores", description="grasp-score matrix by MuJoCo grasp trials"
    )
    _configure(parser)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, FileNotFoundError) as exc:
        print(f"voa grasp-scores: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
