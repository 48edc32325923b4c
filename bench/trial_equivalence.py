"""Do the fast grasp trials (#16) give the reference trials' scores? A two-sample test per cell.

For each object (shipped specs; default the HOLDER with its 2FG7 and the CUP with its 2F-85),
a seeded random subset of pose-grasp pairs is run with ``--trials N`` on the reference code
path (before issue #16) and on the fast one, with independent seeds (root seed 0 and 1), so
the two matrices are independent samples. Per cell, Fisher's exact test of "same success
probability"; under that hypothesis the p-values are uniform (Fisher's test is conservative on
counts, so they pile towards 1). Printed: the p-value histogram (10 bins over [0, 1]), the
number of cells below 0.05 against the 5 % expected by chance, and the mean scores.

Pairs are drawn among those whose analytic score (the spec's provider) is positive, so that
most cells are not 0 / N on both sides (such a cell says nothing: p = 1).

``--timestep DT`` checks a physics change instead: the reference path at the shipped timestep
(2 ms) against the reference path at ``DT``, with the CPU time of each (a larger timestep is
the one change that would cut the steps of every attempt).

Run: ``PYTHONPATH=ros2_ws/src/voa_sim_bridge .venv/bin/python bench/trial_equivalence.py``
(``--pairs 24 --trials 40``: about 5 min on two busy cores).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished children (the worker pool)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--specs", default="endstop_holder_lidar,mug_lidar")
    ap.add_argument("--pairs", type=int, default=24, help="pairs per object")
    ap.add_argument("--trials", type=int, default=40, help="trials per cell and method")
    ap.add_argument("--noise", type=float, default=0.01)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument(
        "--timestep", type=float, default=None, help="compare the reference at this timestep (s)"
    )
    args = ap.parse_args()
    from dataclasses import replace

    from scipy.stats import fisher_exact

    from voa_core.artifact import build_model
    from voa_core.spec import load_spec
    from voa_sim_bridge.trial_runs import run_grasp_trials_result, trial_setup

    all_p: list[float] = []
    for name in [s for s in args.specs.split(",") if s]:
        art = build_model(load_spec(name), progress=False)
        tm, prm = trial_setup(
            art.mesh,
            art.stable.transforms,
            art.pose_set.as_array(),
            art.grasps.poses,
            art.grasps.widths,
            art.gripper,
        )
        rng = np.random.default_rng(16)
        cand = np.argwhere(np.asarray(art.grasp_scores) > 0)
        pick = cand[rng.choice(len(cand), size=min(args.pairs, len(cand)), replace=False)]
        pairs = [(int(p), int(g)) for p, g in pick]
        if args.timestep is None:
            second, other = "fast", ("fast", prm)
        else:
            second = f"reference at {1e3 * args.timestep:g} ms"
            other = ("reference", replace(prm, timestep=args.timestep))
        samples = []
        for seed, (method, run_prm) in enumerate((("reference", prm), other)):
            t0, c0 = time.perf_counter(), _cpu_s()
            samples.append(
                run_grasp_trials_result(
                    tm,
                    args.trials,
                    args.noise,
                    args.workers,
                    seed=seed,
                    params=run_prm,
                    pairs=pairs,
                    progress=False,
                    method=method,  # type: ignore[arg-type]
                )
            )
            dt, cpu = time.perf_counter() - t0, _cpu_s() - c0
            print(
                f"{name}: {method} at {1e3 * run_prm.timestep:g} ms, {len(pairs)} pairs x "
                f"{args.trials} in {dt:.0f} s ({cpu:.0f} CPU s, worker processes included)"
            )
        first, last = samples
        n = args.trials
        counts = [(int(first.successes[p, g]), int(last.successes[p, g])) for p, g in pairs]
        ps = [float(fisher_exact([[a, n - a], [b, n - b]])[1]) for a, b in counts]
        ps_a = np.array(ps)
        ref = np.array([first.gamma[p, g] for p, g in pairs])
        alt = np.array([last.gamma[p, g] for p, g in pairs])
        informative = int(np.sum((ref > 0) | (alt > 0)))
        print(
            f"{name} ({prm.gripper}): {len(pairs)} cells ({informative} not 0/N on both sides), "
            f"mean score reference {ref.mean():.3f} {second} {alt.mean():.3f}; Fisher p < 0.05 in "
            f"{int(np.sum(ps_a < 0.05))} cells (chance: {0.05 * len(pairs):.1f}); p histogram "
            f"(10 bins over [0, 1]): {np.histogram(ps_a, bins=10, range=(0, 1))[0].tolist()}"
        )
        print(f"  per cell reference/{second} successes: {counts}")
        sa = sum(a for a, _ in counts)
        sb = sum(b for _, b in counts)
        total = len(pairs) * n
        pooled = float(fisher_exact([[sa, total - sa], [sb, total - sb]])[1])
        higher = sum(b > a for a, b in counts)
        lower = sum(b < a for a, b in counts)
        # many small per-cell shifts in one direction: only the pooled counts show them
        print(
            f"  pooled: {sa} / {total} against {sb} / {total}, Fisher p = {pooled:.3f}; "
            f"{second} higher in {higher} cells, lower in {lower}"
        )
        all_p.extend(ps)
    allp = np.array(all_p)
    print(
        f"all objects: {len(allp)} cells, p < 0.05 in {int(np.sum(allp < 0.05))}; p histogram "
        f"{np.histogram(allp, bins=10, range=(0, 1))[0].tolist()}"
    )


if __name__ == "__main__":
    main()
