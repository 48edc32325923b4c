"""The soak's exit conditions (``bench/soak_checks.py``, ``bench/soak.py``): each one fails on
the record of the failure it is there for, and holds on a good record. No nodes start."""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import soak_checks as checks


def _ep(
    kind: str,
    step: str,
    *,
    fired: bool = True,
    success: bool = False,
    failed_step: str = "",
    reason: str = "",
    recovery: dict[str, Any] | None = None,
    name: str = "soak-000",
) -> dict[str, Any]:
    return {
        "episode": name,
        "has_outcome": True,
        "success": success,
        "failed_step": failed_step,
        "reason": reason,
        "recovery": recovery or {},
        "fault": {"kind": kind, "step": step, "fired": fired, "variant": ""},
    }


GOOD = [
    _ep(
        "ur_protective_stop",
        "lift",
        failed_step="lift",
        reason="lift: protective_stop: ProtectiveStop: movel: protective stop during motion",
    ),
    _ep(
        "ur_half_open",
        "approach",
        failed_step="approach",
        reason="approach: ConnectionLost: movel: no RTDE package for 1.0 s",
    ),
    _ep("gripper_unreachable", "close", failed_step="close", reason="close: GripperError: x"),
    _ep("helper_killed", "grasp", success=True),
    _ep("lidar_unplug", "observation", failed_step="close", reason="no_grip_detected"),
    _ep("ur_socket_drop", "idle", success=True),
]


def test_good_episodes_pass_every_episode_check() -> None:
    assert checks.unexplained(GOOD) == []
    assert checks.unfired_faults(GOOD) == []
    assert checks.motion_faults_not_failing(GOOD) == []
    assert checks.leftover_programs(GOOD) == [] and checks.failed_recoveries(GOOD) == []


@pytest.mark.parametrize(
    "episode",
    [
        _ep("disk_nearly_full", "grasp", reason="dry_run"),  # any reason no longer explains
        _ep("helper_killed", "drop", failed_step="plan", reason="plan_failed: no IK"),
        _ep("lidar_unplug", "drop", failed_step="close", reason="close: DriverTimeout: busy"),
        # a motion fault that hit the lift but the grasp failed elsewhere, or succeeded
        _ep("ur_program_abort", "lift", failed_step="close", reason="no_grip_detected"),
        _ep("ur_slow_drip", "retreat", success=True),
        # the right step with another fault's error
        _ep("ur_protective_stop", "lift", failed_step="lift", reason="lift: MotionAborted: x"),
        _ep("gripper_unreachable", "open", failed_step="open", reason="dry_run"),
    ],
)
def test_an_explanation_other_than_the_fault_fails(episode: dict[str, Any]) -> None:
    assert checks.unexplained([episode]), episode


def test_no_outcome_and_unfired_and_motion_not_failed() -> None:
    none = dict(_ep("helper_killed", "drop"), has_outcome=False)
    assert checks.unexplained([none]) == ["soak-000: no GraspOutcome"]
    unfired = _ep("ur_protective_stop", "retreat", fired=False, success=True)
    assert checks.unexplained([unfired]) == []  # the grasp itself is fine ...
    assert len(checks.unfired_faults([unfired])) == 1  # ... but the fault never fired
    missed = _ep("ur_socket_drop", "approach", failed_step="retreat", reason="ConnectionLost: x")
    assert checks.motion_faults_not_failing([missed]) == [
        "soak-000: ur_socket_drop hit approach, failed step retreat"
    ]


def test_leftover_programs_and_failed_recoveries() -> None:
    eps = [
        _ep("helper_killed", "drop", success=True, recovery={"stopped_program": True}),
        _ep("ur_protective_stop", "lift", recovery={"unlock_failed": "refused"}, name="soak-1"),
        _ep("ur_program_abort", "lift", recovery={"failed": "OSError: x"}, name="soak-2"),
        _ep("ur_program_abort", "lift", recovery={"homed_from": [0.0]}, name="soak-3"),
    ]
    assert checks.leftover_programs(eps) == ["soak-000"]
    assert checks.failed_recoveries(eps) == ["soak-1: refused", "soak-2: OSError: x"]


def test_a_message_written_twice_is_a_duplicate() -> None:
    soak = {("/scan", "a"): 1, ("/voa/markers", "m"): 2}
    assert checks.duplicates({"bag_000": {("/scan", "a"): 1, ("/voa/markers", "m"): 2}}, soak) == []
    # a latched message again in the next bag: no duplicate
    assert checks.duplicates({"b0": {("/scan", "a"): 1}, "b1": {("/scan", "a"): 1}}, soak) == []
    dup = checks.duplicates({"bag_001": {("/scan", "a"): 2}}, soak)
    assert dup == ["bag_001: /scan a written 2 times, received 1"]


def _rss(gen_vals: list[tuple[int, float]]) -> list[dict[str, Any]]:
    return [{"rss": {"sim_world": {"generation": g, "VmHWM": v}}} for g, v in gen_vals]


