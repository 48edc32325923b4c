"""``voa grasp-scores MODEL_DIR --trials N --noise STD [--protocol paper|actor] [--prior-strength K]
[--workers W] [--scheduler A] [--seed S] [--adaptive WIDTH] [--chunk-dir DIR]`` and
``voa grasp-scores MODEL_DIR --select analytic|mujoco``.

Runs every grasp of an object-model artifact on every pose in MuJoCo
(:mod:`voa_sim_bridge.trial_runs`) and stores the counts in the artifact
(``grasp_score_successes`` / ``grasp_score_trials`` in ``arrays.npz``, the 95 % Wilson interval
``grasp_score_interval``, and the ``model.yaml`` ``grasp_scores`` section: settings, smoothing,
provenance, sha256; :mod:`voa_core.grasp_source`). The active scores ``grasp_scores`` become
the MuJoCo ones, ``(s + K a) / (n + K)`` with the spec's analytic scores ``a`` as the prior
(``--prior-strength K``, default 0: the success fraction; ``--prior-strength fit`` fits ``K`` by
the beta-binomial marginal likelihood of the attempts, :func:`voa_core.grasp_source.
fit_prior_strength`, and needs ``--trials 2`` or more), and ``grasp_scores.source`` says
``mujoco``; the spec's scores stay as ``grasp_scores_analytic``. ``--select`` switches the
source without running anything.

``--protocol``: ``paper`` (default; the paper's simulation, ``TrialParams`` defaults) or
``actor`` (the actor's own execution, what ``voa trial`` attempts:
:func:`voa_sim_bridge.trial_runs.execution_setup`). ``--scale-spread STD`` (``actor`` only)
runs the ``--trials`` attempts of a pair on as many objects, scaled by stratified draws of
``1 + N(0, STD^2)`` (:func:`voa_sim_bridge.trial_runs.scale_draws`; the twin's ``lab``
profile draws its day's object scale with STD 0.01), so a grasp that works only on the exact
mesh scores below one that works on the object of any day. The trials run in chunks of pairs kept in
``--chunk-dir`` (default ``MODEL_DIR/trial_chunks``): a rerun with the same settings resumes
from the finished ones (:mod:`voa_sim_bridge.trial_chunks`).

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


def _prior_strength(text: str) -> float | str:
    """``--prior-strength``: a number ``K >= 0`` or ``fit``."""
    if text == "fit":
        return text
    try:
        k = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0 or 'fit', got {text!r}") from None
    if not (np.isfinite(k) and k >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0 or 'fit', got {text!r}")
    return k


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
        choices=["auto", "hull", "coacd"],
        default=None,
        help="object contact geometry: convex hull, a CoACD decomposition (needs coacd), or "
        "auto (CoACD for a non-convex mesh, as the simulator; actor protocol only); default "
        "hull (paper) / auto (actor)",
    )
    p.add_argument(
        "--protocol",
        choices=["paper", "actor"],
        default="paper",
        help="attempt protocol: the paper's simulation, or the actor's own execution (the "
        "attempts of voa trial)",
    )
    p.add_argument(
        "--prior-strength",
        type=_prior_strength,
        default=0.0,
        metavar="K",
        help="pseudo-attempts at the spec's analytic score (Beta prior); 0: success fraction; "
        "fit: by the beta-binomial likelihood of the attempts (needs --trials >= 2)",
    )
    p.add_argument(
        "--prior-mean",
        choices=["analytic", "calibrated"],
        default="analytic",
        help="the Beta prior's mean: the spec's analytic score, or that score mapped to the "
        "success rate the attempts show at it (isotonic; kept in the artifact)",
    )
    p.add_argument(
        "--scale-spread",
        type=float,
        default=0.0,
        metavar="STD",
        help="actor protocol: run the --trials attempts of a pair on objects scaled by "
        "stratified draws of 1 + N(0, STD^2), one attempt each (the lab twin's object scale "
        "error: 0.01); 0: the mesh's own scale",
    )
    p.add_argument(
        "--select",
        choices=["analytic", "mujoco"],
        default=None,
        help="only switch the artifact's active grasp scores to this source (no trials)",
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
    collision: str | None = None,
    progress: bool = False,
    adaptive: float | None = None,
    chunk_dir: str | Path | None = None,
    chunk_pairs: int = 16,
    method: str = "fast",
    protocol: str = "paper",
    prior_strength: float | str = 0.0,
    scale_spread: float = 0.0,
    prior_mean: str = "analytic",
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
    collision : {"auto", "hull", "coacd"} or None
        Object contact geometry (None: ``hull`` for ``paper``, ``auto`` for ``actor``).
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
    protocol : {"paper", "actor"}
        :func:`voa_sim_bridge.trial_runs.protocol_setup`.
    prior_strength : float or "fit"
        ``K >= 0``, pseudo-attempts at the spec's analytic score, or ``"fit"``: the ``K`` of
        :func:`voa_core.grasp_source.fit_prior_strength` on these attempts (its result is kept
        in the provenance, ``prior_strength_fit``).
    prior_mean : {"analytic", "calibrated"}
        The prior's mean: the analytic score, or
        :func:`voa_core.grasp_source.fit_prior_map`'s calibration of it on these attempts
        (fitted before ``K``).
    scale_spread : float
        ``>= 0``; with ``actor``, attempt ``t`` of every pair runs on the object scaled by
        :func:`voa_sim_bridge.trial_runs.scale_draws` ``(scale_spread, trials)[t]``.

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
    from voa_core.grasp_source import (
        MujocoScores,
        calibrated_prior_mean,
        fit_prior_map,
        fit_prior_strength,
    )
    from voa_sim_bridge.trial_runs import (
        protocol_setup,
        run_grasp_trials_result,
        run_scaled_grasp_trials_result,
        scale_draws,
    )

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
    fit_strength = prior_strength == "fit"
    if fit_strength:
        if trials < 2:
            raise ValueError(
                "--prior-strength fit needs --trials 2 or more (one attempt per pair says "
                "nothing about the prior strength)"
            )
    elif isinstance(prior_strength, str) or not (
        np.isfinite(prior_strength) and prior_strength >= 0
    ):
        raise ValueError("--prior-strength must be a finite number >= 0 or 'fit'")
    if prior_mean not in ("analytic", "calibrated"):
        raise ValueError("--prior-mean must be analytic or calibrated")
    if not (np.isfinite(scale_spread) and scale_spread >= 0):
        raise ValueError("--scale-spread must be a finite number >= 0")
    if scale_spread > 0 and protocol != "actor":
        raise ValueError("--scale-spread needs --protocol actor (the closed loop's object)")
    if scale_spread > 0 and adaptive is not None:
        raise ValueError("--scale-spread and --adaptive cannot be combined")
    coll = collision or ("auto" if protocol == "actor" else "hull")
    t0 = time.perf_counter()
    model = load_artifact(model_dir, mmap=False)
    if model.mujoco_scores is not None:
        prior = model.mujoco_scores.prior
    elif model.grasp_score_source == "analytic":
        prior = np.asarray(model.grasp_scores, dtype=np.float64)
    else:
        raise ValueError(
            f"{model_dir} holds MuJoCo scores without the spec's analytic ones (written before "
            "the grasp_scores section): rebuild it with voa prepare"
        )
    run_options: dict[str, Any] = {
        "progress": progress,
        "chunk_pairs": chunk_pairs,
        "chunk_dir": str(chunk_dir if chunk_dir is not None else Path(model_dir) / "trial_chunks"),
        "method": method,
    }
    scales = scale_draws(scale_spread, trials) if scale_spread > 0 else None
    if scales is None:
        trial_model, params = protocol_setup(
            model, protocol, gripper=gripper, mass=mass, collision=coll
        )
        res = run_grasp_trials_result(
            trial_model,
            trials,
            noise,
            workers,
            scheduler,
            seed=seed,
            params=params,
            adaptive=adaptive,
            **run_options,
        )
    else:
        res, params = run_scaled_grasp_trials_result(
            model,
            scales,
            noise,
            workers,
            scheduler,
            seed=seed,
            mass=mass,
            collision=coll,
            **run_options,
        )
    fitted: dict[str, Any] = {}
    prior_map = (
        fit_prior_map(res.successes, res.trials, prior) if prior_mean == "calibrated" else None
    )
    if fit_strength:
        mean = calibrated_prior_mean(prior, prior_map)
        fit = fit_prior_strength(res.successes, res.trials, mean)
        strength = fit.strength
        fitted = {"prior_strength_fit": fit.as_dict()}
    else:
        strength = float(prior_strength)
    elapsed = time.perf_counter() - t0
    scores = MujocoScores(
        successes=res.successes,
        trials=res.trials,
        prior=prior,
        prior_strength=strength,
        prior_map=prior_map,
        params={
            "protocol": protocol,
            "trials": int(trials),
            "noise": float(noise),
            "seed": int(seed),
            "gripper": params.gripper,
            "mass": float(mass),
            "collision": coll,
            "adaptive": None if adaptive is None else float(adaptive),
            "scale_spread": float(scale_spread),
            "scales": None if scales is None else [float(v) for v in scales],
            "method": method,
            "approach_distance": float(params.approach_distance),
            "lift_height": float(params.lift_height),
        },
        provenance={
            "command": "voa grasp-scores",
            "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "attempts": int(res.trials.sum()),
            "decided_without_physics": int(res.skipped.sum()),
            "chunks": f"{res.resumed_chunks}/{res.total_chunks} resumed",
            "elapsed_s": round(float(elapsed), 1),
            **fitted,
        },
    )
    gamma = scores.scores()
    save_artifact(
        model_dir,
        replace(
            model,
            grasp_scores=gamma,
            grasp_score_source="mujoco",
            mujoco_scores=scores,
            grasp_score_trials=res.trials,
            grasp_score_interval=res.interval,
        ),
    )
    width = res.interval[..., 1] - res.interval[..., 0]
    how = f"{trials} trials" + (f" max, adaptive {adaptive}" if adaptive else "")
    if scales is not None:
        how += f" on objects scaled {scales.min():.4f}-{scales.max():.4f}"
    if fit_strength:
        bound = ", at the search bound: K not identified" if fit.at_bound else ""
        how_k = f"fitted prior strength {strength:.3g} ({fit.informative_pairs} pairs{bound})"
    else:
        how_k = f"prior strength {strength:g}"
    if prior_map is not None:
        how_k += " towards the calibrated analytic score"
    return (
        f"wrote MuJoCo grasp scores {gamma.shape[0]} poses x {gamma.shape[1]} grasps "
        f"({protocol} protocol, {how}"
        f", noise {noise}, {params.gripper}, {how_k}) into "
        f"{model_dir} (grasp_scores.source: mujoco) in {elapsed:.1f} s; "
        f"mean {gamma.mean():.3f}; {int(res.trials.sum())} trials run "
        f"({int(res.skipped.sum())} decided without physics), mean Wilson width "
        f"{float(np.mean(width)):.3f}; {res.resumed_chunks}/{res.total_chunks} chunks resumed"
    )


def run(args: argparse.Namespace) -> int:
    """Handler of ``voa grasp-scores``: returns the exit code."""
    if args.select is not None:
        from voa_core.artifact import select_grasp_scores

        m = select_grasp_scores(args.model_dir, args.select)
        if not args.quiet:
            print(
                f"{args.model_dir}: grasp_scores.source is {m.grasp_score_source} "
                f"(mean {float(np.mean(m.grasp_scores)):.3f})"
            )
        return 0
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
        protocol=args.protocol,
        prior_strength=args.prior_strength,
        scale_spread=args.scale_spread,
        prior_mean=args.prior_mean,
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
