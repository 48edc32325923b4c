"""Closed-loop trials (``voa_trials.closed_loop``, ``voa trial``): statistics, seeding,
determinism over worker counts and schedulers, the oracle's bound, and a small run on the mug."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from voa_trials.closed_loop import (
    POLICIES,
    EpisodeResult,
    PolicyOutcome,
    TrialSettings,
    episode_seed,
    paired_difference,
    run_episodes,
    summarise,
    wilson_interval,
)

#: MuJoCo episodes of every policy on a machine shared with other jobs: well above the 300 s
#: default (the module takes ~1 min alone on two cores).
pytestmark = pytest.mark.timeout(900)

#: Policies that observe at most once: the oracle's options cover theirs.
ONE_OBSERVATION = ("no_help", "voa", "random", "helper_model")


def _wilson_literal(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson (1927): (p + z^2/2n -+ z sqrt(p q / n + z^2 / 4n^2)) / (1 + z^2 / n)."""
    p = k / n
    q = 1.0 - p
    a = p + z**2 / (2 * n)
    b = z * math.sqrt(p * q / n + z**2 / (4 * n**2))
    c = 1 + z**2 / n
    return (a - b) / c, (a + b) / c


@pytest.mark.parametrize("k,n", [(0, 10), (5, 10), (10, 10), (7, 20), (1, 200), (137, 200)])
def test_wilson_interval_matches_the_formula(k: int, n: int) -> None:
    lo, hi = wilson_interval(k, n)
    want_lo, want_hi = _wilson_literal(k, n)
    assert lo == pytest.approx(max(0.0, want_lo), abs=1e-12)
    assert hi == pytest.approx(min(1.0, want_hi), abs=1e-12)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_interval_known_values_and_edges() -> None:
    # textbook values (Newcombe 1998, table I style): 0/10 and 5/10
    assert wilson_interval(0, 10) == (0.0, pytest.approx(0.2775, abs=1e-4))
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    assert wilson_interval(10, 10)[1] == 1.0
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def _result(i: int, success: dict[str, bool], score: dict[str, float]) -> EpisodeResult:
    outs = {
        p: PolicyOutcome(p, (), 0, ok, "", score[p], 0.5, 0.0, 0.001) for p, ok in success.items()
    }
    return EpisodeResult(
        i, 0, (0.0, 0.0, 0.0, 0.0), 0, True, 0, score["no_help"], success["no_help"], outs, (), 0
    )


def test_paired_difference_and_summary_on_handmade_episodes() -> None:
    pairs = [(True, False), (True, True), (False, False), (True, False), (False, True)]
    res = [
        _result(i, {"no_help": b, "voa": a}, {"no_help": 0.25, "voa": 0.75})
        for i, (a, b) in enumerate(pairs)
    ]
    d = paired_difference(res, "voa", "no_help")
    diffs = np.array([float(a) - float(b) for a, b in pairs])
    assert d.mean == pytest.approx(diffs.mean())
    half = 1.959963984540054 * diffs.std(ddof=1) / math.sqrt(len(diffs))
    assert (d.low, d.high) == (pytest.approx(d.mean - half), pytest.approx(d.mean + half))
    assert (d.a_only, d.b_only) == (2, 1)
    assert d.score_mean == pytest.approx(0.5) and d.score_low == pytest.approx(0.5)
    s = {x.policy: x for x in summarise(res)}
    assert s["voa"].successes == 3 and s["voa"].n == 5
    assert s["voa"].mean_realised_gain == pytest.approx(0.5)
    assert s["voa"].mean_physical_gain == pytest.approx(diffs.mean())
    assert s["no_help"].mean_physical_gain == 0.0


def test_episode_seed_depends_on_seed_and_index_only() -> None:
    seeds = [episode_seed(0, i) for i in range(50)]
    assert len(set(seeds)) == 50
    assert seeds == [episode_seed(0, i) for i in range(50)]
    assert episode_seed(1, 0) != episode_seed(0, 0)
    assert all(0 <= s < 2**32 for s in seeds)  # a valid voa_interfaces/Episode.seed (uint32)


def test_settings_are_checked() -> None:
    with pytest.raises(ValueError):
        TrialSettings(artifact="x", policies=("voa", "best"))
    with pytest.raises(ValueError):
        TrialSettings(artifact="x", noise_std=-1.0)
    with pytest.raises(ValueError):
        TrialSettings(artifact="x", budget=0)
    with pytest.raises(ValueError):
        TrialSettings(artifact="x", drop_mode="thrown")


# ------------------------------------------------------------------------------ the mug
@pytest.fixture(scope="module")
def mug_settings(mug_artifact: Path) -> TrialSettings:
    return TrialSettings(
        artifact=str(mug_artifact), noise_std=0.005, seed=3, budget=2, helper_samples=8
    )


