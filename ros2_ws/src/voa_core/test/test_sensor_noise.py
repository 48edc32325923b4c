"""Tests of voa_core.sensor_noise: the helper's stochastic sensor model (issue #15)."""

from __future__ import annotations

import numpy as np
import pytest

from voa_core import similarity as simlib
from voa_core.sensor_noise import StochasticSensorModel, sensor_of


def scan_batch(m: int = 4000) -> np.ndarray:
    """(m, 6) scans: returns at 0.5 m and 2.0 m, +inf, -inf, 0.0 (no echo) and 0.003 m."""
    row = np.array([0.5, 2.0, np.inf, -np.inf, 0.0, 0.003], dtype=np.float32)
    return np.repeat(row[None], m, axis=0)


def test_lidar_noise_statistics_and_beam_values() -> None:
    model = StochasticSensorModel(range_noise_std=0.01)
    out = model.perturb(scan_batch(), np.random.default_rng(0))
    assert out.dtype == np.float32 and out.shape == (4000, 6)
    for b, r in ((0, 0.5), (1, 2.0)):
        assert abs(float(out[:, b].mean()) - r) < 4 * 0.01 / np.sqrt(4000)
        assert float(out[:, b].std()) == pytest.approx(0.01, rel=0.05)
    assert np.all(out[:, 2] == np.inf) and np.all(out[:, 3] == -np.inf)
    assert np.all(out[:, 4] == 0.0)  # no echo stays no echo: noise never creates a return
    # 0.003 m with 0.01 m noise: draws <= 0 read as too close (-inf), never negative.
    near = out[:, 5]
    assert np.all((near > 0) | (near == -np.inf))
    assert 0.3 < float(np.mean(near == -np.inf)) < 0.46  # P(N(0.003, 0.01) <= 0) = 0.38
    assert not np.any(np.isnan(out))


@pytest.mark.parametrize("kind, value", [("not_measured", np.nan), ("no_return", np.inf)])
def test_lidar_dropout_frequency_and_value(kind: str, value: float) -> None:
    model = StochasticSensorModel(beam_dropout=0.2, dropout_as=kind)
    scans = scan_batch(5000)
    out = model.perturb(scans, np.random.default_rng(1))
    lost = np.isnan(out) if np.isnan(value) else (out == np.inf) & (scans != np.inf)
    frac = float(lost[:, [0, 1, 3, 4, 5]].mean())
    assert frac == pytest.approx(0.2, abs=4 * np.sqrt(0.2 * 0.8 / lost[:, :5].size))
    kept = ~(np.isnan(out) | (out != scans))
    assert np.all(out[kept] == scans[kept])  # no range noise: a kept beam is exact


def test_sample_shape_reproducibility_and_independence() -> None:
    model = StochasticSensorModel(range_noise_std=0.02, beam_dropout=0.1)
    pred = np.array([[0.4, 0.5, np.inf], [0.6, np.inf, 0.7]], dtype=np.float32)
    a = model.sample(pred, 5, np.random.default_rng(3))
    b = model.sample(pred, 5, np.random.default_rng(3))
    assert a.shape == (2, 5, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[0, 0], a[0, 1])  # draws differ from each other
    assert np.all(np.isnan(a[1, :, 1]) | (a[1, :, 1] == np.inf))


def test_depth_noise_and_pixel_dropout() -> None:
    img = np.zeros((3000, 4, 5), dtype=np.float32)
    img[:, 1:3, 1:4] = 0.8
    img[:, 0, 0] = np.nan  # invalid on input: stays invalid (0)
    model = StochasticSensorModel(depth_noise_std=0.005, pixel_dropout=0.1)
    out = model.perturb(img, np.random.default_rng(4))
    assert out.dtype == np.float32 and out.shape == img.shape
    assert np.all(out[:, 0, 0] == 0.0) and np.all(out[:, 3, :] == 0.0)
    obj = out[:, 1:3, 1:4]
    valid = obj > 0
    assert float(1 - valid.mean()) == pytest.approx(0.1, abs=0.01)
    assert float(obj[valid].std()) == pytest.approx(0.005, rel=0.05)
    assert abs(float(obj[valid].mean()) - 0.8) < 1e-3
    assert sensor_of(img) == "depth" and sensor_of(img[:, 0]) == "lidar"


def test_deterministic_model_returns_the_prediction() -> None:
    model = StochasticSensorModel()
    assert model.deterministic and model.deterministic_for("lidar")
    scans = scan_batch(3)
    np.testing.assert_array_equal(model.perturb(scans, np.random.default_rng(0)), scans)
    assert not StochasticSensorModel(depth_noise_std=0.01).deterministic_for("depth")
    assert StochasticSensorModel(depth_noise_std=0.01).deterministic_for("lidar")


def test_update_similarity_is_the_gaussian_of_the_noise_with_the_actor_beam_rules() -> None:
    actor = simlib.get("lidar_equivalence", margin=0.008, max_range=1.0, miss_penalty=0.3)
    upd = StochasticSensorModel(range_noise_std=0.02).update_similarity(actor)
    assert isinstance(upd, simlib.LidarGaussian)
    assert (upd.sigma, upd.max_range, upd.miss_penalty) == (0.02, 1.0, 0.3)
    assert StochasticSensorModel().update_similarity(actor) is actor
    iou = simlib.get("depth_iou")
    assert StochasticSensorModel(depth_noise_std=0.01).update_similarity(iou) is iou


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"range_noise_std": -0.1}, "range_noise_std"),
        ({"depth_noise_std": float("nan")}, "depth_noise_std"),
        ({"beam_dropout": 1.5}, "beam_dropout"),
        ({"pixel_dropout": -0.01}, "pixel_dropout"),
        ({"dropout_as": "zero"}, "dropout_as"),
    ],
)
def test_bad_parameters_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        StochasticSensorModel(**kwargs)


def test_bad_shapes_rejected() -> None:
    model = StochasticSensorModel(range_noise_std=0.01)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="lidar observations"):
        model.perturb(np.ones((2, 3, 4)), rng, "lidar")
    with pytest.raises(ValueError, match="depth observations"):
        model.perturb(np.ones((2, 3)), rng, "depth")
    with pytest.raises(ValueError, match="n must be"):
        model.sample(np.ones((2, 3)), 0, rng)
    with pytest.raises(ValueError, match="batch"):
        sensor_of(np.ones(3))
