"""``voa calibrate`` end to end (#21): a small lidar artifact, a lab-profile bag with drops from
``voa collect``, the parameters stored in the artifact, the report, and bad inputs (exit 1)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from voa_core import similarity
from voa_core.artifact import load_artifact, load_calibration
from voa_core.calibration import view_resolution
from voa_core.cli import main as voa_main
from voa_core.dataset import PredictedObserver, write_dataset

SPEC = Path(__file__).resolve().parents[4] / "tests" / "data" / "mug_lidar_small.yaml"


def _voa(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "voa_core.cli", *args], check=True)


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("cal")
    _voa("prepare", str(SPEC), "--out", str(d / "art"), "--quiet")
    _voa(
        "collect",
        str(d / "art"),
        "--out",
        str(d / "bag"),
        "--profile",
        "lab",
        "--drops",
        "20",
        "--seed",
        "1",
        "--quiet",
    )
    # Another object: the same spec with the marker.
    other = yaml.safe_load(SPEC.read_text())
    other["object"] = {"builtin": "marker"}
    (d / "marker.yaml").write_text(yaml.safe_dump(other))
    _voa("prepare", str(d / "marker.yaml"), "--out", str(d / "marker"), "--quiet")
    _voa(
        "collect",
        str(d / "marker"),
        "--out",
        str(d / "marker_bag"),
        "--backend",
        "predicted",
        "--quiet",
    )
    # A dataset bag of the mug without any reading.
    write_dataset(
        load_artifact(d / "art"),
        d / "empty_bag",
        PredictedObserver(load_artifact(d / "art")),
        backend_name="predicted",
        poses=[],
        configs=[],
    )
    return {"dir": d, "art": d / "art", "bag": d / "bag"}


def test_calibrate_end_to_end(data: dict[str, Path], tmp_path: Path) -> None:
    art = Path(shutil.copytree(data["art"], tmp_path / "art"))
    before = {p.name: p.read_bytes() for p in (art / "arrays.npz", art / "mesh.ply")}
    rc = voa_main(
        ["calibrate", str(art), str(data["bag"]), "--out", str(tmp_path / "rep"), "--quiet"]
    )
    assert rc == 0
    params = load_calibration(art)
    assert list(params) == ["lidar_beam_model"]
    p = params["lidar_beam_model"]
    assert 0.0 < p["alpha"] <= 1.0 and 0.0 < p["sigma"] < 0.05
    # The artifact rebuilds the same likelihood, loads with its hashes checked, and the other
    # files are untouched (calibration in place).
    model = load_artifact(art)
    sim = model.similarity_function("lidar_beam_model")
    ref = similarity.get("lidar_beam_model", **p)
    pred = model.similarity_input()[0]
    np.testing.assert_array_equal(sim.log_matrix(pred[:4], pred), ref.log_matrix(pred[:4], pred))
    # The VOA matrix: row k is the bag's real reading of pose k (the grid) under every pose,
    # scaled to a maximum of 1 over the supported poses; not the noise-free prediction, on
    # which a calibrated likelihood recognises every pose (an optimistic VOA).
    from voa_core.belief import scaled_likelihood
    from voa_core.evaluation import load_dataset

    ds = load_dataset([data["bag"]], model)
    assert ds.observed[0].all()
    want = scaled_likelihood(ref.log_matrix(ds.observations[0], pred), model.pose_set.weights)
    got = model.similarity["lidar_beam_model"][0]
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-30)
    assert np.allclose(got.max(axis=1), 1.0)
    assert not np.allclose(got, ref.matrix(pred, pred), atol=1e-3)
    assert {p.name: p.read_bytes() for p in (art / "arrays.npz", art / "mesh.ply")} == before
    cal = model.calibration["lidar_beam_model"]
    prov = cal["provenance"]
    assert prov["twin_profile"] == "lab"
    assert prov["bags"][0]["name"] == "bag" and len(prov["bags"][0]["sha256"]) == 64
    assert prov["n_readings"] == prov["n_train"] + prov["n_test"] > 0
    assert prov["n_off_grid"] == 20 * model.n_configs
    # The drops were made on the simulator's contact geometry (the mug is not convex: its
    # CoACD parts, as sim_world and voa trial drop it), and where they rested is reported
    # against the prior's category mass (issue 21).
    assert prov["drop_collision"] == "coacd"
    dc = prov["drop_categories"]
    assert sum(dc["drop_readings"]) == prov["n_off_grid"]
    assert len(dc["prior_mass"]) == len(dc["drop_readings"])
    assert sum(dc["prior_mass"]) == pytest.approx(1.0)
    # The report holds the stored numbers for the fitted model and for tau1-tau3.
    text = (tmp_path / "rep" / "calibration.md").read_text()
    fitted = cal["metrics"]["fitted"]
    row = re.search(r"^\| beam \(lidar_beam_model\) \| ([^|]+) \| ([^|]+) \|", text, re.M)
    assert row is not None
    assert float(row.group(1)) == pytest.approx(fitted["log_loss"], abs=5e-4)
    assert float(row.group(2)) == pytest.approx(fitted["top1"], abs=5e-4)
    for tau in ("tau1 (lidar_equivalence)", "tau2 (lidar_exp_norm)", "tau3 (lidar_gaussian)"):
        assert f"| {tau} |" in text
    assert set(cal["metrics"]["tau"]) == {"lidar_equivalence", "lidar_exp_norm", "lidar_gaussian"}
    assert sum(fitted["reliability"]["count"]) == prov["n_test"] * model.n_poses
    for png in ("metrics.png", "reliability.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 1000
    assert "## Drops against the prior" in text and "drop contact geometry `coacd`" in text
    # What each configuration can resolve, by the matrices just stored
    res = view_resolution(model.similarity["lidar_beam_model"], model.pose_set.weights)
    rows = re.findall(r"^\| (\d+) \| ([0-9.]+) \| ([0-9.]+) \|$", text, re.M)
    assert [int(r[0]) for r in rows] == list(range(model.n_configs))
    np.testing.assert_allclose([float(r[1]) for r in rows], res[:, 0], atol=5e-4)
    np.testing.assert_allclose([float(r[2]) for r in rows], res[:, 1], atol=5e-4)
    # The default report folder is inside the artifact.
    assert voa_main(["calibrate", str(art), str(data["bag"]), "--quiet", "--seed", "3"]) == 0
    assert (art / "calibration" / "calibration.md").is_file()
    assert load_calibration(art)["lidar_beam_model"] != p  # another split, refitted


@pytest.mark.parametrize(
    ("bag", "message"),
    [
        ("marker_bag", "a different artifact|no usable observation"),
        ("empty_bag", "no usable observation"),
        ("no_such_bag", "no such bag"),
    ],
)
def test_bad_bags_exit_1(
    data: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    bag: str,
    message: str,
) -> None:
    art = Path(shutil.copytree(data["art"], tmp_path / "art"))
    rc = voa_main(["calibrate", str(art), str(data["dir"] / bag), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.startswith("voa calibrate: error: ") and re.search(message, err)
    assert "Traceback" not in err
    assert load_calibration(art) == {}  # nothing written


def test_unknown_artifact_and_bad_holdout_exit_1(
    data: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = voa_main(["calibrate", str(tmp_path / "nope"), str(data["bag"]), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1 and "not an object-model artifact" in err and "Traceback" not in err
    rc = voa_main(["calibrate", str(data["art"]), str(data["bag"]), "--holdout", "1.5"])
    err = capsys.readouterr().err
    assert rc == 1 and "--holdout must be in (0, 1)" in err
    assert load_calibration(data["art"]) == {}


def test_command_is_registered_without_mujoco() -> None:
    # voa_core discovers its cli_calibrate module itself: no MuJoCo import on the way.
    code = (
        "from voa_core.cli import build_parser; "
        "p = build_parser(); a = p.parse_args(['calibrate', 'A', 'B']); "
        "assert a.func.__module__ == 'voa_core.cli_calibrate'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    code = (
        "import sys, voa_core.calibration, voa_core.cli_calibrate; "
        "assert 'mujoco' not in sys.modules, 'mujoco imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_hull_drops_are_told_apart(data: dict[str, Path]) -> None:
    """Bags whose drops rested on a non-convex object's convex hull (voa collect before issue
    21's fix, or --collision hull) are recognised, so voa calibrate can warn about them."""
    from voa_core.calibration import hull_drops

    model = load_artifact(data["art"])
    assert not model.mesh.is_convex
    grid = {"backend": "mujoco", "drops": 0}
    assert not hull_drops(grid, model)
    assert hull_drops({**grid, "drops": 5}, model)  # written before drop_collision existed
    assert hull_drops({**grid, "drops": 5, "drop_collision": "hull"}, model)
    assert not hull_drops({**grid, "drops": 5, "drop_collision": "coacd"}, model)
    assert not hull_drops({"backend": "predicted", "drops": 5}, model)
