"""Benchmark of voa_core.voa.voa_all (issue 3). Every figure is a ratio measured in this run.

Cases
-----
loop      |X|=16, |P|=128, |G|=16: vectorised ``voa_all`` vs the literal-loop transcription of
          Algorithm 2 (``voa_reference_loop``). Target: >= 200x.
matmul    |X|=64, |P|=1024, |G|=32: ``voa_all`` vs a bare numpy matmul of the same posterior
          (X, P, P) float64 x score (P, G) product (the arithmetic floor). Target: <= 3x.
streamed  |X|=64, |P|=4096, |G|=32: the dense float32 stack would be 4.3 GB; ``voa_all`` is fed
          one matrix at a time by a generator (default) or reads a memory-mapped ``.npy``
          (``--memmap``, a temporary file). Measured in a fresh subprocess: peak traced heap
          (tracemalloc) and peak RSS (``VmHWM``). Target: < 1 GB. Pages of a read-only memmap
          are released after each chunk (madvise), so they do not accumulate in the RSS.
similarity (informational, no target) the similarity matrices the tests only check for
          correctness: tau1-tau3 of 200 full 360-beam scans against the bare Gram product
          ``A @ B.T`` (float64), and tau4 (both forms) of 64 x 64 depth images of 45 x 80 px
          against the floor of the windowed form, one float64 Gaussian blur of the 64-image
          stack per row.

Usage::

    .venv/bin/python bench/voa_bench.py            # all cases (~1 min on 2 cores)
    .venv/bin/python bench/voa_bench.py --quick    # smaller |X| (same |P|, |G|)
    .venv/bin/python bench/voa_bench.py --memmap   # streamed case from a memmap file too

Exit status 0 when every target is met, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from voa_core.voa import voa_all, voa_reference_loop

GB = 1e9


def best_time(
    fn: Callable[[], object], repeats: int, clock: Callable[[], float] = time.perf_counter
) -> float:
    """Minimum time (s) of ``repeats`` calls by ``clock``: wall time by default (the
    uncontended window on a shared box); ``time.process_time`` gives CPU time (all threads of
    this process), what a call costs without waiting for a core other processes hold."""
    best = float("inf")
    for _ in range(repeats):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def problem(n_x: int, n_p: int, n_g: int, seed: int, dtype: type = np.float64):
    """Random belief (P,), scores (P, G) and a sparse-ish similarity stack (X, P, P)."""
    rng = np.random.default_rng(seed)
    belief = rng.dirichlet(np.ones(n_p))
    scores = rng.uniform(size=(n_p, n_g))
    stack = rng.random((n_x, n_p, n_p), dtype=np.float32) ** 4
    stack[stack < 0.05] = 0.0
    return belief, scores, stack.astype(dtype, copy=False)


def case_loop(quick: bool) -> dict[str, float]:
    n_x = 16  # the loop takes well under a second at this size, so --quick keeps it
    belief, scores, stack = problem(n_x, 128, 16, seed=1)
    # Many repeats: on a shared machine, OpenBLAS threads of a ~1 ms call are easily delayed by
    # other processes; the minimum over ~0.2-1 s of calls finds an uncontended window. The loop
    # (~0.4 s per call) gets the same best-of treatment with 2 calls.
    t_vec = best_time(lambda: voa_all(belief, scores, stack), 200)
    t_ref = best_time(lambda: voa_reference_loop(belief, scores, stack), 2)
    ref = voa_reference_loop(belief, scores, stack)
    vec = voa_all(belief, scores, stack)
    assert np.allclose(vec, ref, atol=1e-9), "vectorised and loop VOA disagree"
    return {"X": n_x, "t_vec_s": t_vec, "t_loop_s": t_ref, "ratio": t_ref / t_vec}


def case_matmul(quick: bool) -> dict[str, float]:
    n_x, n_p, n_g = (16 if quick else 64), 1024, 32
    belief, scores, stack = problem(n_x, n_p, n_g, seed=2)

    def floor_time() -> float:
        # The floor: the posterior stack (normalised rows, float64) times the score matrix.
        post = stack * belief[None, None, :]
        post /= np.maximum(post.sum(axis=2, keepdims=True), 1e-300)
        return best_time(lambda: np.matmul(post, scores), 3)

    t_floor = floor_time()
    t_vec = best_time(lambda: voa_all(belief, scores, stack), 3)
    s32 = stack.astype(np.float32)
    t_vec32 = best_time(lambda: voa_all(belief, scores, s32), 3)
    return {
        "X": n_x,
        "t_floor_s": t_floor,
        "t_voa_all_f64_s": t_vec,
        "t_voa_all_f32_in_s": t_vec32,
        "ratio": t_vec / t_floor,
        "ratio_f32_input": t_vec32 / t_floor,
    }


def case_similarity(quick: bool) -> dict[str, float]:
    import cv2

    from voa_core import similarity as sim

    rng = np.random.default_rng(5)
    scans = rng.uniform(0.5, 1.0, (200, 360))
    scans[1::2] = scans[0::2] + rng.uniform(-0.01, 0.01, (100, 360))
    scans[:, 100:] = np.inf
    fin = np.where(np.isfinite(scans), scans, 0.0)
    t_gram = best_time(lambda: fin @ fin.T, 20)
    out: dict[str, float] = {"t_gram_s": t_gram}
    for name, kw in [
        ("lidar_equivalence", {}),
        ("lidar_exp_norm", {}),
        ("lidar_gaussian", {"sigma": 0.02}),
    ]:
        fn = sim.get(name, **kw)
        out[f"t_{name}_s"] = best_time(lambda fn=fn: fn.matrix(scans, scans), 3)
    n = 16 if quick else 64
    imgs = np.zeros((n, 45, 80))
    for k in range(n):
        r0, c0 = 10 + k % 7, 20 + k % 11
        imgs[k, r0 : r0 + 20, c0 : c0 + 30] = 0.5 + 0.002 * rng.standard_normal((20, 30))
    stack = np.ascontiguousarray(np.moveaxis(imgs, 0, -1))

    def floor() -> None:
        for _ in range(n):
            cv2.GaussianBlur(stack, (11, 11), 1.5, sigmaY=1.5, borderType=cv2.BORDER_REFLECT)

    out["n_depth"] = n
    out["t_blur_floor_s"] = best_time(floor, 3)
    for form in ("local", "global"):
        fn = sim.get("depth_ssim_structure", form=form)
        out[f"t_tau4_{form}_s"] = best_time(lambda fn=fn: fn.matrix(imgs, imgs), 3)
    return out


def streamed_worker(n_x: int, memmap_path: str | None) -> dict[str, float | str]:
    """Runs in a fresh subprocess so ``ru_maxrss`` reflects this case only."""
    n_p, n_g = 4096, 32
    rng = np.random.default_rng(3)
    belief = rng.dirichlet(np.ones(n_p))
    scores = rng.uniform(size=(n_p, n_g))
    rss0 = peak_rss_bytes()

    def gen() -> Iterator[np.ndarray]:
        g = np.random.default_rng(4)
        for _ in range(n_x):
            yield g.random((n_p, n_p), dtype=np.float32)

    source: object
    if memmap_path is not None:
        source = np.load(memmap_path, mmap_mode="r")
        assert source.shape == (n_x, n_p, n_p)  # type: ignore[attr-defined]
    else:
        source = gen()
    tracemalloc.start()
    t0 = time.perf_counter()
    v = voa_all(belief, scores, source)
    dt = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert v.shape == (n_x,) and np.all(np.isfinite(v))
    rss = peak_rss_bytes()
    return {
        "X": n_x,
        "source": "memmap" if memmap_path else "generator",
        "dense_float32_stack_GB": n_x * n_p * n_p * 4 / GB,
        "t_s": dt,
        "t_per_config_s": dt / n_x,
        "peak_traced_GB": peak / GB,
        "peak_rss_GB": rss / GB,
        "rss_before_GB": rss0 / GB,
    }


def peak_rss_bytes() -> int:
    """Peak resident set size of this process in bytes.

    ``VmHWM`` from ``/proc/self/status`` (reset by exec, so a subprocess reports only itself);
    ``ru_maxrss`` elsewhere (on Linux it survives fork + exec, i.e. it may include the parent).
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def write_memmap(path: str, n_x: int) -> None:
    n_p = 4096
    mm = np.lib.format.open_memmap(path, mode="w+", dtype=np.float32, shape=(n_x, n_p, n_p))
    g = np.random.default_rng(4)
    for x in range(n_x):
        mm[x] = g.random((n_p, n_p), dtype=np.float32)
    mm.flush()
    del mm


