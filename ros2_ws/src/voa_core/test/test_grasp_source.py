"""The artifact's grasp-score source (#21 item 3): MuJoCo counts stored next to the spec's
analytic scores, the active matrix the loader gives, switching, and validation on load."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from voa_core.artifact import (  # _sha: the loader's own hash of an array
    ArtifactError,
    _sha,
    array_hashes,
    grasp_scores_hash,
    load_artifact,
    save_artifact,
    select_grasp_scores,
)
from voa_core.grasp_source import (
    PRIOR_MEAN_CLIP,
    MujocoScores,
    brier_score,
    calibration_table,
    fit_prior_map,
    fit_prior_strength,
    smoothed_scores,
)


def _counts(shape: tuple[int, int], seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = rng.integers(0, 6, size=shape)
    s = rng.binomial(n, 0.4)
    return s.astype(np.int64), n.astype(np.int64)


def _with_mujoco(art: Path, strength: float = 2.0) -> MujocoScores:
    m = load_artifact(art, mmap=False)
    s, n = _counts(m.grasp_scores.shape)
    ms = MujocoScores(
        successes=s,
        trials=n,
        prior=np.asarray(m.grasp_scores),
        prior_strength=strength,
        params={"protocol": "actor", "trials": 5, "noise": 0.0},
        provenance={"command": "test"},
    )
    save_artifact(
        art, replace(m, grasp_scores=ms.scores(), grasp_score_source="mujoco", mujoco_scores=ms)
    )
    return ms


def test_smoothed_scores_is_the_beta_posterior_mean() -> None:
    s = np.array([[0, 3, 0]])
    n = np.array([[1, 4, 0]])
    a = np.array([[0.5, 0.0, 0.3]])
    assert smoothed_scores(s, n, a, 0.0).tolist() == [[0.0, 0.75, 0.3]]  # n = K = 0: the prior
    got = smoothed_scores(s, n, a, 2.0)
    assert got == pytest.approx(np.array([[1.0 / 3.0, 0.5, 0.3]]))


@pytest.mark.parametrize(
    "kw",
    [
        {"successes": [[2]], "trials": [[1]]},  # more successes than attempts
        {"successes": [[-1]], "trials": [[1]]},
        {"successes": [[0.5]], "trials": [[1]]},  # not integers
        {"prior": [[1.5]]},
        {"prior_strength": -1.0},
        {"prior_strength": float("nan")},
        {"successes": [[0, 0]], "trials": [[1, 1]]},  # shapes differ
    ],
)
def test_mujoco_scores_rejects_bad_counts(kw: dict) -> None:
    base = {"successes": [[0]], "trials": [[1]], "prior": [[0.5]], "prior_strength": 0.0}
    base.update(kw)
    with pytest.raises(ValueError):
        MujocoScores(
            successes=np.asarray(base["successes"]),
            trials=np.asarray(base["trials"]),
            prior=np.asarray(base["prior"]),
            prior_strength=base["prior_strength"],
        )


def test_round_trip_and_the_loader_gives_the_source_the_artifact_states(art: Path) -> None:
    analytic = np.asarray(load_artifact(art).grasp_scores).copy()
    assert load_artifact(art).grasp_score_source == "analytic"
    assert load_artifact(art).mujoco_scores is None
    ms = _with_mujoco(art)
    m = load_artifact(art)
    assert m.grasp_score_source == "mujoco"
    assert m.mujoco_scores is not None
    np.testing.assert_array_equal(m.mujoco_scores.successes, ms.successes)
    np.testing.assert_array_equal(m.mujoco_scores.trials, ms.trials)
    assert m.mujoco_scores.prior_strength == 2.0
    assert m.mujoco_scores.params["protocol"] == "actor"
    want = (ms.successes + 2.0 * analytic) / (ms.trials + 2.0)
    np.testing.assert_allclose(m.grasp_scores, want, rtol=0, atol=1e-12)
    assert not np.allclose(m.grasp_scores, analytic)
    # switch to the analytic scores and back, in place, without the trials
    select_grasp_scores(art, "analytic")
    a = load_artifact(art)
    assert a.grasp_score_source == "analytic"
    np.testing.assert_array_equal(a.grasp_scores, analytic)
    assert a.mujoco_scores is not None  # the counts stay
    select_grasp_scores(art, "mujoco")
    np.testing.assert_allclose(load_artifact(art).grasp_scores, want, rtol=0, atol=1e-12)


def test_select_mujoco_without_counts_is_an_error(art: Path) -> None:
    with pytest.raises(ArtifactError, match="holds no mujoco scores"):
        select_grasp_scores(art, "mujoco")
    with pytest.raises(ValueError, match="source must be one of"):
        select_grasp_scores(art, "table")


def _rehash(art: Path, name: str, value: np.ndarray) -> None:
    """Replace one array and its sha256 (so only the grasp-score check can notice)."""
    with np.load(art / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays[name] = value
    np.savez(art / "arrays.npz", **arrays)
    meta = yaml.safe_load((art / "model.yaml").read_text())
    meta["hashes"]["arrays"][name] = _sha(value)
    (art / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def test_active_matrix_that_is_not_the_counts_is_rejected(art: Path) -> None:
    _with_mujoco(art)
    g = np.asarray(load_artifact(art).grasp_scores).copy()
    g[0, 0] = 1.0 - g[0, 0] if g[0, 0] != 0.5 else 0.9
    _rehash(art, "grasp_scores", g)
    with pytest.raises(ArtifactError, match="grasp_scores") as exc:
        load_artifact(art)
    assert exc.value.field == "grasp_scores"


def test_counts_that_are_impossible_are_rejected(art: Path) -> None:
    ms = _with_mujoco(art)
    s = ms.trials + 1
    _rehash(art, "grasp_score_successes", s)
    with pytest.raises(ArtifactError, match="successes <= trials"):
        load_artifact(art)


def _edit_section(art: Path, edit) -> None:
    meta = yaml.safe_load((art / "model.yaml").read_text())
    edit(meta["grasp_scores"])
    (art / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def _reseal(sec: dict) -> None:
    sec["sha256"] = grasp_scores_hash({"source": sec["source"], "mujoco": sec["mujoco"]})


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda s: s["mujoco"].update(prior_strength=0.5), "grasp_scores.sha256"),
        (lambda s: s.update(version=2), "grasp_scores.version"),
        (lambda s: (s.update(source="table"), _reseal(s)), "grasp_scores.source"),
        # a resealed strength edit: the hash matches, the matrix no longer follows
        (lambda s: (s["mujoco"].update(prior_strength=0.5), _reseal(s)), "grasp_scores"),
        (lambda s: (s["mujoco"].update(prior_strength="x"), _reseal(s)), "grasp_score_successes"),
        (lambda s: (s["mujoco"].pop("params"), _reseal(s)), "grasp_scores.mujoco.params"),
    ],
)
def test_edited_section_is_rejected(art: Path, edit, field: str) -> None:
    _with_mujoco(art)
    _edit_section(art, edit)
    with pytest.raises(ArtifactError) as exc:
        load_artifact(art)
    assert exc.value.field == field


def test_missing_counts_array_is_rejected(art: Path) -> None:
    _with_mujoco(art)
    with np.load(art / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files if k != "grasp_scores_analytic"}
    np.savez(art / "arrays.npz", **arrays)
    meta = yaml.safe_load((art / "model.yaml").read_text())
    del meta["hashes"]["arrays"]["grasp_scores_analytic"]
    (art / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    with pytest.raises(ArtifactError) as exc:
        load_artifact(art)
    assert exc.value.field == "grasp_scores_analytic"


def test_counts_are_hashed_like_every_array(art: Path) -> None:
    _with_mujoco(art)
    m = load_artifact(art, mmap=False)
    assert {"grasp_score_successes", "grasp_score_trials", "grasp_scores_analytic"} <= set(
        array_hashes(m)
    )


def test_brier_and_calibration_table() -> None:
    f = np.array([0.0, 0.0, 1.0, 0.6, 0.6])
    y = np.array([0, 1, 1, 1, 0])
    b, ref = brier_score(f, y)
    assert b == pytest.approx((0 + 1 + 0 + 0.16 + 0.36) / 5)
    assert ref == pytest.approx(0.24)  # constant 0.6
    rows = calibration_table(f, y, [0.0, 0.5, 1.0])
    assert [r["n"] for r in rows] == [2, 3]
    assert rows[0]["rate"] == pytest.approx(0.5)
    assert rows[1]["mean_forecast"] == pytest.approx(2.2 / 3)
    assert np.isnan(brier_score([], [])[0])


def _beta_binomial_counts(
    strength: float, attempts: int, shape: tuple[int, int], seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Counts whose per-pair rates are Beta(K a, K (1 - a)) around analytic-like scores a."""
    rng = np.random.default_rng(seed)
    a = rng.choice([0.05, 0.2, 0.5, 0.8, 0.95], size=shape)
    rate = rng.beta(strength * a, strength * (1 - a))
    n = np.full(shape, attempts, dtype=np.int64)
    return rng.binomial(n, rate).astype(np.int64), n, a


