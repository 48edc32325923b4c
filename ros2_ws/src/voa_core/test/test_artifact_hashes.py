"""The sha256 of every array that model.yaml stores is checked on load: a changed value in
arrays.npz or in a similarity matrix is an ArtifactError naming the array, not a model that
quietly grasps with other scores."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from voa_core.artifact import ArtifactError, load_artifact


def _rewrite_arrays(d: Path, change) -> None:
    with np.load(d / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    np.savez(d / "arrays.npz", **arrays)


def _meta(d: Path) -> dict[str, Any]:
    return yaml.safe_load((d / "model.yaml").read_text())


def _error(d: Path) -> ArtifactError:
    with pytest.raises(ArtifactError) as info:
        load_artifact(d)
    return info.value


def test_the_good_artifact_passes_its_hashes(good: Path) -> None:
    assert load_artifact(good).n_poses == 5
    assert load_artifact(good, mmap=False).n_poses == 5


def test_a_changed_grasp_score_names_the_array(art: Path) -> None:
    def change(a: dict) -> None:
        old = float(a["grasp_scores"][0, 0])
        a["grasp_scores"][0, 0] = 0.25 if old != 0.25 else 0.75  # a valid score, another one

    _rewrite_arrays(art, change)
    err = _error(art)
    assert err.path == art / "arrays.npz" and err.field == "grasp_scores"
    assert "does not match its sha256" in str(err)


def test_a_changed_similarity_matrix_names_it(art: Path) -> None:
    f = sorted((art / "similarity").glob("*.npy"))[0]
    s = np.load(f)
    s[0, 0, 1] += 0.25
    np.save(f, s)
    err = _error(art)
    assert err.path == f and err.field == f"similarity/{f.stem}"


def test_an_array_without_a_stored_hash_and_a_hashed_array_gone(art: Path) -> None:
    meta = _meta(art)
    del meta["hashes"]["arrays"]["poi"]
    (art / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    err = _error(art)
    assert err.field == "poi" and "no sha256" in str(err)
    meta["hashes"]["arrays"]["poi"] = "0" * 64
    meta["hashes"]["arrays"]["grasp_score_trials"] = "0" * 64
    (art / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    err = _error(art)
    assert err.field == "hashes.arrays.grasp_score_trials" and "missing" in str(err)


def test_a_malformed_hashes_entry(art: Path) -> None:
    meta = _meta(art)
    meta["hashes"]["arrays"] = ["not", "a", "mapping"]
    (art / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    assert _error(art).field == "hashes.arrays"
