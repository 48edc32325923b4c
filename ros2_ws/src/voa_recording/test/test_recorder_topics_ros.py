"""What a cell's recorder records by default (#22), over DDS in the private netns: its ``tf``,
``tf_static`` (published before the recorder started: transient local), ``joint_states`` and
the absolute ``/diagnostics``, not another cell's ``tf``; a discovered topic of a type outside
the known interface packages is skipped, logged once and counted."""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest
from ros_harness import python_node, wait_until

pytestmark = pytest.mark.ros

CELL = "/cell_rec"
TIMEOUT_ON_DISK = 10.0  # s: 1-s segments
N_MESSAGES = 5


def _counts(bag: Path) -> dict[str, int]:
    from voa_core.bags import BagReader

    if not (bag / "metadata.yaml").exists():
        return {}
    out: dict[str, int] = {}
    for m in BagReader(bag, namespace=CELL).raw_messages():
        out[m.topic] = out.get(m.topic, 0) + 1
    return out


def test_a_cells_recorder_takes_its_tf_joint_states_and_diagnostics(
    probe, launch_node, tmp_path: Path
) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import TransformStamped
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage
    from unique_identifier_msgs.msg import UUID

    from voa_ros_common.qos import QOS_RELIABLE
    from voa_ros_common.tf import QOS_JOINT_STATES, QOS_TF, QOS_TF_STATIC

    node = probe.node
    static = TransformStamped()
    static.header.frame_id, static.child_frame_id = "world", "base_link"
    static.transform.rotation.w = 1.0
    # latched before the recorder exists: it must still get it
    pub_static = node.create_publisher(TFMessage, f"{CELL}/tf_static", QOS_TF_STATIC)
    pub_static.publish(TFMessage(transforms=[static]))
    pub_tf = node.create_publisher(TFMessage, f"{CELL}/tf", QOS_TF)
    pub_other_cell = node.create_publisher(TFMessage, "/tf", QOS_TF)
    pub_js = node.create_publisher(JointState, f"{CELL}/joint_states", QOS_JOINT_STATES)
    pub_diag = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
    pub_uuid = node.create_publisher(UUID, f"{CELL}/voa/test/uuid", QOS_RELIABLE)

    bag = tmp_path / "cell_bag"
    rec = launch_node(
        "recorder",
        python_node(
            "voa_recording.recorder_node",
            "-r",
            f"__ns:={CELL}",
            params={"output": str(bag), "discovery_period": 0.2},
        ),
    )
    for pub in (pub_static, pub_tf, pub_js, pub_diag):
        probe.spin_until(
            lambda pub=pub: pub.get_subscription_count() > 0,
            30.0,
            f"the recorder subscribing to {pub.topic_name}",
            [rec],
        )
    skip = re.compile(rf"not recording {CELL}/voa/test/uuid: .*unique_identifier_msgs/msg/UUID")
    deadline = time.monotonic() + 20.0
    while not skip.search(rec.log_text()):  # discovery saw the topic and refused its type
        assert time.monotonic() < deadline, rec.log_text()[-3000:]
        pub_uuid.publish(UUID())
        probe.spin(0.05)
    moving = TransformStamped()
    moving.header.frame_id, moving.child_frame_id = "world", "laser"
    moving.transform.rotation.w = 1.0
    for i in range(N_MESSAGES):
        moving.header.stamp.sec = i
        pub_tf.publish(TFMessage(transforms=[moving]))
        pub_other_cell.publish(TFMessage(transforms=[moving]))
        pub_js.publish(JointState(name=["shoulder_pan_joint"], position=[0.1 * i]))
        pub_diag.publish(DiagnosticArray(status=[DiagnosticStatus(name=f"{CELL}/x: y")]))
        pub_uuid.publish(UUID())
        probe.spin(0.02)
    want = {
        f"{CELL}/tf_static": 1,
        f"{CELL}/tf": N_MESSAGES,
        f"{CELL}/joint_states": N_MESSAGES,
        "/diagnostics": N_MESSAGES,
    }
    wait_until(
        lambda: _counts(bag) == want,
        TIMEOUT_ON_DISK,
        f"{want} in the bag (got {_counts(bag)})",
        processes=[rec],
    )
    assert rec.stop() == 0
    log = rec.log_text()
    assert len(skip.findall(log)) == 1, log[-3000:]  # logged once, many discoveries later
    assert "(1 topic(s) skipped for their type)" in log
    assert f"1 topic(s) not recorded for their type: {CELL}/voa/test/uuid" in log

    from rosbags.interfaces import QosDurability

    from voa_core.bags import BagReader

    r = BagReader(bag)  # relative names, resolved in the one namespace the bag holds
    (st,) = list(r.messages(["tf_static"]))
    assert [t.child_frame_id for t in st.msg.transforms] == ["base_link"]
    js = [float(m.msg.position[0]) for m in r.messages(["joint_states"])]
    assert js == pytest.approx([0.1 * i for i in range(N_MESSAGES)])
    (qos,) = r.offered_qos()[f"{CELL}/tf_static"]
    assert qos.durability == QosDurability.TRANSIENT_LOCAL  # a replay latches it again
    assert _counts(bag) == want  # nothing else: not the root /tf, not the UUID topic