@pytest.mark.parametrize("strength", [0.7, 3.0, 12.0])
def test_the_prior_strength_fit_recovers_a_known_strength(strength: float) -> None:
    s, n, a = _beta_binomial_counts(strength, 6, (80, 60), seed=int(strength * 10))
    fit = fit_prior_strength(s, n, a)
    assert not fit.at_bound
    assert fit.informative_pairs == s.size
    assert abs(np.log(fit.strength / strength)) < np.log(1.3), fit.strength
    # it is the maximum: both neighbours of the fitted K score lower
    for k in (fit.strength * 0.8, fit.strength * 1.25):
        other = fit_prior_strength(s, n, a, bounds=(k * 0.9999, k * 1.0001))
        assert other.log_likelihood < fit.log_likelihood


def test_the_prior_strength_fit_is_the_beta_binomial_likelihood() -> None:
    from scipy.special import gammaln
    from scipy.stats import betabinom

    s, n, a = _beta_binomial_counts(2.0, 4, (20, 10), seed=5)
    n[0, :3] = [0, 1, 1]  # pairs without information about K are left out
    s[0, :3] = [0, 1, 0]
    fit = fit_prior_strength(s, n, a)
    k = fit.strength
    keep = n >= 2
    ac = np.clip(a[keep], PRIOR_MEAN_CLIP, 1 - PRIOR_MEAN_CLIP)
    pmf = betabinom.logpmf(s[keep], n[keep], k * ac, k * (1 - ac))
    log_choose = gammaln(n[keep] + 1) - gammaln(s[keep] + 1) - gammaln(n[keep] - s[keep] + 1)
    assert fit.log_likelihood == pytest.approx(float(np.sum(pmf - log_choose)), rel=1e-9)
    assert fit.informative_pairs == int(keep.sum())