@pytest.fixture(scope="module")
def mug_results(mug_settings: TrialSettings) -> list[EpisodeResult]:
    return run_episodes(mug_settings, 4, workers=1, chunk_size=2)


def test_results_are_identical_for_one_and_two_workers(
    mug_settings: TrialSettings, mug_results: list[EpisodeResult]
) -> None:
    two = run_episodes(mug_settings, [3, 0, 1], workers=2, chunk_size=1)
    assert [r.episode for r in two] == [0, 1, 3]
    by_index = {r.episode: r for r in mug_results}
    for r in two:
        assert r.comparable() == by_index[r.episode].comparable()


def test_dask_cluster_gives_the_same_episodes(
    mug_settings: TrialSettings, mug_results: list[EpisodeResult]
) -> None:
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, processes=False, threads_per_worker=2, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        got = run_episodes(mug_settings, [0, 3], scheduler=client, chunk_size=1)
        by_address = run_episodes(mug_settings, [2], scheduler=cluster.scheduler_address)
    by_index = {r.episode: r for r in mug_results}
    for r in got + by_address:
        assert r.comparable() == by_index[r.episode].comparable()


def test_oracle_bounds_every_one_observation_policy(mug_results: list[EpisodeResult]) -> None:
    for r in mug_results:
        oracle = r.outcomes["oracle"]
        assert len(oracle.configs) <= 1
        for p in ONE_OBSERVATION:
            assert oracle.success >= r.outcomes[p].success, (r.episode, p)


def test_oracle_is_the_best_option_in_hindsight(
    mug_settings: TrialSettings, mug_results: list[EpisodeResult]
) -> None:
    """Exhaustively: execute the grasp of every option (no observation, each configuration)."""
    from voa_trials.closed_loop import EpisodeRunner, _Episode

    runner = EpisodeRunner(mug_settings)
    for r in mug_results[:2]:
        tp = runner.drop(r.episode_seed).pose
        ep = _Episode(runner, r.episode, tp.as_array(), r.nearest_pose)
        options = [()] + [(x,) for x in range(runner.n_configs)]
        grasps = [ep.actor_after(c).grasp for c in options]
        succeeded = [ep.execute(g)[0] for g in grasps]
        oracle = r.outcomes["oracle"]
        assert oracle.success == any(succeeded)
        assert oracle.grasp == grasps[options.index(oracle.configs)]
    runner.close()


def test_policies_share_drops_readings_and_grasp_outcomes(
    mug_results: list[EpisodeResult], mug_settings: TrialSettings
) -> None:
    for r in mug_results:
        assert set(r.outcomes) == set(POLICIES)
        assert r.episode_seed == episode_seed(mug_settings.seed, r.episode)
        attempts = {g: (ok, s) for g, ok, s in r.attempts}
        for o in r.outcomes.values():
            # every policy's grasp was attempted once in this episode, with that outcome
            assert attempts[o.grasp][0] == o.success
            assert attempts[o.grasp][1] == pytest.approx(o.model_score, nan_ok=True)
        # the same configuration observed gives the same reading, hence the same grasp
        voa, rnd = r.outcomes["voa"], r.outcomes["random"]
        if voa.configs == rnd.configs:
            assert voa.grasp == rnd.grasp
        assert r.outcomes["no_help"].grasp == r.no_help_grasp
        assert r.no_help_success == r.outcomes["no_help"].success


def test_sequential_starts_with_the_voa_choice_and_keeps_the_budget(
    mug_results: list[EpisodeResult], mug_settings: TrialSettings
) -> None:
    for r in mug_results:
        seq, voa = r.outcomes["sequential"], r.outcomes["voa"]
        assert len(seq.configs) <= mug_settings.budget
        assert seq.configs[:1] == voa.configs
        if len(seq.configs) == 1:  # it stopped after one: the same actor choice as voa
            assert seq.grasp == voa.grasp


def test_cli_writes_markdown_json_and_plot(mug_artifact: Path, tmp_path: Path) -> None:
    from voa_trials.cli_trial import main

    out = tmp_path / "trial"
    code = main(
        [str(mug_artifact), "--episodes", "2", "--out", str(out), "--seed", "3", "--quiet"]
        + ["--policies", "no_help,voa,random,oracle"]
    )
    assert code == 0
    md = (out / "trial.md").read_text()
    assert "| VOA choice |" in md and "95 % Wilson" in md and "oracle - voa" in md
    doc = json.loads((out / "trial.json").read_text())
    run = doc["runs"][0]
    assert run["object_id"] == "mug" and len(run["episodes"]) == 2
    assert [s["policy"] for s in run["summary"]] == ["no_help", "voa", "random", "oracle"]
    png = out / "plots" / "trial_success.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main([str(mug_artifact), "--episodes", "0", "--out", str(out), "--quiet"]) == 1
