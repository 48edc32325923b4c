"""``voa trial ARTIFACT... --episodes N --out DIR``: closed-loop trials per assistance policy.

Runs ``N`` simulated episodes per policy on the same seeded drops (the episode, the policies and
why it is the node graph's behaviour: :mod:`voa_trials.closed_loop`) and writes into
``DIR``:

- ``trial.md``: per artifact, grasp success per policy with 95 % Wilson intervals, mean
  observations, mean decision time, the grasp-score model's view (``Gamma`` at the true pose)
  and the helper's predicted VOA against the gain realised (in ``Gamma`` and physically), paired
  differences of the policies on the same drops, and the calibration of the grasp scores
  against the MuJoCo attempts;
- ``trial.json``: the same numbers, the settings and every episode (NaN as null);
- ``plots/trial_success.png`` (success per policy with the Wilson intervals) and
  ``plots/trial_gain.png`` (predicted VOA, realised model gain, physical gain per policy).

Spreads the episodes over ``--workers`` local processes or a Dask cluster (``--scheduler
tcp://host:port``), like ``voa grasp-scores``; results are identical whatever the worker count.

Registration: this package declares ``trial = voa_trials.cli_trial:add_parser`` in the
``voa_core.cli`` entry-point group; without it, ``python -m voa_trials.cli_trial ...``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from voa_sim_bridge import DEFAULT_DROP_HEIGHT_M, TWIN_PROFILE_NAMES

__all__ = ["add_parser", "main", "run", "run_trials", "write_trial_report"]

#: Default reading noise per sensor [m] under the ``ideal`` twin profile: those of ``voa
#: reproduce`` (and its ``voa collect``). Under any other profile the sensor's errors are the
#: profile's, and the extra Gaussian noise defaults to 0.
DEFAULT_NOISE = {"lidar": 0.005, "depth": 0.002}
#: ``voa trial``'s twin profile: the lab's imperfections (docs/reproduction.md).
DEFAULT_TRIAL_PROFILE = "lab"
#: Bins of ``Gamma[t, g]`` for the calibration table (right-open, the last closed).
CALIBRATION_BINS = (0.0, 0.01, 0.25, 0.5, 0.75, 1.0)
#: Policy pairs compared episode by episode: (a, b) reports success(a) - success(b).
PAIRS = (
    ("voa", "random"),
    ("random", "no_help"),
    ("voa", "no_help"),
    ("oracle", "voa"),
    ("sequential", "voa"),
    ("helper_model", "voa"),
    ("full_information", "voa"),
    ("voa_continuous", "voa"),
    ("sequential_continuous", "sequential"),
    ("sequential_continuous", "voa_continuous"),
)


def _configure(p: argparse.ArgumentParser) -> None:
    from voa_trials.closed_loop import ALL_POLICIES, POLICIES

    p.add_argument("artifacts", nargs="+", metavar="ARTIFACT", help="object-model artifact dirs")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--episodes", type=int, default=200, help="episodes per policy")
    p.add_argument(
        "--policies",
        default=",".join(POLICIES),
        help=f"comma-separated subset of {ALL_POLICIES} (default: all but the view-search "
        "policies voa_continuous, sequential_continuous)",
    )
    p.add_argument(
        "--update-function",
        default="",
        help="the actor's update function (default auto, as the launch files: the artifact's "
        "calibrated likelihood if it holds one, else lidar_exp_norm / depth_iou)",
    )
    p.add_argument(
        "--profile",
        choices=TWIN_PROFILE_NAMES,
        default=DEFAULT_TRIAL_PROFILE,
        help="the twin's imperfections (default lab: the paper's lab errors; ideal: the exact "
        "twin with the Gaussian noise below)",
    )
    p.add_argument(
        "--lidar-noise",
        type=float,
        default=None,
        help=f"extra Gaussian range noise std (m); default {DEFAULT_NOISE['lidar']} under "
        "--profile ideal, else 0",
    )
    p.add_argument(
        "--depth-noise",
        type=float,
        default=None,
        help=f"extra Gaussian depth noise std (m); default {DEFAULT_NOISE['depth']} under "
        "--profile ideal, else 0",
    )
    p.add_argument("--seed", type=int, default=0, help="root seed of the drops, noise, draws")
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    p.add_argument("--chunk-size", type=int, default=4, help="episodes per task")
    p.add_argument(
        "--sensing-cost", type=float, default=0.0, help="the VOA policy senses if VOA > this"
    )
    p.add_argument(
        "--drop-mode",
        choices=["prior", "random"],
        default="prior",
        help="as the simulator node: release in a pose of the drop prior, or any orientation",
    )
    p.add_argument(
        "--drop-height", type=float, default=DEFAULT_DROP_HEIGHT_M, help="release height (m)"
    )
    p.add_argument("--budget", type=int, default=3, help="observations of the sequential policy")
    p.add_argument(
        "--helper-samples",
        type=int,
        default=32,
        help="Monte Carlo samples per configuration of the helper's own-model VOA",
    )
    p.add_argument(
        "--helper-noise",
        type=float,
        default=None,
        help="reading noise std (m) of the helper_model policy's own sensor model (default: "
        "the extra Gaussian noise)",
    )
    p.add_argument(
        "--search-evaluations",
        type=int,
        default=0,
        help="evaluation budget of one view search of the continuous policies (default 0: "
        "32 lidar, 16 depth)",
    )
    p.add_argument(
        "--search-coarse",
        type=int,
        default=2,
        help="depth view search: rank on one ray per (downsample * k)^2 pixels, re-score the "
        "best two exactly (0: exact)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=run)


def add_parser(subparsers: Any) -> None:
    """Add the ``trial`` subcommand to a ``voa`` subparsers object."""
    p = subparsers.add_parser(
        "trial", help="closed-loop simulated episodes per assistance policy (success, VOA)"
    )
    _configure(p)


# ------------------------------------------------------------------------------- running
def run_trials(
    artifacts: Sequence[str | Path],
    out: str | Path,
    *,
    episodes: int = 200,
    policies: Sequence[str] | None = None,
    update_function: str = "",
    noise: dict[str, float] | None = None,
    seed: int = 0,
    workers: int = 1,
    scheduler: str | None = None,
    chunk_size: int = 4,
    sensing_cost: float = 0.0,
    drop_mode: str = "prior",
    drop_height: float = DEFAULT_DROP_HEIGHT_M,
    budget: int = 3,
    helper_samples: int = 32,
    profile: str = "ideal",
    progress: bool = False,
    helper_noise: float | None = None,
    search_evaluations: int = 0,
    search_coarse: int = 2,
) -> dict[str, Any]:
    """Run the trials of every artifact and write the report (see the module docstring).

    Returns
    -------
    dict
        What ``trial.json`` holds.
    """
    from voa_core.artifact import load_artifact
    from voa_core.evaluation import artifact_hash
    from voa_core.update_function import AUTO, resolve_update_function
    from voa_trials.closed_loop import (
        POLICIES,
        TrialSettings,
        run_episodes,
    )

    if episodes < 1:
        raise ValueError("--episodes must be >= 1")
    if search_evaluations < 0 or search_coarse < 0:
        raise ValueError("--search-evaluations and --search-coarse must be >= 0")
    if workers < 1:
        raise ValueError("--workers must be >= 1")
    base_noise = DEFAULT_NOISE if profile == "ideal" else {"lidar": 0.0, "depth": 0.0}
    noise = {**base_noise, **{k: v for k, v in (noise or {}).items() if v is not None}}
    runs = []
    for art in artifacts:
        model = load_artifact(art)
        settings = TrialSettings(
            artifact=str(Path(art).resolve()),
            update_function=resolve_update_function(model, update_function or AUTO),
            noise_std=float(noise[model.sensor_type]),
            seed=int(seed),
            policies=tuple(policies or POLICIES),
            sensing_cost=float(sensing_cost),
            drop_mode=drop_mode,
            drop_height=float(drop_height),
            budget=int(budget),
            helper_samples=int(helper_samples),
            artifact_sha=artifact_hash(model),
            twin_profile=profile,
            helper_noise_std=None if helper_noise is None else float(helper_noise),
            search_evaluations=int(search_evaluations),
            search_coarse=int(search_coarse),
        )
        t0 = time.perf_counter()
        results = run_episodes(
            settings,
            episodes,
            workers=workers,
            scheduler=scheduler,
            chunk_size=chunk_size,
            progress=progress,
        )
        elapsed = time.perf_counter() - t0
        runs.append(_run_record(model, settings, results, elapsed, workers, scheduler))
    doc = {"runs": runs}
    write_trial_report(out, doc)
    return doc


def _run_record(
    model: Any,
    settings: Any,
    results: Sequence[Any],
    elapsed: float,
    workers: int,
    scheduler: str | None,
) -> dict[str, Any]:
    from voa_trials.closed_loop import (
        SEARCH_POLICIES,
        paired_difference,
        search_summary,
        settings_dict,
        summarise,
    )

    present = set(results[0].outcomes) if results else set()
    pairs = [paired_difference(results, a, b) for a, b in PAIRS if {a, b} <= present]
    return {
        "object_id": model.object_id,
        "sensor_type": model.sensor_type,
        "sizes": {"poses": model.n_poses, "grasps": model.n_grasps, "configs": model.n_configs},
        "grasp_provider": model.grasp_provider or {},
        "grasp_score_source": model.grasp_score_source,
        "settings": settings_dict(settings),
        "workers": int(workers),
        "scheduler": scheduler,
        "elapsed_s": elapsed,
        "episodes_per_minute": 60.0 * len(results) / elapsed if elapsed > 0 else math.nan,
        "summary": [asdict(s) for s in summarise(results)],
        "paired": [asdict(p) for p in pairs],
        "view_search": [search_summary(results, p) for p in SEARCH_POLICIES if p in present],
        "calibration": _calibration(results),
        "brier": _brier(results),
        "brier_by_source": _brier_by_source(results, model),
        "drops": {
            "not_settled": int(sum(not r.settled for r in results)),
            "off_pose_set": int(sum(r.nearest_pose < 0 for r in results)),
        },
        "episodes": [_episode_json(r) for r in results],
    }


def _brier_by_source(results: Sequence[Any], model: Any) -> dict[str, dict[str, float]]:
    """The Brier score of every score source the artifact holds (``analytic``, ``mujoco``) over
    the same attempted grasps: each attempt's ``Gamma[t, g]`` under that source."""
    ms = getattr(model, "mujoco_scores", None)
    if ms is None:
        return {}
    from voa_core.grasp_source import GRASP_SOURCES, brier_score

    att = [(r.nearest_pose, g, ok) for r in results for g, ok, _ in r.attempts]
    att = [a for a in att if a[0] >= 0]
    out: dict[str, dict[str, float]] = {}
    for src in GRASP_SOURCES:
        gamma = ms.for_source(src)
        f = [gamma[t, g] for t, g, _ in att]
        b, ref = brier_score(f, [float(ok) for _, _, ok in att])
        out[src] = {"brier": b, "reference": ref, "n": len(att)}
    return out


