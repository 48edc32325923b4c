"""MuJoCo simulation benchmark: real-time factor, lidar scans/s, depth frames/s, grasp trials/min.

Each figure is printed with a baseline measured in the same run:

* real-time factor of the full twin (UR5e + 2FG7 + mug, the arm following a movej) vs the bare
  scene (table + mug);
* lidar scans/s by one ``mj_multiRay`` call per scan vs a Python loop of ``mj_ray``;
* depth frames/s (640 x 480, the mug scene with the arm) vs the same camera rendering RGB;
* grasp trials per minute per core (CPU time of this process) on the reference code path
  (before issue #16) vs the fast one, on the same seeded trials: the 2F-85 on a box and a
  random sample of the shipped HOLDER spec's pairs (2FG7), with the estimate for the paper's
  protocol and with ``--adaptive``; then 1 vs 2 worker processes (same seeded matrix);
* for the HOLDER attempts, physics steps per attempt (reference, fast, and the floor that any
  method keeping the physics and the protocol needs) and MuJoCo's timers of one step.

Run: ``PYTHONPATH=ros2_ws/src/voa_sim_bridge .venv/bin/python bench/sim_bench.py`` (about 2-3 min
on two cores; ``--quick`` halves the work; ``--trials-only`` runs only the grasp-trial part).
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
    ap.add_argument("--trials-only", action="store_true", help="only the grasp-trial figures")
    args = ap.parse_args()
    budget = 1.0 if args.quick else 2.0
    if args.trials_only:
        _grasp_trials(args.quick)
        return

    from voa_core.depth_image import CameraIntrinsics
    from voa_core.objects import builtin_mesh
    from voa_core.stable_poses import compute_stable_poses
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
    _grasp_trials(args.quick)


def _interleaved_rates(model, prm, pairs, n_trials: int, noise: float = 0.01):
    """Reference against fast on the same seeded attempts, pair by pair in alternating order,
    so that a change of the machine's speed during the run (this VM's varies by up to 2x)
    falls on both methods alike. Returns ({method: trials per CPU-minute of this process},
    {method: (P, G) scores}, attempts the fast path decided without physics)."""
    from voa_sim_bridge.grasp_trials import run_pair_result

    methods = ("reference", "fast")
    cpu = dict.fromkeys(methods, 0.0)
    gamma = {m: np.full((model.n_poses, model.n_grasps), np.nan) for m in methods}
    skipped = 0
    for i, (p, g) in enumerate(pairs):
        for m in methods if i % 2 == 0 else methods[::-1]:
            c0 = time.process_time()
            r = run_pair_result(model, p, g, n_trials, noise, 0, prm, method=m)
            cpu[m] += time.process_time() - c0
            gamma[m][p, g] = r.successes / r.trials
            skipped += r.skipped if m == "fast" else 0
    rates = {m: 60 * len(pairs) * n_trials / cpu[m] for m in methods}
    return rates, gamma, skipped


def _step_stages(tm, prm, pairs) -> None:
    """Where a step's time goes: MuJoCo's own stage timers over one reference attempt per
    pair, with contacts and solver iterations per step (read by a control callback, which
    MuJoCo calls once a step). The timer callback is Python, so small stages read high."""
    from voa_sim_bridge.grasp_trials import _world_for, noisy_pose, run_trial, trial_seed
    from voa_sim_bridge.mujoco_base import mujoco

    data = _world_for(tm, prm).data
    ncon: list[int] = []
    niter: list[int] = []

    def per_step(_m, d) -> None:
        ncon.append(int(d.ncon))
        niter.append(int(d.solver_niter[0]))

    total = np.zeros(len(data.timer))
    mujoco.set_mjcb_time(lambda: time.perf_counter() * 1e6)
    mujoco.set_mjcb_control(per_step)
    try:
        for p, g in pairs:
            pose = noisy_pose(tm.poses[p], 0.01, trial_seed(0, p, g, 0))
            run_trial(tm, pose, tm.grasps[g], float(tm.widths[g]), prm, method="reference")
            total += [data.timer[k].duration for k in range(len(data.timer))]
    finally:
        mujoco.set_mjcb_time(None)
        mujoco.set_mjcb_control(None)
    t = mujoco.mjtTimer
    step = total[t.mjTIMER_STEP]
    share = {
        "position": total[t.mjTIMER_POSITION],
        "of it collision": total[t.mjTIMER_POS_COLLISION],
        "velocity": total[t.mjTIMER_VELOCITY],
        "actuation": total[t.mjTIMER_ACTUATION],
        "constraint solve": total[t.mjTIMER_CONSTRAINT],
        "integration": total[t.mjTIMER_ADVANCE],
    }
    parts = ", ".join(f"{k} {100 * v / step:.0f} %" for k, v in share.items())
    print(
        f"  one step ({len(pairs)} reference attempts, MuJoCo's timers): {parts}; "
        f"{np.mean(ncon):.1f} contacts (at most {max(ncon)}) and {np.mean(niter):.2f} solver "
        f"iterations per step"
    )


def _step_budget(tm, prm, pairs, per: int) -> None:
    """Physics steps per attempt: reference, fast, and the protocol's floor for an exact method.

    Per attempt (same seeds as above): the steps each path simulated (``data.time`` over the
    timestep at its end; 0 for an attempt decided without physics) and the floor: attempts
    decided at the grasp pose (blocked, table) need the settle and approach; an attempt that
    still holds the object at the end of the close needs the close too (the slip or the lift
    happens after it, and no exact method knows it before simulating it); a success needs
    every step. With the reference's CPU time per step, the floor bounds what any exact
    speed-up of these attempts can reach.
    """
    from voa_sim_bridge.grasp_trials import (
        _world_for,
        certain_miss,
        noisy_pose,
        run_trial,
        trial_seed,
    )

    dt = prm.timestep
    n_pre = round(prm.settle_time / dt) + round(prm.approach_time / dt)
    n_close = round(prm.close_time / dt)
    n_full = n_pre + n_close + round(prm.lift_time / dt) + round(prm.hold_time / dt)
    data = _world_for(tm, prm).data
    ref, fast, floor = [], [], []
    cpu_ref = 0.0
    for p, g in pairs:
        grasp, width = tm.grasps[g], float(tm.widths[g])
        for k in range(per):
            pose = noisy_pose(tm.poses[p], 0.01, trial_seed(0, p, g, k))
            c0 = time.process_time()
            out = run_trial(tm, pose, grasp, width, prm, method="reference")
            cpu_ref += time.process_time() - c0
            ref.append(round(data.time / dt))
            if certain_miss(tm, pose, grasp, width, prm):
                fast.append(0)
                floor.append(0)
                continue
            run_trial(tm, pose, grasp, width, prm, method="fast")
            fast.append(round(data.time / dt))
            if out.success:
                floor.append(n_full)
            elif out.reason.startswith("gripper"):
                floor.append(n_pre)
            else:
                floor.append(min(fast[-1], n_pre + n_close))
    _step_stages(tm, prm, pairs[:20])
    ref_a, fast_a, floor_a = (np.array(x, dtype=float) for x in (ref, fast, floor))
    us = 1e6 * cpu_ref / ref_a.sum()
    print(
        f"  physics steps per attempt ({len(ref)} attempts): reference {ref_a.mean():.0f}, "
        f"fast {fast_a.mean():.0f}, floor of an exact method {floor_a.mean():.0f} (full protocol "
        f"{n_full}); reference CPU {us:.1f} us per step -> an exact method stays above "
        f"{1e3 * floor_a.mean() * us / 1e6:.2f} ms per attempt, i.e. at most "
        f"{ref_a.mean() / max(floor_a.mean(), 1e-9):.2f}x the reference's rate per core "
        f"(steps of equal cost; the reference's Python overhead aside)"
    )


def _grasp_trials(quick: bool) -> None:
    """Grasp trials per minute per core: the reference code path (before #16) against the
    fast one (early stop, cached 2F-85 opening, no-physics misses), on the same seeded trials;
    then 1 against 2 local workers."""
    from voa_core.artifact import build_model
    from voa_core.spec import load_spec
    from voa_sim_bridge.grasp_trials import TrialModel, TrialParams
    from voa_sim_bridge.trial_runs import run_grasp_trials, run_grasp_trials_result, trial_setup

    # (a) the case: 2F-85 on a box (mostly successes: little to stop early)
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
    n_trials = 4 if quick else 8
    total = n_trials * 4
    # warm-up: builds and caches the trial world in this process (forked workers inherit it)
    run_grasp_trials(model, 1, 0.0, pairs=[(0, 0)], params=prm, progress=False)
    box_pairs = [(p, g) for p in range(model.n_poses) for g in range(model.n_grasps)]
    rates, mats, _ = _interleaved_rates(model, prm, box_pairs, n_trials)
    ref_rate, fast_rate = rates["reference"], rates["fast"]
    sim_s = prm.settle_time + prm.approach_time + prm.close_time + prm.lift_time + prm.hold_time
    print(
        f"grasp trials (2F-85, box, {total} trials, noise 0.01; one full trial simulates "
        f"{sim_s:.2f} s + 0.30 s opening): reference {ref_rate:.0f}/min/core, fast "
        f"{fast_rate:.0f}/min/core: {fast_rate / ref_rate:.2f}x; scores reference "
        f"{np.round(mats['reference'].ravel(), 2).tolist()} fast "
        f"{np.round(mats['fast'].ravel(), 2).tolist()}"
    )

    # (b) the shipped HOLDER spec (2FG7): a seeded sample of its pose-grasp pairs, as the
    # paper's protocol runs them
    art = build_model(load_spec("endstop_holder_lidar"), progress=False)
    tm, tprm = trial_setup(
        art.mesh,
        art.stable.transforms,
        art.pose_set.as_array(),
        art.grasps.poses,
        art.grasps.widths,
        art.gripper,
    )
    rng = np.random.default_rng(16)
    n_pairs = 20 if quick else 48
    flat = rng.choice(tm.n_poses * tm.n_grasps, size=n_pairs, replace=False)
    pairs = [(int(i // tm.n_grasps), int(i % tm.n_grasps)) for i in flat]
    per = 2
    run_grasp_trials(tm, 1, 0.0, pairs=pairs[:1], params=tprm, progress=False)
    res = {}

    def holder_run(method: str, adaptive: float | None = None, trials: int = per):
        def fn() -> None:
            res[(method, adaptive)] = run_grasp_trials_result(
                tm,
                trials,
                0.01,
                params=tprm,
                pairs=pairs,
                progress=False,
                method=method,
                adaptive=adaptive,
            )

        return fn

    rates, hmats, skipped = _interleaved_rates(tm, tprm, pairs, per)
    h_ref, h_fast = rates["reference"], rates["fast"]
    same = np.array_equal(hmats["reference"], hmats["fast"], True)
    print(
        f"grasp trials (2FG7, shipped endstop_holder_lidar, {n_pairs} random pairs x {per}, "
        f"noise 0.01): reference {h_ref:.0f}/min/core, fast {h_fast:.0f}/min/core: "
        f"{h_fast / h_ref:.2f}x ({skipped} trials decided without physics; matrices "
        f"{'identical' if same else 'DIFFERENT'})"
    )
    _step_budget(tm, tprm, pairs, per)
    n_all = tm.n_poses * tm.n_grasps * 100
    print(
        f"  the paper's protocol for it ({tm.n_poses} x {tm.n_grasps} pairs x 100 trials = "
        f"{n_all} trials) at these rates: reference {n_all / h_ref / 60:.2f} h, fast "
        f"{n_all / h_fast / 60:.2f} h on one core"
    )
    if not quick:
        # adaptive stopping (Wilson 95 % width 0.2) on the same pairs, up to 100 trials each
        c0 = time.process_time()
        holder_run("fast", 0.2, 100)()
        cpu = time.process_time() - c0
        r = res[("fast", 0.2)]
        ran = int(r.trials.sum())
        print(
            f"  --adaptive 0.2 on those pairs (<= 100 trials): {ran / n_pairs:.1f} trials per "
            f"pair on average, {cpu / n_pairs:.2f} CPU s per pair -> whole protocol "
            f"{cpu / n_pairs * tm.n_poses * tm.n_grasps / 3600:.2f} h on one core"
        )

    # (c) 1 vs 2 local worker processes (fast path, box)
    t0 = time.perf_counter()
    g1 = run_grasp_trials(model, n_trials, 0.01, workers=1, params=prm, progress=False)
    t1 = time.perf_counter() - t0
    t0 = time.perf_counter()
    gw = run_grasp_trials(
        model, n_trials, 0.01, workers=2, params=prm, progress=False, chunk_pairs=1
    )
    t2 = time.perf_counter() - t0
    same = "identical" if np.array_equal(g1, gw) else "DIFFERENT"
    print(
        f"grasp trials (fast, box): {60 * total / t1:.0f}/min wall with 1 worker, "
        f"{60 * total / t2:.0f}/min with 2 workers (speed-up {t1 / t2:.2f}, pool start-up "
        f"included; matrices {same})"
    )


if __name__ == "__main__":
    main()
