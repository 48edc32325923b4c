"""Table I / Table II on a small hand-made dataset whose answers are worked out below.

The dataset bag is written with rosbags' own ``Writer`` and the standard rosbag2 metadata
(message definitions from the .msg text, as ``ros2 bag record`` stores them), not with our
recorder or ``voa collect``, in both mcap and sqlite3.

The model: 3 poses with a uniform prior, 2 grasps, ``Gamma = [[1, 0], [1, 0], [0, 1]]``, a
4-beam lidar and 3 configurations. Scans are constant: A = 0.5 m, B = 0.6 m, C = 0.7 m.

- x = 0 predicts (A, A, B): tau1 (8 mm margin) tells pose 2 from {0, 1}.
- x = 1 predicts (A, B, C): every pose distinguishable.
- x = 2 predicts (C, C, C): uninformative.

No help: E[g0] = 2/3 > E[g1] = 1/3, so g_i = 0; the achievable gain is
E[Gamma(g*) - Gamma(g_i)] = (0 + 0 + 1) / 3 = 1/3.
Predicted VOA (tau1): x0: only pose 2's observation changes the grasp (to g1, +1): 1/3; x1: the
same, 1/3; x2: 0. Tie -> lowest index: x* = 0.

Real observations: x0 sees (A + 3 mm, B, B + 3 mm) (pose 1 misplaced: it looks like pose 2);
x1 sees (A, B, C) + 3 mm; x2 sees C + 3 mm everywhere.
- real: x0: pose 1 -> posterior {2} -> g1, Gamma[1, 1] = 0 (loss 1); pose 2 -> g1 (gain 1):
  delta = (0 - 1 + 1) / 3 = 0, delta* = 0. x1: delta = 1/3, delta* = 1. x2: 0, 0.
  A = delta*(x0) / mean(0, 1, 0) = 0.
- predicted: delta*(x) = (1, 1, 0), delta(x*) = 1/3, delta*(x*) = 1, A = 1 / (2/3) = 1.5.

tau2 / tau3 are too weak to change the grasp here. tau2 on the 4-beam scans: a 0.1 m offset is
a distance of 0.2 m (omega 0.82), 0.2 m one of 0.4 m (omega 0.67). The sharpest update, the
observation C from x1, gives the posterior (0.67, 0.82, 1) / 2.49 and E[g0] = 0.60 > E[g1] =
0.40: g_i stays. So VOA(x) = 0 for every x, x* = 0 (lowest index), no assistance, and
delta = delta* = 0 for every x: A = 0 (mean delta* 0), the same from table_two and from
metrics.evaluate_configurations (one rule for x*).
Table I (lidar, mm): x0 per pose (3, 100, 3) -> mean 35.33, min 3, max 100; x1 and x2 all 3.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from voa_core.artifact import ObjectModel, save_artifact
from voa_core.bags import voa_type_definitions
from voa_core.cli import main as voa_main
from voa_core.evaluation import (
    average_rows,
    load_dataset,
    predicted_similarity,
    table_one,
    table_two,
)
from voa_core.grasps import GraspSet, GripperModel
from voa_core.lidar_prediction import LidarModel
from voa_core.metrics import evaluate_configurations
from voa_core.names import DATASET_OBSERVATION_TOPIC, TRUE_POSE_TOPIC
from voa_core.poses import PoseSet
from voa_core.stable_poses import StablePoses
from voa_core.voa import voa_all

A, B, C = 0.5, 0.6, 0.7
PRED = np.array([[A, A, B], [A, B, C], [C, C, C]], dtype=np.float32)  # (X, P) scan value
REAL = np.array([[A + 0.003, B, B + 0.003], [A + 0.003, B + 0.003, C + 0.003], [C + 0.003] * 3])
N_BEAMS = 4


def hand_model() -> ObjectModel:
    n_p, n_x = 3, 3
    obs = np.repeat(PRED[:, :, None], N_BEAMS, axis=2).astype(np.float32)
    grasps = np.tile(np.eye(4), (2, 1, 1))
    sensor = np.tile(np.eye(4), (n_x, 1, 1))
    sensor[:, 0, 3] = [0.1, 0.2, 0.3]
    return ObjectModel(
        object_id="handmade",
        spec={"sensor": {"type": "lidar"}},
        mesh=trimesh.creation.box([0.05, 0.05, 0.05]),
        stable=StablePoses(np.eye(4)[None], np.array([1.0])),
        pose_set=PoseSet(
            np.zeros(n_p, np.int64),
            np.array([0.0, 1.0, 2.0]),
            np.full(n_p, 0.5),
            np.zeros(n_p),
            np.full(n_p, 1 / 3),
        ),
        pose_transforms=np.tile(np.eye(4), (n_p, 1, 1)),
        grasps=GraspSet(grasps, np.array([0.02, 0.02]), np.array([-1, -1])),
        gripper=GripperModel("test", 0.0, 0.05, 0.01, 0.01, 0.01, 0.05, 0.1, 0.03, 10.0, 100.0),
        grasp_scores=np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
        sensor_type="lidar",
        sensor_poses=sensor,
        observations=obs,
        similarity={},
        similarity_params={},
        poi=np.array([0.5, 0.0, 0.0]),
        lidar=LidarModel(n_beams=N_BEAMS, angle_min=0.0, range_min=0.0, range_max=3.5),
    )


def _rosbags_types():
    """A typestore built the way rosbags users do it: Jazzy + types from the .msg text."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in voa_type_definitions().items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