def _episode_json(r: Any) -> dict[str, Any]:
    d = asdict(r)
    d["outcomes"] = {k: {**v, "configs": list(v["configs"])} for k, v in d["outcomes"].items()}
    d["attempts"] = [list(a) for a in r.attempts]
    d["true_pose"] = list(r.true_pose)
    return d


def _calibration(results: Sequence[Any]) -> list[dict[str, Any]]:
    """Physical success of the attempted grasps per bin of their grasp score at the true pose."""
    pts = [(s, ok) for r in results for _, ok, s in r.attempts if math.isfinite(s)]
    rows = []
    edges = CALIBRATION_BINS
    for i in range(len(edges) - 1):
        lo, hi = edges[i], edges[i + 1]
        last = i == len(edges) - 2
        sel = [(s, ok) for s, ok in pts if lo <= s < hi or (last and s == hi)]
        n = len(sel)
        rows.append(
            {
                "gamma_low": lo,
                "gamma_high": hi,
                "n": n,
                "mean_gamma": float(np.mean([s for s, _ in sel])) if n else math.nan,
                "success_rate": float(np.mean([ok for _, ok in sel])) if n else math.nan,
            }
        )
    return rows


def _brier(results: Sequence[Any]) -> dict[str, float]:
    """Brier score of the grasp scores against the physics: the mean of ``(Gamma[t, g] -
    success)^2`` over every grasp attempted (once per episode), and the same of a constant
    forecast at the mean success (the reference a score must beat to say anything)."""
    pts = np.array(
        [(s, float(ok)) for r in results for _, ok, s in r.attempts if math.isfinite(s)],
        dtype=np.float64,
    ).reshape(-1, 2)
    if not len(pts):
        return {"brier": math.nan, "reference": math.nan, "n": 0}
    base = float(pts[:, 1].mean())
    return {
        "brier": float(np.mean((pts[:, 0] - pts[:, 1]) ** 2)),
        "reference": float(np.mean((base - pts[:, 1]) ** 2)),
        "n": int(len(pts)),
    }


