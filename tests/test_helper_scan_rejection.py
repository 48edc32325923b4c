"""The helper takes the next scan when one lost the object's beams (#13), over DDS.

The sensor stand-in publishes its first scans after each placement with every beam NaN (not
measured: what the LDS-01 driver publishes for the beams of lost packets), then clean scans.
The helper must count and log the rejections, then send a scan the actor can use; the actor's
update is the one of the clean scan, so its grasp is what the artifact predicts.
"""

from __future__ import annotations

import numpy as np
import pytest
from ros_harness import bringup_node, python_node

from voa_core import names

pytestmark = pytest.mark.ros

TIMEOUT_EPISODE = 90.0
UNMEASURED_SCANS = 3  # at 5 Hz: 0.6 s of scans after the placement, longer than settle_time


def test_helper_rejects_unmeasured_scans_then_sends_a_good_one(
    probe, launch_node, mug_artifact
) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from voa_core.artifact import load_artifact
    from voa_core.belief import bayes_update
    from voa_core.voa import best_grasp, voa_all
    from voa_interfaces.msg import Assistance, Episode, GraspOutcome
    from voa_ros_common.qos import QOS_RELIABLE

    model = load_artifact(mug_artifact)
    prior = np.asarray(model.pose_set.weights)
    x_star = int(np.argmax(voa_all(prior, model.grasp_scores, model.similarity["lidar_exp_norm"])))
    true_pose = 5
    art = str(mug_artifact)
    procs = [
        launch_node(
            "predicted_sensor",
            python_node(
                "voa_sim_bridge.predicted_sensor_node",
                params={
                    "artifact_dir": art,
                    "true_pose_index": true_pose,
                    "fault": "unmeasured_after_placement",
                    "fault_scans": UNMEASURED_SCANS,
                },
            ),
        ),
        launch_node(
            "helper",
            bringup_node(
                "voa_helper.helper_node",
                params={
                    "artifact_dir": art,
                    "settle_time": 0.0,
                    "observation_timeout": 15.0,
                    "move_timeout": 15.0,
                },
            ),
        ),
        launch_node(
            "actor",
            bringup_node(
                "voa_actor.actor_node",
                params={"artifact_dir": art, "execution": "dry_run", "assistance_timeout": 30.0},
            ),
        ),
    ]
    outcomes = probe.collect(GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE)
    sent = probe.collect(Assistance, names.ASSISTANCE_TOPIC, QOS_RELIABLE)
    diagnostics = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, 50)
    pub = probe.episode_publisher(episode_readers=1, belief_readers=1, processes=procs)
    pub.publish(Episode(episode_id="lost-beams-1", object_id="mug", drop_height=0.2))
    probe.wait_for_messages(outcomes, 1, "a GraspOutcome", TIMEOUT_EPISODE, procs)
    probe.spin_until(lambda: bool(sent), 10.0, "the helper's Assistance", procs)

    helper_log = procs[1].log_text()
    assert "scan rejected (too_few_measured" in helper_log, helper_log[-2000:]
    # what the helper sent is a clean scan: every beam measured, the stand-in's prediction
    (assist,) = sent
    assert assist.config_index == x_star
    ranges = np.asarray(assist.scan.ranges, dtype=np.float32)
    assert not np.isnan(ranges).any()
    np.testing.assert_array_equal(ranges, np.asarray(model.observations[x_star, true_pose]))
    # the actor used it: its grasp is the one the artifact's update of that scan gives
    out = outcomes[0]
    assert out.assisted and out.config_index == x_star, out.reason
    sim = model.similarity_function("lidar_exp_norm")
    likelihood = sim.matrix(ranges[None], model.observations[x_star])[0]
    posterior = bayes_update(prior, likelihood).posterior
    np.testing.assert_allclose(out.belief, posterior, rtol=1e-9, atol=1e-12)
    assert out.grasp_index == best_grasp(posterior, model.grasp_scores)[0]

    # ... and it says how many scans it rejected on /diagnostics
    def rejected() -> int:
        counts = [
            int(kv.value)
            for a in diagnostics
            for st in a.status
            for kv in st.values
            if kv.key == "rejected_too_few_measured" and "voa_helper" in st.name
        ]
        return max(counts, default=0)

    probe.spin_until(lambda: rejected() >= 1, 10.0, "the helper's rejection count", procs)
    assert rejected() <= UNMEASURED_SCANS
