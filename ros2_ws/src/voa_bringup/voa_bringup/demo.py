"""``make demo``: full simulated episodes on one object, with a table per episode and a report.

Starts, as separate processes over DDS (inside the caller's private network namespace): the
MuJoCo twin (``sim_world``: drop, sim lidar/depth, the simulated UR controller and 2FG7 on
loopback), the ``helper`` (VOA, sensor placement, observation) and the ``actor`` (Bayes update,
grasp choice, execution through the real URScript/RTDE driver and 2FG7 client against the
simulated controller), plus the bag recorder. Then it runs the episodes, prints for each the
VOA of every configuration, the choice, the belief before and after, the grasp and the
simulated result, and writes ``report.md`` with plots and the bag into ``--out``.

    python -m voa_bringup.demo --out demo_out [--object mug --sensor lidar --episodes 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from voa_bringup.params import node_parameters, parameter_files, params_file_args
from voa_bringup.processes import NodeLauncher, python_node
from voa_core import names
from voa_core.evaluation import EpisodeRecord, episode_stats
from voa_core.report import grasp_score_at_true_pose, write_episode_report
from voa_core.update_function import resolve_update_function

#: s of spinning after the graph is discovered, before the first episode (see main).
DISCOVERY_SETTLE_S = 1.0
TIMEOUT_START = 60.0  # s: nodes up and discovered
TIMEOUT_EPISODE = 150.0  # s: drop, decision, placement, observation, grasp execution


#: Off-grid drops of the demo's calibration bag (``voa collect --drops``), and its twin
#: profile and seed: sim.yaml's (the lab day the demo's episodes run on).
CALIBRATION_DROPS = 100
CALIBRATION_PROFILE = "lab"
CALIBRATION_SEED = 0
#: Bumped when what voa calibrate stores changes, or how its bag is collected, so a cached
#: calibration is made again (3: the drops on the simulator's contact geometry, issue 21).
CALIBRATION_FORMAT = 3


def ensure_artifact(spec: Path, out_dir: Path, calibrate: bool = True) -> Path:
    """Build the artifact with ``voa prepare`` and calibrate its observation likelihood
    (``voa collect --profile lab --drops`` then ``voa calibrate``) unless an up-to-date one
    exists (spec hash; the calibration has its own stamp)."""
    import hashlib
    import shutil

    digest = hashlib.sha256(spec.read_bytes()).hexdigest()[:16]
    stamp = out_dir / ".spec-sha256"
    cal_stamp = out_dir / ".calibration-sha256"
    cal_key = (
        f"{digest}-{CALIBRATION_PROFILE}-{CALIBRATION_DROPS}-{CALIBRATION_SEED}-"
        f"v{CALIBRATION_FORMAT}"
    )
    if not ((out_dir / "model.yaml").exists() and stamp.exists() and stamp.read_text() == digest):
        print(f"[demo] building the artifact from {spec.name} (voa prepare) ...", flush=True)
        subprocess.run(
            [sys.executable, "-m", "voa_core.cli", "prepare", str(spec), "--out", str(out_dir)],
            check=True,
        )
        stamp.write_text(digest)
        cal_stamp.unlink(missing_ok=True)
    if not calibrate or (cal_stamp.exists() and cal_stamp.read_text() == cal_key):
        return out_dir
    bag = out_dir.parent / f"{out_dir.name}_calibration_bag"
    shutil.rmtree(bag, ignore_errors=True)
    print(
        f"[demo] calibrating the observation likelihood: {CALIBRATION_DROPS} drops under the "
        f"'{CALIBRATION_PROFILE}' twin profile (voa collect, voa calibrate) ...",
        flush=True,
    )
    cli = [sys.executable, "-m", "voa_core.cli"]
    subprocess.run(
        [*cli, "collect", str(out_dir), "--out", str(bag), "--profile", CALIBRATION_PROFILE]
        + ["--drops", str(CALIBRATION_DROPS), "--seed", str(CALIBRATION_SEED), "--quiet"],
        check=True,
    )
    subprocess.run([*cli, "calibrate", str(out_dir), str(bag), "--quiet"], check=True)
    cal_stamp.write_text(cal_key)
    return out_dir


def _top(weights: np.ndarray | None, k: int = 3) -> str:
    if weights is None or len(weights) == 0:
        return "-"
    w = np.asarray(weights)
    idx = np.argsort(-w, kind="stable")[:k]
    return ", ".join(f"p{i}:{w[i]:.3f}" for i in idx)


def print_episode(rec: EpisodeRecord, model: Any) -> None:
    """The per-episode table of the demo (stdout)."""
    print(f"\n=== episode {rec.episode_id} (seed {rec.seed}) ===")
    print(
        f"true pose: category {rec.true_category}, yaw {rec.true_yaw:+.2f} rad, "
        f"x {rec.true_xy[0]:.3f} m, y {rec.true_xy[1]:.3f} m "
        f"(nearest pose p{-1 if rec.true_pose is None else rec.true_pose})"
    )
    print("config | VOA")
    for x, v in enumerate([] if rec.voa is None else rec.voa):
        mark = "  <- chosen" if x == rec.chosen_config else ""
        print(f"  x{x:<4d}| {v:+.4f}{mark}")
    print(
        f"assist: {rec.assist}  expected success without help {rec.expected_without_help:.3f},"
        f" with help {rec.expected_with_help:.3f}  "
        f"(decision {1000 * rec.decision_time_s:.1f} ms)"
    )
    print(f"belief before: {_top(rec.prior)}")
    print(f"belief after:  {_top(rec.posterior)}")
    print(
        f"grasp g{rec.grasp_index}: expected {rec.expected_score:.3f}, "
        f"score at the true pose {grasp_score_at_true_pose(rec, model):.3f}"
    )
    result = "SUCCESS" if rec.success else f"FAILED ({rec.reason})"
    print(f"simulated grasp: {result}   [{rec.wall_time_s:.1f} s]")


def run_demo(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from voa_core.artifact import load_artifact
    from voa_interfaces.msg import Episode, GraspOutcome, PoseBelief, SensorChoice, TruePose
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE

    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    import voa_core

    spec = Path(voa_core.__file__).parent / "specs" / f"{args.object}_{args.sensor}.yaml"
    artifact = ensure_artifact(
        spec, Path(args.artifacts).resolve() / spec.stem, calibrate=not args.no_calibration
    )
    model = load_artifact(artifact)
    # The nodes take the launch files' parameters (sim.launch.py uses the same files); the
    # demo overrides only the artifact and what its own options set.
    files = parameter_files("sim", args.object, args.sensor)
    ros_args = params_file_args(files)
    update = resolve_update_function(
        model, args.update_function or node_parameters(files, names.ACTOR_NODE)["update_function"]
    )
    launcher = NodeLauncher(out / "logs")
    bag = out / "bag"
    common = {"artifact_dir": str(artifact)}
    chosen = {"update_function": args.update_function} if args.update_function else {}
    cost = {} if args.cost is None else {"sensing_cost": args.cost}
    procs = []
    try:
        procs.append(
            launcher(
                "sim_world",
                python_node("voa_sim_bridge.sim_world_node", *ros_args, params=common),
            )
        )
        procs.append(
            launcher(
                "helper",
                python_node(
                    "voa_helper.helper_node", *ros_args, params={**common, **chosen, **cost}
                ),
            )
        )
        procs.append(
            launcher(
                "actor",
                python_node("voa_actor.actor_node", *ros_args, params={**common, **chosen}),
            )
        )
        if _recorder_available():
            import shutil

            shutil.rmtree(bag, ignore_errors=True)
            procs.append(
                launcher(
                    "recorder",
                    python_node("voa_recording.recorder_node", params={"output": str(bag)}),
                )
            )
        else:
            bag = None

        rclpy.init()
        node = rclpy.create_node("voa_demo")
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        inbox: dict[str, list[Any]] = {"choice": [], "belief": [], "outcome": [], "true": []}
        node.create_subscription(
            SensorChoice, names.SENSOR_CHOICE_TOPIC, inbox["choice"].append, QOS_LATCHED
        )
        node.create_subscription(
            PoseBelief, names.ACTOR_BELIEF_TOPIC, inbox["belief"].append, QOS_LATCHED
        )
        node.create_subscription(
            GraspOutcome, names.GRASP_OUTCOME_TOPIC, inbox["outcome"].append, QOS_RELIABLE
        )
        node.create_subscription(
            TruePose, names.TRUE_POSE_TOPIC, inbox["true"].append, QOS_RELIABLE
        )
        pub = node.create_publisher(Episode, names.EPISODE_TOPIC, QOS_RELIABLE)

        def spin_until(pred: Any, timeout: float, what: str) -> None:
            deadline = time.monotonic() + timeout
            while not pred():
                for p in procs:
                    p.assert_alive()
                if time.monotonic() > deadline:
                    raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
                ex.spin_once(timeout_sec=0.05)

        spin_until(
            lambda: pub.get_subscription_count() >= 2,
            TIMEOUT_START,
            f"the actor and the simulator subscribing to {names.EPISODE_TOPIC}",
        )
        for topic in (names.TRUE_POSE_TOPIC, names.GRASP_OUTCOME_TOPIC, names.SENSOR_CHOICE_TOPIC):
            spin_until(
                lambda topic=topic: node.count_publishers(topic) >= 1,
                TIMEOUT_START,
                f"a publisher on {topic}",
            )
        spin_until(
            lambda: node.count_subscribers(names.ACTOR_BELIEF_TOPIC) >= 2,
            TIMEOUT_START,
            f"the helper subscribing to {names.ACTOR_BELIEF_TOPIC}",
        )
        # The counts above are this side's matches; a subscriber may match our publisher a
        # moment later, and a volatile message sent before that is not delivered to it (seen:
        # the simulator missed the first episode on a loaded machine). Let discovery settle.
        settle = time.monotonic() + DISCOVERY_SETTLE_S
        spin_until(lambda: time.monotonic() > settle, TIMEOUT_START, "discovery to settle")
        print(
            f"[demo] {model.object_id} / {model.sensor_type}: |P|={model.n_poses} "
            f"|G|={model.n_grasps} |X|={model.n_configs}; update {update}",
            flush=True,
        )
        records = []
        for i in range(args.episodes):
            ep_id = f"{model.object_id}-{i:03d}"
            seed = args.seed + i
            start = time.monotonic()
            msg = Episode(
                episode_id=ep_id, object_id=model.object_id, seed=seed, drop_height=args.drop_height
            )
            msg.drop_point.x, msg.drop_point.y = float(model.poi[0]), float(model.poi[1])
            pub.publish(msg)
            spin_until(
                lambda ep_id=ep_id: any(o.episode_id == ep_id for o in inbox["outcome"]),
                TIMEOUT_EPISODE,
                f"the grasp outcome of {ep_id}",
            )
            records.append(_record(ep_id, seed, inbox, model, time.monotonic() - start))
            print_episode(records[-1], model)
        node.destroy_node()
        rclpy.try_shutdown()
    finally:
        problems = launcher.shutdown()
        for p in problems:
            print(f"[demo] {p}", file=sys.stderr)
    stats = episode_stats(records, {model.object_id: model})
    report = write_episode_report(out, model, records, stats, bag)
    n_ok = sum(r.success for r in records)
    print(f"\n[demo] {n_ok}/{len(records)} grasps succeeded; report: {report}", flush=True)
    return 0 if not problems else 1


def _recorder_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("voa_recording.recorder_node") is not None


def _record(
    ep_id: str, seed: int, inbox: dict[str, list[Any]], model: Any, wall: float
) -> EpisodeRecord:
    rec = EpisodeRecord(
        episode_id=ep_id, object_id=model.object_id, seed=seed, wall_time_s=wall, has_outcome=True
    )
    true = [t for t in inbox["true"] if t.episode_id == ep_id]
    if true:
        t = true[-1]
        rec.true_category, rec.true_yaw = int(t.category), float(t.yaw)
        rec.true_xy = (float(t.x), float(t.y))
        rec.true_pose = int(t.nearest_pose_index) if t.nearest_pose_index >= 0 else None
    choices = [c for c in inbox["choice"] if c.episode_id == ep_id]
    if choices:
        c = choices[-1]
        rec.voa = np.asarray(c.voa, dtype=np.float64)
        rec.chosen_config, rec.assist = int(c.config_index), bool(c.assist)
        rec.update_function = str(c.update_function)
        rec.expected_without_help = float(c.expected_score_without_help)
        rec.expected_with_help = float(c.expected_score_with_help)
        rec.decision_time_s = float(c.decision_time)
    beliefs = [b for b in inbox["belief"] if b.episode_id == ep_id]
    if beliefs:
        # the first belief is the prior; the last one, if the actor updated, the posterior
        rec.prior = np.asarray(beliefs[0].weights, dtype=np.float64)
        if len(beliefs) > 1:
            rec.posterior = np.asarray(beliefs[-1].weights, dtype=np.float64)
    o = next(o for o in inbox["outcome"] if o.episode_id == ep_id)
    rec.grasp_index, rec.expected_score = int(o.grasp_index), float(o.expected_score)
    rec.config_index, rec.assisted = int(o.config_index), bool(o.assisted)
    rec.executed, rec.success, rec.reason = bool(o.executed), bool(o.success), o.reason
    return rec


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="demo_out", help="output folder (report, bag, logs)")
    parser.add_argument(
        "--object",
        default="mug",
        choices=["mug", "marker", "spray_flask", "mouse", "endstop_holder"],
    )
    parser.add_argument("--sensor", default="lidar", choices=["lidar", "depth"])
    parser.add_argument("--artifacts", default="build/artifacts", help="artifact cache folder")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument(
        "--no-calibration",
        action="store_true",
        help="do not calibrate the artifact (the actor then updates with the paper's tau2 / tau5)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--cost", type=float, default=None, help="sensing cost (success prob.); default: YAML"
    )
    parser.add_argument("--drop-height", type=float, default=0.1, help="m")
    parser.add_argument(
        "--update-function",
        default="",
        help="default: the object YAML's (auto: the calibrated likelihood, else tau2 / tau5)",
    )
    args = parser.parse_args(argv)
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        print("[demo] run through `make demo` (a private network namespace)", file=sys.stderr)
        return 2
    return run_demo(args)


if __name__ == "__main__":
    sys.exit(main())
