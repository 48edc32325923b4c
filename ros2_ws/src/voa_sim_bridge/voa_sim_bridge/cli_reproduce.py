"""``voa reproduce --out DIR``: the paper's whole protocol in simulation, then the evaluation.

For every shipped spec ``<object>_<sensor>`` (five objects x lidar and depth camera by
default): ``voa prepare`` (the artifact, with the spec's grasp scores: analytic by default),
optionally ``voa grasp-scores --trials N`` (MuJoCo grasp trials, the paper's protocol with
``--trials 100``; with ``--scheduler tcp://host:port`` on a Dask cluster, with ``--adaptive W``
stopping a pair once its Wilson interval is narrower than W; finished chunks of pairs are kept
in ``DIR/trials/<name>`` and a rerun resumes from them), ``voa collect`` (MuJoCo ray casting /
rendering of every pose from every configuration, with Gaussian sensor noise), and finally one
``voa evaluate`` over all dataset bags: ``DIR/report.md`` with Table I per object and Table II
with the AVG rows.

The collection stays local: it takes seconds per spec (ray casting and offscreen rendering of
|P| x |X| observations), not worth a cluster round trip.

Layout: ``DIR/artifacts/<name>``, ``DIR/bags/<name>``, ``DIR/trials/<name>`` (trial chunks),
``DIR/report.md``, ``DIR/tables.json``,
``DIR/plots/``, ``DIR/reproduce.yaml`` (settings and the time of every step). The report
states the grasp-score provider and the noise used.

Registration: this package declares ``reproduce = voa_sim_bridge.cli_reproduce:add_parser`` in
the ``voa_core.cli`` entry-point group. Each step is a Python call with typed arguments:
:func:`voa_core.artifact.build_model`, :func:`voa_sim_bridge.cli_grasp_scores.write_grasp_scores`,
:func:`voa_sim_bridge.collect.collect_dataset` and :func:`voa_core.cli_evaluate.evaluate`.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path
from typing import Any

import yaml

from voa_sim_bridge import OBSERVATION_BACKENDS

__all__ = ["OBJECTS", "SENSORS", "add_parser", "run"]

#: The paper's five objects (HOLDER, EXPO marker, MOUSE, CUP, FLASK) as shipped spec names.
OBJECTS = ("endstop_holder", "marker", "mouse", "mug", "spray_flask")
SENSORS = ("lidar", "depth")


def add_parser(subparsers: Any) -> None:
    """Register ``voa reproduce``."""
    p = subparsers.add_parser(
        "reproduce", help="prepare, collect (MuJoCo) and evaluate every object and sensor"
    )
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--objects", default=",".join(OBJECTS), help="comma-separated shipped objects")
    p.add_argument("--sensors", default=",".join(SENSORS), help="comma-separated: lidar,depth")
    p.add_argument(
        "--trials",
        type=int,
        default=0,
        help="MuJoCo grasp trials per pose-grasp pair (0: the spec's grasp scores, analytic; "
        "100: the paper's protocol)",
    )
    p.add_argument(
        "--trial-noise", type=float, default=0.0, help="pose noise of the trials (m/rad)"
    )
    p.add_argument("--workers", type=int, default=1, help="worker processes for the trials")
    p.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address (tcp://host:port): the grasp trials run on that cluster",
    )
    p.add_argument(
        "--adaptive",
        type=float,
        default=None,
        metavar="WIDTH",
        help="stop a pair's trials once its 95%% Wilson interval is narrower than WIDTH",
    )
    p.add_argument(
        "--specs",
        default=None,
        help="folder of <object>_<sensor>.yaml specs to use instead of the shipped ones",
    )
    p.add_argument(
        "--lidar-noise", type=float, default=0.005, help="simulated lidar range noise std (m)"
    )
    p.add_argument("--depth-noise", type=float, default=0.002, help="simulated depth noise std (m)")
    p.add_argument(
        "--placement-xy", type=float, default=0.002, help="object placement error std (m)"
    )
    p.add_argument(
        "--placement-yaw", type=float, default=0.02, help="object placement error std (rad)"
    )
    p.add_argument("--backend", choices=OBSERVATION_BACKENDS, default="mujoco")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``voa reproduce``; returns the exit code of the evaluation."""
    from voa_core.artifact import build_model, load_artifact, save_artifact
    from voa_core.cli_evaluate import evaluate
    from voa_core.spec import load_spec
    from voa_sim_bridge.cli_grasp_scores import write_grasp_scores
    from voa_sim_bridge.collect import collect_dataset

    objects = [o for o in args.objects.split(",") if o]
    sensors = [s for s in args.sensors.split(",") if s]
    bad = [s for s in sensors if s not in SENSORS]
    if bad or not objects or not sensors:
        raise ValueError(f"--sensors must be among {SENSORS}, --objects non-empty")
    if args.trials < 0 or args.lidar_noise < 0 or args.depth_noise < 0:
        raise ValueError("--trials and the noise levels must be >= 0")
    out = Path(args.out)
    (out / "artifacts").mkdir(parents=True, exist_ok=True)
    (out / "bags").mkdir(parents=True, exist_ok=True)
    progress = not args.quiet
    timings: dict[str, dict[str, float]] = {}
    bags: list[str] = []
    t_all = time.perf_counter()
    for obj in objects:
        for sensor in sensors:
            name = f"{obj}_{sensor}"
            tm: dict[str, float] = {}
            t0 = time.perf_counter()
            art = out / "artifacts" / name
            spec_src = name if args.specs is None else str(Path(args.specs) / f"{name}.yaml")
            model = build_model(load_spec(spec_src), progress=progress)
            save_artifact(art, model)
            tm["prepare"] = time.perf_counter() - t0
            if args.trials > 0:
                t0 = time.perf_counter()
                summary = write_grasp_scores(
                    art,
                    trials=args.trials,
                    noise=args.trial_noise,
                    workers=args.workers,
                    scheduler=args.scheduler,
                    seed=args.seed,
                    progress=progress,
                    adaptive=args.adaptive,
                    chunk_dir=out / "trials" / name,
                )
                if progress:
                    print(summary)
                tm["grasp_trials"] = time.perf_counter() - t0
            model = load_artifact(art)
            t0 = time.perf_counter()
            noise = args.lidar_noise if sensor == "lidar" else args.depth_noise
            bag = out / "bags" / name
            if bag.exists():
                shutil.rmtree(bag)
            placement = (
                (0.0, 0.0)
                if args.backend == "predicted"
                else (args.placement_xy, args.placement_yaw)
            )
            collect_dataset(
                model,
                bag,
                backend=args.backend,
                noise_std=noise,
                placement_xy=placement[0],
                placement_yaw=placement[1],
                seed=args.seed,
                # the paper's tables are measured on the exact twin plus the documented noise
                # and placement error; the lab's imperfections are voa collect --profile lab
                profile="ideal",
                progress=progress,
            )
            tm["collect"] = time.perf_counter() - t0
            timings[name] = tm
            bags.append(str(bag))
    t0 = time.perf_counter()
    code = evaluate(
        bags,
        out,
        artifacts=[out / "artifacts" / Path(b).name for b in bags],
        quiet=args.quiet,
    )
    t_eval = time.perf_counter() - t0
    settings = {
        "objects": objects,
        "sensors": sensors,
        "grasp_scores": (
            f"MuJoCo grasp trials: {args.trials} per pair"
            + (f" at most (adaptive, Wilson width {args.adaptive})" if args.adaptive else "")
            + f", pose noise {args.trial_noise}"
            if args.trials
            else "the specs' grasp-score provider (analytic)"
        ),
        "backend": args.backend,
        "twin_profile": "ideal",
        "lidar_noise_m": args.lidar_noise,
        "depth_noise_m": args.depth_noise,
        "placement_xy_std_m": args.placement_xy if args.backend == "mujoco" else 0.0,
        "placement_yaw_std_rad": args.placement_yaw if args.backend == "mujoco" else 0.0,
        "seed": args.seed,
        "timings_s": timings,
        "evaluate_s": t_eval,
        "total_s": time.perf_counter() - t_all,
    }
    (out / "reproduce.yaml").write_text(yaml.safe_dump(settings, sort_keys=False))
    report = out / "report.md"
    text = report.read_text()
    head = (
        f"Reproduction settings: grasp scores from {settings['grasp_scores']}; observations "
        f"from the '{args.backend}' backend, twin profile ideal (the exact twin), with noise "
        f"std {args.lidar_noise} m (lidar), "
        f"{args.depth_noise} m (depth), object placement error std "
        f"{settings['placement_xy_std_m']} m / {settings['placement_yaw_std_rad']} rad, seed "
        f"{args.seed}; total "
        f"{settings['total_s']:.0f} s (see reproduce.yaml).\n\n"
    )
    title, _, rest = text.partition("\n")
    report.write_text(f"{title}\n\n{head}{rest}")
    if not args.quiet:
        print(f"voa reproduce: {report} in {settings['total_s']:.0f} s")
    return code
