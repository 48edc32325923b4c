"""Decision latencies of the node graph, measured on the code paths the nodes run.

1. Actor: observation received -> grasp program ready to send, at |P| = 256 (mug lidar):
   LaserScan -> ranges (``scan_to_ranges``), validation + likelihood + Bayes
   (``ActorBelief.update``), grasp choice, grasp planning (IK), and the URScript programs of the
   grasp sequence (the driver in dry-run builds and checks them exactly as before sending).
   Target: under 50 ms. Baseline in the same run: rclpy serialize + deserialize of the same
   LaserScan (the cost of receiving it at all).
2. Helper: VOA of every configuration (``VoaPlanner.decide``) for the shipped models, against a
   bare posterior x score matmul of the same size in the same run (the arithmetic floor).

    .venv/bin/python bench/latency_bench.py [--objects mug marker ...] [--repeats 50]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SPECS = REPO / "ros2_ws" / "src" / "voa_core" / "voa_core" / "specs"


def _best_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def _artifact(spec: str, root: Path) -> Path:
    """The artifact of a shipped spec, rebuilt when the spec changed (as ``make demo`` does)."""
    from voa_bringup.demo import ensure_artifact

    return ensure_artifact(SPECS / f"{spec}.yaml", root / spec)


def actor_latency(model_dir: Path, repeats: int) -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import LaserScan

    from voa_actor.actor_node import scan_to_ranges
    from voa_actor.belief_tracker import ActorBelief
    from voa_actor.grasp_execution import GraspExecutor
    from voa_actor.grasp_planning import GraspGeometry, plan_grasp
    from voa_core.artifact import load_artifact
    from voa_core.transforms import yaw_matrix
    from voa_core.ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD, UR5E_HOME_Q
    from voa_drivers.ur.motion import URController

    model = load_artifact(model_dir)
    belief = ActorBelief(
        model.pose_set.weights,
        model.grasp_scores,
        model.similarity_input(),
        model.similarity_function("lidar_exp_norm"),
    )
    geometry = GraspGeometry(
        yaw_matrix(*DEFAULT_ACTOR_BASE_IN_WORLD),
        np.array([0.0, 0.0, 0.156, 0.0, 0.0, 0.0]),
        np.array(UR5E_HOME_Q),
    )
    executor = GraspExecutor(URController("127.0.0.1", dry_run=True), gripper=None)
    x, k = 0, 7
    lidar = model.lidar
    msg = LaserScan()
    msg.angle_min, msg.angle_increment = lidar.angle_min, lidar.angle_increment
    msg.range_min, msg.range_max = lidar.range_min, lidar.range_max
    msg.ranges = model.observations[x, k].tolist()
    wire = serialize_message(msg)

    def path() -> None:
        belief.reset()
        obs = scan_to_ranges(msg, model)
        belief.update(obs, x, "lidar")
        g, _ = belief.choose_grasp()
        plan = plan_grasp(model.grasps.poses[g], float(model.grasps.widths[g]), geometry)
        executor.execute(plan)

    def receive() -> None:
        deserialize_message(wire, LaserScan)

    path()  # warm-up (imports, caches)
    t_path = _best_ms(path, repeats)
    t_recv = _best_ms(receive, repeats)
    print(
        f"actor |P|={model.n_poses} |G|={model.n_grasps}: observation -> grasp programs "
        f"{t_path:.2f} ms (target 50 ms: {t_path / 50:.2f} of budget); LaserScan "
        f"deserialize {t_recv:.3f} ms; ratio {t_path / t_recv:.0f}x"
    )


def helper_latency(model_dir: Path, repeats: int, update: str) -> None:
    from voa_core.artifact import load_artifact
    from voa_helper.planner import VoaPlanner

    model = load_artifact(model_dir)
    stack = np.asarray(model.similarity[update], dtype=np.float64)
    planner = VoaPlanner(model.grasp_scores, stack)
    prior = np.asarray(model.pose_set.weights)
    t_dec = _best_ms(lambda: planner.decide(prior), repeats)
    b = np.ascontiguousarray(stack * prior[None, None, :])
    t_floor = _best_ms(lambda: b @ model.grasp_scores, repeats)
    print(
        f"helper {model.object_id:>15s}/{model.sensor_type:<5s} |X|={model.n_configs:<3d} "
        f"|P|={model.n_poses:<4d} |G|={model.n_grasps:<3d} {update:<16s} decide "
        f"{t_dec:7.2f} ms, matmul floor {t_floor:7.2f} ms, ratio {t_dec / t_floor:5.2f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--objects", nargs="*", default=["mug", "marker", "spray_flask", "mouse", "endstop_holder"]
    )
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--artifacts", default=str(REPO / "build" / "artifacts"))
    args = parser.parse_args()
    root = Path(args.artifacts)
    root.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory():
        actor_latency(_artifact("mug_lidar", root), args.repeats)
        for obj in args.objects:
            for sensor, update in (("lidar", "lidar_exp_norm"), ("depth", "depth_iou")):
                helper_latency(_artifact(f"{obj}_{sensor}", root), args.repeats, update)


if __name__ == "__main__":
    main()
