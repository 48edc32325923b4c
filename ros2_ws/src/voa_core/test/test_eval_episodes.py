"""Episode-bag statistics on hand-made episodes (the hand model of test_eval_table_two).

Episodes (Gamma = [[1, 0], [1, 0], [0, 1]], uniform prior, g_i = 0):

- e1: assisted from x0 (VOA (1/3, 1/3, 0)), grasp 1 executed, success; true pose 2.
- e2: not assisted (VOA (0, 0, 0), config -1), grasp 0 executed, failure; true pose 1.
- e3: assisted from x1, dry run (not executed), grasp 0; no true pose recorded.

Success rate assisted = 1/1 (e3 is not executed), unassisted = 0/1. Scored episodes: e1, e2.
Gamma at the true pose of the actual grasp: e1 Gamma[2, 1] = 1, e2 Gamma[1, 0] = 1 -> 1.0.
No help: Gamma[2, 0] = 0, Gamma[1, 0] = 1 -> 0.5. Random configuration (predicted
observations, tau1): pose 2: x0 -> g1 (1), x1 -> g1 (1), x2 -> g0 (0): 2/3; pose 1: always
g0 (1): 1 -> mean 5/6. VOA of the chosen configuration: e1 1/3, e2 0 (no assistance), e3 1/3
-> 2/9; mean VOA: (2/9 + 0 + 2/9) / 3 = 4/27.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from voa_core.bags import BagWriter, make_typestore
from voa_core.evaluation import episode_stats, load_episodes
from voa_core.names import (
    ACTOR_BELIEF_TOPIC,
    EPISODE_TOPIC,
    GRASP_OUTCOME_TOPIC,
    SENSOR_CHOICE_TOPIC,
    TRUE_POSE_TOPIC,
)


def _hand_model():
    spec = importlib.util.spec_from_file_location(
        "_voa_hand", Path(__file__).with_name("test_eval_table_two.py")
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.hand_model()


def _write(path: Path) -> Path:
    ts = make_typestore()
    T = ts.types

    def hdr():
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="world"
        )

    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    third = np.full(3, 1 / 3)
    episodes = [
        ("e1", [1 / 3, 1 / 3, 0.0], 0, True, 1, True, True, np.array([0.0, 0.0, 1.0]), 2),
        ("e2", [0.0, 0.0, 0.0], -1, False, 0, True, False, third, 1),
        ("e3", [1 / 3, 1 / 3, 0.0], 1, True, 0, False, False, third, None),
    ]
    t = 0
    with BagWriter(path, "mcap", ts) as w:
        for eid, voa, cfg, assisted, g, executed, success, post, k in episodes:
            t += 10
            w.write(
                EPISODE_TOPIC,
                "voa_interfaces/msg/Episode",
                t,
                T["voa_interfaces/msg/Episode"](
                    header=hdr(),
                    episode_id=eid,
                    object_id="handmade",
                    drop_point=pose.position,
                    drop_height=0.2,
                    seed=0,
                ),
            )
            if k is not None:
                w.write(
                    TRUE_POSE_TOPIC,
                    "voa_interfaces/msg/TruePose",
                    t + 1,
                    T["voa_interfaces/msg/TruePose"](
                        header=hdr(),
                        episode_id=eid,
                        object_id="handmade",
                        category=0,
                        yaw=0.0,
                        x=0.0,
                        y=0.0,
                        pose=pose,
                        nearest_pose_index=k,
                    ),
                )
            w.write(
                ACTOR_BELIEF_TOPIC,
                "voa_interfaces/msg/PoseBelief",
                t + 2,
                T["voa_interfaces/msg/PoseBelief"](
                    header=hdr(),
                    episode_id=eid,
                    object_id="handmade",
                    pose_set_id="",
                    weights=third,
                    source="prior",
                ),
            )
            w.write(
                SENSOR_CHOICE_TOPIC,
                "voa_interfaces/msg/SensorChoice",
                t + 3,
                T["voa_interfaces/msg/SensorChoice"](
                    header=hdr(),
                    episode_id=eid,
                    object_id="handmade",
                    sensor_type="lidar",
                    update_function="lidar_equivalence",
                    config_index=cfg,
                    sensor_pose=pose,
                    voa=np.array(voa),
                    expected_score_without_help=2 / 3,
                    expected_score_with_help=1.0,
                    sensing_cost=0.0,
                    assist=assisted,
                    decision_time=0.001,
                    voa_stderr=np.zeros(len(voa)),
                    costs=np.zeros(len(voa)),
                    helper_model="shared",
                    sequential=False,
                    observations_taken=0,
                    reason="assist" if assisted else "no_gain",
                    sensor_search="fixed",
                    searched=False,
                    sensor_joints=np.zeros(0),
                    chosen_voa=float(voa[cfg]) if cfg >= 0 else 0.0,
                    best_fixed_index=cfg,
                ),
            )
            w.write(
                GRASP_OUTCOME_TOPIC,
                "voa_interfaces/msg/GraspOutcome",
                t + 4,
                T["voa_interfaces/msg/GraspOutcome"](
                    header=hdr(),
                    episode_id=eid,
                    object_id="handmade",
                    grasp_index=g,
                    expected_score=1.0 if assisted else 2 / 3,
                    assisted=assisted,
                    config_index=cfg if assisted else -1,
                    executed=executed,
                    success=success,
                    reason="" if success else "no_grip_detected",
                    belief=post,
                    failed_step="" if success else "close",
                    steps_completed=["open", "pre_grasp", "approach", "close", "lift", "retreat"]
                    if executed
                    else [],
                    commands_sent=6 if executed else 0,
                ),
            )
    return path


def test_episode_statistics_match_the_worked_answer(tmp_path: Path) -> None:
    recs, damage = load_episodes(_write(tmp_path / "eps"))
    assert not damage and [r.episode_id for r in recs] == ["e1", "e2", "e3"]
    assert recs[0].true_pose == 2 and recs[2].true_pose is None
    np.testing.assert_allclose(recs[0].prior, 1 / 3)
    (st,) = episode_stats(recs, {"handmade": _hand_model()})
    assert (st.n_episodes, st.n_assisted, st.n_executed_assisted, st.n_executed_unassisted) == (
        3,
        2,
        1,
        1,
    )
    assert st.success_rate_assisted == 1.0 and st.success_rate_unassisted == 0.0
    assert st.n_scored == 2
    assert st.score_voa == pytest.approx(1.0)
    assert st.score_no_help == pytest.approx(0.5)
    assert st.score_random == pytest.approx(5 / 6)
    assert st.voa_chosen == pytest.approx(2 / 9)
    assert st.voa_mean == pytest.approx(4 / 27)


def test_without_the_artifact_only_rates_are_given(tmp_path: Path) -> None:
    recs, _ = load_episodes(_write(tmp_path / "eps"))
    (st,) = episode_stats(recs)
    assert st.n_scored == 0 and np.isnan(st.score_voa)
    assert st.expected_unassisted == pytest.approx(2 / 3)
