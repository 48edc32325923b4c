"""The actor's and the helper's /diagnostics over DDS (private netns): rejected observations
by reason, decisions."""

from __future__ import annotations

from pathlib import Path

import pytest
from ros_harness import bringup_node

from voa_core import names

pytestmark = pytest.mark.ros

TIMEOUT_DIAGNOSTICS = 60.0  # s: actor start-up (artifact load) and its first status


def test_actor_publishes_its_observation_status(probe, launch_node, mug_artifact: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from voa_actor.belief_tracker import RejectReason

    arrays = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC)
    actor = launch_node(
        "actor",
        bringup_node(
            "voa_actor.actor_node",
            params={"artifact_dir": str(mug_artifact), "execution": "dry_run"},
        ),
    )

    def ours() -> list[DiagnosticStatus]:
        return [s for a in arrays for s in a.status if s.name.startswith(f"{names.ACTOR_NODE}:")]

    probe.spin_until(lambda: bool(ours()), TIMEOUT_DIAGNOSTICS, "the actor's diagnostics", [actor])
    st = ours()[-1]
    assert st.name == f"{names.ACTOR_NODE}: observations"
    assert st.level == DiagnosticStatus.OK and st.message == "0 observations rejected"
    assert {kv.key: kv.value for kv in st.values} == {
        f"rejected_{r.value}": "0" for r in RejectReason
    }
    # a dry run drives no arm: no UR status
    assert all(s.name != f"{names.ACTOR_NODE}: UR arm" for s in ours())


def test_helper_publishes_its_decision_status(probe, launch_node, mug_artifact: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    arrays = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC)
    helper = launch_node(
        "helper",
        bringup_node("voa_helper.helper_node", params={"artifact_dir": str(mug_artifact)}),
    )

    def ours() -> list[DiagnosticStatus]:
        return [s for a in arrays for s in a.status if s.name == f"{names.HELPER_NODE}: decisions"]

    probe.spin_until(lambda: bool(ours()), TIMEOUT_DIAGNOSTICS, "helper diagnostics", [helper])
    st = ours()[-1]
    assert st.level == DiagnosticStatus.OK and st.message == "0 decisions, 0 scans rejected"
    assert {kv.key: kv.value for kv in st.values} == {
        "decisions": "0",
        "rejected_too_few_measured": "0",
    }


def test_actor_with_ur_rtde_execution_reports_its_arm(
    probe, launch_node, mug_artifact: Path
) -> None:
    """``execution: ur_rtde`` builds the ur_rtde arm (RTDEControlArm) and reports it like the
    URScript driver: not connected until the first grasp."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    arrays = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC)
    actor = launch_node(
        "actor",
        bringup_node(
            "voa_actor.actor_node",
            params={"artifact_dir": str(mug_artifact), "execution": "ur_rtde"},
        ),
    )

    def arm() -> list[DiagnosticStatus]:
        return [s for a in arrays for s in a.status if s.name == f"{names.ACTOR_NODE}: UR arm"]

    probe.spin_until(lambda: bool(arm()), TIMEOUT_DIAGNOSTICS, "the actor's UR arm status", [actor])
    st = arm()[-1]
    assert st.level == DiagnosticStatus.WARN and "not connected" in st.message
