"""``voa calibrate ARTIFACT BAG... [--out DIR] [--holdout F] [--seed S]`` (issue 21).

Fits the artifact's calibrated likelihood (``lidar_beam_model`` for a lidar artifact,
``depth_pixel_model`` for a depth one) on the readings of the dataset bags (``voa collect
ARTIFACT --out BAG --drops N --profile lab``, or lab recordings), as
:mod:`voa_core.calibration` describes: a split by pose, EM on the training readings, the
exponent cross-fitted, the metrics on the held-out poses' readings against every tau of the
sensor stored in the artifact.

The fitted parameters, their provenance and held-out metrics, and the likelihood's
predicted-vs-predicted matrices are written **into the artifact, in place**
(:func:`voa_core.artifact.write_calibration`; other files untouched, ``model.yaml`` replaced
atomically; a new calibration of the same likelihood replaces the old one): the demo calibrates
its cached artifact, and the actor and helper then find the name like tau1-tau6
(``--update-function lidar_beam_model``). The report goes to ``DIR/calibration.md`` with
``metrics.png`` and ``reliability.png`` (default ``DIR``: ``ARTIFACT/calibration``).

Exit status: 0 success; 1 bad input (no such artifact or an invalid one, a bag that is missing,
of another object or without readings, a bad ``--holdout``): one line ``voa calibrate: error:
...`` on stderr, no traceback.

Discovered by :mod:`voa_core.cli` as a built-in ``cli_*`` module (no MuJoCo, no ROS).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Any) -> None:
    """Register ``voa calibrate``."""
    p = subparsers.add_parser(
        "calibrate",
        help="fit the artifact's calibrated likelihood on dataset bags (stored in the artifact)",
    )
    p.add_argument("artifact", help="object-model artifact directory (updated in place)")
    p.add_argument("bags", nargs="+", metavar="BAG", help="dataset bags (voa collect --drops)")
    p.add_argument(
        "--out", help="report directory for calibration.md and plots (default ARTIFACT/calibration)"
    )
    p.add_argument(
        "--holdout",
        type=float,
        default=0.3,
        help="fraction of the set poses whose readings are held out for the metrics",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the split by pose")
    p.add_argument(
        "--marginalise",
        type=int,
        default=0,
        metavar="M",
        help="also score the likelihood marginalised over M poses around each set pose "
        "(a comparison in the report; the stored model is the plain one)",
    )
    p.add_argument("--offset-xy", type=float, default=0.0015, help="offset std (m, --marginalise)")
    p.add_argument("--offset-yaw", type=float, default=0.01, help="offset std (rad, --marginalise)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``voa calibrate``; returns the exit code (see the module docstring)."""
    from voa_core.artifact import ArtifactError

    try:
        return _run(args)
    except (ArtifactError, ValueError, FileNotFoundError, KeyError) as exc:
        # Bad input is one line, exit 1, whatever layer found it (voa_core.cli would give an
        # ArtifactError status 2; the calibration treats every bad input alike).
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"voa calibrate: error: {msg}", file=sys.stderr)
        return 1


def _run(args: argparse.Namespace) -> int:
    from voa_core.artifact import load_artifact
    from voa_core.calibration import (
        calibrate,
        hull_drops,
        max_reliability_deviation,
        store,
        view_resolution,
        voa_matrices,
        write_report,
    )
    from voa_core.evaluation import TAU_LABELS, load_dataset

    if not (0.0 < args.holdout < 1.0):
        raise ValueError(f"--holdout must be in (0, 1), got {args.holdout}")
    model = load_artifact(args.artifact)
    bags = [Path(b) for b in args.bags]
    for b in bags:
        if not b.exists():
            raise FileNotFoundError(f"{b}: no such bag")
    ds = load_dataset(bags, model, progress=not args.quiet)
    for d in ds.damage:
        print(f"voa calibrate: warning: {d} (the readable part was used)", file=sys.stderr)
    if hull_drops(ds.info, model):
        print(
            "voa calibrate: warning: the bags' drops rested on the object's convex hull "
            f"(drop_collision {ds.info.get('drop_collision', 'not recorded')}), but the mesh is "
            "not convex and sim_world / voa trial drop it on its CoACD parts: its drops may rest "
            "in other poses than the closed loop's (issue 21); collect again with voa collect "
            "--collision auto",
            file=sys.stderr,
        )
    if args.marginalise < 0:
        raise ValueError(f"--marginalise must be >= 0, got {args.marginalise}")
    result = calibrate(
        model,
        ds,
        holdout=args.holdout,
        seed=args.seed,
        marginalise=args.marginalise,
        offset_xy=args.offset_xy,
        offset_yaw=args.offset_yaw,
    )
    matrices = voa_matrices(model, result, ds)
    store(model, result, matrices=matrices)
    resolution = view_resolution(matrices, model.pose_set.weights)
    out = Path(args.out) if args.out else Path(args.artifact) / "calibration"
    report = write_report(out, model, result, resolution)
    if not args.quiet:
        m = result.metrics
        taus = ", ".join(
            f"{TAU_LABELS.get(n, n)} {t.log_loss:.3f}" for n, t in result.tau_metrics.items()
        )
        print(
            f"wrote {result.name} into {args.artifact} and {report}: held-out log-loss "
            f"{m.log_loss:.3f} ({taus}), top-1 {m.top1:.3f}, reliability max dev "
            f"{max_reliability_deviation(m.reliability):.3f} "
            f"(alpha {result.params['alpha']:.4g}, {result.provenance['n_test']} test readings)"
        )
    return 0