def test_memory_growth_bound() -> None:
    flat = _rss([(0, 400.0), (0, 426.0), (0, 426.1), (0, 426.2), (0, 426.3), (0, 426.4)])
    per, over = checks.memory_growth(flat, bound_mb=5.0)
    assert over == [] and per["sim_world"]["growth_mb"] == pytest.approx(0.2)  # 426.4 - 426.2
    leak = _rss([(0, 400.0), (0, 410.0), (0, 420.0), (0, 430.0), (0, 440.0), (0, 450.0)])
    assert checks.memory_growth(leak, bound_mb=5.0)[1]  # +20 MB over the second half
    # a short-lived process (fewer samples) is not judged; each process apart
    short = _rss([(1, 170.0), (1, 196.0), (2, 170.0), (2, 196.0), (2, 196.0), (2, 196.1)])
    per, over = checks.memory_growth(short, bound_mb=5.0)
    assert over == [] and per["sim_world"]["generation"] == 2


def test_disk_stop_accounting_has_no_margin() -> None:
    stop, until = 1_000, 2_000
    soak = [
        ("/scan", 900, "s1", 890),  # before the stop: in the bag
        ("/scan", 1_100, "s2", 995),  # published before the stop, the soak got it after
        ("/scan", 1_500, "s3", 1_490),  # after the stop: listed
        ("/scan", 1_999, "s4", 1_998),  # 2 ns before taken_until: must be listed too
        ("/scan", 2_100, "s5", 2_050),  # published after taken_until: not required
        ("/scan", 50, "s0", 40),  # before the window
    ]
    bag = {("/scan", "s1"), ("/scan", "s2")}
    listed = {("/scan", "s3"), ("/scan", "s4")}
    assert checks.disk_stop_unaccounted(soak, bag, listed, (100, 5_000), until) == []
    assert stop < until
    # the old bug: a message taken at the close is lost; no margin forgives it
    lost = checks.disk_stop_unaccounted(soak, bag, listed - {("/scan", "s4")}, (100, 5_000), until)
    assert lost == [("/scan", 1_999, "s4")]


def _summary(**over: Any) -> dict[str, Any]:
    s: dict[str, Any] = {
        "unexplained": [],
        "unfired_faults": [],
        "motion_faults_not_failing": [],
        "messages_equal": True,
        "duplicates": [],
        "disk_stop_problems": [],
        "leftover_programs_stopped": [],
        "recovery_failures": [],
        "unplanned": [],
        "memory_over_bound": [],
    }
    s.update(over)
    return s


@pytest.mark.parametrize(
    "key,value",
    [
        ("unexplained", ["soak-001: dry_run"]),
        ("unfired_faults", ["soak-002: never fired"]),
        ("motion_faults_not_failing", ["soak-003"]),
        ("messages_equal", False),
        ("duplicates", ["bag_000: /scan"]),
        ("disk_stop_problems", ["soak-004: 1 lost"]),
        ("leftover_programs_stopped", ["soak-005"]),
        ("recovery_failures", ["soak-006: x"]),
        ("unplanned", [{"node": "actor", "code": -9}]),
        ("memory_over_bound", ["helper +9 MB"]),
    ],
)
def test_each_condition_alone_makes_the_exit_code_nonzero(key: str, value: Any) -> None:
    assert checks.exit_problems(_summary()) == []
    assert len(checks.exit_problems(_summary(**{key: value}))) == 1


def test_disk_stop_problems_of_the_recorder_account(tmp_path: Path) -> None:
    import soak

    good = {
        "episode": "soak-003",
        "parsed": True,
        "listed": 5,
        "listed_logged": 5,
        "after_stop_recorder": 5,
        "listed_in_bag": 0,
        "lost": 0,
        "bag_messages_read": 200,
        "bag_messages_logged": 200,
        "bag_messages_after_stop": 0,
        "recorder_exit": 2,
    }
    assert soak.disk_stop_problems(good) == []
    for key, value in (
        ("lost", 1),
        ("listed", 4),
        ("listed_in_bag", 1),
        ("bag_messages_read", 199),
        ("bag_messages_after_stop", 1),
        ("recorder_exit", 0),
        ("listed", None),
    ):
        bad = copy.deepcopy(good)
        bad[key] = value
        assert soak.disk_stop_problems(bad), key
    # the recorder's own disk-full code (EXIT_DISK_FULL, 3) where it has one
    assert soak.disk_stop_problems(dict(good, recorder_exit=3, recorder_exit_expected=3)) == []
    assert soak.disk_stop_problems(dict(good, recorder_exit=2, recorder_exit_expected=3))
    # the recorder's list file as soak.py reads it
    path = soak.after_stop_path(tmp_path / "bag_003")
    rows = [{"stop_ns": 1, "taken_until_ns": 9, "messages": 1, "bag": "x"}]
    rows.append({"topic": "/scan", "received_ns": 5, "source_ns": 4, "seq": 7, "sha1": "ab"})
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    got = soak.read_after_stop_list(path)
    assert got == {"taken_until_ns": 9, "listed_count": 1, "listed": [["/scan", "ab", 5, 4]]}
