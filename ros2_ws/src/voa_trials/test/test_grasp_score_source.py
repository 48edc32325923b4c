"""MuJoCo grasp scores of the actor's protocol (#21 item 3): ``voa grasp-scores --protocol
actor`` attempts what ``voa trial`` attempts, and ``voa trial`` uses the scores the artifact
states (``grasp_scores.source``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from voa_core.artifact import build_model, load_artifact, save_artifact, select_grasp_scores
from voa_core.spec import parse_spec
from voa_sim_bridge.cli_grasp_scores import write_grasp_scores
from voa_sim_bridge.grasp_trials import run_trial
from voa_sim_bridge.trial_runs import execution_setup
from voa_trials.closed_loop import EpisodeRunner, TrialSettings

pytestmark = pytest.mark.timeout(600)

#: A tiny HOLDER lidar model (5 poses, 3 configurations, 2FG7: fast attempts).
TINY: dict[str, Any] = {
    "object": {"builtin": "endstop_holder"},
    "drop_point": [0.5, 0.0],
    "gripper": {"name": "onrobot_2fg7_inward"},
    "pose_set": {"mode": "sampled", "n": 5, "seed": 3, "cov_xy": 1.0e-4},
    "grasps": {"mode": "generated", "n_poses": 3, "per_pose": 2, "pre_grasp_margin": 0.01},
    "grasp_scores": {"provider": "analytic", "params": {"sigma_xy": 0.01, "n_samples": 2}},
    "sensor": {"type": "lidar", "ring": {"distance": 0.3, "height": 0.012, "n": 3}},
}


def test_actor_protocol_scores_are_the_closed_loops_attempts(tmp_path: Path) -> None:
    art = tmp_path / "art"
    save_artifact(art, build_model(parse_spec(TINY)))
    analytic = np.asarray(load_artifact(art).grasp_scores).copy()
    write_grasp_scores(art, trials=1, noise=0.0, protocol="actor", collision="hull")
    m = load_artifact(art)
    assert m.grasp_score_source == "mujoco"
    assert m.mujoco_scores is not None
    assert m.mujoco_scores.params["approach_distance"] == 0.10
    assert m.mujoco_scores.params["lift_height"] == 0.15
    runner = EpisodeRunner(
        TrialSettings(artifact=str(art), collision="hull", policies=("no_help",))
    )
    try:
        # voa trial's actor and helper use the matrix the artifact states
        np.testing.assert_array_equal(runner.gamma, m.grasp_scores)
        np.testing.assert_array_equal(runner.actor.grasp_scores, m.grasp_scores)
        # the scores' attempt is the closed loop's: same gripper, opening, approach, lift,
        # contact geometry and object (the ideal twin's object is the artifact's mesh)
        tm, prm = execution_setup(m, collision="hull")
        assert prm == runner.trial_params
        assert tm.token == runner.trial_model.token
        np.testing.assert_allclose(tm.widths, runner.trial_model.widths)
        # noise-free attempts are deterministic: the stored outcome is the closed loop's
        poses = m.pose_set.as_array()
        for p in range(m.n_poses):
            for g in range(m.n_grasps):
                out = run_trial(
                    runner.trial_model,
                    poses[p],
                    runner.trial_model.grasps[g],
                    float(runner.trial_model.widths[g]),
                    runner.trial_params,
                )
                assert out.success == bool(m.mujoco_scores.successes[p, g]), (p, g)
    finally:
        runner.close()
    assert m.mujoco_scores.successes.sum() > 0  # the tiny model has grasps that work
    select_grasp_scores(art, "analytic")
    back = EpisodeRunner(TrialSettings(artifact=str(art), collision="hull", policies=("no_help",)))
    try:
        np.testing.assert_array_equal(back.gamma, analytic)
    finally:
        back.close()


def test_trial_report_scores_both_sources_on_the_same_attempts() -> None:
    from types import SimpleNamespace

    from voa_core.grasp_source import MujocoScores
    from voa_trials.cli_trial import _brier_by_source
    from voa_trials.closed_loop import EpisodeResult

    ms = MujocoScores(
        successes=np.array([[1, 0], [0, 1]]),
        trials=np.array([[1, 1], [1, 1]]),
        prior=np.array([[0.5, 0.25], [1.0, 0.0]]),
    )
    # (nearest pose, attempts (grasp, success, score)); an attempt off the pose set is left out
    eps = [(0, [(0, True), (1, False)]), (1, [(1, True)]), (-1, [(0, True)])]
    results = [
        EpisodeResult(
            i, 0, (0.0,) * 4, t, True, 0, 0.0, False, {}, tuple((g, ok, 0.0) for g, ok in att), 0.0
        )
        for i, (t, att) in enumerate(eps)
    ]
    got = _brier_by_source(results, SimpleNamespace(mujoco_scores=ms))
    assert got["mujoco"]["brier"] == 0.0 and got["mujoco"]["n"] == 3
    assert got["analytic"]["brier"] == pytest.approx((0.25 + 0.0625 + 1.0) / 3)
    assert _brier_by_source(results, SimpleNamespace(mujoco_scores=None)) == {}


def test_grasp_scores_fit_the_prior_strength_from_repeated_noisy_attempts(tmp_path: Path) -> None:
    from voa_core.grasp_source import fit_prior_strength, smoothed_scores
    from voa_sim_bridge.cli_grasp_scores import _prior_strength

    art = tmp_path / "art"
    save_artifact(art, build_model(parse_spec(TINY)))
    analytic = np.asarray(load_artifact(art).grasp_scores).copy()
    with pytest.raises(ValueError, match="--trials 2"):
        write_grasp_scores(art, trials=1, noise=0.005, protocol="actor", prior_strength="fit")
    assert load_artifact(art).grasp_score_source == "analytic"  # nothing was written
    write_grasp_scores(
        art, trials=3, noise=0.005, protocol="actor", collision="hull", prior_strength="fit"
    )
    m = load_artifact(art)
    ms = m.mujoco_scores
    assert ms is not None and m.grasp_score_source == "mujoco"
    fit = fit_prior_strength(ms.successes, ms.trials, analytic)
    assert ms.prior_strength == pytest.approx(fit.strength)
    stored = ms.provenance["prior_strength_fit"]
    assert stored["strength"] == pytest.approx(fit.strength)
    assert stored["informative_pairs"] == m.n_poses * m.n_grasps
    np.testing.assert_allclose(
        m.grasp_scores, smoothed_scores(ms.successes, ms.trials, analytic, fit.strength)
    )
    assert _prior_strength("fit") == "fit" and _prior_strength("1.5") == 1.5
    import argparse

    for bad in ("-1", "nan", "two"):
        with pytest.raises(argparse.ArgumentTypeError):
            _prior_strength(bad)


def test_grasp_scores_with_a_calibrated_prior_mean(tmp_path: Path) -> None:
    from voa_core.grasp_source import fit_prior_map, fit_prior_strength, smoothed_scores

    art = tmp_path / "art"
    save_artifact(art, build_model(parse_spec(TINY)))
    analytic = np.asarray(load_artifact(art).grasp_scores).copy()
    with pytest.raises(ValueError, match="--prior-mean"):
        write_grasp_scores(art, trials=2, protocol="actor", prior_mean="raw")
    write_grasp_scores(
        art,
        trials=2,
        noise=0.005,
        protocol="actor",
        collision="hull",
        prior_strength="fit",
        prior_mean="calibrated",
    )
    ms = load_artifact(art).mujoco_scores
    assert ms is not None
    levels, means = fit_prior_map(ms.successes, ms.trials, analytic)
    assert ms.prior_map == (levels, means)
    mean = np.interp(analytic, levels, means)
    assert not np.allclose(mean, analytic)  # the calibration moves the prior on this model
    fit = fit_prior_strength(ms.successes, ms.trials, mean)  # K is fitted around that mean
    assert ms.prior_strength == pytest.approx(fit.strength)
    np.testing.assert_allclose(
        load_artifact(art).grasp_scores,
        smoothed_scores(ms.successes, ms.trials, mean, fit.strength),
        atol=1e-12,
    )


def test_scale_draws_are_stratified_normal_quantiles() -> None:
    from scipy.stats import norm

    from voa_sim_bridge.trial_runs import scale_draws

    d = scale_draws(0.01, 3)
    np.testing.assert_allclose(d, 1 + 0.01 * norm.ppf([1 / 6, 0.5, 5 / 6]))
    assert d[1] == 1.0 and np.all(np.diff(d) > 0)
    many = scale_draws(0.02, 400)
    assert abs(many.mean() - 1) < 1e-12 and abs(many.std() / 0.02 - 1) < 0.02
    np.testing.assert_array_equal(scale_draws(0.0, 2), [1.0, 1.0])
    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="spread"):
            scale_draws(bad, 3)
    with pytest.raises(ValueError, match="non-positive"):
        scale_draws(1.0, 5)


def test_scaled_scores_attempt_each_scaled_object_as_the_closed_loop_does(tmp_path: Path) -> None:
    """Attempt t of every pair runs on the object scaled by scale_draws(spread, trials)[t]: the
    closed loop's object and attempt on a lab day of that scale."""
    from voa_sim_bridge.trial_runs import scale_draws, scaled_execution_setup

    art = tmp_path / "art"
    save_artifact(art, build_model(parse_spec(TINY)))
    with pytest.raises(ValueError, match="--protocol actor"):
        write_grasp_scores(art, trials=3, scale_spread=0.05)
    write_grasp_scores(
        art, trials=3, noise=0.0, protocol="actor", collision="hull", scale_spread=0.05
    )
    m = load_artifact(art)
    ms = m.mujoco_scores
    assert ms is not None
    scales = scale_draws(0.05, 3)
    np.testing.assert_allclose(ms.params["scales"], scales)
    assert ms.params["scale_spread"] == 0.05
    np.testing.assert_array_equal(ms.trials, 3)
    poses = m.pose_set.as_array()
    per_scale = np.zeros((len(scales), m.n_poses, m.n_grasps), dtype=np.int64)
    for t, s in enumerate(scales):
        tm, prm = scaled_execution_setup(m, float(s), collision="hull")
        for p in range(m.n_poses):
            for g in range(m.n_grasps):
                out = run_trial(tm, poses[p], tm.grasps[g], float(tm.widths[g]), prm)
                per_scale[t, p, g] = int(out.success)
    np.testing.assert_array_equal(ms.successes, per_scale.sum(axis=0))
    # the scales change what succeeds on this tiny model (else the test could not tell)
    assert np.any(per_scale != per_scale[1])
    # a lab day of one of these scales attempts on that very object
    runner = EpisodeRunner(
        TrialSettings(
            artifact=str(art),
            collision="hull",
            policies=("no_help",),
            seed=4,
            twin_profile="lab",
        )
    )
    try:
        day = runner.session.mesh_scale
        assert day != 1.0
        tm_day, prm_day = scaled_execution_setup(m, day, collision="hull")
        assert tm_day.token == runner.trial_model.token and prm_day == runner.trial_params
        np.testing.assert_allclose(tm_day.vertices, runner.trial_model.vertices)
    finally:
        runner.close()
