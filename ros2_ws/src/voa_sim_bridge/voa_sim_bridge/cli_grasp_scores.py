"""``voa grasp-scores MODEL_DIR --trials N --noise STD [--workers W] [--scheduler A] [--seed S]
[--adaptive WIDTH] [--chunk-dir DIR]``.

Runs every grasp of an object-model artifact on every pose in MuJoCo
(:mod:`voa_sim_bridge.grasp_trials`) and writes the (P, G) success-fraction matrix into the
artifact (``grasp_scores`` in ``arrays.npz``, with ``grasp_score_trials``, the attempts behind
each cell, and ``grasp_score_interval``, its 95 % Wilson interval; ``grasp_provider`` in
``model.yaml`` records the provider ``mujoco`` and its parameters). The trials run in chunks of
pairs kept in ``--chunk-dir`` (default ``MODEL_DIR/trial_chunks``): a rerun with the same
settings resumes from the finished ones (:mod:`voa_sim_bridge.trial_chunks`).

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

import numpy as np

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
    p.add_argument(
        "--adaptive",
        type=float,
        default=None,
        metavar="WIDTH",
        help="stop a pair's trials once its 95%% Wilson interval is narrower than WIDTH "
        "(at least 10 trials; off by default)",
    )
    p.add_argument(
        "--chunk-dir",
        default=None,
        help="folder of finished trial chunks, for resuming (default MODEL_DIR/trial_chunks)",
    )
    p.add_argument("--chunk-pairs", type=int, default=16, help="pose-grasp pairs per task")
    p.add_argument(
        "--method",
        choices=["fast", "reference"],
        default="fast",
        help="trial code path: fast (early stop, no-physics misses) or the pre-#16 reference",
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
    adaptive: float | None = None,
    chunk_dir: str | Path | None = None,
    chunk_pairs: int = 16,
    method: str = "fast",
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
    adaptive : float or None
        Wilson-interval width at which a pair's trials stop (None: always ``trials``).
    chunk_dir : path or None
        Folder of finished chunks (None: ``MODEL_DIR/trial_chunks``).
    chunk_pairs : int
        Pairs per task.
    method : {"fast", "reference"}
        Trial code path (:func:`voa_sim_bridge.grasp_trials.run_trial`).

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
    from voa_sim_bridge.trial_runs import run_grasp_trials_result, trial_setup

    if trials < 1:
        raise ValueError("--trials must be >= 1")
    if noise < 0:
        raise ValueError("--noise must be >= 0")
    if workers < 1:
        raise ValueError("--workers must be >= 1")
    if adaptive is not None and not 0 < adaptive <= 1:
        raise ValueError("--adaptive must be in (0, 1]")
    if method not in ("fast", "reference"):
        raise ValueError("--method must be fast or reference")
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
    res = run_grasp_trials_result(
        trial_model,
        trials,
        noise,
        workers,
        scheduler,
        seed=seed,
        params=params,
        progress=progress,
        adaptive=adaptive,
        chunk_pairs=chunk_pairs,
        chunk_dir=str(chunk_dir if chunk_dir is not None else Path(model_dir) / "trial_chunks"),
        method=method,  # type: ignore[arg-type]
    )
    gamma = res.gamma
    provider = {
        "provider": "mujoco",
        "params": {
            "trials": int(trials),
            "noise": float(noise),
            "seed": int(seed),
            "gripper": params.gripper,
            "mass": float(mass),
            "collision": collision,
            "adaptive": None if adaptive is None else float(adaptive),
            "method": method,
        },
    }
    save_artifact(
        model_dir,
        replace(
            model,
            grasp_scores=gamma,
            grasp_provider=provider,
            grasp_score_trials=res.trials,
            grasp_score_interval=res.interval,
        ),
    )
    width = res.interval[..., 1] - res.interval[..., 0]
    return (
        f"wrote grasp scores {gamma.shape[0]} poses x {gamma.shape[1]} grasps "
        f"({trials} trials{' max, adaptive ' + str(adaptive) if adaptive else ''}, noise "
        f"{noise}, {params.gripper}) into {model_dir} in {time.perf_counter() - t0:.1f} s; "
        f"mean {gamma.mean():.3f}; {int(res.trials.sum())} trials run "
        f"({int(res.skipped.sum())} decided without physics), mean Wilson width "
        f"{float(np.mean(width)):.3f}; {res.resumed_chunks}/{res.total_chunks} chunks resumed"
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
        adaptive=args.adaptive,
        chunk_dir=args.chunk_dir,
        chunk_pairs=args.chunk_pairs,
        method=args.method,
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
