"""MuJoCo simulation benchmark: real-time factor, lidar scans/s, depth frames/s, grasp trials/min.

Each figure is printed with a baseline measured in the same run:

* real-time factor of the full twin (UR5e + 2FG7 + mug, the arm following a movej) vs the bare
  scene (table + mug);
* lidar scans/s by one ``mj_multiRay`` call per scan vs a Python loop of ``mj_ray``;
* depth frames/s (640 x 480, the mug scene with the arm) vs the same camera rendering RGB;
* grasp trials per minute with 1 worker vs 2 worker processes (same seeded matrix).

Run: ``PYTHONPATH=ros2_ws/src/voa_sim_bridge .venv/bin/python bench/sim_bench.py`` (about 30-60 s
on two cores; ``--quick`` halves the work).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import trimesh


def _timeit(fn, min_time: float) -> tuple[float, int]:
    """Calls ``fn`` until ``min_time`` s passed; returns (seconds per call, calls)."""
    fn()  # warm-up
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= min_time:
            return dt / n, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    budget = 1.0 if args.quick else 2.0

    from voa_core.depth_image import CameraIntrinsics
    from voa_core.objects import builtin_mesh
    from voa_core.stable_poses import compute_stable_poses
    from voa_sim_bridge.grasp_trials import TrialModel, TrialParams, run_grasp_trials
    from voa_sim_bridge.mujoco_backend import MuJoCoArmBackend
    from voa_sim_bridge.mujoco_base import mujoco
    from voa_sim_bridge.scene import build_world
    from voa_sim_bridge.scene_object import ObjectSpec
    from voa_sim_bridge.sim_sensors import SimDepthCamera, SimLidar
    from voa_sim_bridge.world_config import WorldConfig

    mesh = builtin_mesh("mug")
    sp = compute_stable_poses(mesh)
    t_obj = sp.transforms[0].copy()
    t_obj[:2, 3] += [0.05, 0.0]
    print(f"MUJOCO_GL={__import__('os').environ.get('MUJOCO_GL')}, mujoco {mujoco.__version__}")

    # ---------------------------------------------------------------- real-time factor
    bare = build_world(
        WorldConfig(obj=ObjectSpec(mesh), arm=False, gripper=None, camera=None, lidar=False)
    )
    bare.set_object_pose(t_obj)
    per, _ = _timeit(lambda: bare.step(50), budget)
    rtf_bare = 50 * bare.model.opt.timestep / per
    full = build_world(WorldConfig(obj=ObjectSpec(mesh), gripper="2fg7"))
    full.set_object_pose(t_obj)
    arm = MuJoCoArmBackend(full)
    home = arm.joint_positions()
    goals = [home + np.array([0.4, 0.2, -0.2, 0.1, 0.3, 0.5]), home]
    k = [0]

    def arm_chunk() -> None:
        if not arm.is_moving():
            arm.set_joint_target(goals[k[0] % 2], 1.0, 2.0)
            k[0] += 1
        arm.step(0.1)

    per, _ = _timeit(arm_chunk, budget)
    rtf_full = 0.1 / per
    print(
        f"real-time factor: full twin {rtf_full:.1f}x, bare table+mug {rtf_bare:.1f}x "
        f"(ratio {rtf_full / rtf_bare:.2f})"
    )

    # ---------------------------------------------------------------- lidar
    lidar = SimLidar(full)
    pose = trimesh.transformations.rotation_matrix(math.pi, [0, 0, 1])
    pose[:3, 3] = [0.45, 0.0, 0.03]
    rng = np.random.default_rng(0)

    def scan() -> None:
        p = pose.copy()
        p[:2, 3] += rng.normal(0, 0.01, 2)
        lidar.scan(p)

    per_scan, _ = _timeit(scan, budget)
    m, d = full.model, full.data
    geomid = np.zeros(1, np.int32)
    groups = np.array([1, 0, 0, 0, 0, 0], np.uint8)
    dirs = np.stack([np.cos(lidar.angles), np.sin(lidar.angles), np.zeros(360)], 1) @ pose[:3, :3].T
    origin = pose[:3, 3].copy()

    def loop_scan() -> None:
        for v in dirs:
            mujoco.mj_ray(m, d, origin, v, groups, 1, full.lidar_body, geomid)

    per_loop, _ = _timeit(loop_scan, budget)
    print(
        f"lidar: {1 / per_scan:.0f} scans/s (mj_multiRay, pose update included) vs "
        f"{1 / per_loop:.0f} scans/s (Python loop of mj_ray): {per_loop / per_scan:.1f}x"
    )

    # ---------------------------------------------------------------- depth
    cam_pose = np.diag([1.0, -1.0, -1.0, 1.0])
    cam_pose[:3, 3] = [0.05, 0.0, 0.6]
    full.set_camera_pose(cam_pose)
    intr = CameraIntrinsics()
    with SimDepthCamera(full) as cam:
        per_depth, _ = _timeit(lambda: cam.render(), budget)
    rgb = mujoco.Renderer(full.model, height=intr.height, width=intr.width)
    try:

        def render_rgb() -> None:
            rgb.update_scene(full.data, camera=full.camera_id)
            rgb.render()

        per_rgb, _ = _timeit(render_rgb, budget)
    finally:
        rgb.close()
    print(
        f"depth 640x480: {1 / per_depth:.0f} frames/s vs RGB {1 / per_rgb:.0f} frames/s "
        f"(ratio {per_rgb / per_depth:.2f})"
    )

    # ---------------------------------------------------------------- grasp trials
    box = trimesh.creation.box([0.05, 0.04, 0.06])
    st, _ = trimesh.poses.compute_stable_poses(box)
    heights = np.array([np.ptp((box.vertices @ t[:3, :3].T)[:, 2]) for t in st])
    c = int(np.argmin(np.abs(heights - 0.06)))
    yaw = 0.0 if abs((st[c][:3, :3] @ [0, 1.0, 0])[1]) > 0.5 else np.pi / 2
    g = np.eye(4)
    g[:3, :3] = np.array([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])
    g[:3, 3] = [0, 0, 0.035]
    g2 = g.copy()
    g2[0, 3] = 0.02
    model = TrialModel.from_mesh(
        box, st, [[c, yaw, 0, 0], [c, yaw + 0.3, 0.01, 0]], np.stack([g, g2]), [0.08, 0.08]
    )
    prm = TrialParams(gripper="2f85")
    n_trials = 4 if args.quick else 8
    total = n_trials * 4
    # warm-up: builds and caches the trial world in this process (forked workers inherit it)
    run_grasp_trials(model, 1, 0.0, pairs=[(0, 0)], params=prm, progress=False)
    t0 = time.perf_counter()
    g1 = run_grasp_trials(model, n_trials, 0.01, workers=1, params=prm, progress=False)
    t1 = time.perf_counter() - t0
    t0 = time.perf_counter()
    gw = run_grasp_trials(model, n_trials, 0.01, workers=2, params=prm, progress=False)
    t2 = time.perf_counter() - t0
    same = "identical" if np.array_equal(g1, gw) else "DIFFERENT"
    sim_s = prm.settle_time + prm.approach_time + prm.close_time + prm.lift_time + prm.hold_time
    print(
        f"grasp trials (2F-85, box): {60 * total / t1:.0f}/min with 1 worker, "
        f"{60 * total / t2:.0f}/min with 2 workers (speed-up {t1 / t2:.2f}, pool start-up "
        f"included; matrices {same}); one trial simulates {sim_s:.2f} s"
    )


if __name__ == "__main__":
    main()
