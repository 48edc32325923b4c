"""Closed-loop trials (``voa_trials.closed_loop``, ``voa trial``): statistics, seeding,
determinism over worker counts and schedulers, the oracle's bound, and a small run on the mug."""

from __future__ import annotations

import json
import math
from dataclasses import replace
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


@pytest.mark.parametrize("k,n", [(0, 10), (5, 10), (10, 10), (7, 20), (1, 200), (137, 200)])
def test_wilson_interval_matches_scipy(k: int, n: int) -> None:
    """An independent implementation as the reference: scipy's binomtest Wilson interval."""
    from scipy.stats import binomtest

    want = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(want.low, abs=1e-12)
    assert hi == pytest.approx(want.high, abs=1e-12)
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
    # By hand: differences (1, 0, 0, 1, -1), mean 0.2, sample variance 2.8 / 4 = 0.7, standard
    # error sqrt(0.7 / 5) = 0.374166, half width 1.959964 * 0.374166 = 0.733351.
    assert d.mean == pytest.approx(0.2)
    assert (d.low, d.high) == (
        pytest.approx(-0.533351, abs=1e-6),
        pytest.approx(0.933351, abs=1e-6),
    )
    from scipy.stats import norm

    want = norm.interval(0.95, loc=0.2, scale=math.sqrt(0.7 / 5))
    assert (d.low, d.high) == (pytest.approx(want[0], abs=1e-9), pytest.approx(want[1], abs=1e-9))
    assert (d.a_only, d.b_only) == (2, 1)
    assert d.score_mean == pytest.approx(0.5) and d.score_low == pytest.approx(0.5)
    s = {x.policy: x for x in summarise(res)}
    assert s["voa"].successes == 3 and s["voa"].n == 5
    assert s["voa"].mean_realised_gain == pytest.approx(0.5)
    assert s["voa"].mean_physical_gain == pytest.approx(0.2)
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
    with pytest.raises(ValueError, match="helper_noise_std"):
        TrialSettings(artifact="x", helper_noise_std=-0.01)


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


def test_true_pose_weight_is_the_actors_final_belief_there(
    mug_settings: TrialSettings, mug_results: list[EpisodeResult]
) -> None:
    """Replayed: the actor's belief at the nearest set pose after the policy's readings; the
    prior's weight there without a reading; the summary's median over the episodes."""
    from voa_trials.closed_loop import EpisodeRunner, _Episode

    runner = EpisodeRunner(mug_settings)
    try:
        for r in mug_results[:2]:
            tp = runner.drop(r.episode_seed).pose
            ep = _Episode(runner, r.episode, tp.as_array(), r.nearest_pose)
            for p in ("no_help", "voa", "random"):
                o = r.outcomes[p]
                ep.actor_after(o.configs)
                assert o.true_pose_weight == pytest.approx(runner.actor.belief[r.nearest_pose])
            assert r.outcomes["no_help"].true_pose_weight == pytest.approx(
                runner.prior[r.nearest_pose]
            )
    finally:
        runner.close()
    s = {x.policy: x for x in summarise(mug_results)}
    want = float(np.median([r.outcomes["voa"].true_pose_weight for r in mug_results]))
    assert s["voa"].median_true_pose_weight == pytest.approx(want)


def test_full_information_takes_the_true_poses_best_grasp(
    mug_settings: TrialSettings, mug_results: list[EpisodeResult]
) -> None:
    """The bound's grasp is argmax_g Gamma[t, g] (lowest index on ties) at the nearest set pose,
    so its model score is at least every other policy's in the same episode."""
    from voa_core.artifact import load_artifact

    gamma = np.asarray(load_artifact(mug_settings.artifact).grasp_scores, dtype=np.float64)
    for r in mug_results:
        full = r.outcomes["full_information"]
        row = gamma[r.nearest_pose]
        assert full.grasp == int(np.flatnonzero(row == row.max())[0])
        assert full.configs == () and full.model_score == pytest.approx(row.max())
        for p, o in r.outcomes.items():
            assert full.model_score >= o.model_score - 1e-12, (r.episode, p)


