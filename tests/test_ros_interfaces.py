"""Cross-process tests of the voa_interfaces types over real DDS (in the private namespace)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

from voa_core import names

NODES = Path(__file__).parent / "nodes"
sys.path.insert(0, str(NODES))
#: The helper's service, as the minimal test server (named like the helper) offers it.
COMPUTE_VOA = names.private_name(names.HELPER_NODE, names.COMPUTE_VOA_SERVICE)

pytestmark = pytest.mark.ros


def test_network_rule_holds() -> None:
    import os

    from ros_harness import network_interfaces

    assert network_interfaces() == ["lo"]
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_every_message_crosses_processes_intact(probe, launch_node) -> None:
    from sample_messages import sample_messages, topic_for

    expected = sample_messages()
    inbox = {name: probe.collect(type(msg), topic_for(name)) for name, msg in expected.items()}
    pub = launch_node(
        "interface_publisher", [sys.executable, str(NODES / "interface_publisher.py")]
    )
    for name in expected:
        probe.wait_for_publisher(topic_for(name), processes=[pub])
    for name, received in inbox.items():
        probe.wait_for_messages(received, 1, f"{name} on {topic_for(name)}", processes=[pub])

    for name, msg in expected.items():
        got = inbox[name][0]
        assert got == msg, f"{name} changed in transit"
    # Spot checks that the comparison is meaningful (a default message would differ).
    scan = inbox["Assistance"][0].scan
    assert math.isinf(scan.ranges[0]) and scan.ranges[1] == pytest.approx(0.125)
    assert bytes(inbox["Assistance"][0].depth.data) == bytes(expected["Assistance"].depth.data)
    assert list(inbox["PoseBelief"][0].weights) == [0.1, 0.2, 0.3, 0.4]


def test_compute_voa_across_processes(probe, launch_node) -> None:
    import numpy as np

    from voa_interfaces.srv import ComputeVoa

    gamma = np.array([[0.9, 0.1, 0.5], [0.2, 0.8, 0.5], [0.1, 0.3, 0.6]])
    server = launch_node(
        "compute_voa_server",
        [
            sys.executable,
            str(NODES / "minimal_compute_voa_server.py"),
            "--ros-args",
            "-p",
            f"grasp_scores:={[float(v) for v in gamma.ravel()]}",
            "-p",
            "num_grasps:=3",
            "-p",
            "object_id:=mug",
        ],
    )
    weights = np.array([0.5, 0.3, 0.2])
    req = ComputeVoa.Request(object_id="mug", weights=list(weights), sensing_cost=0.05)
    res = probe.call_service(ComputeVoa, COMPUTE_VOA, req, processes=[server])
    # Hand-worked: expected scores per grasp = [0.53, 0.35, 0.52] -> g0 = 0, 0.53 without help;
    # perfect information: 0.5*0.9 + 0.3*0.8 + 0.2*0.6 = 0.81 -> VOA = 0.28 > cost.
    assert res.success
    assert res.expected_score_without_help == pytest.approx(0.53)
    assert list(res.voa) == pytest.approx([0.28])
    assert res.best_index == 0

    bad = ComputeVoa.Request(object_id="marker", weights=list(weights))
    res = probe.call_service(ComputeVoa, COMPUTE_VOA, bad, processes=[server])
    assert not res.success and res.best_index == -1 and "mug" in res.message
