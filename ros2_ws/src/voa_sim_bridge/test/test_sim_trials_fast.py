"""Fast grasp trials (#16): early stop and no-physics misses decide what the full trial decides;
adaptive stopping; chunks on a Dask cluster, identical to one worker; resume after a kill."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from voa_sim_bridge.grasp_trials import (
    TrialModel,
    TrialParams,
    certain_miss,
    noisy_pose,
    run_pair_result,
    run_trial,
    trial_seed,
    wilson_interval,
)
from voa_sim_bridge.trial_runs import run_grasp_trials, run_grasp_trials_result

_DOWN = np.array([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])


def _grasp(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    t[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ _DOWN
    t[:3, 3] = [x, y, z]
    return t


def box_model(width: float = 0.039) -> TrialModel:
    """A 5 x 2.5 x 6 cm box standing upright, and grasps that succeed, slip, miss and land
    beside it (for the 2FG7; the 2F-85 closes on the same box)."""
    box = trimesh.creation.box([0.05, 0.025, 0.06])
    st, _ = trimesh.poses.compute_stable_poses(box)
    heights = np.array([np.ptp((box.vertices @ t[:3, :3].T)[:, 2]) for t in st])
    c = int(np.argmin(np.abs(heights - 0.06)))
    yaw = 0.0 if abs((st[c][:3, :3] @ [0, 1.0, 0])[1]) > 0.5 else np.pi / 2
    grasps = np.stack(
        [
            _grasp(0, 0, 0.035),  # centred: succeeds
            _grasp(0.022, 0, 0.035),  # at the edge: noise decides
            _grasp(0, 0, 0.035, yaw=np.pi / 2),  # across the 5 cm side: blocked or slips
            _grasp(0.03, 0, 0.035),  # on the edge: slips, or closes on nothing
            _grasp(0.15, 0, 0.035),  # far away: certain miss
            _grasp(0, 0.03, 0.055),  # high on one face: slips
        ]
    )
    return TrialModel.from_mesh(
        box, st, [[c, yaw, 0.0, 0.0], [c, yaw + 0.3, 0.01, 0.0]], grasps, [width] * len(grasps)
    )


def _seeded(model: TrialModel, n: int, sigma: float) -> list[tuple[int, int, np.ndarray]]:
    return [
        (p, g, noisy_pose(model.poses[p], sigma, trial_seed(4, p, g, k)))
        for p in range(model.n_poses)
        for g in range(model.n_grasps)
        for k in range(n)
    ]


@pytest.mark.parametrize(("gripper", "width"), [("2fg7", 0.039), ("2f85", 0.08)])
def test_early_stop_gives_the_outcome_of_the_full_trial(gripper: str, width: float) -> None:
    m = box_model(width)
    prm = TrialParams(gripper=gripper)  # type: ignore[arg-type]
    stopped = 0
    outcomes = []
    for _, g, pose in _seeded(m, 2, 0.015):
        full = run_trial(m, pose, m.grasps[g], width, prm, early_stop=False)
        fast = run_trial(m, pose, m.grasps[g], width, prm)
        assert fast.success == full.success, (g, pose, fast.reason, full.reason)
        if "stopped early" in fast.reason:
            stopped += 1
            assert abs(fast.lift - full.lift) < 0.005  # the object stayed where it rested
        outcomes.append(full.success)
    assert stopped >= 4  # the early stop was exercised
    assert any(outcomes) and not all(outcomes)


def test_fast_and_reference_simulate_the_same_2fg7_steps() -> None:
    m = box_model()
    prm = TrialParams(gripper="2fg7")
    for _, g, pose in _seeded(m, 1, 0.01)[: m.n_grasps]:
        a = run_trial(m, pose, m.grasps[g], 0.039, prm, method="reference")
        b = run_trial(m, pose, m.grasps[g], 0.039, prm, early_stop=False)
        assert a == b


def test_certain_misses_fail_in_the_full_simulation() -> None:
    m = box_model()
    prm = TrialParams(gripper="2fg7")
    seen = 0
    for _, g, pose in _seeded(m, 2, 0.02):
        if certain_miss(m, pose, m.grasps[g], 0.039, prm):
            seen += 1
            out = run_trial(m, pose, m.grasps[g], 0.039, prm, method="reference")
            assert not out.success
    assert seen >= 4  # the far grasp (index 4) at least
    assert certain_miss(m, m.poses[0], m.grasps[4], 0.039, prm)
    assert not certain_miss(m, m.poses[0], m.grasps[0], 0.039, prm)
    assert not certain_miss(m, m.poses[0], m.grasps[3], 0.039, prm)  # within reach
    assert not certain_miss(m, m.poses[0], m.grasps[4], 0.08, TrialParams(gripper="2f85"))
    r = run_pair_result(m, 0, 4, 5, 0.01, 0, prm)
    assert r.skipped == 5 and r.successes == 0 and r.trials == 5
    assert run_pair_result(m, 0, 4, 5, 0.01, 0, prm, method="reference").skipped == 0


def test_wilson_interval_and_adaptive_stop() -> None:
    lo, hi = wilson_interval(np.array([0, 5, 10]), np.array([10, 10, 10]))
    z2 = 1.959963984540054**2
    np.testing.assert_allclose(hi[0], z2 / (10 + z2))
    np.testing.assert_allclose(lo[0], 0.0)
    np.testing.assert_allclose([lo[1], hi[1]], [0.2366, 0.7634], atol=1e-4)
    np.testing.assert_allclose(lo[2], 1 - hi[0])
    m = box_model()
    prm = TrialParams(gripper="2fg7")
    # the far grasp never succeeds: width 0.2775 at 10 trials < 0.3
    r = run_pair_result(m, 0, 4, 40, 0.01, 0, prm, adaptive=0.3)
    assert (r.trials, r.successes) == (10, 0)
    # 0.15: z^2 / (n + z^2) < 0.15 needs n >= 22
    assert run_pair_result(m, 0, 4, 40, 0.01, 0, prm, adaptive=0.15).trials == 22
    assert run_pair_result(m, 0, 4, 40, 0.01, 0, prm).trials == 40
    res = run_grasp_trials_result(
        m, 12, 0.01, seed=1, params=prm, pairs=[(0, 4), (0, 0)], adaptive=0.3, progress=False
    )
    assert res.trials[0, 4] == 10 and res.trials[1, 0] == 0
    assert res.interval[0, 4, 1] - res.interval[0, 4, 0] < 0.3
    assert np.isnan(res.interval[1, 0]).all()
    with pytest.raises(ValueError):
        run_pair_result(m, 0, 4, 10, 0.01, 0, prm, adaptive=0.0)


def test_chunks_resume_and_rerun_only_what_is_missing(tmp_path: Path) -> None:
    m = box_model()
    prm = TrialParams(gripper="2fg7")
    pairs = [(p, g) for p in range(2) for g in (0, 3, 4)]
    kw = dict(seed=2, params=prm, pairs=pairs, progress=False, chunk_pairs=2)
    ref = run_grasp_trials(m, 2, 0.01, **kw)
    first = run_grasp_trials_result(m, 2, 0.01, chunk_dir=str(tmp_path), **kw)
    np.testing.assert_array_equal(first.gamma, ref)
    (run_dir,) = [d for d in tmp_path.iterdir() if d.is_dir()]
    files = sorted(run_dir.glob("c*.npz"))
    assert len(files) == 3 and first.resumed_chunks == 0
    again = run_grasp_trials_result(m, 2, 0.01, chunk_dir=str(tmp_path), **kw)
    assert again.resumed_chunks == 3
    np.testing.assert_array_equal(again.gamma, ref)
    files[1].unlink()
    files[2].write_bytes(b"truncated")
    third = run_grasp_trials_result(m, 2, 0.01, chunk_dir=str(tmp_path), **kw)
    assert third.resumed_chunks == 1
    np.testing.assert_array_equal(third.gamma, ref)
    # other settings never read these chunks
    other = run_grasp_trials_result(m, 2, 0.02, chunk_dir=str(tmp_path), **kw)
    assert other.resumed_chunks == 0


distributed = pytest.importorskip("distributed")


def _cluster() -> distributed.LocalCluster:
    return distributed.LocalCluster(
        n_workers=2,
        processes=True,
        threads_per_worker=1,
        dashboard_address=None,
        host="127.0.0.1",
        silence_logs=50,
    )


def test_two_dask_workers_give_the_one_worker_matrix() -> None:
    m = box_model()
    prm = TrialParams(gripper="2fg7")
    pairs = [(p, g) for p in range(2) for g in range(m.n_grasps)]
    kw = dict(seed=9, params=prm, pairs=pairs, progress=False, chunk_pairs=3)
    ref = run_grasp_trials_result(m, 2, 0.015, workers=1, **kw)
    with _cluster() as cluster:
        got = run_grasp_trials_result(m, 2, 0.015, scheduler=cluster.scheduler_address, **kw)
    for name in ("gamma", "successes", "trials", "skipped", "interval"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))


_CHILD = """
import sys
sys.path.insert(0, {testdir!r})
from test_sim_trials_fast import box_model
from voa_sim_bridge.trial_runs import TrialParams, run_grasp_trials
m = box_model()
run_grasp_trials(m, 3, 0.015, scheduler={addr!r}, seed=5, params=TrialParams(gripper="2fg7"),
                 pairs=[(p, g) for p in range(2) for g in range(m.n_grasps)], progress=False,
                 chunk_pairs=1, chunk_dir={chunks!r})
