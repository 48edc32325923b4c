"""Benchmark of the continuous view search (issue #23). Figures measured in this run.

Problem (seeded): the builtin mug, its stable poses, |P| = 256 poses sampled from the drop
prior (1 cm position spread, almost uniform yaw), |G| = 96 grasps with synthetic scores (grasp
g works for one stable category at a preferred yaw: Gamma = 0.95 exp(-wrap(yaw - phi_g)^2 /
(2 0.35^2)) for its category, 0.05 otherwise; the timing does not depend on where Gamma came
from), a uniform prior.

Cases
-----
lidar   ``search_view`` over the laser positions of a 1.2 m x 1.2 m reachable area around the
        drop point minus the drop area (disc 0.15 m) and the actor's base (disc 0.25 m), beam
        height 0.03 m, LDS-01 scans predicted on demand (embree, culled to the object's bounding
        sphere). Starts from the fixed ring of 8 (0.4 m), whose VOA comes from the stored stack;
        24 evaluations (``--lidar-evals``). Two likelihoods (``--likelihood``):

        * ``tau2``: ``lidar_exp_norm``, every evaluation exact;
        * ``beam``: the calibrated ``lidar_beam_model`` the actor uses by default, with the
          parameters fitted on ``build/artifacts/mug_lidar`` (``--calibration DIR``; when that
          artifact has no calibration, the values fitted there on 2026-12-22, ``FITTED``). One
          exact evaluation (the 256 x 256 beam-likelihood matrix) costs ~30 ms, so the search
          ranks on the surrogate of ``PredictedVoa(subsample=96)`` (the same likelihood and
          VOA on 96 poses drawn by systematic resampling of the belief, ``--lidar-subsample``;
          0 = exact throughout) and re-scores its best 2 exactly (``--lidar-exact``): the
          reported VOA is exact.

        Target: decision < 300 ms.
depth   ``search_view`` over the helper UR5e's joints (joint limits, arm-safety box, link
        capsules clear of the table and of a keep-out capsule around the actor's base),
        160 x 90 depth images downsampled to 80 x 45, ``depth_iou`` (tau5). Starts from the
        6 fixed configurations of ``depth_camera_configs`` (VOA from the stored stack); 16
        evaluations on the coarse surrogate (one ray per 4 x 4 pixels, ``--depth-coarse 2``)
        and the best 2 re-scored exactly (``--depth-exact``); ``--depth-likelihood pixel``:
        the calibrated ``depth_pixel_model`` (default parameters) instead of tau5.
        Target: decision < 1.5 s.

Both are compared with the fixed-set decision of the same problem in the same run: VOA of every
fixed configuration from the precomputed similarity stack (``voa_all``) and its argmax, what
the helper does today. The decision time of the search is everything a node would do per
belief: building the objective (support of the belief, the ray intersector) and the search.
Each is the best of ``--repeats`` runs (the machine is shared; the CPU time of that run is
printed too, the figure an idle machine would show as wall time). Both report the VOA reached.
The pass/fail is on the wall time.

OpenBLAS threads: the similarity matrices are small (256 x 256), where OpenBLAS's threads only
synchronise; on a loaded 2-core machine a 64 x 360 Gram product took 8-20 ms with 2 threads
against 0.07 ms with 1. The benchmark runs with ``OPENBLAS_NUM_THREADS=1`` unless the
environment sets it (``--blas-threads`` to choose).

Usage::

    .venv/bin/python bench/view_search_bench.py              # both cases (~30 s)
    .venv/bin/python bench/view_search_bench.py --quick      # one repeat
    .venv/bin/python bench/view_search_bench.py --lidar-evals 48 --depth-evals 24
    .venv/bin/python bench/view_search_bench.py --case lidar --likelihood beam --lidar-subsample 0

Exit status 0 when both targets are met, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys


def _blas_threads(argv: list[str] | None) -> None:
    args = sys.argv[1:] if argv is None else argv
    if "--blas-threads" in args:
        os.environ["OPENBLAS_NUM_THREADS"] = args[args.index("--blas-threads") + 1]
    else:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


_blas_threads(None)

import time  # noqa: E402

import numpy as np  # noqa: E402

from voa_core import similarity as simlib  # noqa: E402
from voa_core.artifact import load_calibration  # noqa: E402
from voa_core.depth_image import CameraIntrinsics, downsample_depth  # noqa: E402
from voa_core.depth_prediction import predict_depth  # noqa: E402
from voa_core.lidar_prediction import LDS01, predict_lidar  # noqa: E402
from voa_core.objects import builtin_mesh  # noqa: E402
from voa_core.pose_sets import sampled_pose_set  # noqa: E402
from voa_core.sensor_configs import (  # noqa: E402
    DEFAULT_CAMERA_OFFSET,
    depth_camera_configs,
    lidar_ring,
)
from voa_core.stable_poses import (  # noqa: E402
    compute_stable_poses,
    pose_transforms,
    rotation_z,
)
from voa_core.view_limits import ArmViewLimits, Capsule, Disc, LidarArea  # noqa: E402
from voa_core.view_search import (  # noqa: E402
    ArmViewSpace,
    LidarViewSpace,
    PredictedVoa,
    search_view,
)
from voa_core.voa import max_voa_configuration, voa_all  # noqa: E402

DROP = np.array([0.5, 0.0])
N_P, N_G = 256, 96
LIDAR_TARGET_S, DEPTH_TARGET_S = 0.300, 1.5
CALIBRATED = "build/artifacts/mug_lidar"
#: lidar_beam_model as fitted by ``voa calibrate`` on build/artifacts/mug_lidar (2026-12-22,
#: twin profile ``lab``); used when that artifact is absent or not calibrated.
FITTED = {
    "alpha": 0.17262761013883735, "lambda_short": 0.05040248339093937, "max_range": 3.5,
    "min_range": 0.12, "p_return_when_none": 0.0013474133959113892,
    "sigma": 0.0031331593340489655, "w_hit": 0.9405159517997057, "w_max": 0.04616127141724411,
    "w_rand": 0.003472690355962212, "w_short": 0.009850086427087972,
}  # fmt: skip


def beam_model(directory: str) -> tuple[simlib.Similarity, str]:
    """The calibrated lidar_beam_model of ``directory`` (or :data:`FITTED`) and its source."""
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    path = directory if os.path.isabs(directory) else os.path.join(root, directory)
    try:
        params = load_calibration(path).get("lidar_beam_model")
    except Exception:  # absent or invalid: the recorded fit
        params = None
    src = f"fitted on {directory}"
    if params is None:
        params, src = FITTED, "FITTED (recorded fit of build/artifacts/mug_lidar)"
    return simlib.get("lidar_beam_model", **params), src


def problem(seed: int = 0) -> dict[str, object]:
    mesh = builtin_mesh("mug")
    st = compute_stable_poses(mesh, min_probability=0.01)
    ps = sampled_pose_set(st.probabilities, DROP, N_P, seed=seed, kappa=0.001, cov_xy=1e-4)
    tp = pose_transforms(st.transforms, ps)
    rng = np.random.default_rng(seed)
    cat_g = rng.integers(0, len(st), N_G)
    phi_g = rng.uniform(-np.pi, np.pi, N_G)
    cat_p, yaw_p = np.asarray(ps.category), np.asarray(ps.yaw)
    d = (yaw_p[:, None] - phi_g[None, :] + np.pi) % (2 * np.pi) - np.pi
    gamma = np.where(cat_p[:, None] == cat_g[None, :], 0.95 * np.exp(-(d**2) / (2 * 0.35**2)), 0.05)
    return {"mesh": mesh, "tp": tp, "gamma": gamma, "belief": np.full(N_P, 1.0 / N_P)}


CPU: dict[str, float] = {}


def best_of(fn, repeats: int, key: str = ""):  # type: ignore[no-untyped-def]
    """Best wall time of ``repeats`` runs (CPU time of that run in ``CPU[key]``)."""
    best, out = np.inf, None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        wall = time.perf_counter() - t
        if wall < best:
            best, CPU[key] = wall, time.process_time() - c
    return best, out


def report(case, t_fixed, v_fixed, x_fixed, t_search, res, target, head="") -> None:  # type: ignore[no-untyped-def]
    heads = {
        "lidar": "lidar  |P|=256 |G|=96, 360 beams, fixed ring X=8, tau2 lidar_exp_norm",
        "depth": "depth  |P|=256 |G|=96, 160x90 -> 80x45, fixed X=6, tau5 depth_iou",
    }
    print(head or heads[case])
    print(
        f"  fixed set decision (voa_all on the stored stack + argmax): {t_fixed * 1e3:.2f} ms "
        f"wall, VOA {v_fixed:.4f} (configuration {x_fixed}); "
        f"{int(res.fixed_feasible.sum())} of {res.fixed_feasible.size} pass the limits"
    )
    print(
        f"  search decision ({res.n_evaluations} evaluations, stopped by {res.stopped_by}): "
        f"{t_search * 1e3:.1f} ms wall, {CPU[case] * 1e3:.1f} ms CPU; VOA {res.voa:.4f} "
        f"({'a searched pose' if not res.from_fixed else 'a fixed configuration'})"
    )
    print(
        f"  search / fixed (wall) {t_search / t_fixed:.0f}x; per evaluation "
        f"{t_search / res.n_evaluations * 1e3:.1f} ms wall; target < {target * 1e3:.0f} ms "
        f"wall: {'met' if t_search < target else 'MISSED'} (CPU "
        f"{'within' if CPU[case] < target else 'over'})"
    )


def lidar_case(  # type: ignore[no-untyped-def]
    pb: dict,  # type: ignore[type-arg]
    evals: int,
    repeats: int,
    likelihood: str = "tau2",
    subsample: int = 96,
    n_exact: int = 2,
    calibration: str = CALIBRATED,
) -> bool:
    mesh, tp, gamma, belief = pb["mesh"], pb["tp"], pb["gamma"], pb["belief"]
    if likelihood == "beam":
        sim, src = beam_model(calibration)
        how = (f"surrogate on {subsample} poses, best {n_exact} re-scored exactly" if subsample
               else "exact throughout")  # fmt: skip
        head = (f"lidar  |P|=256 |G|=96, 360 beams, fixed ring X=8, lidar_beam_model ({src}; "
                f"{how})")  # fmt: skip
    else:
        sim, subsample = simlib.get("lidar_exp_norm"), 0
        head = "lidar  |P|=256 |G|=96, 360 beams, fixed ring X=8, tau2 lidar_exp_norm"
    ring = lidar_ring(DROP, 0.4, 0.03, 8)
    obs = predict_lidar(mesh, tp, ring, model=LDS01)
    stack = np.stack([sim.matrix(o, o) for o in obs]).astype(np.float32)  # the artifact's

    def fixed():  # type: ignore[no-untyped-def]
        v = voa_all(belief, gamma, stack)
        return v, max_voa_configuration(v)

    t_fixed, (v_fixed, x_fixed) = best_of(fixed, max(repeats, 5))
    square = [[-0.1, -0.6], [1.1, -0.6], [1.1, 0.6], [-0.1, 0.6]]
    area = LidarArea(
        polygon=square,
        height=0.03,
        keep_out_discs=[Disc(DROP, 0.15), Disc(np.array([0.0, -0.45]), 0.25)],
    )
    space = LidarViewSpace(area, DROP)
    fixed_params = space.params_of(ring)

    def search():  # type: ignore[no-untyped-def]
        fn = PredictedVoa(mesh, tp, gamma, belief, sim, sensor="lidar", subsample=subsample)
        v = voa_all(belief, gamma, stack)  # the fixed set as the helper decides it today
        exact = fn.exact() if fn.subsampled else None
        return search_view(space, fn, fixed_params=fixed_params, fixed_values=v,
                           exact_objective=exact, n_exact=n_exact, max_evaluations=evals,
                           seed=0)  # fmt: skip

    t_search, res = best_of(search, repeats, "lidar")
    report("lidar", t_fixed, v_fixed[x_fixed], int(x_fixed), t_search, res, LIDAR_TARGET_S, head)
    return t_search < LIDAR_TARGET_S


def depth_case(  # type: ignore[no-untyped-def]
    pb: dict,  # type: ignore[type-arg]
    evals: int,
    n_exact: int,
    repeats: int,
    coarse: int = 2,
    likelihood: str = "iou",
) -> bool:
    mesh, tp, gamma, belief = pb["mesh"], pb["tp"], pb["gamma"], pb["belief"]
    sim = simlib.get("depth_iou" if likelihood == "iou" else "depth_pixel_model")
    lik = "tau5 depth_iou" if likelihood == "iou" else "depth_pixel_model (defaults)"
    head = f"depth  |P|=256 |G|=96, 160x90 -> 80x45, fixed X=6, {lik}"
    intr = CameraIntrinsics(
        width=160, height=90, fx=112.67625, fy=112.67625, cx=80.1025, cy=44.92
    )  # fmt: skip  (realsense_1280x720 at scale 0.125)
    base = rotation_z(np.pi / 2)
    base[:3, 3] = [0.5, -0.45, 0.0]
    cfg = depth_camera_configs([0.5, 0.0, 0.0], intr, k=6, n_samples=20000, seed=0,
                               base_pose=base, d_max=0.8, d_min=0.2)  # fmt: skip
    obs = downsample_depth(predict_depth(mesh, tp, cfg.camera_poses, intr), 2)
    stack = np.stack([sim.matrix(o, o) for o in obs]).astype(np.float32)

    def fixed():  # type: ignore[no-untyped-def]
        v = voa_all(belief, gamma, stack)
        return v, max_voa_configuration(v)

    t_fixed, (v_fixed, x_fixed) = best_of(fixed, max(repeats, 5))
    limits = ArmViewLimits(
        base_pose=base,
        camera_offset=DEFAULT_CAMERA_OFFSET,
        keep_out=[Capsule(np.array([0.0, -0.45, 0.0]), np.array([0.0, -0.45, 0.9]), 0.2)],
    )
    space = ArmViewSpace(limits, poi=[0.5, 0.0, 0.0], intrinsics=intr)

    def search():  # type: ignore[no-untyped-def]
        fn = PredictedVoa(mesh, tp, gamma, belief, sim, sensor="depth", intrinsics=intr,
                          downsample=2, coarse=coarse)  # fmt: skip
        v = voa_all(belief, gamma, stack)
        return search_view(space, fn, fixed_params=cfg.joints, fixed_values=v,
                           exact_objective=fn.exact(), n_exact=n_exact, max_evaluations=evals,
                           seed=0)  # fmt: skip

    t_search, res = best_of(search, repeats, "depth")
    report("depth", t_fixed, v_fixed[x_fixed], int(x_fixed), t_search, res, DEPTH_TARGET_S, head)
    return t_search < DEPTH_TARGET_S


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one repeat")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--lidar-evals", type=int, default=24)
    ap.add_argument("--depth-evals", type=int, default=16, help="coarse evaluations")
    ap.add_argument("--depth-exact", type=int, default=2, help="exact re-scorings")
    ap.add_argument("--depth-coarse", type=int, default=2, help="surrogate: 1 ray per (2k)^2 px")
    ap.add_argument("--blas-threads", default=None, help="OPENBLAS_NUM_THREADS (default 1)")
    ap.add_argument("--case", choices=("lidar", "depth", "all"), default="all")
    ap.add_argument("--likelihood", choices=("tau2", "beam", "all"), default="all",
                    help="lidar: tau2 lidar_exp_norm, beam lidar_beam_model")  # fmt: skip
    ap.add_argument("--lidar-subsample", type=int, default=96,
                    help="beam: surrogate on this many poses (0 = exact throughout)")  # fmt: skip
    ap.add_argument("--lidar-exact", type=int, default=2, help="beam: exact re-scorings")
    ap.add_argument("--calibration", default=CALIBRATED, help="artifact with the beam fit")
    ap.add_argument("--depth-likelihood", choices=("iou", "pixel"), default="iou",
                    help="depth: tau5 depth_iou or depth_pixel_model")  # fmt: skip
    args = ap.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")  # fmt: skip
    pb = problem()
    ok = True
    if args.case in ("lidar", "all"):
        for lik in ("tau2", "beam") if args.likelihood == "all" else (args.likelihood,):
            ok &= lidar_case(pb, args.lidar_evals, repeats, lik, args.lidar_subsample,
                             args.lidar_exact, args.calibration)  # fmt: skip
    if args.case in ("depth", "all"):
        ok &= depth_case(pb, args.depth_evals, args.depth_exact, repeats, args.depth_coarse,
                         args.depth_likelihood)  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