@pytest.fixture(scope="module")
def replayed_grasps(
    mug_settings: TrialSettings, mug_results: list[EpisodeResult]
) -> list[dict[str, int]]:
    """Per episode, every policy's grasp recomputed by a fresh runner: the same drop, the
    readings of the configurations that policy observed (episode i's j-th reading from x is
    seeded by (i, x, j) alone), the actor's update from its prior. No physics."""
    from voa_trials.closed_loop import EpisodeRunner, _Episode

    runner = EpisodeRunner(mug_settings)
    out = []
    for r in mug_results:
        tp = runner.drop(r.episode_seed).pose
        ep = _Episode(runner, r.episode, tp.as_array(), r.nearest_pose)
        out.append({p: ep.actor_after(o.configs).grasp for p, o in r.outcomes.items()})
    runner.close()
    return out


def test_policies_share_drops_readings_and_grasp_outcomes(
    mug_results: list[EpisodeResult],
    mug_settings: TrialSettings,
    replayed_grasps: list[dict[str, int]],
) -> None:
    for r, replay in zip(mug_results, replayed_grasps, strict=True):
        assert set(r.outcomes) == set(POLICIES)
        assert r.episode_seed == episode_seed(mug_settings.seed, r.episode)
        attempts = {g: (ok, s) for g, ok, s in r.attempts}
        for p, o in r.outcomes.items():
            # every policy's grasp was attempted once in this episode, with that outcome
            assert attempts[o.grasp][0] == o.success
            assert attempts[o.grasp][1] == pytest.approx(o.model_score, nan_ok=True)
            if p == "full_information":  # no actor choice: the true pose's best grasp
                continue
            # and it is the actor's choice after the readings of what it observed, whichever
            # policy observed them: the same configuration gives the same reading and grasp
            assert o.grasp == replay[p], (r.episode, p)
        assert r.outcomes["no_help"].grasp == r.no_help_grasp
        assert r.no_help_success == r.outcomes["no_help"].success
    # Not vacuous: in some episode two policies observed the same configurations.
    assert any(
        len({o.configs for o in r.outcomes.values() if o.configs})
        < sum(bool(o.configs) for o in r.outcomes.values())
        for r in mug_results
    )


def test_sequential_starts_with_the_voa_choice_and_keeps_the_budget(
    mug_results: list[EpisodeResult],
    mug_settings: TrialSettings,
    replayed_grasps: list[dict[str, int]],
) -> None:
    for r, replay in zip(mug_results, replayed_grasps, strict=True):
        seq, voa = r.outcomes["sequential"], r.outcomes["voa"]
        assert 1 <= len(seq.configs) <= mug_settings.budget  # the VOA on the prior is > 0
        assert seq.configs[:1] == voa.configs
        # Its grasp is the actor's after all of its readings (after one: voa's grasp, since
        # the first configuration and its reading are voa's).
        assert seq.grasp == replay["sequential"]


def test_helper_model_differs_when_its_sensor_model_does(mug_artifact: Path) -> None:
    """tau1 (the artifact's 8 mm margin) and 5 mm reading noise in the simulator. A helper
    whose own model assumes 10 mm noise expects every reading to miss the margin of every pose
    (no update, VOA 0) and declines, where the shared-model VOA (noise-free prediction) is
    positive and the voa policy senses. With a noise-free helper model the two policies are
    the same decision (same VOA, same tie rule)."""
    base = TrialSettings(
        artifact=str(mug_artifact),
        update_function="lidar_equivalence",
        noise_std=0.005,
        seed=5,
        policies=("voa", "helper_model"),
        helper_samples=16,
    )
    pessimist = run_episodes(replace(base, helper_noise_std=0.01), 2)
    exact = run_episodes(replace(base, helper_noise_std=0.0), 2)
    for r, e in zip(pessimist, exact, strict=True):
        voa, own = r.outcomes["voa"], r.outcomes["helper_model"]
        assert len(voa.configs) == 1 and voa.predicted_voa > 0.0
        assert own.configs == () and own.predicted_voa == 0.0
        assert e.outcomes["helper_model"].configs == e.outcomes["voa"].configs == voa.configs
        assert e.outcomes["helper_model"].predicted_voa == pytest.approx(
            e.outcomes["voa"].predicted_voa, abs=1e-12
        )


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
    att = [(float(a[2]), float(a[1])) for e in run["episodes"] for a in e["attempts"]]
    brier = float(np.mean([(g - ok) ** 2 for g, ok in att]))
    assert run["brier"]["n"] == len(att) and run["brier"]["brier"] == pytest.approx(brier)
    assert "Brier score of the grasp scores against MuJoCo" in md
    png = out / "plots" / "trial_success.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main([str(mug_artifact), "--episodes", "0", "--out", str(out), "--quiet"]) == 1
