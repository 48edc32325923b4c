"""The artifact's calibration section (#21): write / load round trip, validation on load, and
:func:`voa_core.calibration.calibrate` on readings drawn from a known beam model (no MuJoCo)."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from voa_core import likelihood_fit as lf
from voa_core import similarity
from voa_core.artifact import (
    CALIBRATION_VERSION,
    ArtifactError,
    calibration_hash,
    likelihood_parameters,
    load_artifact,
    load_calibration,
    save_artifact,
    write_calibration,
)
from voa_core.calibration import (
    calibrate,
    max_reliability_deviation,
    offset_predictions,
    pose_split,
    predicted_matrices,
    store,
    write_report,
)
from voa_core.evaluation import TAU_LABELS, Dataset, Readings
from voa_core.spec import SpecError, parse_spec

SPEC = Path(__file__).resolve().parents[4] / "tests" / "data" / "mug_lidar_small.yaml"

#: A beam model with the lab's order of magnitude (sigma 4 mm), alpha as fitted later.
PARAMS: dict[str, float] = {
    "sigma": 0.004,
    "w_hit": 0.88,
    "w_short": 0.02,
    "w_max": 0.06,
    "w_rand": 0.04,
    "lambda_short": 1.5,
    "p_return_when_none": 0.003,
    "alpha": 0.5,
    "min_range": 0.12,
    "max_range": 3.5,
}


@pytest.fixture(scope="module")
def mug_art(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("art") / "mug"
    subprocess.run(
        [sys.executable, "-m", "voa_core.cli", "prepare", str(SPEC), "--out", str(out), "--quiet"],
        check=True,
    )
    return out


@pytest.fixture()
def art(mug_art: Path, tmp_path: Path) -> Path:
    """A fresh copy (the tests write into it)."""
    return Path(shutil.copytree(mug_art, tmp_path / "art"))


def _write(art: Path, params: dict[str, float] | None = None) -> None:
    model = load_artifact(art)
    sim = similarity.get("lidar_beam_model", **(params or PARAMS))
    write_calibration(
        art,
        "lidar_beam_model",
        dict(params or PARAMS),
        predicted_matrices(model, sim),
        provenance={"bags": [{"name": "b", "sha256": "0" * 64}], "n_readings": 3},
        metrics={"fitted": {"log_loss": 1.5, "top1": math.inf}},
    )


def _edit(art: Path, fn: Any, *, rehash: bool = True) -> None:
    """Edit model.yaml's calibration section with ``fn(section)``; recompute its sha256 so
    that the check under test (not the hash) is the one that fails, unless ``rehash=False``."""
    path = art / "model.yaml"
    meta = yaml.safe_load(path.read_text())
    fn(meta["calibration"])
    if rehash:
        meta["calibration"]["sha256"] = calibration_hash(meta["calibration"]["likelihoods"])
    path.write_text(yaml.safe_dump(meta, sort_keys=False))


def test_round_trip_params_rebuild_the_same_likelihood(art: Path) -> None:
    assert load_calibration(art) == {}
    assert load_artifact(art).calibration == {}
    _write(art)
    got = load_calibration(art)
    assert got == {"lidar_beam_model": PARAMS}
    model = load_artifact(art)
    assert model.calibration_params == got
    assert model.calibration["lidar_beam_model"]["provenance"]["n_readings"] == 3
    assert model.calibration["lidar_beam_model"]["metrics"]["fitted"]["top1"] == math.inf
    # The planner's matrix and the actor's likelihood are the stored model.
    sim = model.similarity_function("lidar_beam_model")
    ref = similarity.get("lidar_beam_model", **PARAMS)
    obs = model.similarity_input()[2]
    np.testing.assert_array_equal(sim.log_matrix(obs[:5], obs), ref.log_matrix(obs[:5], obs))
    s = np.asarray(model.similarity["lidar_beam_model"])
    assert s.shape == (model.n_configs, model.n_poses, model.n_poses) and s.dtype == np.float32
    np.testing.assert_allclose(s[2], ref.matrix(obs, obs), rtol=1e-6, atol=1e-30)
    # tau1-tau3 and the other files are untouched.
    assert set(model.similarity) == {
        "lidar_equivalence",
        "lidar_exp_norm",
        "lidar_gaussian",
        "lidar_beam_model",
    }
    # save_artifact of a loaded calibrated model keeps the section (and it validates).
    copy = save_artifact(art.parent / "copy", model)
    assert load_calibration(copy) == got
    assert load_artifact(copy).calibration == model.calibration
    # A second calibration replaces the first.
    _write(art, {**PARAMS, "alpha": 0.25})
    assert load_calibration(art)["lidar_beam_model"]["alpha"] == 0.25
    assert load_artifact(art).similarity_params["lidar_beam_model"]["alpha"] == 0.25


def test_tampered_value_is_an_artifact_error(art: Path) -> None:
    _write(art)

    def bump(sec: dict[str, Any]) -> None:
        sec["likelihoods"]["lidar_beam_model"]["params"]["sigma"] = 0.005

    _edit(art, bump, rehash=False)
    for load in (load_artifact, load_calibration):
        with pytest.raises(ArtifactError, match="calibration.sha256"):
            load(art)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda s: s.__setitem__("version", CALIBRATION_VERSION + 1), "calibration.version"),
        (lambda s: s.__setitem__("version", True), "calibration.version"),
        (
            lambda s: s["likelihoods"].__setitem__(
                "lidar_magic", s["likelihoods"]["lidar_beam_model"]
            ),
            "calibration.likelihoods.lidar_magic",
        ),
        (
            lambda s: s["likelihoods"]["lidar_beam_model"]["params"].pop("w_rand"),
            "params.w_rand",
        ),
        (
            lambda s: s["likelihoods"]["lidar_beam_model"]["params"].__setitem__("k", 1.0),
            "params.k",
        ),
        (
            lambda s: s["likelihoods"]["lidar_beam_model"]["params"].__setitem__("sigma", math.nan),
            "params.sigma",
        ),
        (
            lambda s: s["likelihoods"]["lidar_beam_model"]["params"].__setitem__("alpha", math.inf),
            "params.alpha",
        ),
        (
            lambda s: s["likelihoods"]["lidar_beam_model"]["params"].__setitem__("sigma", "x"),
            "params.sigma",
        ),
        (
            lambda s: s["likelihoods"]["lidar_beam_model"]["params"].__setitem__("w_hit", 0.5),
            "lidar_beam_model.params",  # weights no longer sum to 1: the model refuses
        ),
        (lambda s: s["likelihoods"]["lidar_beam_model"].pop("provenance"), "provenance"),
        (
            lambda s: s["likelihoods"].__setitem__(
                "depth_pixel_model", {"params": {}, "provenance": {}, "metrics": {}}
            ),
            "depth_pixel_model.params",
        ),
    ],
)
def test_invalid_calibration_is_an_artifact_error(art: Path, edit: Any, field: str) -> None:
    _write(art)
    _edit(art, edit)
    with pytest.raises(ArtifactError, match=field.replace(".", r"\.")):
        load_artifact(art)


def test_depth_likelihood_in_a_lidar_artifact_is_refused(art: Path) -> None:
    _write(art)
    depth = {"sigma": 0.01, "w_hit": 0.9, "p_dropout": 0.1, "p_spurious": 0.02}
    depth |= {"alpha": 1.0, "max_depth": 2.0}
    assert set(depth) == set(likelihood_parameters("depth_pixel_model"))
    _edit(
        art,
        lambda s: s["likelihoods"].__setitem__(
            "depth_pixel_model", {"params": depth, "provenance": {}, "metrics": {}}
        ),
    )
    with pytest.raises(ArtifactError, match="depth likelihood in a lidar artifact"):
        load_artifact(art)


def test_similarity_entry_must_match_the_calibration(art: Path) -> None:
    _write(art)
    path = art / "model.yaml"
    meta = yaml.safe_load(path.read_text())
    meta["similarity"]["lidar_beam_model"]["params"]["alpha"] = 0.75
    path.write_text(yaml.safe_dump(meta, sort_keys=False))
    with pytest.raises(ArtifactError, match="differ from calibration"):
        load_artifact(art)


def test_write_calibration_refuses_bad_input(art: Path) -> None:
    model = load_artifact(art)
    good = predicted_matrices(model, similarity.get("lidar_beam_model", **PARAMS))
    kw: dict[str, Any] = {"provenance": {}, "metrics": {}}
    with pytest.raises(ArtifactError, match="unknown calibrated likelihood"):
        write_calibration(art, "lidar_exp_norm", {}, good, **kw)
    with pytest.raises(ArtifactError, match="params.sigma"):
        write_calibration(art, "lidar_beam_model", {**PARAMS, "sigma": math.inf}, good, **kw)
    with pytest.raises(ArtifactError, match="matrix"):
        write_calibration(art, "lidar_beam_model", PARAMS, good[:, :3], **kw)
    with pytest.raises(ArtifactError, match="not an object-model artifact"):
        write_calibration(art / "nope", "lidar_beam_model", PARAMS, good, **kw)
    # Nothing was written by the refused calls.
    assert load_calibration(art) == {}
    assert "lidar_beam_model" not in load_artifact(art).similarity


def test_spec_accepts_the_likelihood_names_and_labels_cover_them() -> None:
    data = yaml.safe_load(SPEC.read_text())
    data["similarity"] = ["lidar_exp_norm", {"name": "lidar_beam_model", "params": PARAMS}]
    spec = parse_spec(data, base_dir=SPEC.parent)
    assert [n for n, _ in spec.similarity] == ["lidar_exp_norm", "lidar_beam_model"]
    data["similarity"] = ["depth_pixel_model"]
    with pytest.raises(SpecError, match="depth similarity but sensor.type is 'lidar'"):
        parse_spec(data, base_dir=SPEC.parent)
    data.pop("similarity")  # the default stays tau1-tau3
    assert [n for n, _ in parse_spec(data, base_dir=SPEC.parent).similarity] == [
        "lidar_equivalence",
        "lidar_exp_norm",
        "lidar_gaussian",
    ]
    names = similarity.names() + similarity.likelihood_names()
    assert set(TAU_LABELS) == set(names)
    assert len(set(TAU_LABELS.values())) == len(names)


def test_pose_split() -> None:
    m = pose_split(10, 0.3, 4)
    assert m.sum() == 3 and m.dtype == bool
    np.testing.assert_array_equal(m, pose_split(10, 0.3, 4))
    assert pose_split(2, 0.01, 0).sum() == 1 and pose_split(2, 0.99, 0).sum() == 1
    for bad in (0.0, 1.0, math.nan):
        with pytest.raises(ValueError, match="holdout"):
            pose_split(10, bad, 0)


def _drawn_dataset(model: Any, n_rep: int, seed: int) -> Dataset:
    """Readings of every (configuration, pose), ``n_rep`` times, drawn from PARAMS with a
    shared per-reading range offset (correlated beams, so the fitted alpha is < 1)."""
    rng = np.random.default_rng(seed)
    pred = np.asarray(model.similarity_input(), dtype=np.float64)
    n_x, n_p = pred.shape[:2]
    x, k = np.meshgrid(np.arange(n_x), np.arange(n_p), indexing="ij")
    x, k = np.tile(x.ravel(), n_rep), np.tile(k.ravel(), n_rep)
    shifted = pred[x, k] + rng.normal(0.0, 0.003, (x.size, 1))  # inf stays inf
    obs = lf.sample_lidar_beam_model(PARAMS, shifted, rng).astype(np.float32)
    readings = Readings(
        config=x.astype(np.int64),
        nearest=k.astype(np.int64),
        off_grid=np.zeros(x.size, dtype=bool),
        true_pose=model.pose_set.as_array()[k],
        observations=obs,
    )
    return Dataset(
        model.object_id,
        model.sensor_type,
        np.zeros((0,), np.float32),
        np.zeros((n_x, n_p), bool),
        info={"twin_profile": "drawn"},
        readings=readings,
    )


def test_calibrate_recovers_the_drawn_model_and_beats_the_taus(art: Path, tmp_path: Path) -> None:
    model = load_artifact(art)
    ds = _drawn_dataset(model, 3, seed=1)
    res = calibrate(model, ds, holdout=0.3, seed=2)
    p = res.params
    assert set(p) == set(likelihood_parameters("lidar_beam_model"))
    assert p["sigma"] == pytest.approx(0.005, rel=0.3)  # 4 mm noise (+) 3 mm shared offset
    assert p["w_max"] == pytest.approx(PARAMS["w_max"], abs=0.01)
    assert 0.0 < p["alpha"] < 0.9  # the shared offset correlates the beams
    # The split is by pose: no test pose has a training reading.
    test_labels = set(ds.readings.nearest[res.test_rows])
    assert test_labels.isdisjoint(set(ds.readings.nearest[~res.test_rows]))
    assert res.provenance["n_test"] == int(res.test_rows.sum()) > 0
    assert set(res.tau_metrics) == {"lidar_equivalence", "lidar_exp_norm", "lidar_gaussian"}
    assert all(res.metrics.log_loss < t.log_loss for t in res.tau_metrics.values())
    assert max_reliability_deviation(res.metrics.reliability) < 0.15
    # Store and report.
    store(model, res)
    assert load_calibration(art) == {"lidar_beam_model": res.params}
    stored = load_artifact(art).calibration["lidar_beam_model"]
    assert stored["metrics"]["fitted"]["log_loss"] == pytest.approx(res.metrics.log_loss)
    assert stored["provenance"]["twin_profile"] == "drawn"
    report = write_report(tmp_path / "rep", model, res)
    text = report.read_text()
    assert f"{res.metrics.log_loss:.3f}" in text and "beats every tau" in text
    assert (tmp_path / "rep" / "metrics.png").stat().st_size > 0
    assert (tmp_path / "rep" / "reliability.png").stat().st_size > 0


def test_calibrate_refuses_another_object_and_no_readings(art: Path) -> None:
    model = load_artifact(art)
    ds = _drawn_dataset(model, 1, seed=0)
    other = Dataset("marker", "lidar", ds.observations, ds.observed, readings=ds.readings)
    with pytest.raises(ValueError, match="dataset is of marker"):
        calibrate(model, other)
    empty = Readings(
        config=np.zeros(0, np.int64),
        nearest=np.zeros(0, np.int64),
        off_grid=np.zeros(0, bool),
        true_pose=np.zeros((0, 4)),
        observations=np.zeros((0, model.observations.shape[2]), np.float32),
    )
    none = Dataset(model.object_id, "lidar", ds.observations, ds.observed, readings=empty)
    with pytest.raises(ValueError, match="no readings"):
        calibrate(model, none)


def test_offset_predictions_and_marginalised_comparison(art: Path) -> None:
    model = load_artifact(art)
    off = offset_predictions(model, 3, 0.002, 0.02, seed=0)
    pred = model.similarity_input()
    assert off.shape == (model.n_configs, 3, model.n_poses, pred.shape[2])
    # Offset 0 is the set pose itself (the same ray casting as the artifact's predictions).
    np.testing.assert_allclose(off[:, 0], pred, atol=1e-5)
    moved = np.isfinite(off[:, 1]) & np.isfinite(pred)
    assert np.max(np.abs(off[:, 1][moved] - pred[moved])) > 1e-4  # the others are moved
    ds = _drawn_dataset(model, 2, seed=3)
    res = calibrate(model, ds, holdout=0.3, seed=1, marginalise=3, offset_xy=0.002)
    mg = res.marginalised
    assert mg is not None and mg["m"] == 3 and 0.0 < mg["alpha"] <= 1.0
    assert mg["metrics"].n == res.metrics.n  # the same test readings
    assert math.isfinite(mg["metrics"].log_loss)
    stored = res.stored_metrics()["marginalised"]
    assert stored["offset_xy"] == 0.002 and stored["log_loss"] == mg["metrics"].log_loss
    # Without the option nothing is rendered or stored.
    assert "marginalised" not in calibrate(model, ds, holdout=0.3, seed=1).stored_metrics()


def test_table_two_average_rows_order_the_calibrated_names_after_the_taus() -> None:
    from voa_core.evaluation import TableIIRow, average_rows

    def row(name: str, delta: float) -> TableIIRow:
        z = np.zeros(1)
        return TableIIRow(
            "mug",
            "lidar",
            name,
            TAU_LABELS[name],
            "real",
            delta,
            0.5,
            1.0,
            0,
            True,
            0,
            z,
            z,
            z,
            np.zeros(1, np.int64),
            np.zeros((1, 1), np.int64),
        )

    rows = [row("lidar_beam_model", 0.3), row("lidar_exp_norm", 0.1), row("lidar_beam_model", 0.5)]
    avg = average_rows(rows)
    assert [a["tau"] for a in avg] == ["tau2", "beam"]
    assert avg[1]["delta"] == pytest.approx(0.4)