def test_counts_at_the_prior_mean_push_the_strength_to_its_upper_bound() -> None:
    # every pair succeeds at exactly its analytic rate: the prior explains everything
    a = np.tile(np.array([0.25, 0.5, 0.75]), (200, 1))
    n = np.full(a.shape, 4000, dtype=np.int64)
    s = np.round(a * n).astype(np.int64)
    fit = fit_prior_strength(s, n, a, bounds=(0.01, 100.0))
    assert fit.at_bound and fit.strength == pytest.approx(100.0)
    # deterministic pairs (all or nothing) against a middling prior: the counts explain it
    s2 = np.where(np.arange(a.size).reshape(a.shape) % 2 == 0, n, 0)
    fit2 = fit_prior_strength(s2, n, np.full(a.shape, 0.5), bounds=(0.01, 100.0))
    assert fit2.at_bound and fit2.strength == pytest.approx(0.01)


def test_one_attempt_per_pair_cannot_fit_the_prior_strength() -> None:
    s, n, a = _beta_binomial_counts(2.0, 1, (10, 10), seed=1)
    with pytest.raises(ValueError, match="two attempts"):
        fit_prior_strength(s, n, a)
    with pytest.raises(ValueError, match="differ"):
        fit_prior_strength(s, n, a[:, :5])
    with pytest.raises(ValueError, match="bounds"):
        fit_prior_strength(s, n + 1, a, bounds=(0.0, 10.0))


