"""Observation-prediction benchmark (issue 4): ratios measured in one run.

1. Lidar rays per second: embree (trimesh + embreex) vs trimesh's plain ray-triangle engine
   on the mug, rays moved into the object frame of every pose (one batched call). The plain
   engine gets fewer rays (it is slow); rays/s are compared. Targets: >= 50x, >= 2 M rays/s.
2. Depth frames per second per backend (raycast, pyrender) at 160x120 and 640x480.
3. ``voa prepare`` of the shipped mug lidar spec (|P| = 256, |X| = 16): wall time (target
   < 60 s).

Run: ``.venv/bin/python bench/prediction_bench.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from voa_core.artifact import build_model, save_artifact
from voa_core.depth_image import CameraIntrinsics
from voa_core.depth_prediction import predict_depth
from voa_core.lidar_prediction import predict_lidar
from voa_core.objects import builtin_mesh
from voa_core.poses import sample_drop_prior
from voa_core.sensor_configs import lidar_ring, optical_look_at
from voa_core.spec import load_spec
from voa_core.stable_poses import compute_stable_poses, pose_transforms


def _best(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="smaller sizes, skip voa prepare")
    args = ap.parse_args()
    mesh = builtin_mesh("mug")
    st = compute_stable_poses(mesh)
    n_pose = 64 if args.quick else 256
    ps = sample_drop_prior(st.probabilities, [0.5, 0.0], n_pose, cov_xy=1e-4 * np.eye(2), seed=0)
    tp = pose_transforms(st.transforms, ps)
    lasers = lidar_ring([0.5, 0.0], 0.4, 0.03, n=16)
    print(f"mesh: mug, {len(mesh.faces)} faces")

    # 1. lidar
    n_emb = lasers.shape[0] * tp.shape[0] * 360
    t_emb = _best(lambda: predict_lidar(mesh, tp, lasers, engine="embree"), 3)
    small_p, small_x = tp[:4], lasers[:2]
    n_plain = small_x.shape[0] * small_p.shape[0] * 360
    t_plain = _best(lambda: predict_lidar(mesh, small_p, small_x, engine="plain"), 1)
    r_emb, r_plain = n_emb / t_emb, n_plain / t_plain
    print(f"lidar embree: {n_emb} rays in {t_emb:.3f} s = {r_emb / 1e6:.2f} M rays/s")
    print(f"lidar plain:  {n_plain} rays in {t_plain:.3f} s = {r_plain / 1e6:.4f} M rays/s")
    print(f"lidar embree / plain rays/s ratio: {r_emb / r_plain:.0f}x (target >= 50x)")

    # 2. depth
    frames = tp[:16]
    for w, h in ((160, 120), (640, 480)):
        intr = CameraIntrinsics(
            width=w, height=h, fx=w * 1.25, fy=w * 1.25, cx=(w - 1) / 2, cy=(h - 1) / 2
        )
        cam = optical_look_at([0.8, 0.25, 0.35], [0.5, 0.0, 0.04])[None]

        def render(backend: str, intr: CameraIntrinsics = intr, cam: np.ndarray = cam) -> None:
            predict_depth(mesh, frames, cam, intr, backend=backend)

        t_rc = _best(lambda: render("raycast"), 2)
        line = f"depth {w}x{h}: raycast {len(frames) / t_rc:.1f} frames/s"
        try:
            predict_depth(mesh, frames[:1], cam, intr, backend="pyrender")  # context warm-up
            t_pr = _best(lambda: render("pyrender"), 2)
            line += f", pyrender ({os.environ['PYOPENGL_PLATFORM']}) {len(frames) / t_pr:.1f}"
            line += f" frames/s, pyrender / raycast {t_rc / t_pr:.2f}x"
        except Exception as exc:  # no OpenGL platform
            line += f", pyrender unavailable ({exc})"
        print(line)

    # 3. voa prepare
    if not args.quick:
        spec = load_spec("mug_lidar")
        t0 = time.perf_counter()
        model = build_model(spec)
        with tempfile.TemporaryDirectory() as d:
            save_artifact(d, model)
        t = time.perf_counter() - t0
        print(
            f"voa prepare mug_lidar (P={model.n_poses}, X={model.n_configs}, "
            f"G={model.n_grasps}): {t:.1f} s (target < 60 s, ratio {t / 60:.2f} of target)"
        )


if __name__ == "__main__":
    main()