def run_sub(args: list[str]) -> dict[str, Any]:
    out = subprocess.run(
        [sys.executable, os.path.abspath(__file__), *args],
        check=True,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller |X| for a fast run")
    ap.add_argument("--memmap", action="store_true", help="also stream from a memmap file")
    ap.add_argument(
        "--case", choices=["all", "loop", "matmul", "streamed", "similarity"], default="all"
    )
    ap.add_argument("--worker", choices=["streamed"], help=argparse.SUPPRESS)
    ap.add_argument("--n-x", type=int, default=64, help=argparse.SUPPRESS)
    ap.add_argument("--file", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker == "streamed":
        print(json.dumps(streamed_worker(a.n_x, a.file)))
        return 0
    ok = True
    print(f"voa_bench  numpy {np.__version__}  cpus {os.cpu_count()}  quick={a.quick}")
    if a.case in ("all", "loop"):
        r = case_loop(a.quick)
        good = r["ratio"] >= 200
        ok &= good
        print(
            f"[loop]     |X|={r['X']} |P|=128 |G|=16: loop {r['t_loop_s']:.3f} s, "
            f"voa_all {1e3 * r['t_vec_s']:.3f} ms -> speed-up {r['ratio']:.0f}x "
            f"(target >= 200x) {'PASS' if good else 'FAIL'}"
        )
    if a.case in ("all", "matmul"):
        r = case_matmul(a.quick)
        good = r["ratio"] <= 3.0
        ok &= good
        print(
            f"[matmul]   |X|={r['X']} |P|=1024 |G|=32: bare matmul {r['t_floor_s']:.3f} s, "
            f"voa_all {r['t_voa_all_f64_s']:.3f} s -> {r['ratio']:.2f}x the floor "
            f"(target <= 3x) {'PASS' if good else 'FAIL'}; float32 input "
            f"{r['t_voa_all_f32_in_s']:.3f} s -> {r['ratio_f32_input']:.2f}x"
        )
    if a.case in ("all", "streamed"):
        n_x = 8 if a.quick else 64
        results = [run_sub(["--worker", "streamed", "--n-x", str(n_x)])]
        if a.memmap:
            with tempfile.TemporaryDirectory() as d:
                path = os.path.join(d, "S_stack.npy")
                write_memmap(path, n_x)
                results.append(run_sub(["--worker", "streamed", "--n-x", str(n_x), "--file", path]))
        for r in results:
            good = r["peak_rss_GB"] < 1.0 and r["peak_traced_GB"] < 1.0
            ok &= good
            print(
                f"[streamed] |X|={r['X']} |P|=4096 |G|=32 from a {r['source']} (dense stack "
                f"{r['dense_float32_stack_GB']:.2f} GB float32): {r['t_s']:.1f} s "
                f"({r['t_per_config_s']:.2f} s/config), peak heap {r['peak_traced_GB']:.3f} GB, "
                f"peak RSS {r['peak_rss_GB']:.3f} GB (target < 1 GB) {'PASS' if good else 'FAIL'}"
            )
    if a.case in ("all", "similarity"):
        r = case_similarity(a.quick)
        g = r["t_gram_s"]
        print(
            f"[similarity] 200 x 360-beam scans: Gram product {1e3 * g:.2f} ms; tau1 "
            f"{r['t_lidar_equivalence_s'] / g:.1f}x, tau2 {r['t_lidar_exp_norm_s'] / g:.1f}x, "
            f"tau3 {r['t_lidar_gaussian_s'] / g:.1f}x of it. tau4 {r['n_depth']} x "
            f"{r['n_depth']} images 45 x 80: blur floor {r['t_blur_floor_s']:.3f} s; local "
            f"{r['t_tau4_local_s']:.3f} s ({r['t_tau4_local_s'] / r['t_blur_floor_s']:.1f}x), "
            f"global {1e3 * r['t_tau4_global_s']:.1f} ms (informational)"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