"""


def test_killed_worker_and_client_then_rerun_gives_the_same_matrix(tmp_path: Path) -> None:
    m = box_model()
    prm = TrialParams(gripper="2fg7")
    pairs = [(p, g) for p in range(2) for g in range(m.n_grasps)]
    kw = dict(seed=5, params=prm, pairs=pairs, progress=False, chunk_pairs=1)
    ref = run_grasp_trials(m, 3, 0.015, **kw)
    chunks = tmp_path / "chunks"
    with _cluster() as cluster, distributed.Client(cluster) as client:
        addr = cluster.scheduler_address
        code = _CHILD.format(testdir=str(Path(__file__).parent), addr=addr, chunks=str(chunks))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
        child = subprocess.Popen([sys.executable, "-c", code], env=env)
        try:
            deadline = time.monotonic() + 300
            while not list(chunks.glob("*/c*.npz")):
                assert child.poll() is None, "the run ended before any chunk was kept"
                assert time.monotonic() < deadline
                time.sleep(0.05)
            pids = list(client.run(os.getpid).values())
            os.kill(pids[0], signal.SIGKILL)  # a worker dies mid-run ...
            child.kill()  # ... and so does the run itself
            child.wait(30)
        finally:
            if child.poll() is None:
                child.kill()
        kept = len(list(chunks.glob("*/c*.npz")))
        assert 1 <= kept < len(pairs)
        client.wait_for_workers(1, timeout=60)
        res = run_grasp_trials_result(m, 3, 0.015, scheduler=addr, chunk_dir=str(chunks), **kw)
    assert res.resumed_chunks >= 1
    np.testing.assert_array_equal(res.gamma, ref)


def _tiny_spec() -> dict:
    return {
        "object": {"builtin": "endstop_holder"},
        "table_z": 0.0,
        "drop_point": [0.5, 0.0],
        "stable_poses": {"min_probability": 0.05},
        "gripper": {"name": "onrobot_2fg7_inward"},
        "pose_set": {"mode": "sampled", "n": 3, "seed": 0, "kappa": 3.0, "cov_xy": 2.5e-5},
        "grasps": {
            "mode": "generated",
            "at": "pose_set",
            "n_poses": 3,
            "per_pose": 1,
            "seed": 0,
            "pre_grasp_margin": 0.015,
        },
        "grasp_scores": {"provider": "analytic", "params": {"sigma_xy": 0.0, "n_samples": 1}},
        "sensor": {"type": "lidar", "ring": {"distance": 0.25, "height": 0.012, "n": 2}},
        "similarity": ["lidar_equivalence"],
    }


def test_reproduce_on_a_two_worker_cluster_equals_one_worker(tmp_path: Path) -> None:
    import argparse

    from voa_core.artifact import load_artifact
    from voa_sim_bridge.cli_reproduce import add_parser

    specs = tmp_path / "specs"
    specs.mkdir()
    (specs / "endstop_holder_lidar.yaml").write_text(yaml.safe_dump(_tiny_spec()))
    top = argparse.ArgumentParser()
    sub = top.add_subparsers()
    add_parser(sub)
    common = [
        "reproduce",
        "--objects",
        "endstop_holder",
        "--sensors",
        "lidar",
        "--specs",
        str(specs),
        "--trials",
        "2",
        "--trial-noise",
        "0.01",
        "--quiet",
    ]
    one = top.parse_args([*common, "--out", str(tmp_path / "one"), "--workers", "1"])
    assert one.func(one) in (0, 1)
    with _cluster() as cluster:
        two = top.parse_args(
            [*common, "--out", str(tmp_path / "two"), "--scheduler", cluster.scheduler_address]
        )
        assert two.func(two) in (0, 1)
    a = load_artifact(tmp_path / "one" / "artifacts" / "endstop_holder_lidar")
    b = load_artifact(tmp_path / "two" / "artifacts" / "endstop_holder_lidar")
    np.testing.assert_array_equal(a.grasp_scores, b.grasp_scores)
    np.testing.assert_array_equal(a.grasp_score_interval, b.grasp_score_interval)
    assert a.grasp_score_trials is not None and np.all(a.grasp_score_trials == 2)
    assert a.grasp_score_source == "mujoco"
    # the tables are the same but for the output folder in the bag paths
    ta = (tmp_path / "one" / "tables.json").read_text().replace(str(tmp_path / "one"), "OUT")
    tb = (tmp_path / "two" / "tables.json").read_text().replace(str(tmp_path / "two"), "OUT")
    assert ta == tb
    assert list((tmp_path / "two" / "trials" / "endstop_holder_lidar").glob("*/c*.npz"))
