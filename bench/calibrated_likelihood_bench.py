"""Benchmark of the calibrated likelihoods (issue 21). Every figure is a ratio measured in this run.

Cases (|P| = 256 poses, B = 360 beams, best of interleaved repeats, wall time)
-----------------------------------------------------------------------------
lidar_object  one real scan against the 256 predicted scans (the actor's Bayes update),
              ``lidar_beam_model.log_matrix`` vs ``lidar_exp_norm.log_matrix`` (tau2) on the same
              inputs. Predicted scans see the object on a sector of 20-80 beams at 0.25-0.8 m
              (no return elsewhere); the real scan is the true pose's with 1 cm noise, 2 % NaN,
              2 % 0.0 and a few -inf beams. Target: <= 2x.
lidar_dense   as ``lidar_object`` but the real scan also has a return (a wall at 1-3 m) on every
              other beam, so the mixture is evaluated on almost every beam. Target: <= 2x.
lidar_worst   (informational) every predicted scan returns on every beam (e.g. predictions
              that include walls) and so does the real scan: the mixture is evaluated on all
              256 x 360 pairs of beams, against tau2's three matrix-vector products.
lidar_matrix  (informational) the 256 x 256 matrix ``matrix(pred, pred)`` of the artifact
              precompute: the mixture costs one exp/log per pair of beams where tau2 is three
              matrix products, so this ratio is far above 2 and is only reported.
depth         (informational) one 45 x 80 px real image against 256 predictions,
              ``depth_pixel_model`` vs ``depth_iou`` (tau5).

Usage::

    .venv/bin/python bench/calibrated_likelihood_bench.py           # ~20 s on 2 cores
    .venv/bin/python bench/calibrated_likelihood_bench.py --quick   # fewer repeats

Exit status 0 when every target is met, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable

import numpy as np

from voa_core import similarity as simlib

P, B = 256, 360
TARGET = 2.0


def interleaved_best(
    fns: dict[str, Callable[[], object]], rounds: int, inner: int
) -> dict[str, float]:
    """Best (minimum) time per call (s) of each function, measured in alternating rounds so
    that both see the same load on a shared machine."""
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(rounds):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(inner):
                fn()
            best[name] = min(best[name], (time.perf_counter() - t0) / inner)
    return best


def object_scans(rng: np.random.Generator, n: int) -> np.ndarray:
    """Predicted scans ``(n, B)`` of an object: a sector of returns, +inf elsewhere (m)."""
    out = np.full((n, B), np.inf)
    for i in range(n):
        width = int(rng.integers(20, 81))
        start = int(rng.integers(0, B))
        d = rng.uniform(0.25, 0.8)
        beams = (start + np.arange(width)) % B
        out[i, beams] = d + 0.05 * np.sin(np.linspace(0, np.pi, width))
    return out


def real_scan(rng: np.random.Generator, pred_true: np.ndarray, dense: bool) -> np.ndarray:
    """One real scan ``(1, B)`` of the true pose: noise, NaN, 0.0 and -inf beams; with
    ``dense`` a wall return on every beam without object."""
    r = pred_true + rng.normal(0.0, 0.01, B)
    if dense:
        wall = rng.uniform(1.0, 3.0, B)
        r = np.where(np.isfinite(r), r, wall)
    r[rng.random(B) < 0.02] = np.nan
    r[rng.random(B) < 0.02] = 0.0
    r[rng.integers(0, B, 3)] = -np.inf
    return r[None]


def case_lidar(rounds: int, dense: bool) -> float:
    rng = np.random.default_rng(1 + int(dense))
    pred = object_scans(rng, P)
    real = real_scan(rng, pred[7], dense)
    tau2 = simlib.get("lidar_exp_norm", max_range=3.5)
    model = simlib.get("lidar_beam_model", p_return_when_none=0.5 if dense else 0.02)
    t = interleaved_best(
        {
            "tau2": lambda: tau2.log_matrix(real, pred),
            "model": lambda: model.log_matrix(real, pred),
        },
        rounds,
        inner=20,
    )
    return t["model"] / t["tau2"]


def case_worst(rounds: int) -> float:
    rng = np.random.default_rng(5)
    pred = rng.uniform(0.3, 3.0, (P, B))
    real = pred[3:4] + rng.normal(0.0, 0.01, (1, B))
    tau2 = simlib.get("lidar_exp_norm", max_range=3.5)
    model = simlib.get("lidar_beam_model")
    t = interleaved_best(
        {
            "tau2": lambda: tau2.log_matrix(real, pred),
            "model": lambda: model.log_matrix(real, pred),
        },
        rounds,
        inner=10,
    )
    return t["model"] / t["tau2"]


def case_matrix(rounds: int) -> tuple[float, float]:
    rng = np.random.default_rng(3)
    pred = object_scans(rng, P)
    tau2 = simlib.get("lidar_exp_norm", max_range=3.5)
    model = simlib.get("lidar_beam_model")
    t = interleaved_best(
        {"tau2": lambda: tau2.matrix(pred, pred), "model": lambda: model.matrix(pred, pred)},
        max(2, rounds // 4),
        inner=1,
    )
    return t["model"] / t["tau2"], t["model"]


def case_depth(rounds: int) -> float:
    rng = np.random.default_rng(4)
    h, w = 45, 80
    yy, xx = np.mgrid[0:h, 0:w]
    pred = np.zeros((P, h, w), np.float32)
    for i in range(P):
        cy, cx, r = rng.uniform(10, 35), rng.uniform(15, 65), rng.uniform(5, 12)
        blob = (yy - cy) ** 2 + (xx - cx) ** 2 < r * r
        pred[i][blob] = rng.uniform(0.3, 0.6) + 0.001 * (yy[blob] - cy)
    real = pred[11:12] + rng.normal(0, 0.003, (1, h, w)).astype(np.float32) * (pred[11:12] > 0)
    iou = simlib.get("depth_iou")
    model = simlib.get("depth_pixel_model")
    t = interleaved_best(
        {"iou": lambda: iou.log_matrix(real, pred), "model": lambda: model.log_matrix(real, pred)},
        rounds,
        inner=10,
    )
    return t["model"] / t["iou"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    a = ap.parse_args(argv)
    rounds = 10 if a.quick else 40
    print(
        f"calibrated_likelihood_bench  numpy {np.__version__}  cpus {os.cpu_count()}  P={P} B={B}"
    )
    ok = True
    for label, dense in (("lidar_object", False), ("lidar_dense", True)):
        ratio = case_lidar(rounds, dense)
        met = ratio <= TARGET
        ok &= met
        print(
            f"{label:13s} lidar_beam_model / lidar_exp_norm (1 x {P} log_matrix): {ratio:5.2f}x"
            f"  target <= {TARGET:.0f}x  {'OK' if met else 'MISSED'}"
        )
    print(
        f"lidar_worst   lidar_beam_model / lidar_exp_norm (1 x {P}, all beams return): "
        f"{case_worst(rounds):5.2f}x  (informational)"
    )
    ratio, secs = case_matrix(rounds)
    print(
        f"lidar_matrix  lidar_beam_model / lidar_exp_norm ({P} x {P} matrix): {ratio:5.1f}x"
        f"  ({secs * 1e3:.0f} ms; informational)"
    )
    print(
        f"depth         depth_pixel_model / depth_iou (1 x {P}, 45 x 80 px): "
        f"{case_depth(rounds):5.2f}x  (informational)"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