def write_hand_bag(
    path: Path, storage: str, *, real=REAL, skip=(), labels=True, observations=True
) -> Path:
    """The dataset as observation + true-pose messages, via rosbags' Writer (``labels`` /
    ``observations`` False: without the true poses / the observations)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = _rosbags_types()
    T = ts.types
    hdr = T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="world"
    )
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    scan0 = dict(
        header=hdr,
        angle_min=0.0,
        angle_max=0.0,
        angle_increment=2 * np.pi / N_BEAMS,
        time_increment=0.0,
        scan_time=0.0,
        range_min=0.0,
        range_max=3.5,
        intensities=np.zeros(0, np.float32),
    )
    img = T["sensor_msgs/msg/Image"](
        header=hdr,
        height=0,
        width=0,
        encoding="",
        is_bigendian=0,
        step=0,
        data=np.zeros(0, np.uint8),
    )
    roi = T["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    info = T["sensor_msgs/msg/CameraInfo"](
        header=hdr,
        height=0,
        width=0,
        distortion_model="",
        d=np.zeros(0),
        k=np.zeros(9),
        r=np.zeros(9),
        p=np.zeros(12),
        binning_x=0,
        binning_y=0,
        roi=roi,
    )
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        c_tp = w.add_connection(TRUE_POSE_TOPIC, "voa_interfaces/msg/TruePose", typestore=ts)
        c_ob = w.add_connection(
            DATASET_OBSERVATION_TOPIC, "voa_interfaces/msg/Assistance", typestore=ts
        )
        t = 1_000
        for k in range(3):
            eid = f"hand-{k}"
            tp = T["voa_interfaces/msg/TruePose"](
                header=hdr,
                episode_id=eid,
                object_id="handmade",
                category=0,
                yaw=float(k),
                x=0.5,
                y=0.0,
                pose=pose,
                nearest_pose_index=k,
            )
            if labels:
                w.write(c_tp, t, ts.serialize_cdr(tp, "voa_interfaces/msg/TruePose"))
            t += 1
            for x in range(3):
                if (x, k) in skip or not observations:
                    continue
                ranges = np.broadcast_to(np.asarray(real[x][k], np.float32), (N_BEAMS,))
                scan = T["sensor_msgs/msg/LaserScan"](ranges=ranges.copy(), **scan0)
                a = T["voa_interfaces/msg/Assistance"](
                    header=hdr,
                    episode_id=eid,
                    object_id="handmade",
                    sensor_type="lidar",
                    config_index=x,
                    sensor_pose=pose,
                    scan=scan,
                    depth=img,
                    camera_info=info,
                )
                w.write(c_ob, t, ts.serialize_cdr(a, "voa_interfaces/msg/Assistance"))
                t += 1
    return path


@pytest.fixture(params=["mcap", "sqlite3"])
def hand_bag(request, tmp_path: Path) -> Path:
    return write_hand_bag(tmp_path / f"hand_{request.param}", request.param)


def test_labels_are_matched_across_bags(tmp_path: Path) -> None:
    """An episode split by a respawned recorder: its observations in one bag, its label in the
    next (either order); one bag alone has no label for them."""
    model = hand_model()
    obs = write_hand_bag(tmp_path / "obs", "mcap", labels=False)
    lab = write_hand_bag(tmp_path / "lab", "mcap", observations=False)
    for bags in ([obs, lab], [lab, obs]):
        ds = load_dataset(bags, model)
        assert ds.observed.all() and not ds.skipped, ds.skipped
    with pytest.raises(ValueError, match="no TruePose for its episode_id"):
        load_dataset(obs, model)


def _row(rows, name, variant):
    (r,) = [r for r in rows if r.update_function == name and r.variant == variant]
    return r


def test_table_two_matches_the_worked_answer(hand_bag: Path) -> None:
    model = hand_model()
    ds = load_dataset(hand_bag, model)
    assert ds.observed.all() and not ds.damage and not ds.skipped
    rows = table_two(model, ds)
    assert {r.tau for r in rows} == {"tau1", "tau2", "tau3"}
    real = _row(rows, "lidar_equivalence", "real")
    pred = _row(rows, "lidar_equivalence", "predicted")
    assert real.initial_grasp == 0
    np.testing.assert_allclose(real.voa, [1 / 3, 1 / 3, 0.0], atol=1e-12)
    assert real.chosen == pred.chosen == 0 and real.assist
    np.testing.assert_allclose(real.delta_per_config, [0.0, 1 / 3, 0.0], atol=1e-12)
    np.testing.assert_allclose(real.delta_star_per_config, [0.0, 1.0, 0.0], atol=1e-12)
    assert real.delta == pytest.approx(0.0, abs=1e-12)
    assert real.delta_star == pytest.approx(0.0, abs=1e-12)
    assert real.advantage == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(real.final_grasp[0], [0, 1, 1])
    np.testing.assert_allclose(pred.delta_star_per_config, [1.0, 1.0, 0.0], atol=1e-12)
    assert pred.delta == pytest.approx(1 / 3)
    assert pred.delta_star == pytest.approx(1.0)
    assert pred.advantage == pytest.approx(1.5)


def test_average_row_is_the_mean_over_objects(hand_bag: Path) -> None:
    model = hand_model()
    rows = table_two(model, load_dataset(hand_bag, model), update_functions=["lidar_equivalence"])
    avg = average_rows(rows)
    assert [(a["tau"], a["variant"]) for a in avg] == [("tau1", "predicted"), ("tau1", "real")]
    a_pred = next(a for a in avg if a["variant"] == "predicted")
    assert a_pred["advantage"] == pytest.approx(1.5) and a_pred["n_objects"] == 1


def test_table_one_matches_the_worked_answer(hand_bag: Path) -> None:
    model = hand_model()
    t1 = table_one(model, load_dataset(hand_bag, model))
    assert [r.label for r in t1] == ["I", "II", "III"]
    assert t1[0].mean == pytest.approx((3 + 100 + 3) / 3, abs=1e-3)
    assert t1[0].min == pytest.approx(3.0, abs=1e-3) and t1[0].max == pytest.approx(100.0, abs=1e-3)
    for r in t1[1:]:
        assert r.n_poses == 3 and r.mean == pytest.approx(3.0, abs=1e-3)


def test_complete_grid_agrees_with_metrics_evaluate_configurations(hand_bag: Path) -> None:
    model = hand_model()
    ds = load_dataset(hand_bag, model)
    for name in ("lidar_exp_norm", "lidar_gaussian"):
        fn = model.similarity_function(name) if name in model.similarity_params else None
        from voa_core.similarity import get

        fn = fn or get(name)
        s_real = np.stack([fn.matrix(ds.observations[x], model.observations[x]) for x in range(3)])
        prior = model.pose_set.weights
        ref = evaluate_configurations(
            prior,
            model.grasp_scores,
            s_real,
            voa_all(prior, model.grasp_scores, predicted_similarity(model, name)),
        )
        row = _row(table_two(model, ds, update_functions=[name]), name, "real")
        np.testing.assert_allclose(row.delta_per_config, ref.delta, atol=1e-12)
        np.testing.assert_allclose(row.delta_star_per_config, ref.delta_star, atol=1e-12)
        np.testing.assert_allclose(row.voa, 0.0, atol=1e-12)
        assert row.chosen == ref.chosen == 0
        assert not row.assist and not ref.assist
        assert row.advantage == ref.advantage == 0.0
        np.testing.assert_allclose(row.delta_star_per_config, 0.0, atol=1e-12)


def test_nothing_to_gain_gives_undefined_delta_star(hand_bag: Path, tmp_path: Path) -> None:
    """Grasp 0 succeeds at every pose: g_i is optimal everywhere, the achievable gain is 0, so
    delta* is NaN for every configuration ("-" in the report), never a silent 1.0, and A is
    NaN; delta itself is 0."""
    model = hand_model()
    model.grasp_scores = np.array([[1.0, 0.0], [1.0, 0.5], [1.0, 1.0]])
    rows = table_two(model, load_dataset(hand_bag, model))
    for r in rows:
        np.testing.assert_allclose(r.delta_per_config, 0.0, atol=1e-12)
        assert np.isnan(r.delta_star_per_config).all() and np.isnan(r.delta_star)
        assert np.isnan(r.advantage)
    art = save_artifact(tmp_path / "art", model)
    out = tmp_path / "eval"
    args = ["evaluate", str(hand_bag), "--out", str(out), "--artifact", str(art), "--quiet"]
    assert voa_main(args) == 0
    md = (out / "report.md").read_text()
    assert (
        "| handmade | tau1 | lidar_equivalence | I (VOA<=0) | 0.00 | - | - | 0.00 | - | - |" in md
    )


def test_tau3_with_a_small_sigma_does_not_underflow_on_real_observations(tmp_path: Path) -> None:
    """tau3 with sigma = 0.02 m, and from x1 the real scans miss beam 3 (inf where every
    prediction has a return): each likelihood is exp(-(1 + d^2) / 0.0008) <= exp(-1250), 0 in
    linear space for every pose. In log space the true pose is exp(-(0.1 - 0.003)^2 * 3 /
    0.0008) ~ e^-35 ahead of the next, so every pose is recognised from x1: g_f = (0, 0, 1),
    delta(x1) = 1/3, delta*(x1) = 1, as without the missing beam (not the degenerate keep-the-
    prior update: delta 0)."""
    model = hand_model()
    model.similarity_params = {"lidar_gaussian": {"sigma": 0.02}}
    real = [list(r) for r in REAL]
    real[1] = [np.array([v, v, v, np.inf]) for v in REAL[1]]
    ds = load_dataset(write_hand_bag(tmp_path / "miss", "mcap", real=real), model)
    row = _row(table_two(model, ds, update_functions=["lidar_gaussian"]), "lidar_gaussian", "real")
    np.testing.assert_array_equal(row.final_grasp[1], [0, 0, 1])
    assert row.delta_per_config[1] == pytest.approx(1 / 3)
    assert row.delta_star_per_config[1] == pytest.approx(1.0)
    from voa_core.evaluation import real_likelihood, real_similarity

    s_lin, _ = real_similarity(model, ds, "lidar_gaussian")
    assert np.all(s_lin[1] == 0.0)  # omega itself underflows
    lik, observed = real_likelihood(model, ds, "lidar_gaussian")
    assert observed.all()
    np.testing.assert_allclose(lik[1].max(axis=1), 1.0)
    np.testing.assert_array_equal(lik[1].argmax(axis=1), [0, 1, 2])


def test_real_likelihood_scales_over_the_poses_the_prior_supports(tmp_path: Path) -> None:
    """Prior (1/2, 1/2, 0); from x0 the reading of pose 2 (B + 3 mm) is e^-4700 closer to pose
    2's prediction (B) than to poses 0 and 1 (A) under tau3 with sigma 2 mm. Scaled by the
    maximum over all poses, both supported entries round to 0 (a degenerate update); scaled over
    the supported poses they are 1 and 1 (the reading cannot tell 0 from 1), pose 2 gets 0."""
    from voa_core.evaluation import real_likelihood

    model = hand_model()
    model.pose_set = PoseSet(
        model.pose_set.category,
        model.pose_set.yaw,
        model.pose_set.x,
        model.pose_set.y,
        np.array([0.5, 0.5, 0.0]),
    )
    model.similarity_params = {"lidar_gaussian": {"sigma": 0.002}}
    ds = load_dataset(write_hand_bag(tmp_path / "zero", "mcap"), model)
    lik, _ = real_likelihood(model, ds, "lidar_gaussian")
    np.testing.assert_array_equal(lik[0, 2], [1.0, 1.0, 0.0])


def test_missing_observations_use_the_observed_true_poses(tmp_path: Path) -> None:
    model = hand_model()
    bag = write_hand_bag(tmp_path / "partial", "mcap", skip={(0, 1)})
    ds = load_dataset(bag, model)
    assert ds.n_observed == 8 and not ds.observed[0, 1]
    real = _row(table_two(model, ds), "lidar_equivalence", "real")
    # x0 without pose 1: true poses {0, 2} with weights 1/2: gain 1 at pose 2 -> delta 1/2,
    # achievable 1/2 -> delta* 1.
    assert real.n_true_poses.tolist() == [2, 3, 3]
    assert real.delta == pytest.approx(0.5) and real.delta_star == pytest.approx(1.0)
    assert np.isnan(table_one(model, ds)[0].per_pose[1])


def test_wrong_object_is_not_a_dataset(hand_bag: Path) -> None:
    model = hand_model()
    model.object_id = "other"
    with pytest.raises(ValueError, match="no usable observation of 'other'"):
        load_dataset(hand_bag, model)


def test_voa_evaluate_writes_the_report(hand_bag: Path, tmp_path: Path, capsys) -> None:
    art = save_artifact(tmp_path / "art", hand_model())
    out = tmp_path / "eval"
    assert (
        voa_main(["evaluate", str(hand_bag), "--out", str(out), "--artifact", str(art), "--quiet"])
        == 0
    )
    md = (out / "report.md").read_text()
    assert "Table I" in md and "Table II" in md and "| handmade | tau1 | lidar_equivalence |" in md
    tables = json.loads((out / "tables.json").read_text())
    t2 = {(r["tau"], r["variant"]): r for r in tables["table_two"]}
    assert t2[("tau1", "predicted")]["advantage"] == pytest.approx(1.5)
    assert t2[("tau1", "real")]["delta_star"] == pytest.approx(0.0, abs=1e-12)
    for png in (
        "grasp_scores_handmade_lidar.png",
        "voa_handmade_lidar.png",
        "similarity_handmade_lidar_tau1.png",
        "beliefs_handmade_lidar_tau1.png",
    ):
        assert (out / "plots" / png).stat().st_size > 1000
