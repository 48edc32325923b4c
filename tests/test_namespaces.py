"""Two cells on one ROS domain, each in its own namespace, run their episodes without crosstalk.

Each cell is the sim launch's graph (sim_world with its simulated UR controller and 2FG7, the
helper, the actor), started as ``ros2 run ... --ros-args -r __ns:=/cell_x --params-file ...``
with the launch files' parameter files; only the loopback ports differ (two simulated
controllers on one machine). Every graph name is relative, so ``/cell_a/voa/episode`` reaches
cell A only: each cell's topics carry its own episode and nothing of the other's, and each
cell's ``tf`` places its own sensor.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ros_harness import bringup_node

from voa_core import names

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TIMEOUT_EPISODE = 240.0  # s: two MuJoCo graphs share the machine's cores
CELLS = {"cell_a": 0, "cell_b": 100}  # namespace -> offset of the simulated controller's ports
PORTS = {"script_port": 30002, "rtde_port": 30004, "dashboard_port": 29999, "gripper_port": 41414}


def _cell(launch_node, artifact: Path, namespace: str, port_offset: int) -> list:
    ports = {k: v + port_offset for k, v in PORTS.items()}

    def node(module: str, params: dict) -> list[str]:
        return bringup_node(
            module,
            obj="mug",
            sensor="lidar",
            namespace=namespace,
            params={"artifact_dir": str(artifact), **params},
        )

    return [
        launch_node(f"{namespace}_sim", node("voa_sim_bridge.sim_world_node", ports)),
        launch_node(
            f"{namespace}_helper",
            node("voa_helper.helper_node", {"observation_timeout": 30.0, "move_timeout": 30.0}),
        ),
        launch_node(
            f"{namespace}_actor",
            node("voa_actor.actor_node", {"assistance_timeout": 90.0, **ports}),
        ),
    ]


def test_two_namespaced_cells_run_two_episodes_without_crosstalk(
    probe, launch_node, mug_artifact
) -> None:
    from tf2_msgs.msg import TFMessage

    from voa_core.artifact import load_artifact
    from voa_interfaces.msg import Episode, GraspOutcome, SensorChoice
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE
    from voa_ros_common.tf import QOS_TF

    model = load_artifact(mug_artifact)
    procs = {ns: _cell(launch_node, mug_artifact, ns, off) for ns, off in CELLS.items()}
    everything = [p for ps in procs.values() for p in ps]

    def topic(name: str, ns: str) -> str:
        return names.resolve_name(name, ns)

    outcomes = {
        ns: probe.collect(GraspOutcome, topic(names.GRASP_OUTCOME_TOPIC, ns), QOS_RELIABLE)
        for ns in CELLS
    }
    choices = {
        ns: probe.collect(SensorChoice, topic(names.SENSOR_CHOICE_TOPIC, ns), QOS_LATCHED)
        for ns in CELLS
    }
    tfs = {ns: probe.collect(TFMessage, topic(names.TF_TOPIC, ns), QOS_TF) for ns in CELLS}
    root_outcomes = probe.collect(GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE)
    pubs = {
        ns: probe.episode_publisher(
            # the actor and sim_world read the episode; the helper the actor's belief
            episode_readers=2,
            belief_readers=1,
            timeout=180.0,
            processes=everything,
            namespace=ns,
        )
        for ns in CELLS
    }
    for i, (ns, pub) in enumerate(pubs.items()):
        ep = Episode(episode_id=f"{ns}-ep", object_id=model.object_id, seed=3 + i, drop_height=0.05)
        ep.drop_point.x, ep.drop_point.y = float(model.poi[0]), float(model.poi[1])
        pub.publish(ep)
    probe.spin_until(
        lambda: all(outcomes[ns] for ns in CELLS),
        TIMEOUT_EPISODE,
        "a GraspOutcome in each cell",
        everything,
    )
    probe.spin(1.0)  # anything that would leak into the other cell has had time to arrive
    for ns in CELLS:
        assert [o.episode_id for o in outcomes[ns]] == [f"{ns}-ep"], ns
        assert {c.episode_id for c in choices[ns]} == {f"{ns}-ep"}, ns
        out, choice = outcomes[ns][0], choices[ns][-1]
        assert out.executed, out.reason
        assert out.assisted and out.config_index == choice.config_index
        # this cell's tf places this cell's sensor at the configuration its helper chose
        lasers = [
            t.transform.translation
            for m in tfs[ns]
            for t in m.transforms
            if t.child_frame_id == names.LASER_FRAME
        ]
        assert lasers, f"no world -> laser on {topic(names.TF_TOPIC, ns)}"
        want = model.sensor_poses[choice.config_index][:3, 3]
        got = np.array([lasers[-1].x, lasers[-1].y, lasers[-1].z])
        np.testing.assert_allclose(got, want, atol=1e-6)
    assert not root_outcomes  # nothing in the root namespace
