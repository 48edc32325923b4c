"""Closed-loop trials throughput (issue #15): episodes per minute per core of ``voa trial``.

Runs the closed-loop episodes of :mod:`voa_trials.closed_loop` (every policy on each drop)
on one artifact and prints, all measured in this run:

* episodes per minute per core with 1 worker (the runner's start-up, i.e. loading the artifact
  and building the MuJoCo worlds, timed apart and excluded), by the wall clock and per minute
  of CPU time (the process's own CPU time: the figure of one idle core, whatever else runs on
  the machine; the load average is printed next to it);
* the same with 2 local worker processes (start-up included, as ``voa trial --workers 2``
  pays it; CPU time of the workers from ``getrusage(RUSAGE_CHILDREN)``) per core, and its
  wall-clock speed-up over 1 worker;
* where an episode's time goes: the drop, the sensor readings, the helper's decisions (VOA,
  own-model VOA), the grasp attempts in MuJoCo (and how many per episode), the rest.

Run: ``.venv/bin/python bench/closed_loop_bench.py [--artifact DIR] [--episodes N]`` (default:
``build/artifacts/mug_lidar`` when present, else the shipped ``mug_lidar`` spec prepared into a
temporary folder; 24 episodes; about a minute on two cores).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _artifact(arg: str | None, tmp: Path) -> Path:
    if arg:
        return Path(arg)
    cached = ROOT / "build" / "artifacts" / "mug_lidar"
    if (cached / "model.yaml").exists():
        return cached
    out = tmp / "mug_lidar"
    print("preparing the shipped mug_lidar artifact (voa prepare) ...", flush=True)
    subprocess.run(
        [sys.executable, "-m", "voa_core.cli", "prepare", "mug_lidar", "--out", str(out)],
        check=True,
    )
    return out


def _instrument(totals: dict[str, float], counts: dict[str, int]) -> None:
    """Wrap the episode's steps with wall-clock timers (bench only)."""
    from voa_helper.planner import VoaPlanner
    from voa_sim_bridge import closed_loop as cl

    def timed(owner: object, name: str, key: str) -> None:
        fn = getattr(owner, name)

        def wrapper(*a: object, **k: object) -> object:
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                totals[key] += time.perf_counter() - t0
                counts[key] += 1

        setattr(owner, name, wrapper)

    timed(cl.EpisodeRunner, "drop", "drop")
    timed(cl.EpisodeRunner, "observe", "readings")
    timed(VoaPlanner, "decide", "decisions (VOA)")
    from voa_core.helper_voa import OwnModelVoa

    timed(OwnModelVoa, "estimate", "decisions (own-model VOA)")
    import voa_sim_bridge.grasp_trials as gt

    fn = gt.run_trial

    def run_trial(*a: object, **k: object) -> object:
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            totals["grasp attempts"] += time.perf_counter() - t0
            counts["grasp attempts"] += 1

    gt.run_trial = run_trial  # type: ignore[assignment]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--artifact", help="artifact directory (default: the mug with the lidar)")
    ap.add_argument("--episodes", type=int, default=24, help="episodes per measurement")
    ap.add_argument("--noise", type=float, default=0.005, help="reading noise std (m)")
    ap.add_argument(
        "--profile",
        default="ideal",
        choices=["ideal", "lab", "datasheet"],
        help="the twin's imperfections (ideal: the figures in docs/reproduction.md)",
    )
    args = ap.parse_args()

    from voa_trials.closed_loop import (
        POLICIES,
        TrialSettings,
        run_episode_chunk,
        run_episodes,
    )

    with tempfile.TemporaryDirectory() as tmp:
        art = _artifact(args.artifact, Path(tmp))
        settings = TrialSettings(
            artifact=str(art.resolve()), noise_std=args.noise, seed=0, twin_profile=args.profile
        )
        n = int(args.episodes)
        print(f"artifact {art}; policies {', '.join(POLICIES)}; {os.cpu_count()} cores")

        totals: dict[str, float] = defaultdict(float)
        counts: dict[str, int] = defaultdict(int)
        t0 = time.perf_counter()
        run_episode_chunk(settings, [])  # builds this process's runner (cached)
        startup = time.perf_counter() - t0
        _instrument(totals, counts)
        load0 = os.getloadavg()[0]
        t0, c0 = time.perf_counter(), time.process_time()
        one = run_episode_chunk(settings, list(range(n)))
        t1, cpu1 = time.perf_counter() - t0, time.process_time() - c0
        rate1, cpu_rate1 = 60.0 * n / t1, 60.0 * n / cpu1
        print(
            f"1 worker : {rate1:7.1f} episodes/min/core by the wall clock, {cpu_rate1:.1f} per "
            f"CPU-minute ({n} episodes in {t1:.1f} s wall, {cpu1:.1f} s CPU; load average "
            f"{load0:.1f} at the start; runner start-up {startup:.1f} s, excluded)"
        )

        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0, c0 = time.perf_counter(), time.process_time()
        two = run_episodes(settings, n, workers=2, chunk_size=2)
        t2 = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu2 = (ru1.ru_utime + ru1.ru_stime - ru0.ru_utime - ru0.ru_stime) + (
            time.process_time() - c0
        )
        rate2 = 60.0 * n / t2
        same = [a.comparable() for a in one] == [b.comparable() for b in two]
        print(
            f"2 workers: {rate2 / 2:7.1f} episodes/min/core by the wall clock, "
            f"{60.0 * n / cpu2:.1f} per CPU-minute ({rate2:.1f} episodes/min in {t2:.1f} s, "
            f"start-up of both processes included); speed-up {rate2 / rate1:.2f}x over 1 worker; "
            f"identical results: {same}"
        )

        print(f"per episode (1 worker, {t1 / n * 1000:.0f} ms):")
        accounted = 0.0
        for key in (
            "drop",
            "readings",
            "decisions (VOA)",
            "decisions (own-model VOA)",
            "grasp attempts",
        ):
            ms = 1000.0 * totals[key] / n
            accounted += totals[key]
            print(
                f"  {key:<27s} {ms:8.1f} ms  ({counts[key] / n:.1f} calls, "
                f"{100 * totals[key] / t1:4.1f} %)"
            )
        rest = t1 - accounted
        print(
            f"  {'rest (updates, bookkeeping)':<27s} {1000 * rest / n:8.1f} ms  "
            f"({100 * rest / t1:4.1f} %)"
        )
        print(
            f"closed-loop trials throughput: {cpu_rate1:.1f} episodes per minute per core "
            f"(CPU time, 1 worker; {rate1:.1f} by the wall clock at load {load0:.1f})"
        )
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
