"""The view-search policies of ``voa trial`` (issue #23): ``voa_continuous`` and
``sequential_continuous`` start from the fixed set, stay inside the movers' limits, share their
first decision, and fall back to the best fixed configuration when a mover would refuse."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from voa_core.artifact import load_artifact
from voa_core.view_limits import ViewLimitError
from voa_core.view_search import view_limits_from_model
from voa_core.voa import TIE_ATOL
from voa_trials.closed_loop import (
    EpisodeResult,
    EpisodeRunner,
    TrialSettings,
    run_episodes,
    search_summary,
)

pytestmark = pytest.mark.timeout(300)

POLICIES = ("voa", "sequential", "voa_continuous", "sequential_continuous")


@pytest.fixture(scope="module")
def settings(mug_artifact: Path) -> TrialSettings:
    # a small search budget keeps the test fast; the lab twin gives searched poses offsets
    return TrialSettings(
        artifact=str(mug_artifact),
        seed=1,
        policies=POLICIES,
        budget=2,
        twin_profile="lab",
        search_evaluations=12,
        collision="hull",  # no CoACD decomposition: fast
    )


@pytest.fixture(scope="module")
def results(settings: TrialSettings) -> list[EpisodeResult]:
    return run_episodes(settings, 2, chunk_size=2)


def test_searched_views_start_from_the_fixed_set_and_stay_in_the_limits(
    results: list[EpisodeResult], settings: TrialSettings
) -> None:
    model = load_artifact(settings.artifact)
    area = view_limits_from_model(model)
    searched = 0
    for r in results:
        voa, one = r.outcomes["voa"], r.outcomes["voa_continuous"]
        seq, fixed_seq = r.outcomes["sequential_continuous"], r.outcomes["sequential"]
        # the first search's best fixed configuration is the fixed-set policy's choice
        assert one.search_fixed_voa[0] == pytest.approx(voa.predicted_voa, abs=1e-12)
        for o in (one, seq):
            assert o.refusals == 0
            assert len(o.search_voa) == len(o.search_fixed_voa) >= 1
            assert all(
                v >= f - TIE_ATOL for v, f in zip(o.search_voa, o.search_fixed_voa, strict=True)
            )
            assert len(o.views) == len(o.configs)
            for x, p in zip(o.configs, o.views, strict=True):
                if x >= 0:  # a kept fixed configuration: its own laser position
                    np.testing.assert_allclose(p, model.sensor_poses[x][:2, 3])
                else:
                    searched += 1
                    pose = np.eye(4)
                    pose[:2, 3], pose[2, 3] = p, area.height
                    assert area.feasible(np.asarray(p)[None])[0]
        # one decision: the searched VOA, at least the fixed set's
        assert len(one.configs) == 1 and one.predicted_voa == pytest.approx(one.search_voa[0])
        assert one.predicted_voa >= voa.predicted_voa - TIE_ATOL
        # the sequential form starts with the one-shot choice and searches on each posterior
        assert seq.views[:1] == one.views and seq.search_voa[:1] == one.search_voa
        assert 1 <= len(seq.configs) <= settings.budget
        assert len(seq.search_voa) == len(seq.configs) + (len(seq.configs) < settings.budget)
        assert fixed_seq.configs[:1] == voa.configs
    assert searched > 0  # not vacuous: some observation came from a searched pose
    s = search_summary(results, "sequential_continuous")
    assert s["decisions"] == sum(
        len(r.outcomes["sequential_continuous"].search_voa) for r in results
    )
    assert s["at_least_fixed"] == 1.0 and s["refusals"] == 0 and s["mean_gain"] >= -TIE_ATOL


def test_a_refused_searched_pose_falls_back_to_the_best_fixed_configuration(
    settings: TrialSettings, results: list[EpisodeResult], monkeypatch: pytest.MonkeyPatch
) -> None:
    # every episode starts from the prior with the run's one search seed: the same first view
    assert results[0].outcomes["voa_continuous"].configs == (-1,)  # the search left the set

    def refuse(self: EpisodeRunner, result: object) -> None:
        raise ViewLimitError("reachable_area", "test: the mover refuses every searched pose")

    monkeypatch.setattr(EpisodeRunner, "check_view", refuse)
    got = run_episodes(settings, [0])[0]
    before = results[0]
    one, voa = got.outcomes["voa_continuous"], got.outcomes["voa"]
    assert one.refusals == 1
    assert one.configs == voa.configs and one.grasp == voa.grasp
    assert one.predicted_voa == pytest.approx(voa.predicted_voa)
    assert one.search_voa == before.outcomes["voa_continuous"].search_voa  # same decision
    seq = got.outcomes["sequential_continuous"]
    n = len(seq.configs)  # the searches that led to an observation: refused when they left
    left = zip(seq.search_voa[:n], seq.search_fixed_voa[:n], strict=True)
    assert seq.refusals == sum(v > f + TIE_ATOL for v, f in left) >= 1
    assert all(x >= 0 for o in got.outcomes.values() for x in o.configs)
    fixed = (got.outcomes["voa"], before.outcomes["voa"])
    assert fixed[0].configs == fixed[1].configs and fixed[0].grasp == fixed[1].grasp


def test_cli_reports_the_view_search(mug_artifact: Path, tmp_path: Path) -> None:
    from voa_trials.cli_trial import main

    out = tmp_path / "trial"
    args = [str(mug_artifact), "--episodes", "1", "--out", str(out), "--seed", "1", "--quiet"]
    assert main(args + ["--policies", "voa,voa_continuous", "--search-evaluations", "8"]) == 0
    md = (out / "trial.md").read_text()
    assert "View search (issue #23)" in md and "| VOA, searched view | 1 |" in md
    assert "voa_continuous - voa" in md
    run = json.loads((out / "trial.json").read_text())["runs"][0]
    assert [v["policy"] for v in run["view_search"]] == ["voa_continuous"]
    assert run["settings"]["search_evaluations"] == 8
    assert main(args + ["--policies", "voa", "--search-evaluations", "-1"]) == 1