def test_the_prior_map_is_the_isotonic_fit_of_the_pooled_rates() -> None:
    a = np.array([[0.0, 0.0, 0.25, 0.5, 0.5, 1.0, 0.75]])
    n = np.array([[4, 2, 2, 3, 1, 5, 0]])  # the 0.75 pair was never attempted: not a level
    s = np.array([[1, 1, 2, 1, 0, 5, 0]])
    levels, means = fit_prior_map(s, n, a)
    assert levels == (0.0, 0.25, 0.5, 1.0)
    # pooled rates 2/6, 2/2, 1/4, 5/5: 1.0 at 0.25 above 0.25 at 0.5 violates the order, so
    # the two pool to (2 + 1) / (2 + 4) = 0.5
    assert means == pytest.approx((1 / 3, 0.5, 0.5, 1.0))
    with pytest.raises(ValueError, match="attempted"):
        fit_prior_map(s, np.zeros_like(n), a)


def test_scores_with_a_prior_map_shrink_towards_the_calibrated_mean() -> None:
    a = np.array([[0.0, 0.5, 0.75, 1.0]])
    ms = MujocoScores(
        successes=np.array([[1, 0, 2, 0]]),
        trials=np.array([[2, 0, 2, 1]]),
        prior=a,
        prior_strength=2.0,
        prior_map=((0.0, 0.5, 1.0), (0.1, 0.6, 0.9)),
    )
    mean = np.array([[0.1, 0.6, 0.75, 0.9]])  # 0.75 interpolated between 0.6 and 0.9
    np.testing.assert_allclose(ms.prior_mean(), mean)
    np.testing.assert_allclose(ms.scores(), (ms.successes + 2 * mean) / (ms.trials + 2))
    np.testing.assert_array_equal(ms.for_source("analytic"), a)  # the analytic source is a
    for bad in (((0.5, 0.0), (0.1, 0.2)), ((0.0, 1.0), (0.5, 0.2)), ((0.0,), (0.1, 0.2))):
        with pytest.raises(ValueError, match="prior_map"):
            MujocoScores(successes=[[0]], trials=[[1]], prior=[[0.5]], prior_map=bad)


def test_a_calibrated_prior_round_trips_and_an_edited_map_is_rejected(art: Path) -> None:
    m = load_artifact(art, mmap=False)
    s, n = _counts(m.grasp_scores.shape)
    analytic = np.asarray(m.grasp_scores)
    ms = MujocoScores(
        successes=s,
        trials=n,
        prior=analytic,
        prior_strength=1.5,
        prior_map=fit_prior_map(s, n, analytic),
    )
    save_artifact(
        art, replace(m, grasp_scores=ms.scores(), grasp_score_source="mujoco", mujoco_scores=ms)
    )
    back = load_artifact(art).mujoco_scores
    assert back is not None and back.prior_map == ms.prior_map
    np.testing.assert_allclose(load_artifact(art).grasp_scores, ms.scores(), atol=1e-12)
    assert (
        yaml.safe_load((art / "model.yaml").read_text())["grasp_scores"]["mujoco"]["prior"]
        == "calibrated"
    )

    def lower_first_mean(sec: dict) -> None:
        sec["mujoco"]["prior_map"]["mean"][0] = 0.0
        _reseal(sec)

    _edit_section(art, lower_first_mean)
    with pytest.raises(ArtifactError) as exc:
        load_artifact(art)
    assert exc.value.field == "grasp_scores"  # the matrix no longer follows the map
    _edit_section(art, lambda sec: (sec["mujoco"].pop("prior_map"), _reseal(sec)))
    with pytest.raises(ArtifactError) as exc:
        load_artifact(art)
    assert exc.value.field == "grasp_scores.mujoco.prior_map"
