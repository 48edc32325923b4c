"""Grasp trials: a grasp that must succeed, ones that must fail, seeding, parallel and Dask runs."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import yaml

from voa_core.artifact import build_model, load_artifact, save_artifact
from voa_core.grasps import get_gripper
from voa_core.spec import load_spec
from voa_sim_bridge.cli_grasp_scores import main
from voa_sim_bridge.grasp_trials import (
    TrialModel,
    TrialParams,
    noisy_pose,
    run_trial,
    trial_seed,
)
from voa_sim_bridge.trial_runs import run_grasp_trials, trial_setup

#: tcp pointing down (approach along -world z), closing along world y.
_DOWN = np.array([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])


def _grasp(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _DOWN
    t[:3, 3] = [x, y, z]
    return t


def _model(width: float = 0.08) -> TrialModel:
    box = trimesh.creation.box([0.05, 0.04, 0.06])
    st, _ = trimesh.poses.compute_stable_poses(box)
    heights = [np.ptp((box.vertices @ t[:3, :3].T)[:, 2]) for t in st]
    c = int(np.argmin(np.abs(np.array(heights) - 0.06)))  # standing on its 5 x 4 cm face
    # yaw so that the 4 cm side lies along world y (the closing direction)
    r = st[c][:3, :3]
    side_y = np.abs(r @ np.array([0.0, 1.0, 0.0]))
    yaw = 0.0 if side_y[1] > 0.5 else np.pi / 2
    grasps = np.stack([_grasp(0, 0, 0.035), _grasp(0.12, 0, 0.035), _grasp(0, 0, 0.004)])
    return TrialModel.from_mesh(
        box,
        st,
        [[c, yaw, 0.0, 0.0], [c, yaw, 0.02, 0.0]],
        grasps,
        [width] * 3,
    )


def test_centred_grasp_succeeds_and_lifts_10cm() -> None:
    m = _model()
    out = run_trial(m, m.poses[0], m.grasps[0], m.widths[0], TrialParams(gripper="2f85"))
    assert out.success, out.reason
    assert out.lift >= 0.10


def test_twofg7_grasp_succeeds_on_a_narrow_box() -> None:
    box = trimesh.creation.box([0.05, 0.025, 0.06])
    st, _ = trimesh.poses.compute_stable_poses(box)
    heights = np.array([np.ptp((box.vertices @ t[:3, :3].T)[:, 2]) for t in st])
    c = int(np.argmin(np.abs(heights - 0.06)))
    yaw = 0.0 if abs((st[c][:3, :3] @ [0, 1.0, 0])[1]) > 0.5 else np.pi / 2
    m = TrialModel.from_mesh(box, st, [[c, yaw, 0, 0]], _grasp(0, 0, 0.035)[None], [0.039])
    out = run_trial(m, m.poses[0], m.grasps[0], 0.039, TrialParams(gripper="2fg7"))
    assert out.success, out.reason


def test_grasp_beside_the_object_fails() -> None:
    m = _model()
    out = run_trial(m, m.poses[0], m.grasps[1], m.widths[1], TrialParams())
    assert not out.success
    assert out.lift < 0.01
    assert "lifted" in out.reason


def test_grasp_through_the_table_fails() -> None:
    m = _model()
    out = run_trial(m, m.poses[0], m.grasps[2], m.widths[2], TrialParams())
    assert not out.success
    assert "table" in out.reason


def test_grasp_too_narrow_is_blocked() -> None:
    m = _model(width=0.02)  # opening narrower than the 4 cm box: fingers land on top
    out = run_trial(m, m.poses[0], m.grasps[0], 0.02, TrialParams())
    assert not out.success


def test_trial_seeds_are_independent_of_scheduling() -> None:
    a = trial_seed(3, 1, 2, 7).normal(size=3)
    b = trial_seed(3, 1, 2, 7).normal(size=3)
    c = trial_seed(3, 1, 2, 8).normal(size=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    p = noisy_pose([0, 0.0, 0.0, 0.0], 0.0, trial_seed(0, 0, 0, 0))
    np.testing.assert_array_equal(p, [0, 0, 0, 0])


def test_matrix_is_the_same_for_1_and_2_workers_and_noise_matters() -> None:
    m = _model()
    pairs = [(0, 0), (1, 0), (0, 1)]
    g1 = run_grasp_trials(m, 3, 0.02, workers=1, seed=11, pairs=pairs, progress=False)
    g2 = run_grasp_trials(m, 3, 0.02, workers=2, seed=11, pairs=pairs, progress=False)
    np.testing.assert_array_equal(g1, g2)
    assert g1[0, 0] > 0.5 and g1[0, 1] == 0.0
    assert np.isnan(g1[0, 2])  # not requested
    seen: list[tuple[int, int, int]] = []
    run_grasp_trials(m, 1, 0.0, pairs=[(0, 0)], progress=False, on_result=lambda *r: seen.append(r))
    assert seen == [(0, 0, 1)]


def test_dask_local_cluster_gives_the_same_matrix() -> None:
    distributed = pytest.importorskip("distributed")
    m = _model()
    pairs = [(0, 0), (0, 1)]
    ref = run_grasp_trials(m, 2, 0.02, seed=5, pairs=pairs, progress=False)
    with (
        distributed.LocalCluster(
            n_workers=1, processes=False, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        got = run_grasp_trials(m, 2, 0.02, scheduler=client, seed=5, pairs=pairs, progress=False)
        # a scheduler address (what --scheduler passes): the function opens its own Client
        by_address = run_grasp_trials(
            m, 2, 0.02, scheduler=cluster.scheduler_address, seed=5, pairs=pairs, progress=False
        )
    np.testing.assert_array_equal(ref, got)
    np.testing.assert_array_equal(ref, by_address)


def test_bad_arguments() -> None:
    m = _model()
    with pytest.raises(ValueError):
        run_grasp_trials(m, 0, 0.0, progress=False)
    with pytest.raises(ValueError):
        run_grasp_trials(m, 1, -0.1, progress=False)
    with pytest.raises(ValueError):
        run_grasp_trials(m, 1, 0.0, pairs=[(5, 0)], progress=False)
    with pytest.raises(ValueError):
        TrialParams(lift_height=0.05)
    with pytest.raises(ValueError):
        TrialModel(m.vertices, m.faces, m.stable_transforms, m.poses, m.grasps, m.widths[:1])


def _u_channel() -> trimesh.Trimesh:
    """A U channel: base 6 x 3 x 1 cm and two 5 mm walls 4 cm high (concave between them)."""
    parts = [
        trimesh.creation.box([0.06, 0.03, 0.01], transform=_tr(0, 0, 0.005)),
        trimesh.creation.box([0.005, 0.03, 0.04], transform=_tr(-0.0275, 0, 0.03)),
        trimesh.creation.box([0.005, 0.03, 0.04], transform=_tr(0.0275, 0, 0.03)),
    ]
    return trimesh.boolean.union(parts)


def _tr(x: float, y: float, z: float) -> np.ndarray:
    return trimesh.transformations.translation_matrix([x, y, z])


def test_convex_decomposition_lets_fingers_grip_a_wall_inside_the_hull() -> None:
    pytest.importorskip("coacd")
    mesh = _u_channel()
    st, _ = trimesh.poses.compute_stable_poses(mesh)
    up = int(np.argmax(st[:, 2, 2]))  # resting on its base, walls up
    # grip the right wall (5 mm thick) from above; closing axis across the wall (world x)
    g = np.eye(4)
    g[:3, :3] = np.array([[0, 1.0, 0], [1.0, 0, 0], [0, 0, -1.0]])  # y -> world x, z down
    g[:3, 3] = [0.0275, 0.0, 0.035]
    common = dict(gripper_choice="2fg7")
    gripper = get_gripper("onrobot_2fg7_inward")
    pose = [[up, 0.0, 0.0, 0.0]]
    hull_m, hull_p = trial_setup(mesh, st, pose, g[None], [0.005], gripper, **common)
    out_hull = run_trial(hull_m, hull_m.poses[0], g, hull_m.widths[0], hull_p)
    assert not out_hull.success  # the hull fills the channel: the inner finger cannot go down
    dec_m, dec_p = trial_setup(
        mesh, st, pose, g[None], [0.005], gripper, collision="coacd", **common
    )
    assert dec_m.parts is not None and len(dec_m.parts) >= 2
    out = run_trial(dec_m, dec_m.poses[0], g, dec_m.widths[0], dec_p)
    assert out.success, out.reason


def test_cli_writes_the_matrix_into_the_artifact(tmp_path) -> None:
    spec = {
        "object": {"builtin": "endstop_holder"},
        "table_z": 0.0,
        "drop_point": [0.5, 0.0],
        "stable_poses": {"min_probability": 0.01},
        "gripper": {"name": "onrobot_2fg7_inward"},
        "pose_set": {"mode": "sampled", "n": 2, "seed": 0, "kappa": 0.001, "cov_xy": 1e-4},
        "grasps": {
            "mode": "generated",
            "at": "pose_set",
            "n_poses": 2,
            "per_pose": 1,
            "seed": 0,
            "pre_grasp_margin": 0.005,
        },
        "grasp_scores": {"provider": "analytic", "params": {"sigma_xy": 0.0, "n_samples": 1}},
        "sensor": {"type": "lidar", "ring": {"distance": 0.4, "height": 0.012, "n": 2}},
        "similarity": ["lidar_equivalence"],
    }
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    out = tmp_path / "model"
    save_artifact(out, build_model(load_spec(str(path))))
    before = load_artifact(out)
    rc = main([str(out), "--trials", "2", "--noise", "0.01", "--seed", "3", "--quiet"])
    assert rc == 0
    after = load_artifact(out)
    assert after.grasp_scores.shape == before.grasp_scores.shape
    assert np.all((after.grasp_scores >= 0) & (after.grasp_scores <= 1))
    assert set(np.unique(after.grasp_scores * 2)) <= {0.0, 1.0, 2.0}  # 2 trials per pair
    # the active scores are MuJoCo's; the spec's provider and scores stay next to the counts
    assert after.grasp_score_source == "mujoco"
    assert after.grasp_provider == before.grasp_provider
    assert after.mujoco_scores is not None
    assert after.mujoco_scores.params["trials"] == 2
    assert after.mujoco_scores.params["protocol"] == "paper"
    np.testing.assert_array_equal(after.mujoco_scores.prior, before.grasp_scores)
    np.testing.assert_array_equal(after.grasp_scores * 2, after.mujoco_scores.successes)
    np.testing.assert_array_equal(after.observations, before.observations)
    assert main([str(out), "--select", "analytic", "--quiet"]) == 0
    np.testing.assert_array_equal(load_artifact(out).grasp_scores, before.grasp_scores)
    assert main([str(out), "--trials", "0", "--quiet"]) == 1
