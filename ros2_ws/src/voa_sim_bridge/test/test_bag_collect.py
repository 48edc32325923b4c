"""``voa collect``: the dataset bag format, both observation backends, and evaluation of it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from voa_core.artifact import load_artifact, pose_set_id
from voa_core.bags import BagReader
from voa_core.cli import main as voa_main
from voa_core.dataset import PredictedObserver, dataset_episode_id, write_dataset
from voa_core.evaluation import (
    artifact_hash,
    load_dataset,
    table_one,
    table_two,
)
from voa_core.names import DATASET_INFO_TOPIC, DATASET_OBSERVATION_TOPIC, TRUE_POSE_TOPIC
from voa_sim_bridge.collect import make_observer

SPEC = Path(__file__).resolve().parents[4] / "tests" / "data" / "mug_lidar_small.yaml"
#: A small mug + depth camera model (6 poses, 3 camera configurations, 160 x 90 images).
DEPTH_SPEC = """
object: {builtin: mug}
table_z: 0.0
drop_point: [0.5, 0.0]
stable_poses: {min_probability: 0.01}
gripper: {name: robotiq_2f85}
pose_set: {mode: sampled, n: 6, seed: 0, kappa: 0.001, cov_xy: 1.0e-4}
grasps: {mode: generated, at: pose_set, n_poses: 4, per_pose: 1, seed: 0, pre_grasp_margin: 0.005}
grasp_scores:
  provider: analytic
  params: {sigma_xy: 0.01, n_samples: 8, seed: 0, pre_grasp_margin: 0.005}
sensor:
  type: depth
  intrinsics: {preset: realsense_1280x720, scale: 0.125}
  arm:
    base_xyz: [0.5, -0.45, 0.0]
    base_yaw: 1.5707963267948966
    k: 3
    n_samples: 4000
    seed: 0
    d_max: 0.8
    d_min: 0.2
  backend: raycast
  downsample: 2
