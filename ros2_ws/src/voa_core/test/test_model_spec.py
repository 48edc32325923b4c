"""Spec validation: shipped specs parse, bad specs give errors naming the field."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import trimesh
import yaml

from voa_core.spec import SpecError, load_spec, parse_spec, shipped_spec_path

SHIPPED = [
    f"{o}_{s}"
    for o in ("mug", "marker", "spray_flask", "mouse", "endstop_holder")
    for s in ("lidar", "depth")
]

BASE: dict[str, Any] = {
    "object": {"builtin": "mug"},
    "gripper": {"name": "robotiq_2f85"},
    "pose_set": {"mode": "sampled", "n": 8, "seed": 0},
    "sensor": {"type": "lidar", "ring": {"distance": 0.4, "height": 0.03, "n": 4}},
}


def _with(path: str, value: Any) -> dict[str, Any]:
    d = copy.deepcopy(BASE)
    keys = path.split(".")
    cur = d
    for k in keys[:-1]:
        cur = cur.setdefault(k, {})
    cur[keys[-1]] = value
    return d


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_specs_parse(name: str) -> None:
    spec = load_spec(shipped_spec_path(name))
    assert spec.sensor_type == name.rsplit("_", 1)[1]
    assert spec.object_id == name.rsplit("_", 1)[0]
    assert spec.similarity  # at least one update function fits the sensor
    assert load_spec(name).data == spec.data  # by shipped name too


def test_defaults_filled() -> None:
    s = parse_spec(BASE)
    assert s.data["sensor"]["range_min"] == 0.12 and s.data["sensor"]["n_beams"] == 360
    assert [n for n, _ in s.similarity] == ["lidar_equivalence", "lidar_exp_norm", "lidar_gaussian"]


@pytest.mark.parametrize(
    ("path", "value", "pattern"),
    [
        ("sensor.type", "sonar", r"^sensor\.type: unknown sensor 'sonar' \(valid: lidar, depth\)"),
        ("gripper.max_width", 0.0, r"^gripper\.max_width: must be > 0"),
        ("gripper.min_width", 0.09, r"^gripper\.min_width: impossible width range"),
        ("gripper.name", "hand", r"^gripper\.name: unknown gripper 'hand'"),
        ("object.builtin", "teapot", r"^object\.builtin: unknown object 'teapot'"),
        ("pose_set.n", 0, r"^pose_set\.n: must be >= 1"),
        ("pose_set.cov_xy", [[1, 2], [3, 4]], r"^pose_set\.cov_xy: must be symmetric"),
        ("sensor.ring.distance", -1, r"^sensor\.ring\.distance: must be > 0"),
        ("sensor.colour", "red", r"^sensor\.colour: unknown field"),
        ("similarity", ["depth_iou"], r"^similarity\[0\]\.name: 'depth_iou' is a depth similarity"),
        ("similarity", ["tau9"], r"^similarity\[0\]\.name: unknown similarity"),
        ("grasp_scores.provider", "oracle", r"^grasp_scores\.provider: unknown provider"),
        ("drop_point", [1, 2, 3], r"^drop_point: expected shape \(2,\)"),
        ("grasps.at", "everywhere", r"^grasps\.at: unknown location 'everywhere'"),
        ("grasps.n_yaw", 4, r"^grasps\.n_yaw: only for at: category_yaw"),
        ("grasps.approach_sweep", -0.1, r"^grasps\.approach_sweep: must be >= 0"),
        ("grasps.approach_tilts", [2.0], r"^grasps\.approach_tilts: tilts must be within"),
        ("grasps.width_clearance", 0.05, r"^grasps\.width_clearance: leaves no width"),
        ("grasps.horizontal_candidates", "yes", r"^grasps\.horizontal_candidates: expected true"),
        ("grasps.reachability", {"tcp_offset": [0, 0, 0.16]}, r"^grasps\.reachability\.tcp_offset"),
        (
            "grasps.reachability",
            {"lift_height": 0},
            r"^grasps\.reachability\.lift_height: must be >",
        ),
        ("grasps.reachability", {"base": [0, 0, 0]}, r"^grasps\.reachability\.base: unknown field"),
    ],
)
def test_bad_field_named(path: str, value: Any, pattern: str) -> None:
    with pytest.raises(SpecError, match=pattern):
        parse_spec(_with(path, value))


def test_missing_mesh(tmp_path: Path) -> None:
    d = _with("object", {"mesh": "parts/missing.stl", "scale": 0.001})
    with pytest.raises(
        SpecError, match=r"^object\.mesh: mesh file .*missing\.stl.* does not exist"
    ):
        parse_spec(d, base_dir=tmp_path)


def test_zero_size_mesh(tmp_path: Path) -> None:
    from voa_core.artifact import build_model
    from voa_core.objects import MeshError

    box = trimesh.creation.box([1.0, 1.0, 1.0])
    box.export(tmp_path / "tiny.stl")
    spec = parse_spec(_with("object", {"mesh": "tiny.stl", "scale": 1e-6}), base_dir=tmp_path)
    with pytest.raises(MeshError, match=r"^object\.mesh: .*below"):
        build_model(spec)
    with pytest.raises(SpecError, match=r"^object\.scale: must be > 0"):
        parse_spec(_with("object", {"mesh": "tiny.stl", "scale": 0}), base_dir=tmp_path)


def test_explicit_grasp_width_outside_gripper() -> None:
    d = _with(
        "grasps",
        {
            "mode": "explicit",
            "list": [
                {
                    "position": [0.5, 0, 0.05],
                    "approach": [0, 0, -1],
                    "closing": [0, 1, 0],
                    "width": 0.12,
                }
            ],
        },
    )
    with pytest.raises(SpecError, match=r"^grasps\.list\[0\]\.width: 0\.12 m is outside"):
        parse_spec(d)


def test_explicit_pose_missing_field() -> None:
    d = _with("pose_set", {"mode": "explicit", "poses": [{"category": 0, "yaw": 0.0, "x": 0.5}]})
    with pytest.raises(SpecError, match=r"^pose_set\.poses\[0\]\.y: missing"):
        parse_spec(d)


EXPLICIT = {
    "mode": "explicit",
    "poses": [
        {"category": 0, "yaw": 0.0, "x": 0.5, "y": 0.0},
        {"category": 0, "yaw": 3.141592653589793, "x": 0.5, "y": 0.0},
    ],
}


@pytest.mark.parametrize(
    ("pose_set", "pattern"),
    [
        (
            {**EXPLICIT, "mu_yaw": 1.0},
            r"^pose_set\.mu_yaw: only for mode 'sampled' or prior 'drop'",
        ),
        ({**EXPLICIT, "kappa": 3.0}, r"^pose_set\.kappa: only for mode 'sampled' or prior 'drop'"),
        ({**EXPLICIT, "prior": "given", "cov_xy": 1e-4}, r"^pose_set\.cov_xy: only for mode"),
        ({**EXPLICIT, "n": 4}, r"^pose_set\.n: only for mode 'sampled'"),
        ({**EXPLICIT, "prior": "drop", "seed": 1}, r"^pose_set\.seed: only for mode 'sampled'"),
        (
            {"mode": "sampled", "n": 4, "prior": "drop"},
            r"^pose_set\.prior: only for mode 'explicit'",
        ),
        ({"mode": "sampled", "n": 4, "poses": []}, r"^pose_set\.poses: only for mode 'explicit'"),
        (
            {**EXPLICIT, "poses": [{**EXPLICIT["poses"][0], "weight": 1.0}]},
            r"^pose_set\.poses\[0\]\.weight: only for prior 'given'",
        ),
    ],
)
def test_pose_set_keys_that_do_not_apply_are_errors(pose_set: dict, pattern: str) -> None:
    with pytest.raises(SpecError, match=pattern):
        parse_spec(_with("pose_set", pose_set))


def test_explicit_drop_prior_spec_honours_mu_yaw() -> None:
    """pose_set: explicit, prior: drop, mu_yaw: pi, kappa: 3 -> the pose at yaw pi carries
    e^6 / (1 + e^6) = 0.9975 of the weight (it was weighted around yaw 0)."""
    import math

    import numpy as np

    from voa_core.artifact import _pose_set
    from voa_core.stable_poses import StablePoses

    spec = parse_spec(
        _with("pose_set", {**EXPLICIT, "prior": "drop", "mu_yaw": math.pi, "kappa": 3.0})
    )
    assert spec.data["pose_set"]["mu_yaw"] == math.pi
    ps = _pose_set(spec, StablePoses(np.eye(4)[None], np.array([1.0])))
    big = math.exp(6.0) / (1.0 + math.exp(6.0))
    np.testing.assert_allclose(ps.weights, [1.0 - big, big], rtol=1e-12)
    uniform = parse_spec(_with("pose_set", EXPLICIT)).data["pose_set"]
    assert not {"mu_yaw", "kappa", "cov_xy"} & set(uniform)


def test_missing_sections_and_yaml(tmp_path: Path) -> None:
    d = copy.deepcopy(BASE)
    del d["sensor"]
    with pytest.raises(SpecError, match=r"^sensor: missing"):
        parse_spec(d)
    p = tmp_path / "bad.yaml"
    p.write_text("object: [unclosed\n")
    with pytest.raises(SpecError, match="not valid YAML"):
        load_spec(p)
    p.write_text(yaml.safe_dump(BASE))
    assert load_spec(p).source == p.resolve()


def test_grasp_generation_fields() -> None:
    g = {"at": "category_yaw", "n_yaw": 4, "yaw_span": 3.0, "reachability": {}}
    d = parse_spec(_with("grasps", g)).data["grasps"]
    assert d["at"] == "category_yaw" and d["n_yaw"] == 4 and d["yaw_span"] == 3.0
    r = d["reachability"]  # ArmReach defaults, the actor arm of the lab and the simulation
    assert r["base_xyz"] == [0.0, -0.45, 0.0] and r["tcp_offset"][2] == 0.16
    assert r["approach_distance"] == 0.10 and r["lift_height"] == 0.15
    assert r["home_q"] == [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    d2 = parse_spec(_with("grasps", {"at": "category_yaw"})).data["grasps"]
    assert d2["n_yaw"] == 8 and "reachability" not in d2  # no filter unless asked for
    assert "reachability" not in parse_spec(_with("grasps.reachability", False)).data["grasps"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_specs_filter_reachability(name: str) -> None:
    g = load_spec(name).data["grasps"]
    assert g["approach_sweep"] == 0.1
    assert g["at"] == "category_yaw" and g["reachability"]["base_yaw"] == pytest.approx(
        1.5708, 1e-4
    )
