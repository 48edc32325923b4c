"""Full episodes in MuJoCo: sim_world (drop, sensors, simulated UR controller and 2FG7 on
loopback), helper and actor, the actor executing through the real URScript/RTDE driver."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ros_harness import bringup_node, wait_until

from voa_bringup.processes import TIMEOUT_SHUTDOWN
from voa_core import names

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SPECS = Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "voa_core" / "voa_core" / "specs"
TIMEOUT_EPISODE = 180.0  # s: drop, decision, placement, observation, a real-time grasp


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("sim_artifacts")
    out = {}
    for name in ("endstop_holder_lidar", "endstop_holder_depth"):
        out[name] = root / name
        subprocess.run(
            [
                sys.executable,
                "-m",
                "voa_core.cli",
                "prepare",
                str(SPECS / f"{name}.yaml"),
                "--out",
                str(out[name]),
            ],
            check=True,
            capture_output=True,
        )
    return out


def _graph(
    launch_node,
    artifact: Path,
    sim_params: dict | None = None,
    *,
    helper: bool = True,
    actor_params: dict | None = None,
):
    """sim_world, helper (unless ``helper=False``) and actor processes, in that order.

    Every node takes sim.launch.py's parameter files for the artifact's object and sensor
    (the simulated gripper's TCP, the update function, execution on the simulated controller);
    the tests add only the artifact, longer timeouts and their fault injection."""
    obj, sensor = artifact.name.rsplit("_", 1)

    def node(module: str, params: dict) -> list[str]:
        return bringup_node(
            module, obj=obj, sensor=sensor, params={"artifact_dir": str(artifact), **params}
        )

    procs = [launch_node("sim_world", node("voa_sim_bridge.sim_world_node", sim_params or {}))]
    if helper:
        procs.append(
            launch_node(
                "helper",
                node(
                    "voa_helper.helper_node",
                    {"observation_timeout": 20.0, "move_timeout": 20.0},
                ),
            )
        )
    params = {"assistance_timeout": 60.0, **(actor_params or {})}
    procs.append(launch_node("actor", node("voa_actor.actor_node", params)))
    return procs


def _episode(probe, procs, artifact: Path, episode_id: str, seed: int):
    from rclpy.qos import QoSProfile

    from voa_core.artifact import load_artifact
    from voa_interfaces.msg import Episode, GraspOutcome, PoseBelief, SensorChoice, TruePose
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE

    model = load_artifact(artifact)
    outcomes = probe.collect(GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE)
    choices = probe.collect(SensorChoice, names.SENSOR_CHOICE_TOPIC, QOS_LATCHED)
    # depth 10, not the publisher's 1: the probe must not coalesce the prior and the update
    beliefs = probe.collect(
        PoseBelief,
        names.ACTOR_BELIEF_TOPIC,
        QoSProfile(depth=10, durability=QOS_LATCHED.durability),
    )
    truth = probe.collect(TruePose, names.TRUE_POSE_TOPIC, QOS_RELIABLE)
    # the actor and sim_world on /voa/episode; the probe and the helper on /voa/actor_belief
    pub = probe.episode_publisher(
        episode_readers=2, belief_readers=2, timeout=60.0, processes=procs
    )
    ep = Episode(episode_id=episode_id, object_id=model.object_id, seed=seed, drop_height=0.05)
    ep.drop_point.x, ep.drop_point.y = float(model.poi[0]), float(model.poi[1])
    pub.publish(ep)
    probe.wait_for_messages(outcomes, 1, "a GraspOutcome", TIMEOUT_EPISODE, procs)
    # Each topic is ordered on its own only: wait for what the checks read, not just the outcome.
    probe.spin_until(
        lambda: bool(truth) and any(c.episode_id == episode_id for c in choices),
        10.0,
        "the true pose and the helper's SensorChoice",
        procs,
    )
    if outcomes[0].assisted:
        # The updated belief and the outcome travel on different topics: either may be first.
        probe.spin_until(
            lambda: any(b.episode_id == episode_id and b.source != "prior" for b in beliefs),
            10.0,
            "the actor's updated belief on /voa/actor_belief",
            procs,
        )
    return model, outcomes[0], choices, beliefs, truth


def _check_informed_episode(model, outcome, choices, beliefs, truth) -> None:
    assert truth and truth[0].nearest_pose_index >= 0
    true_cat = truth[0].category
    choice = [c for c in choices if c.episode_id == outcome.episode_id][-1]
    assert choice.assist and choice.config_index == int(np.argmax(choice.voa))
    assert outcome.assisted and outcome.config_index == choice.config_index
    # The real (simulated) observation moved belief mass onto the true resting category.
    prior = np.asarray(model.pose_set.weights)
    post = np.asarray(outcome.belief)
    in_cat = model.pose_set.category == true_cat
    assert post[in_cat].sum() > prior[in_cat].sum()
    sources = [b.source for b in beliefs if b.episode_id == outcome.episode_id]
    assert sources[0] == "prior" and sources[-1] in ("observation", "degenerate_update")
    # The grasp ran on the simulated arm: the arm reached the pre-grasp, and the outcome is a
    # physical one (grip or not, approach blocked by the object), never a transport fault.
    assert outcome.executed, outcome.reason
    physical = ("", "no_grip_detected", "approach: MotionAborted", "lift: MotionAborted")
    assert outcome.reason.startswith(physical), outcome.reason
    assert "pre_grasp" not in outcome.reason


#: The URScript driver's episode on seed 3, the reference of the ur_rtde one (#24: the same
#: outcome on the same seed).
_URSCRIPT_LIDAR_EPISODE: dict[str, object] = {}


def test_full_lidar_episode_in_mujoco(probe, launch_node, artifacts) -> None:
    art = artifacts["endstop_holder_lidar"]
    procs = _graph(launch_node, art)
    result = _episode(probe, procs, art, "holder-lidar-0", seed=3)
    _check_informed_episode(*result)
    _URSCRIPT_LIDAR_EPISODE["outcome"] = result[1]


def test_full_lidar_episode_in_mujoco_through_ur_rtde(probe, launch_node, artifacts) -> None:
    """The actor drives the MuJoCo twin through ur_rtde's control interface (#24): the twin
    serves URScript on 30003 too, where ur_rtde uploads its rtde_control program."""
    pytest.importorskip("rtde_control")
    art = artifacts["endstop_holder_lidar"]
    procs = _graph(
        launch_node,
        art,
        sim_params={"extra_script_ports": [30001, 30003]},
        actor_params={"execution": "ur_rtde"},
    )
    result = _episode(probe, procs, art, "holder-lidar-rtde-0", seed=3)
    _check_informed_episode(*result)
    ref = _URSCRIPT_LIDAR_EPISODE.get("outcome")
    if ref is None:
        pytest.skip("the URScript reference (test_full_lidar_episode_in_mujoco) did not run")
    got = result[1]
    # the same drop, reading, belief and grasp; and the same physical outcome
    assert (got.config_index, got.grasp_index) == (ref.config_index, ref.grasp_index)
    assert (got.executed, got.success, got.failed_step) == (
        ref.executed,
        ref.success,
        ref.failed_step,
    ), (got.reason, ref.reason)


def test_full_depth_episode_in_mujoco(probe, launch_node, artifacts) -> None:
    art = artifacts["endstop_holder_depth"]
    procs = _graph(launch_node, art)
    _check_informed_episode(*_episode(probe, procs, art, "holder-depth-0", seed=3))


def test_protective_stop_during_the_grasp(probe, launch_node, artifacts) -> None:
    art = artifacts["endstop_holder_lidar"]
    procs = _graph(
        launch_node,
        art,
        sim_params={"inject_protective_stop_after": 0.6},
        # slow (0.1 rad/s): the stop, checked at the 5-Hz sensor rate, lands in the pre-grasp
        actor_params={"joint_speed": 0.1},
    )
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    diagnostics = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, 50)
    _, outcome, _, _, _ = _episode(probe, procs, art, "holder-pstop-0", seed=3)
    assert outcome.executed and not outcome.success
    assert "ProtectiveStop" in outcome.reason and outcome.reason.startswith("pre_grasp")

    # The actor's driver status on /diagnostics (execution ur, over DDS) reports the stop.
    def arm_status() -> list:
        return [st for a in diagnostics for st in a.status if st.name.endswith("UR arm")]

    probe.spin_until(
        lambda: any(st.level == DiagnosticStatus.ERROR for st in arm_status()),
        10.0,
        "the actor's UR arm status at ERROR",
        procs,
    )
    stopped = next(st for st in arm_status() if st.level == DiagnosticStatus.ERROR)
    values = {kv.key: kv.value for kv in stopped.values}
    assert values["safety_mode"] == "PROTECTIVE_STOP", values
    assert stopped.hardware_id == "127.0.0.1"
    # No motion program reached the controller after the protective stop: the controller
    # refuses (and logs) any program sent while the protective stop holds.
    log = procs[0].log_text().splitlines()
    stop_at = next(i for i, line in enumerate(log) if "C153: Protective Stop" in line)
    assert not [line for line in log[stop_at:] if "Cannot start program" in line]


def test_actor_stopped_mid_grasp_stops_the_arm(probe, launch_node, artifacts) -> None:
    """Ctrl-C (SIGINT) on the actor while the arm moves: the program on the controller is
    stopped (dashboard ``stop``) and the node exits promptly instead of finishing the grasp."""
    from voa_drivers.ur.dashboard import DashboardClient
    from voa_interfaces.msg import Episode
    from voa_ros_common.qos import QOS_RELIABLE

    art = artifacts["endstop_holder_lidar"]
    # No helper: the actor waits 0.5 s for a SensorChoice, then grasps on its prior.
    sim, actor = _graph(
        launch_node,
        art,
        helper=False,
        # slow moves (0.1 rad/s): the pre-grasp movej lasts seconds, a wide window for the stop
        actor_params={"decision_timeout": 0.5, "joint_speed": 0.1},
    )
    from voa_core.artifact import load_artifact

    model = load_artifact(art)
    pub = probe.node.create_publisher(Episode, names.EPISODE_TOPIC, QOS_RELIABLE)
    probe.spin_until(
        lambda: pub.get_subscription_count() >= 2, 60.0, "actor and sim_world", [sim, actor]
    )
    ep = Episode(episode_id="holder-sigint-0", object_id=model.object_id, seed=5, drop_height=0.05)
    ep.drop_point.x, ep.drop_point.y = float(model.poi[0]), float(model.poi[1])
    pub.publish(ep)
    probe.spin_until(
        lambda: "executing grasp" in actor.log_text(),
        60.0,
        "the actor starting the grasp",
        [sim, actor],
    )
    with DashboardClient("127.0.0.1", 29999) as dash:
        # the gripper opens first, then the pre-grasp movej program starts
        probe.spin_until(dash.running, 30.0, "the pre-grasp program running", [sim, actor])
    probe.spin(0.3)
    os.killpg(actor.pid, signal.SIGINT)  # what Ctrl-C in the actor's terminal sends
    with DashboardClient("127.0.0.1", 29999) as dash:
        # At 0.1 rad/s the pre-grasp alone lasts seconds more: only a stop ends it this soon.
        probe.spin_until(lambda: not dash.running(), 3.0, "the arm's program stopped", [sim])
    wait_until(lambda: not actor.alive(), TIMEOUT_SHUTDOWN, "the actor to exit")
    assert actor.stop() == 0
    log = actor.log_text()
    assert "actor node shutting down; dashboard stop sent" in log, log[-3000:]
