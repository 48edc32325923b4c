"""Malformed artifacts: one ArtifactError naming the file and the field; the CLI prints one line
and exits 2."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from voa_core.artifact import ArtifactError, load_artifact, save_artifact
from voa_core.cli import main


def _meta(d: Path) -> dict[str, Any]:
    return yaml.safe_load((d / "model.yaml").read_text())


def _write_meta(d: Path, meta: dict[str, Any]) -> None:
    (d / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def _rewrite_arrays(d: Path, change) -> None:
    with np.load(d / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    np.savez(d / "arrays.npz", **arrays)


def _error(d: Path) -> ArtifactError:
    with pytest.raises(ArtifactError) as info:
        load_artifact(d)
    assert "\n" not in str(info.value)
    return info.value


def test_the_good_artifact_loads(good: Path) -> None:
    assert load_artifact(good).n_poses == 5


def test_missing_model_yaml(art: Path) -> None:
    (art / "model.yaml").unlink()
    err = _error(art)
    assert err.path == art / "model.yaml" and err.field is None and "missing" in str(err)
    assert isinstance(err, ValueError)  # callers that catch ValueError keep working


def test_bad_yaml(art: Path) -> None:
    (art / "model.yaml").write_text("schema_version: 1\nobject_id: [unclosed\n")
    err = _error(art)
    assert err.path == art / "model.yaml" and "invalid YAML" in err.problem


def test_model_yaml_that_is_not_a_mapping(art: Path) -> None:
    (art / "model.yaml").write_text("- 1\n- 2\n")
    assert "mapping" in _error(art).problem


def test_unknown_schema_version(art: Path) -> None:
    meta = _meta(art)
    meta["schema_version"] = 99
    _write_meta(art, meta)
    err = _error(art)
    assert err.field == "schema_version" and "99" in err.problem


@pytest.mark.parametrize("key", ["object_id", "similarity", "gripper", "lidar", "sensor_type"])
def test_a_missing_model_yaml_field_is_named(art: Path, key: str) -> None:
    meta = _meta(art)
    del meta[key]
    _write_meta(art, meta)
    err = _error(art)
    assert err.path == art / "model.yaml" and err.field == key


def test_missing_array(art: Path) -> None:
    _rewrite_arrays(art, lambda a: a.pop("grasp_scores"))
    err = _error(art)
    assert err.path == art / "arrays.npz" and err.field == "grasp_scores"
    assert "missing" in err.problem


def test_wrong_shape(art: Path) -> None:
    def cut(a: dict[str, np.ndarray]) -> None:
        a["grasp_scores"] = a["grasp_scores"][:-1]

    _rewrite_arrays(art, cut)
    err = _error(art)
    assert err.field == "grasp_scores" and "shape" in err.problem


def test_wrong_observation_width(art: Path) -> None:
    def cut(a: dict[str, np.ndarray]) -> None:
        a["observations"] = a["observations"][..., :359]

    _rewrite_arrays(art, cut)
    err = _error(art)
    assert err.field == "observations" and "(3, 5, 360)" in err.problem


def test_wrong_dtype(art: Path) -> None:
    def to_float(a: dict[str, np.ndarray]) -> None:
        a["pose_category"] = a["pose_category"].astype(np.float64)
        a["observations"] = a["observations"].astype(np.float64)

    _rewrite_arrays(art, to_float)
    err = _error(art)
    assert err.field == "pose_category" and "integer" in err.problem


def test_truncated_npz(art: Path) -> None:
    data = (art / "arrays.npz").read_bytes()
    (art / "arrays.npz").write_bytes(data[: len(data) // 2])
    err = _error(art)
    assert err.path == art / "arrays.npz" and "BadZipFile" in err.problem


@pytest.mark.parametrize("entry", ["../outside.npy", "/tmp/outside.npy", "similarity/../../x.npy"])
def test_a_similarity_file_outside_the_artifact_is_refused(art: Path, entry: str) -> None:
    # The file exists (a valid matrix), so only the location is wrong.
    outside = art.parent / "outside.npy"
    shutil.copy(art / "similarity" / "lidar_exp_norm.npy", outside)
    meta = _meta(art)
    meta["similarity"]["lidar_exp_norm"]["file"] = entry
    _write_meta(art, meta)
    err = _error(art)
    assert err.field == "similarity.lidar_exp_norm.file" and "outside" in err.problem


def test_a_similarity_matrix_of_the_wrong_shape(art: Path) -> None:
    np.save(art / "similarity" / "lidar_gaussian.npy", np.zeros((3, 5, 4), np.float32))
    err = _error(art)
    assert err.path == art / "similarity" / "lidar_gaussian.npy" and "(3, 5, 5)" in err.problem


def test_a_truncated_similarity_matrix(art: Path) -> None:
    path = art / "similarity" / "lidar_gaussian.npy"
    path.write_bytes(path.read_bytes()[:100])
    assert _error(art).path == path


def test_cli_show_prints_one_line_and_exits_2(art: Path, capsys) -> None:
    _rewrite_arrays(art, lambda a: a.pop("sensor_poses"))
    assert main(["show", str(art), "--no-plots"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("voa show: error: ") and "arrays.npz: sensor_poses" in lines[0]


def test_grasp_score_trials_and_intervals_round_trip_and_are_checked(art: Path) -> None:
    from dataclasses import replace

    m = load_artifact(art, mmap=False)
    assert m.grasp_score_trials is None and m.grasp_score_interval is None
    n = np.full(m.grasp_scores.shape, 7, dtype=np.int64)
    ci = np.stack([m.grasp_scores * 0.5, np.minimum(m.grasp_scores + 0.1, 1.0)], axis=-1)
    save_artifact(art, replace(m, grasp_score_trials=n, grasp_score_interval=ci))
    back = load_artifact(art)
    np.testing.assert_array_equal(back.grasp_score_trials, n)
    np.testing.assert_array_equal(back.grasp_score_interval, ci)

    def cut(a: dict[str, np.ndarray]) -> None:
        a["grasp_score_interval"] = a["grasp_score_interval"][..., :1]

    _rewrite_arrays(art, cut)
    err = _error(art)
    assert err.field == "grasp_score_interval" and "shape" in err.problem
