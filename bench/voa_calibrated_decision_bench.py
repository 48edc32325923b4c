"""Benchmark of one VOA decision on calibrated-likelihood matrices (issue 21), in one run.

The helper's decision (``voa_helper.planner.VoaPlanner.decide``: the VOA of every configuration
and the choice) at |X| = 16 configurations, |P| = 256 poses, |G| = 96 grasps, on the matrices of
the paper's tau2 (``lidar_exp_norm``, ``S[x, k, j]`` over the noise-free predictions) and of the
calibrated ``lidar_beam_model`` (row ``k``: the likelihood of a real reading of pose ``k`` under
every pose, scaled to a maximum of 1, as ``voa calibrate`` stores them), both with analytic-like
scores (fractions in [0, 1]) and MuJoCo-like 0 / 1 scores of one noise-free attempt per pair.
Scans are synthetic (an object sector of 20-80 beams at 0.25-0.8 m, the real reading with 1 cm
noise, NaN, 0.0 and -inf beams; ``calibrated_likelihood_bench``'s generators). Best of
interleaved rounds, wall clock, one BLAS thread (``OPENBLAS_NUM_THREADS=1`` is set here: on the
shared 2-core machine threaded BLAS only synchronises on these products).

Target: the calibrated decision under 50 ms. Exit status 0 when met, 1 otherwise.

Usage::

    .venv/bin/python bench/voa_calibrated_decision_bench.py [--quick]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibrated_likelihood_bench import interleaved_best, object_scans, real_scan

from voa_core import similarity as simlib
from voa_helper.planner import VoaPlanner

X, P, G = 16, 256, 96
TARGET_MS = 50.0


def matrices(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(X, P, P) float32 stacks: tau2 on the predictions, the beam model on real readings."""
    rng = np.random.default_rng(seed)
    tau2 = simlib.get("lidar_exp_norm", max_range=3.5)
    beam = simlib.get("lidar_beam_model", p_return_when_none=0.02)
    s_tau2 = np.empty((X, P, P), np.float32)
    s_beam = np.empty((X, P, P), np.float32)
    for x in range(X):
        pred = object_scans(rng, P)
        s_tau2[x] = tau2.matrix(pred, pred)
        real = np.concatenate([real_scan(rng, pred[k], dense=False) for k in range(P)])
        log_l = beam.log_matrix(real, pred)
        s_beam[x] = np.exp(log_l - log_l.max(axis=1, keepdims=True))
    return s_tau2, s_beam


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    a = ap.parse_args(argv)
    rounds = 5 if a.quick else 15
    rng = np.random.default_rng(0)
    s_tau2, s_beam = matrices(1)
    prior = rng.dirichlet(np.ones(P))
    frac = rng.beta(0.5, 0.5, (P, G))  # analytic-like fractions
    binary = (rng.random((P, G)) < 0.3).astype(np.float64)  # MuJoCo-like 0 / 1
    cases = {
        "tau2, fractions": VoaPlanner(frac, s_tau2),
        "beam model, fractions": VoaPlanner(frac, s_beam),
        "tau2, 0/1 scores": VoaPlanner(binary, s_tau2),
        "beam model, 0/1 scores": VoaPlanner(binary, s_beam),
    }
    best = interleaved_best(
        {k: (lambda pl=pl: pl.decide(prior)) for k, pl in cases.items()}, rounds, inner=3
    )
    print(
        f"voa_calibrated_decision_bench  numpy {np.__version__}  cpus {os.cpu_count()}  "
        f"X={X} P={P} G={G}  OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
    )
    ok = True
    for k, sec in best.items():
        ms = 1e3 * sec
        met = ms < TARGET_MS if k.startswith("beam") else True
        ok &= met
        print(f"{k:24s} {ms:7.2f} ms per decision  ({ms / (1e3 * best['tau2, fractions']):.2f}x)")
    print(f"target: calibrated decision < {TARGET_MS:.0f} ms  {'OK' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
