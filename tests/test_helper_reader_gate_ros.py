"""A restarted helper's first messages reach a reader that matches late (#22 part 2, item 4a;
docs/reliability.md finding 2). Before, the helper published its decision as soon as it had the
actor's latched belief: a reader whose participant was still being discovered (a recorder or a
monitor started at the same time, or the other way round: a helper restarted while they run)
never got the VOLATILE messages. Now the helper holds its first messages until every reader in
its graph has matched, at least ``reader_discovery_time`` after its start (voa_ros_common
ReaderGate)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from ros_harness import TIMEOUT_DISCOVERY, bringup_node

from voa_core import names

pytestmark = pytest.mark.ros


class _LateReader:
    """A reader in a participant of its own, made when the helper has just started: the
    helper's SensorChoice, ``/tf`` and ``/diagnostics`` (as a recorder reads them)."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from tf2_msgs.msg import TFMessage

        from voa_interfaces.msg import SensorChoice
        from voa_ros_common.qos import QOS_RELIABLE
        from voa_ros_common.tf import QOS_TF

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("late_reader", context=self.context)
        self.choices: list = []
        self.tf: list = []
        self.diagnostics: list = []
        # VOLATILE, as a generic monitor or `ros2 topic echo` subscribes: no history on match.
        self.node.create_subscription(
            SensorChoice, names.SENSOR_CHOICE_TOPIC, self.choices.append, QOS_RELIABLE
        )
        self.node.create_subscription(TFMessage, names.TF_TOPIC, self.tf.append, QOS_TF)
        self.node.create_subscription(
            DiagnosticArray, names.DIAGNOSTICS_TOPIC, self.diagnostics.append, 10
        )
        self.made_at = time.monotonic()
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(5.0)


def test_a_restarted_helpers_first_decision_reaches_a_late_reader(
    probe, launch_node, mug_artifact: Path
):
    from voa_core.artifact import load_artifact, pose_set_id
    from voa_interfaces.msg import PoseBelief, SensorChoice
    from voa_ros_common.qos import QOS_LATCHED

    model = load_artifact(mug_artifact)
    # The actor's prior belief of the running episode, latched (as the actor publishes it).
    pub = probe.node.create_publisher(PoseBelief, names.ACTOR_BELIEF_TOPIC, QOS_LATCHED)
    msg = PoseBelief(
        episode_id="gate-1", object_id=model.object_id, pose_set_id=pose_set_id(model),
        weights=[float(w) for w in model.pose_set.weights], source="prior",
    )  # fmt: skip
    pub.publish(msg)
    seen = probe.collect(SensorChoice, names.SENSOR_CHOICE_TOPIC, QOS_LATCHED)
    helper = launch_node(
        "helper",
        bringup_node(
            "voa_helper.helper_node",
            params={"artifact_dir": str(mug_artifact), "mover": "none"},
        ),
    )
    # The helper is up (its belief subscription is in the graph): the late reader starts now,
    # a new participant that the helper still has to discover.
    probe.spin_until(
        lambda: pub.get_subscription_count() >= 1, TIMEOUT_DISCOVERY, "the helper", [helper]
    )
    late = _LateReader()
    try:
        probe.spin_until(
            lambda: any(c.episode_id == "gate-1" for c in seen), 60.0, "the decision", [helper]
        )
        deadline = time.monotonic() + 5.0
        while not late.choices and time.monotonic() < deadline:
            probe.spin(0.05)
        assert [c.episode_id for c in late.choices][:1] == ["gate-1"], (
            "the late reader missed the restarted helper's first decision"
        )
    finally:
        late.close()
    assert "every reader in the graph matched" in helper.log_text()


def _stamp(msg) -> tuple[int, int]:
    return (msg.header.stamp.sec, msg.header.stamp.nanosec)


def _helper_tf(msgs: list) -> list[tuple[int, int]]:
    """Stamps of the helper's ``world -> object_ml`` transforms, in arrival order."""
    return [_stamp(t) for m in msgs for t in m.transforms if t.child_frame_id == "object_ml"]


def _helper_diagnostics(msgs: list) -> list[tuple[int, int]]:
    return [_stamp(m) for m in msgs if any(s.name.startswith(names.HELPER_NODE) for s in m.status)]


def test_a_restarted_helpers_first_tf_and_diagnostics_reach_a_late_reader(
    probe, launch_node, mug_artifact: Path
):
    """Soak finding 8 (s8): a restarted helper's first ``/tf`` and ``/diagnostics`` reached the
    soak's reader and not the recorder that matched later (or the other way round). They are
    held by the same gate as its VOA topics now: the first of each that an early reader gets,
    a reader made after the helper's start gets too."""
    from diagnostic_msgs.msg import DiagnosticArray
    from tf2_msgs.msg import TFMessage

    from voa_core.artifact import load_artifact, pose_set_id
    from voa_interfaces.msg import PoseBelief
    from voa_ros_common.qos import QOS_LATCHED
    from voa_ros_common.tf import QOS_TF

    model = load_artifact(mug_artifact)
    pub = probe.node.create_publisher(PoseBelief, names.ACTOR_BELIEF_TOPIC, QOS_LATCHED)
    pub.publish(
        PoseBelief(
            episode_id="gate-2", object_id=model.object_id, pose_set_id=pose_set_id(model),
            weights=[float(w) for w in model.pose_set.weights], source="prior",
        )
    )  # fmt: skip
    early_tf = probe.collect(TFMessage, names.TF_TOPIC, QOS_TF)
    early_diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, 10)
    helper = launch_node(
        "helper",
        bringup_node(
            "voa_helper.helper_node",
            # a wide discovery window: the late reader below is made ~1.5 s in, on a loaded
            # machine its discovery can take seconds
            params={
                "artifact_dir": str(mug_artifact),
                "mover": "none",
                "reader_discovery_time": 8.0,
            },  # fmt: skip
        ),
    )
    probe.spin_until(
        lambda: pub.get_subscription_count() >= 1, TIMEOUT_DISCOVERY, "the helper", [helper]
    )
    # 1 s into the helper's life (its discovery window is 8 s here): without the gate its first
    # transform (on the latched belief) and diagnostics (1 Hz) are out by then.
    t_up = time.monotonic()
    while time.monotonic() - t_up < 1.0:
        probe.spin(0.05)
    late = _LateReader()
    try:
        probe.spin_until(
            lambda: _helper_tf(early_tf) and _helper_diagnostics(early_diag),
            60.0,
            "the helper's /tf and /diagnostics",
            [helper],
        )
        first_tf = _helper_tf(early_tf)[0]
        first_diag = _helper_diagnostics(early_diag)[0]
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not (
            first_tf in _helper_tf(late.tf) and first_diag in _helper_diagnostics(late.diagnostics)
        ):
            probe.spin(0.05)
        gate_log = [ln for ln in helper.log_text().splitlines() if "first messages" in ln]
        assert first_tf in _helper_tf(late.tf), (
            f"the late reader missed the helper's first /tf {first_tf}: got "
            f"{_helper_tf(late.tf)[:3]}; {gate_log}"
        )
        assert first_diag in _helper_diagnostics(late.diagnostics), (
            f"the late reader missed the helper's first /diagnostics; {gate_log}"
        )
    finally:
        late.close()