# ------------------------------------------------------------------------------- report
_LABELS = {
    "no_help": "no help",
    "voa": "VOA choice",
    "random": "random configuration",
    "oracle": "oracle (hindsight)",
    "sequential": "sequential (budget k)",
    "helper_model": "helper's own model",
    "full_information": "full information (bound)",
    "voa_continuous": "VOA, searched view",
    "sequential_continuous": "sequential, searched views",
}


def _num(v: Any, digits: int = 3) -> str:
    """Table cell in the evaluation report's format (``-`` for NaN / None)."""
    from voa_core.report import format_number

    return format_number(v, digits)


def _run_md(run: dict[str, Any]) -> list[str]:
    s = run["settings"]
    sz = run["sizes"]
    prov = run.get("grasp_score_source") or run["grasp_provider"].get("provider", "?")
    n = run["summary"][0]["n"] if run["summary"] else 0
    lines = [
        f"## {run['object_id']} / {run['sensor_type']}",
        "",
        f"{n} episodes per policy; |P| = {sz['poses']}, |G| = {sz['grasps']}, "
        f"|X| = {sz['configs']}; update function {s['update_function']}; grasp scores: "
        f"{prov}; twin profile {s.get('twin_profile', 'ideal')}; extra reading noise "
        f"{s['noise_std']} m; drop {s['drop_mode']} from "
        f"{s['drop_height']} m; sensing cost {s['sensing_cost']}; budget k = {s['budget']}; "
        f"helper-model samples {s['helper_samples']} (noise "
        f"{s['noise_std'] if s.get('helper_noise_std') is None else s['helper_noise_std']} m); "
        f"seed {s['seed']}; "
        f"{run['elapsed_s']:.0f} s on {run['scheduler'] or str(run['workers']) + ' worker(s)'} "
        f"({run['episodes_per_minute']:.1f} episodes/min). Drops not settled: "
        f"{run['drops']['not_settled']}, off the pose set: {run['drops']['off_pose_set']}.",
        "",
        "| policy | success | rate | 95 % Wilson | mean obs. | decision [ms] | "
        "Gamma at true pose | predicted VOA | realised Gamma gain | physical gain | "
        "median true-pose weight |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in run["summary"]:
        lines.append(
            f"| {_LABELS.get(r['policy'], r['policy'])} | {r['successes']}/{r['n']} | "
            f"{_num(r['success_rate'])} | [{_num(r['wilson_low'])}, {_num(r['wilson_high'])}] | "
            f"{_num(r['mean_observations'], 2)} | {_num(r['mean_decision_time_ms'], 2)} | "
            f"{_num(r['mean_model_score'])} | {_num(r['mean_predicted_voa'])} | "
            f"{_num(r['mean_realised_gain'])} | {_num(r['mean_physical_gain'])} | "
            f"{_num(r.get('median_true_pose_weight'))} |"
        )
    rate = {r["policy"]: r["success_rate"] for r in run["summary"]}
    if "full_information" in rate and "voa" in rate and rate["full_information"]:
        lines += [
            "",
            f"One-reading VOA success against the full-information bound: "
            f"{_num(rate['voa'] / rate['full_information'])} "
            f"({_num(rate['voa'])} / {_num(rate['full_information'])}).",
        ]
    if run["paired"]:
        lines += [
            "",
            "Paired differences on the same drops (success a - success b, 95 % normal "
            "interval; a only / b only = episodes only one of them succeeded; the same for "
            "Gamma at the true pose):",
            "",
            "| a - b | success | 95 % interval | a only | b only | Gamma | 95 % interval |",
            "|---|---|---|---|---|---|---|",
        ]
        for p in run["paired"]:
            lines.append(
                f"| {p['a']} - {p['b']} | {_num(p['mean'])} | "
                f"[{_num(p['low'])}, {_num(p['high'])}] | {p['a_only']} | {p['b_only']} | "
                f"{_num(p['score_mean'])} | "
                f"[{_num(p['score_low'])}, {_num(p['score_high'])}] |"
            )
    if run.get("view_search"):
        lines += [
            "",
            "View search (issue #23): every search decision's VOA against the best fixed "
            "configuration's on the same belief; observations from a searched pose (not a fixed "
            "configuration) and searched poses the movers' limit checks refused:",
            "",
            "| policy | decisions | VOA >= best fixed | mean searched VOA | mean best fixed VOA | "
            "mean gain | observations | from a searched pose | refusals |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for v in run["view_search"]:
            lines.append(
                f"| {_LABELS.get(v['policy'], v['policy'])} | {v['decisions']} | "
                f"{_num(v['at_least_fixed'])} | {_num(v['mean_voa'])} | "
                f"{_num(v['mean_fixed_voa'])} | {_num(v['mean_gain'])} | {v['observations']} | "
                f"{v['searched_observations']} | {v['refusals']} |"
            )
    lines += [
        "",
        "Grasp-score model against the physics (every grasp attempted, once per episode):",
        "",
        "| Gamma[t, g] in | attempts | mean Gamma | MuJoCo success |",
        "|---|---|---|---|",
    ]
    for c in run["calibration"]:
        lines.append(
            f"| [{c['gamma_low']:.2f}, {c['gamma_high']:.2f}) | {c['n']} | "
            f"{_num(c['mean_gamma'])} | {_num(c['success_rate'])} |"
        )
    b = run.get("brier")
    if b:
        lines += [
            "",
            f"Brier score of the grasp scores against MuJoCo: {_num(b['brier'])} over "
            f"{b['n']} attempts (a constant forecast at the mean success: "
            f"{_num(b['reference'])}).",
        ]
    for src, v in (run.get("brier_by_source") or {}).items():
        lines.append(f"- the artifact's {src} scores on the same attempts: {_num(v['brier'])}")
    return lines + [""]


def _plots(doc: dict[str, Any], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = doc["runs"]
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 3.6), squeeze=False)
    for ax, run in zip(axes[0], runs, strict=True):
        summ = run["summary"]
        x = np.arange(len(summ))
        rate = np.array([r["success_rate"] for r in summ])
        err = np.array(
            [
                [r["success_rate"] - r["wilson_low"], r["wilson_high"] - r["success_rate"]]
                for r in summ
            ]
        ).T
        ax.bar(x, rate, yerr=np.clip(err, 0.0, None), capsize=4, color="tab:blue", alpha=0.8)
        for i, r in enumerate(summ):
            ax.text(i, r["wilson_high"] + 0.02, f"{r['successes']}/{r['n']}", ha="center", size=7)
        ax.set_xticks(x, [r["policy"] for r in summ], rotation=30, ha="right")
        ax.set_ylim(0, 1.1)
        ax.set_ylabel("grasp success (95 % Wilson)")
        ax.set_title(f"{run['object_id']} / {run['sensor_type']}", fontsize=9)
    fig.tight_layout()
    p = out / "trial_success.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 3.6), squeeze=False)
    for ax, run in zip(axes[0], runs, strict=True):
        summ = run["summary"]
        x = np.arange(len(summ))
        w = 0.27
        for k, (key, label) in enumerate(
            [
                ("mean_predicted_voa", "predicted VOA"),
                ("mean_realised_gain", "realised Gamma gain"),
                ("mean_physical_gain", "physical gain"),
            ]
        ):
            v = np.array([np.nan if r[key] is None else r[key] for r in summ], dtype=float)
            ax.bar(x + (k - 1) * w, v, w, label=label)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xticks(x, [r["policy"] for r in summ], rotation=30, ha="right")
        ax.set_ylabel("gain in success probability")
        ax.set_title(f"{run['object_id']} / {run['sensor_type']}", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / "trial_gain.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    return paths


def write_trial_report(out: str | Path, doc: dict[str, Any]) -> Path:
    """Write ``trial.md``, ``trial.json`` and the plots of ``doc`` (:func:`run_trials`) into
    ``out``; returns the path of ``trial.md``."""
    from voa_core.report import json_safe

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "trial.json").write_text(json.dumps(json_safe(doc), indent=1) + "\n")
    plots = _plots(doc, out / "plots")
    lines = [
        "# Closed-loop trials",
        "",
        "Every policy runs on the same simulated drops (episode i's drop, reading noise and "
        "random draw depend only on the seed and i). Success: one MuJoCo grasp attempt at the "
        "true resting pose (lifted >= 0.10 m, held by both pads). Gamma at true pose: the "
        "artifact's grasp score of the chosen grasp at the drop's nearest pose; predicted VOA: "
        "the helper's VOA (under the prior) of the configuration observed from, 0 without an "
        "observation; realised Gamma gain: Gamma[t, g] - Gamma[t, g0] with g0 the no-help "
        "grasp; physical gain: success - success(g0). Oracle: the best option in hindsight "
        "(no observation or one configuration; physical success first, Gamma at the true pose "
        "to rank). Decision time: wall clock of the helper's decision (the VOA of every "
        "configuration) or of the random draw.",
        "",
    ]
    for run in doc["runs"]:
        lines += _run_md(run)
    lines += [f"![{p.stem}](plots/{p.name})" for p in plots]
    path = out / "trial.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def run(args: argparse.Namespace) -> int:
    """Handler of ``voa trial``; returns the exit code."""
    policies = [p for p in args.policies.split(",") if p]
    for v in (args.lidar_noise, args.depth_noise):
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise ValueError("--lidar-noise and --depth-noise must be finite values >= 0")
    t0 = time.perf_counter()
    doc = run_trials(
        args.artifacts,
        args.out,
        episodes=args.episodes,
        policies=policies,
        update_function=args.update_function,
        noise={"lidar": args.lidar_noise, "depth": args.depth_noise},
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
        chunk_size=args.chunk_size,
        sensing_cost=args.sensing_cost,
        drop_mode=args.drop_mode,
        drop_height=args.drop_height,
        budget=args.budget,
        helper_samples=args.helper_samples,
        profile=args.profile,
        progress=not args.quiet,
        helper_noise=args.helper_noise,
        search_evaluations=args.search_evaluations,
        search_coarse=args.search_coarse,
    )
    if not args.quiet:
        for r in doc["runs"]:
            rates = ", ".join(f"{s['policy']} {s['successes']}/{s['n']}" for s in r["summary"])
            print(f"{r['object_id']}/{r['sensor_type']}: {rates}")
        print(
            f"wrote {Path(args.out) / 'trial.md'} in {time.perf_counter() - t0:.0f} s "
            f"(pid {os.getpid()})"
        )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry point (``python -m voa_trials.cli_trial``)."""
    parser = argparse.ArgumentParser(prog="voa trial", description=__doc__.splitlines()[0])
    _configure(parser)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, FileNotFoundError) as exc:
        print(f"voa trial: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
