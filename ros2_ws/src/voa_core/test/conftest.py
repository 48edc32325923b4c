"""Fixtures shared by voa_core's artifact tests: a tiny HOLDER lidar artifact, built once per
module, and a fresh copy of it per test (to corrupt)."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

from voa_core.artifact import build_model, save_artifact
from voa_core.spec import parse_spec

#: A tiny HOLDER lidar model (5 poses, 3 configurations).
TINY_SPEC: dict[str, Any] = {
    "object": {"builtin": "endstop_holder"},
    "drop_point": [0.5, 0.0],
    "gripper": {"name": "onrobot_2fg7_inward"},
    "pose_set": {"mode": "sampled", "n": 5, "seed": 3, "cov_xy": 1.0e-4},
    "grasps": {"mode": "generated", "n_poses": 2, "per_pose": 1},
    "grasp_scores": {"provider": "analytic", "params": {"sigma_xy": 0.01, "n_samples": 2}},
    "sensor": {"type": "lidar", "ring": {"distance": 0.3, "height": 0.012, "n": 3}},
}


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny artifact, saved once per module."""
    out = tmp_path_factory.mktemp("good") / "art"
    save_artifact(out, build_model(parse_spec(TINY_SPEC)))
    return out


@pytest.fixture
def art(good: Path, tmp_path: Path) -> Path:
    """A copy of the tiny artifact that the test may change."""
    d = tmp_path / "art"
    shutil.copytree(good, d)
    return d
