"""``update_function: auto`` picks the calibrated likelihood when the artifact holds one."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from voa_core.update_function import resolve_update_function


def _model(sensor: str, names: list[str]) -> SimpleNamespace:
    return SimpleNamespace(sensor_type=sensor, similarity={n: None for n in names})


@pytest.mark.parametrize(
    "sensor, names, want",
    [
        ("lidar", ["lidar_equivalence", "lidar_exp_norm", "lidar_gaussian"], "lidar_exp_norm"),
        ("lidar", ["lidar_exp_norm", "lidar_beam_model"], "lidar_beam_model"),
        ("depth", ["depth_iou", "depth_ssim_structure"], "depth_iou"),
        ("depth", ["depth_iou", "depth_pixel_model"], "depth_pixel_model"),
    ],
)
def test_auto_prefers_the_calibrated_likelihood(sensor: str, names: list[str], want: str) -> None:
    assert resolve_update_function(_model(sensor, names), "auto") == want


def test_explicit_names_and_the_first_stay_selectable() -> None:
    m = _model("lidar", ["lidar_gaussian", "lidar_exp_norm", "lidar_beam_model"])
    assert resolve_update_function(m, "lidar_gaussian") == "lidar_gaussian"
    assert resolve_update_function(m, "") == "lidar_beam_model"  # first by name
    with pytest.raises(ValueError, match="not in the artifact"):
        resolve_update_function(m, "depth_iou")
    with pytest.raises(ValueError, match="holds neither"):
        resolve_update_function(_model("lidar", ["lidar_gaussian"]), "auto")