similarity: [depth_ssim_structure, depth_iou, depth_contour]
"""


@pytest.fixture(scope="module")
def mug(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("art") / "mug"
    subprocess.run(
        [sys.executable, "-m", "voa_core.cli", "prepare", str(SPEC), "--out", str(out), "--quiet"],
        check=True,
    )
    return out


def test_dataset_bag_format(mug: Path, tmp_path: Path) -> None:
    model = load_artifact(mug)
    bag = write_dataset(
        model,
        tmp_path / "ds",
        PredictedObserver(model),
        backend_name="predicted",
        poses=[0, 3],
        configs=[1, 2],
        start_ns=5_000_000_000,
    )
    r = BagReader(bag)
    msgs = list(r.messages([DATASET_INFO_TOPIC, TRUE_POSE_TOPIC, DATASET_OBSERVATION_TOPIC]))
    assert not r.damage
    assert set(r.topics()) == {
        f"/{t}" for t in (DATASET_INFO_TOPIC, TRUE_POSE_TOPIC, DATASET_OBSERVATION_TOPIC)
    }
    assert [m.topic for m in msgs] == [
        DATASET_INFO_TOPIC,
        TRUE_POSE_TOPIC,
        DATASET_OBSERVATION_TOPIC,
        DATASET_OBSERVATION_TOPIC,
        TRUE_POSE_TOPIC,
        DATASET_OBSERVATION_TOPIC,
        DATASET_OBSERVATION_TOPIC,
    ]
    info = yaml.safe_load(msgs[0].msg.data)
    assert info == yaml.safe_load(r.custom_data()["voa_dataset"])
    assert info["format"] == "voa_dataset" and info["version"] == 1
    assert info["artifact_hash"] == artifact_hash(model) and info["pose_set_id"] == pose_set_id(
        model
    )
    assert info["artifact_dir"] == str(mug.resolve())
    tp = msgs[4].msg
    assert tp.nearest_pose_index == 3 and tp.episode_id == dataset_episode_id("mug", 3)
    assert tp.yaw == pytest.approx(model.pose_set.yaw[3])
    assert tp.pose.position.x == pytest.approx(model.pose_transforms[3][0, 3])
    ob = msgs[6].msg
    assert ob.config_index == 2 and ob.episode_id == tp.episode_id and ob.sensor_type == "lidar"
    np.testing.assert_array_equal(ob.scan.ranges, model.observations[2, 3])
    assert ob.sensor_pose.position.y == pytest.approx(model.sensor_poses[2][1, 3])
    assert [m.timestamp for m in msgs] == [5_000_000_000 + i * 1_000_000 for i in range(7)]
    ds = load_dataset(bag, model)
    assert ds.observed.sum() == 4 and ds.observed[[1, 2, 1, 2], [0, 0, 3, 3]].all()


def test_bad_subsets_are_rejected(mug: Path, tmp_path: Path) -> None:
    model = load_artifact(mug)
    with pytest.raises(ValueError, match="pose 64 not in"):
        write_dataset(model, tmp_path / "a", PredictedObserver(model), poses=[64])
    with pytest.raises(ValueError, match="backend must be one of"):
        make_observer(model, "gazebo")


def test_predicted_backend_noise_is_seeded(mug: Path) -> None:
    model = load_artifact(mug)
    a = PredictedObserver(model, 0.003, seed=4).observe(5, 1)
    b = PredictedObserver(model, 0.003, seed=4).observe(5, 1)
    np.testing.assert_array_equal(a, b)
    hit = np.isfinite(model.observations[1, 5])
    assert np.all(np.isfinite(a) == hit)
    d = a[hit] - model.observations[1, 5][hit]
    assert 0.001 < float(np.std(d)) < 0.006


def test_mujoco_collect_agrees_with_the_prediction(mug: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds_mj"
    assert voa_main(["collect", str(mug), "--out", str(out), "--quiet"]) == 0
    model = load_artifact(mug)
    ds = load_dataset(out, model)
    assert ds.observed.all() and ds.info["backend"] == "mujoco"
    t1 = table_one(model, ds)
    # MuJoCo ray casts the same mesh the prediction does: sub-millimetre agreement
    assert all(r.n_poses == model.n_poses and r.max < 0.5 for r in t1)
    real = [r for r in table_two(model, ds) if r.variant == "real"]
    pred = {r.update_function: r for r in table_two(model, None)}
    for r in real:
        assert r.delta == pytest.approx(pred[r.update_function].delta, abs=1e-9)


def test_noisy_dataset_evaluates_end_to_end(mug: Path, tmp_path: Path) -> None:
    bag = tmp_path / "ds_noisy"
    assert (
        voa_main(
            [
                "collect",
                str(mug),
                "--out",
                str(bag),
                "--backend",
                "predicted",
                "--noise",
                "0.004",
                "--seed",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    out = tmp_path / "eval"
    # no --artifact: the dataset names its artifact
    assert voa_main(["evaluate", str(bag), "--out", str(out), "--quiet"]) == 0
    md = (out / "report.md").read_text()
    assert (
        "### mug (lidar)" in md
        and "'predicted' backend, twin profile 'ideal', noise std 0.004 m" in md
    )
    for tau in ("tau1", "tau2", "tau3"):
        assert f"| mug | {tau} |" in md


def test_depth_collect_in_mujoco_and_tables(tmp_path: Path) -> None:
    spec = yaml.safe_load(DEPTH_SPEC)
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(spec))
    art = tmp_path / "art"
    assert voa_main(["prepare", str(tmp_path / "s.yaml"), "--out", str(art), "--quiet"]) == 0
    model = load_artifact(art)
    bag = tmp_path / "ds"
    assert voa_main(["collect", str(art), "--out", str(bag), "--quiet"]) == 0
    ds = load_dataset(bag, model)
    assert ds.observed.all() and ds.observations.shape == model.observations.shape
    (first,) = [m.msg for m in BagReader(bag).messages([DATASET_OBSERVATION_TOPIC])][:1]
    assert first.depth.encoding == "32FC1" and first.camera_info.k[0] == pytest.approx(
        model.intrinsics.fx
    )
    t1 = table_one(model, ds)
    # MuJoCo renders the mesh the prediction ray casts: masks agree up to edge pixels
    assert all(r.n_poses == model.n_poses and r.min > 0.9 for r in t1)
    rows = table_two(model, ds)
    assert {r.tau for r in rows} == {"tau4", "tau5", "tau6"}
    assert all(np.isfinite(r.delta) for r in rows)


def test_placement_error_moves_the_object_and_is_recorded(mug: Path, tmp_path: Path) -> None:
    model = load_artifact(mug)
    obs = make_observer(model, "mujoco", 0.0, 3, 0.004, 0.05)
    bag = write_dataset(
        model, tmp_path / "ds", obs, poses=[0, 1, 2], placement=(0.004, 0.05), seed=3
    )
    tps = [m.msg for m in BagReader(bag).messages([TRUE_POSE_TOPIC])]
    assert [t.nearest_pose_index for t in tps] == [0, 1, 2]
    dxy = np.hypot(
        [t.x - model.pose_set.x[k] for k, t in enumerate(tps)],
        [t.y - model.pose_set.y[k] for k, t in enumerate(tps)],
    )
    assert np.all(dxy > 0) and np.all(dxy < 0.004 * 5)
    t0, (dx, dy, dyaw) = obs.placement(1)  # type: ignore[attr-defined]
    assert tps[1].pose.position.x == pytest.approx(t0[0, 3])
    assert tps[1].yaw == pytest.approx(model.pose_set.yaw[1] + dyaw)
    ds = load_dataset(bag, model)
    # the scans now differ from the prediction by millimetres, not by rounding
    assert all(np.nanmax(r.per_pose) > 0.5 for r in table_one(model, ds))
    with pytest.raises(ValueError, match="no placement error"):
        make_observer(model, "predicted", 0.0, 0, 0.01, 0.0)


def test_voa_reproduce_one_object(tmp_path: Path) -> None:
    out = tmp_path / "repro"
    code = voa_main(
        ["reproduce", "--out", str(out), "--objects", "marker", "--sensors", "lidar", "--quiet"]
    )
    assert code == 0
    settings = yaml.safe_load((out / "reproduce.yaml").read_text())
    assert settings["grasp_scores"].startswith("the specs' grasp-score provider")
    assert set(settings["timings_s"]["marker_lidar"]) == {"prepare", "collect"}
    md = (out / "report.md").read_text()
    assert md.splitlines()[2].startswith("Reproduction settings: grasp scores from the specs'")
    assert "| **AVG** | tau1 |" in md and "### marker (lidar)" in md
    assert (out / "bags" / "marker_lidar" / "metadata.yaml").is_file()


def test_off_grid_drops_are_read_where_they_rest_and_kept_off_the_grid(
    mug: Path, tmp_path: Path
) -> None:
    """``voa collect --drops N``: N drops from the drop prior, labelled with their nearest set
    pose; the loader lists them with the grid's readings and leaves the grid (Table I) alone."""
    from voa_core.evaluation import is_drop_episode
    from voa_sim_bridge.artifact_world import nearest_pose_index
    from voa_sim_bridge.collect import collect_dataset

    model = load_artifact(mug)
    bag = tmp_path / "drops"
    assert (
        voa_main(
            ["collect", str(mug), "--out", str(bag), "--drops", "3", "--seed", "4", "--quiet"]
            + ["--collision", "hull"]  # the hull: no CoACD here (test_calibrate_command: auto)
        )
        == 0
    )
    ds = load_dataset([bag], model)
    assert ds.info["drop_collision"] == "hull"
    x_n, p_n = model.n_configs, model.n_poses
    assert ds.info["drops"] == 3 and ds.n_observed == x_n * p_n and ds.duplicates == 0
    r = ds.readings
    assert r is not None and len(r) == (p_n + 3) * x_n and int(r.off_grid.sum()) == 3 * x_n
    drops = r.true_pose[r.off_grid].reshape(3, x_n, 4)
    assert (drops == drops[:, :1]).all()  # one resting pose per drop, read from every x
    ps = model.pose_set.as_array()
    for d, k in zip(drops[:, 0], r.nearest[r.off_grid].reshape(3, x_n)[:, 0]):
        c, yaw, x, y = d
        assert k == nearest_pose_index(model, int(c), yaw, x, y)
        assert not np.any(np.all(np.isclose(ps, d), axis=1))  # between the set's poses
    # the grid readings equal a collection without drops (the drops come after the grid)
    plain = load_dataset([collect_dataset(model, tmp_path / "plain", seed=4)], model)
    np.testing.assert_array_equal(plain.observations, ds.observations)
    assert "drop_collision" not in plain.info  # no drops: the object never moves
    # the drops are seeded: the same seed gives the same drops, another seed others
    again = load_dataset(
        [collect_dataset(model, tmp_path / "again", seed=4, drops=3, collision="hull")], model
    )
    np.testing.assert_array_equal(again.readings.true_pose, r.true_pose)
    np.testing.assert_array_equal(again.readings.observations, r.observations)
    other = load_dataset(
        [collect_dataset(model, tmp_path / "other", seed=5, drops=3, collision="hull")], model
    )
    assert not np.array_equal(
        other.readings.true_pose[other.readings.off_grid], drops.reshape(-1, 4)
    )
    names = [m.episode_id for _, _, m in BagReader(bag).messages([TRUE_POSE_TOPIC])]
    assert sum(is_drop_episode(n) for n in names) == 3
    with pytest.raises(ValueError, match="off-grid"):
        collect_dataset(model, tmp_path / "pred", backend="predicted", drops=1)
