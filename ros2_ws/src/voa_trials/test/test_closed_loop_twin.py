"""Closed-loop trials under the twin's ``lab`` profile: the readings and outcomes depend on the
seed only (1 and 2 workers agree), and differ from the exact twin's."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from voa_trials.closed_loop import EpisodeRunner, TrialSettings, _Episode, run_episodes

pytestmark = pytest.mark.timeout(900)


def _readings(settings: TrialSettings, episodes: list[int]) -> list[np.ndarray]:
    """Episode i's first reading from every configuration, after its drop (one process)."""
    from voa_sim_bridge.artifact_world import nearest_pose_index
    from voa_trials.closed_loop import episode_seed

    runner = EpisodeRunner(settings)
    out = []
    try:
        for i in episodes:
            tp = runner.drop(episode_seed(settings.seed, i)).pose
            t = nearest_pose_index(runner.model, tp.category, tp.yaw, tp.x, tp.y)
            ep = _Episode(runner, i, tp.as_array(), t)
            out.append(np.stack([ep.reading(x) for x in range(runner.n_configs)]))
    finally:
        runner.close()
    return out


@pytest.fixture(scope="module")
def lab_settings(mug_artifact: Path) -> TrialSettings:
    return TrialSettings(
        artifact=str(mug_artifact),
        seed=11,
        budget=2,
        helper_samples=4,
        twin_profile="lab",
        policies=("no_help", "voa", "random"),
    )


def test_lab_readings_are_the_same_in_one_process_and_in_two(lab_settings) -> None:
    here = _readings(lab_settings, [0, 1, 2, 3])
    with ProcessPoolExecutor(2) as pool:
        there = list(pool.map(_readings, [lab_settings] * 2, [[2, 3], [0, 1]]))
    other = there[1] + there[0]
    for a, b in zip(here, other):
        np.testing.assert_array_equal(a, b)
    ideal = TrialSettings(**{**lab_settings.__dict__, "twin_profile": "ideal"})
    exact = _readings(ideal, [0])
    assert not np.array_equal(exact[0], here[0], equal_nan=True)


def test_lab_outcomes_are_the_same_for_one_and_two_workers(lab_settings) -> None:
    one = run_episodes(lab_settings, 4, workers=1, chunk_size=2)
    two = run_episodes(lab_settings, [3, 0, 1, 2], workers=2, chunk_size=1)
    assert [r.comparable() for r in one] == [r.comparable() for r in two]


def test_unknown_profile_is_refused_before_any_worker_starts(mug_artifact: Path) -> None:
    with pytest.raises(ValueError, match="unknown twin profile"):
        TrialSettings(artifact=str(mug_artifact), twin_profile="lab2")
