"""``voa lab ...``: the operator's commands for a lab day (#26).

One ``voa`` subcommand group (registered through the ``voa_core.cli`` entry point of this
package; voa_core itself never imports ROS), run in a second terminal next to
``ros2 launch voa_bringup lab.launch.py``. They read ``<data_dir>/session.yaml`` that the launch
wrote (:mod:`voa_bringup.lab_session`), so the usual call needs no argument:

``voa lab check``
    Pre-flight, nothing moves: the session and the artifact (object, sensor, the gripper it was
    built for, its grasps against the 2FG7's width range), the UR controller (dashboard
    reachable, robot mode RUNNING, safety NORMAL, remote control; RTDE state fresh), the 2FG7
    (device connected, width range), the sensor (scan rate, packet errors from
    ``/diagnostics``), the nodes of the launch, the TF of the actor arm and every
    ``/diagnostics`` status. A pass/fail table; exit 0 when every row passes.
``voa lab episode``
    Publishes an ``Episode`` with a fresh id, waits until the actor has reset its belief to
    the prior, and prints what to do next.
``voa lab placed``
    Prints the pose the helper chose for the sensor (x, y, yaw, height; RViz shows it as the
    ``voa/sensor_goal`` pose), waits for Enter (``--yes``: at once) and confirms the placement
    (``std_srvs/Trigger`` on ``voa_helper/sensor_placed``).
``voa lab label --category C --x X --y Y --yaw DEG``
    Records the true pose of the last episode (the nearest pose of the artifact's pose set is
    computed here) as a ``TruePose`` on ``voa/sim/true_pose``, the topic ``voa evaluate`` pairs
    with the observations, and in the session file. Refused when no recorder listens.
``voa lab recover``
    After a protective stop or an emergency stop: each step confirmed (unlock, or power on and
    brake release; open the gripper to release the object; lift 5 cm; move home slowly).
``voa lab status``
    The session, the episodes and labels, the nodes up and every ``/diagnostics`` status.

Why a ``voa`` group and not ROS 2 CLI verbs: the lab PC's ``voa`` is already the operator's
offline tool (``voa prepare``, ``voa evaluate``), the commands need the artifact and the
session file as much as the graph, and a group prints one table with the next step instead of
raw service replies. Its ROS parts are plain rclpy clients of the graph's own topics and
services (nothing the nodes do not offer to ``ros2 topic pub`` / ``ros2 service call`` too).

Exit codes: 0 done; 1 failed (a check failed, nothing to confirm, no recorder); 2 bad usage.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from voa_bringup.lab_session import (
    SessionError,
    default_data_dir,
    new_episode_id,
    read_session,
    update_session,
)

__all__ = ["Check", "add_parser", "format_table", "run"]

#: s to wait for the graph (discovery inside a fresh DDS domain takes up to a few seconds).
DISCOVERY_TIMEOUT_S = 20.0
#: LDS-01: 300 rpm = 5 revolutions (scans) per second; below this the rate check fails.
MIN_LIDAR_RATE_HZ = 4.0
#: RTDE state older than this (s) fails the freshness check.
MAX_RTDE_AGE_S = 0.1
#: Nodes of lab.launch.py with the lidar (the depth camera replaces lds01_driver).
LAB_NODES = ("voa_actor", "voa_helper")
#: s to wait after a protective stop before unlocking works (UR e-Series: 5 s).
UNLOCK_DELAY_S = 5.0


@dataclass
class Check:
    """One row of ``voa lab check``."""

    name: str
    ok: bool
    detail: str


def format_table(rows: list[Check]) -> str:
    """The pass/fail table (Markdown)."""
    lines = ["| check | result | detail |", "|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.name} | {'PASS' if r.ok else 'FAIL'} | {r.detail} |")
    return "\n".join(lines)


# --- the command line ------------------------------------------------------------------------
def add_parser(subparsers: Any) -> None:
    """Register ``voa lab`` and its subcommands."""
    lab = subparsers.add_parser("lab", help="the operator's commands on a lab day (docs/lab.md)")
    lab.add_argument(
        "--data-dir",
        default="",
        help="the launch's data_dir (default $VOA_DATA_DIR or ~/voa_data)",
    )
    lab.add_argument(
        "--timeout", type=float, default=DISCOVERY_TIMEOUT_S, help="s to wait for the graph"
    )
    sub = lab.add_subparsers(dest="lab_command", metavar="STEP")
    c = sub.add_parser("check", help="pre-flight: devices, sensor, artifact, nodes, TF")
    c.add_argument("--window", type=float, default=3.0, help="s of scans to measure the rate")
    c.add_argument("--no-devices", action="store_true", help="skip the UR and 2FG7 rows")
    e = sub.add_parser("episode", help="start an episode (publish an Episode with a fresh id)")
    e.add_argument("--id", default="", help="episode id (default <object>-lab-<UTC time>)")
    e.add_argument("--drop-point", type=float, nargs=2, metavar=("X", "Y"), default=None)
    e.add_argument("--drop-height", type=float, default=0.0, help="m above the table")
    p = sub.add_parser("placed", help="show where the sensor goes, then confirm its placement")
    p.add_argument("--yes", action="store_true", help="confirm without waiting for Enter")
    p.add_argument("--wait", type=float, default=120.0, help="s to wait for the helper's choice")
    lb = sub.add_parser("label", help="record the true pose of the last episode")
    lb.add_argument("--episode", default="", help="episode id (default: the last one)")
    lb.add_argument("--category", type=int, help="stable-pose category (voa show ARTIFACT)")
    lb.add_argument("--x", type=float, help="m, world")
    lb.add_argument("--y", type=float, help="m, world")
    lb.add_argument("--yaw", type=float, help="deg about world z")
    lb.add_argument("--pose-index", type=int, default=None, help="a pose of the set instead")
    r = sub.add_parser("recover", help="after a protective stop or e-stop: steps, confirmed")
    r.add_argument("--yes", action="store_true", help="do every step without asking")
    r.add_argument("--lift", type=float, default=0.05, help="m to lift after opening")
    sub.add_parser("status", help="session, episodes, nodes and diagnostics")
    lab.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``voa lab``."""
    step = getattr(args, "lab_command", None)
    if not step:
        print("usage: voa lab {check,episode,placed,label,recover,status} (docs/lab.md)")
        return 2
    data_dir = default_data_dir(args.data_dir)
    try:
        session = read_session(data_dir)
    except SessionError as exc:
        print(f"voa lab {step}: {exc}", file=sys.stderr)
        return 1
    handler: Callable[[argparse.Namespace, Path, dict[str, Any]], int] = {
        "check": _check,
        "episode": _episode,
        "placed": _placed,
        "label": _label,
        "recover": _recover,
        "status": _status,
    }[step]
    return handler(args, data_dir, session)


# --- ROS plumbing ------------------------------------------------------------------------------
class _Graph:
    """An rclpy node in the session's namespace, with waits that say what they waited for."""

    def __init__(self, session: dict[str, Any], timeout: float) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        ns = "/" + str(session.get("namespace") or "").strip("/")
        self.node = rclpy.create_node(f"voa_lab_operator_{os.getpid()}", namespace=ns,
                                      context=self.context)  # fmt: skip
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.timeout = float(timeout)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout: float | None = None) -> bool:
        end = time.monotonic() + (self.timeout if timeout is None else timeout)
        while not predicate():
            if time.monotonic() > end:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def node_names(self) -> set[str]:
        return {n for n, _ in self.node.get_node_names_and_namespaces()}

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def _count(text: str) -> int:
    try:
        return int(float(text))
    except ValueError:
        return 0


def _level(status: Any) -> int:
    """A DiagnosticStatus level as an int (rclpy gives the byte field as bytes)."""
    lv = status.level
    return int.from_bytes(lv, "little") if isinstance(lv, bytes) else int(lv)


def _resolve(graph: _Graph, name: str) -> str:
    from voa_core import names

    return names.resolve_name(name, graph.node.get_namespace())


# --- check -------------------------------------------------------------------------------------
def _actor_parameters(session: dict[str, Any]) -> dict[str, Any]:
    from voa_bringup.params import node_parameters

    files = [f for f in session.get("parameter_files", []) if Path(f).is_file()]
    return node_parameters(files, "voa_actor") if files else {}


def _artifact_rows(session: dict[str, Any], width_range_mm: tuple[float, float] | None) -> list:
    from voa_bringup.params import LAB_GRIPPERS, ParameterFileError, check_artifact
    from voa_core.artifact import load_artifact

    rows = []
    try:
        path = check_artifact(session["artifact_dir"], session["object_id"], session["sensor_type"])
        model = load_artifact(path)
    except (ParameterFileError, KeyError, ValueError, OSError) as exc:
        return [Check("artifact", False, str(exc))]
    g = model.gripper
    rows.append(
        Check(
            "artifact",
            g.name in LAB_GRIPPERS,
            f"{path}: {model.object_id} / {model.sensor_type}, gripper {g.name} "
            f"({g.min_width * 1000:.0f}-{g.max_width * 1000:.0f} mm)"
            + ("" if g.name in LAB_GRIPPERS else f"; the lab has {', '.join(LAB_GRIPPERS)}"),
        )
    )
    lo, hi = width_range_mm or (g.min_width * 1000.0, g.max_width * 1000.0)
    widths = np.asarray(model.grasps.widths, dtype=np.float64) * 1000.0
    bad = int(np.sum((widths < lo) | (widths > hi)))
    rows.append(
        Check(
            "grasp widths",
            bad == 0,
            f"{len(widths)} grasps {widths.min():.1f}-{widths.max():.1f} mm against "
            f"{lo:.1f}-{hi:.1f} mm ({'device' if width_range_mm else 'artifact'}): "
            + ("all fit" if bad == 0 else f"{bad} outside, the actor refuses them"),
        )
    )
    return rows


def _device_rows(session: dict[str, Any]) -> tuple[list[Check], tuple[float, float] | None]:
    from voa_drivers.twofg7 import TwoFG7Client
    from voa_drivers.ur import DashboardClient, RTDEClient

    params = _actor_parameters(session)
    host = str(session.get("robot_ip") or "")
    rows: list[Check] = []
    try:
        with DashboardClient(host, int(params.get("dashboard_port", 29999))) as dash:
            mode = dash.robotmode()
            safety = dash.safetystatus().value
            remote = dash.is_in_remote_control()
        rows.append(Check("UR dashboard", True, f"{host}: robot mode {mode}, safety {safety}"))
        rows.append(
            Check("UR robot mode", mode == "RUNNING", f"{mode} (power on, release the brakes)")
        )
        rows.append(Check("UR safety", safety == "NORMAL", safety))
        rows.append(Check("UR remote control", remote, "pendant in Remote" if remote else
                          "pendant in Local: switch to Remote (docs/lab.md)"))  # fmt: skip
    except Exception as exc:  # any driver error is a failed row, never a traceback
        rows.append(Check("UR dashboard", False, f"{host}: {type(exc).__name__}: {exc}"))
    try:
        rtde = RTDEClient(host, int(params.get("rtde_port", 30004)))
        try:
            rtde.connect()
            state = rtde.read_latest(timeout=1.0)
            if state is None:
                rows.append(Check("UR RTDE", False, f"{host}: no data package within 1 s"))
            else:
                age = rtde.age(state)
                rows.append(
                    Check(
                        "UR RTDE",
                        age <= MAX_RTDE_AGE_S,
                        f"state {age * 1000:.0f} ms old (max {MAX_RTDE_AGE_S * 1000:.0f} ms), "
                        f"q {np.array2string(state.actual_q, precision=2)}",
                    )
                )
        finally:
            rtde.close()
    except Exception as exc:
        rows.append(Check("UR RTDE", False, f"{host}: {type(exc).__name__}: {exc}"))
    gh = str(session.get("gripper_ip") or "")
    width: tuple[float, float] | None = None
    try:
        fg = TwoFG7Client(gh, int(params.get("gripper_port", 41414)))
        try:
            wr = fg.connect()
            width = (wr.min_width_mm, wr.max_width_mm)
            rows.append(
                Check(
                    "2FG7",
                    wr.source == "device",
                    f"{gh}: connected, width {wr.min_width_mm:.1f}-{wr.max_width_mm:.1f} mm "
                    f"({wr.source})",
                )
            )
        finally:
            fg.close()
    except Exception as exc:
        rows.append(Check("2FG7", False, f"{gh}: {type(exc).__name__}: {exc}"))
    return rows, width


def _graph_rows(graph: _Graph, session: dict[str, Any], window: float) -> list[Check]:
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import LaserScan
    from tf2_msgs.msg import TFMessage

    from voa_core import names
    from voa_ros_common.qos import QOS_LATCHED, QOS_SENSOR

    rows: list[Check] = []
    lidar = session.get("sensor_type") == "lidar"
    want = set(LAB_NODES) | ({names.LDS01_NODE} if lidar else {names.DEPTH_CAMERA_NODE})
    if session.get("bag"):
        want.add(names.RECORDER_NODE)
    graph.spin_until(lambda: want <= graph.node_names())
    missing = sorted(want - graph.node_names())
    rows.append(
        Check(
            "nodes",
            not missing,
            "missing: " + ", ".join(missing) if missing else ", ".join(sorted(want)),
        )  # fmt: skip
    )
    scans: list[float] = []
    diags: dict[str, Any] = {}
    statics: list[Any] = []

    first_lidar: dict[str, str] = {}

    def on_diag(msg: Any) -> None:
        for st in msg.status:
            diags[st.name] = st
            if st.name.endswith(": LDS-01") and not first_lidar:
                first_lidar.update({kv.key: kv.value for kv in st.values})

    graph.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS_TOPIC, on_diag, 50)
    graph.node.create_subscription(
        TFMessage, _resolve(graph, names.TF_STATIC_TOPIC), statics.append, QOS_LATCHED
    )
    if lidar:
        graph.node.create_subscription(
            LaserScan,
            _resolve(graph, names.SCAN_TOPIC),
            lambda _m: scans.append(time.monotonic()),
            QOS_SENSOR,
        )
    graph.spin(window)
    if lidar:
        rate = (len(scans) - 1) / (scans[-1] - scans[0]) if len(scans) > 2 else 0.0
        rows.append(
            Check(
                "lidar rate",
                rate >= MIN_LIDAR_RATE_HZ,
                f"{rate:.1f} Hz on {_resolve(graph, names.SCAN_TOPIC)} over {window:g} s "
                f"(LDS-01: 5 Hz; min {MIN_LIDAR_RATE_HZ:g})",
            )
        )
        st = next((s for n, s in diags.items() if n.endswith(": LDS-01")), None)
        if st is None:
            rows.append(Check("lidar packets", False, "no LDS-01 status on /diagnostics"))
        else:
            # Errors during the window (the counts since the driver started include the
            # partial revolution it joined the stream in).
            v = {kv.key: kv.value for kv in st.values}
            errors = {}
            for k in v:
                if k.startswith("rejects_") or k in ("checksum_rejects", "missing_packets"):
                    n = _count(v[k]) - _count(first_lidar.get(k, "0"))
                    if n:
                        errors[k] = n
            ok_n = _count(v.get("packets_ok", "0")) - _count(first_lidar.get("packets_ok", "0"))
            rows.append(
                Check(
                    "lidar packets",
                    not errors and v.get("state") == "streaming" and ok_n > 0,
                    f"state {v.get('state')}, {ok_n} packets ok in the window"
                    + (f", errors {errors}" if errors else ", no errors"),
                )
            )
    frames = {(t.header.frame_id, t.child_frame_id) for m in statics for t in m.transforms}
    rows.append(
        Check(
            "TF",
            (names.WORLD_FRAME, "base_link") in frames,
            "tf_static: " + (", ".join(f"{a}->{b}" for a, b in sorted(frames)) or "nothing"),
        )
    )
    bad = {n: s.message for n, s in diags.items() if _level(s) == 2}
    rows.append(
        Check(
            "diagnostics",
            bool(diags) and not bad,
            f"{len(diags)} statuses" + (f", ERROR: {bad}" if bad else ", none ERROR")
            if diags
            else "no /diagnostics received",
        )
    )
    return rows


def _check(args: argparse.Namespace, data_dir: Path, session: dict[str, Any]) -> int:
    rows = [
        Check(
            "session",
            True,
            f"{data_dir / 'session.yaml'}: execution {session.get('execution')}, bag "
            f"{session.get('bag') or '(not recording)'}",
        )
    ]
    width = None
    if not args.no_devices:
        dev, width = _device_rows(session)
        rows += dev
    rows += _artifact_rows(session, width)
    graph = _Graph(session, args.timeout)
    try:
        rows += _graph_rows(graph, session, args.window)
    finally:
        graph.close()
    print(format_table(rows))
    failed = [r.name for r in rows if not r.ok]
    if failed:
        print(f"\nFAILED: {', '.join(failed)} (docs/lab.md, troubleshooting)")
        return 1
    nxt = (
        "a dry run first: relaunch with execution:=dry_run"
        if session.get("execution") == "ur"
        else "dry run: `voa lab episode`"
    )
    print(f"\nall {len(rows)} checks pass; next: {nxt}")
    return 0


# --- episode -----------------------------------------------------------------------------------
def _episode(args: argparse.Namespace, data_dir: Path, session: dict[str, Any]) -> int:
    from voa_core import names
    from voa_core.artifact import load_artifact
    from voa_interfaces.msg import Episode, PoseBelief
    from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE

    obj = str(session["object_id"])
    taken = {str(e.get("id")) for e in session.get("episodes", [])}
    episode_id = args.id or new_episode_id(obj, taken)
    if episode_id in taken:
        print(f"voa lab episode: episode id {episode_id!r} already used today", file=sys.stderr)
        return 1
    if args.drop_point is not None:
        drop = [float(v) for v in args.drop_point]
    else:
        spec = load_artifact(session["artifact_dir"]).spec
        drop = [float(v) for v in spec.get("drop_point", [0.0, 0.0])]
    graph = _Graph(session, args.timeout)
    try:
        pub = graph.node.create_publisher(
            Episode, _resolve(graph, names.EPISODE_TOPIC), QOS_RELIABLE
        )
        beliefs: list[Any] = []
        graph.node.create_subscription(
            PoseBelief, _resolve(graph, names.ACTOR_BELIEF_TOPIC), beliefs.append, QOS_LATCHED
        )
        # The actor and the helper listen to the episode; the helper starts on the actor's prior.
        if not graph.spin_until(lambda: pub.get_subscription_count() >= 2):
            print(
                f"voa lab episode: {pub.get_subscription_count()} subscriber(s) of "
                f"{pub.topic_name} after {args.timeout:g} s (the actor and the helper must "
                "run: is lab.launch.py up in this namespace and ROS_DOMAIN_ID?)",
                file=sys.stderr,
            )
            return 1
        msg = Episode()
        msg.header.stamp = graph.node.get_clock().now().to_msg()
        msg.header.frame_id = names.WORLD_FRAME
        msg.episode_id = episode_id
        msg.object_id = obj
        msg.drop_point.x, msg.drop_point.y = drop
        msg.drop_height = float(args.drop_height)
        msg.seed = 0
        pub.publish(msg)
        started = graph.spin_until(
            lambda: any(b.episode_id == episode_id and b.source == "prior" for b in beliefs)
        )
    finally:
        graph.close()
    episodes = [*session.get("episodes", []), {"id": episode_id, "started_utc": _utc()}]
    update_session(data_dir, episodes=episodes)
    if not started:
        print(f"voa lab episode: published {episode_id}, but the actor did not reset its belief")
        return 1
    print(
        f"episode {episode_id} started ({obj} dropped at ({drop[0]:.3f}, {drop[1]:.3f}) m).\n"
        "next:\n"
        "  1. the helper decides (a few seconds); if it asks for the sensor, `voa lab placed`\n"
        "     prints where to put it and confirms the placement;\n"
        "  2. the actor grasps (watch the arm, e-stop within reach);\n"
        "  3. `voa lab label --category C --x X --y Y --yaw DEG` records where the object lay."
    )
    return 0


def _utc() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _last_episode(session: dict[str, Any], chosen: str = "") -> str | None:
    if chosen:
        return chosen
    eps = session.get("episodes", [])
    return str(eps[-1]["id"]) if eps else None


# --- placed ------------------------------------------------------------------------------------
def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _placed(args: argparse.Namespace, data_dir: Path, session: dict[str, Any]) -> int:
    from std_srvs.srv import Trigger

    from voa_core import names
    from voa_interfaces.msg import SensorChoice
    from voa_ros_common.qos import QOS_LATCHED

    episode_id = _last_episode(session)
    if episode_id is None:
        print("voa lab placed: no episode started (`voa lab episode`)", file=sys.stderr)
        return 1
    graph = _Graph(session, args.timeout)
    try:
        choices: list[Any] = []
        graph.node.create_subscription(
            SensorChoice, _resolve(graph, names.SENSOR_CHOICE_TOPIC), choices.append, QOS_LATCHED
        )

        def mine() -> Any:
            return next((c for c in reversed(choices) if c.episode_id == episode_id), None)

        if not graph.spin_until(lambda: mine() is not None, args.wait):
            print(
                f"voa lab placed: no sensor choice for {episode_id} within {args.wait:g} s",
                file=sys.stderr,
            )
            return 1
        choice = mine()
        if not choice.assist:
            print(
                f"{episode_id}: the helper does not ask for the sensor ({choice.reason}); "
                "nothing to place, the actor grasps on its prior"
            )
            return 1
        p, q = choice.sensor_pose.position, choice.sensor_pose.orientation
        print(
            f"{episode_id}: place the {choice.sensor_type} at configuration "
            f"{choice.config_index}:\n"
            f"  x {p.x:+.3f} m, y {p.y:+.3f} m (world), height {p.z:.3f} m above the table,\n"
            f"  yaw {math.degrees(_yaw(q)):+.1f} deg (the sensor's +x, about world z from +x "
            "towards +y)\n"
            f"  RViz: the pose on {_resolve(graph, names.SENSOR_GOAL_TOPIC)} "
            "('sensor goal' display); docs/lab.md 'Placing the LDS-01'."
        )
        if not args.yes:
            input("press Enter once the sensor stands there ... ")
        client = graph.node.create_client(
            Trigger, f"{_resolve(graph, names.HELPER_NODE)}/sensor_placed"
        )
        if not graph.spin_until(client.service_is_ready):
            print(f"voa lab placed: service {client.srv_name} not available", file=sys.stderr)
            return 1
        future = client.call_async(Trigger.Request())
        if not graph.spin_until(future.done):
            print(f"voa lab placed: no answer from {client.srv_name}", file=sys.stderr)
            return 1
        res = future.result()
    finally:
        graph.close()
    if not res.success:
        print(
            f"voa lab placed: the helper refused ({res.message}): it no longer waits (its "
            "move_timeout ran out, it declined, or the episode ended)",
            file=sys.stderr,
        )
        return 1
    print(f"placement confirmed ({res.message}); the helper observes and sends the scan")
    return 0


# --- label -------------------------------------------------------------------------------------
def _label(args: argparse.Namespace, data_dir: Path, session: dict[str, Any]) -> int:
    from voa_core import names
    from voa_core.artifact import load_artifact
    from voa_core.likelihood_fit import nearest_pose_index
    from voa_interfaces.msg import TruePose
    from voa_ros_common.qos import QOS_RELIABLE

    episode_id = _last_episode(session, args.episode)
    if episode_id is None:
        print("voa lab label: no episode started (`voa lab episode`)", file=sys.stderr)
        return 1
    model = load_artifact(session["artifact_dir"])
    poses = model.pose_set.as_array()  # (P, 4): category, yaw, x, y
    if args.pose_index is not None:
        if not 0 <= args.pose_index < len(poses):
            print(f"voa lab label: --pose-index in [0, {len(poses)})", file=sys.stderr)
            return 2
        k, dist = int(args.pose_index), 0.0
        cat, yaw, x, y = (float(v) for v in poses[k])
    else:
        if None in (args.category, args.x, args.y, args.yaw):
            print("voa lab label: give --category, --x, --y and --yaw (or --pose-index)")
            return 2
        cat, yaw, x, y = float(args.category), math.radians(args.yaw), args.x, args.y
        try:
            idx, d = nearest_pose_index(np.array([[cat, yaw, x, y]]), poses)
        except ValueError as exc:
            print(f"voa lab label: {exc}", file=sys.stderr)
            return 2
        k, dist = int(idx[0]), float(d[0])
    msg = TruePose()
    msg.header.frame_id = names.WORLD_FRAME
    msg.episode_id = episode_id
    msg.object_id = model.object_id
    msg.category = int(cat)
    msg.yaw, msg.x, msg.y = float(yaw), float(x), float(y)
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    msg.nearest_pose_index = k
    graph = _Graph(session, args.timeout)
    try:
        pub = graph.node.create_publisher(
            TruePose, _resolve(graph, names.TRUE_POSE_TOPIC), QOS_RELIABLE
        )
        if session.get("bag") and not graph.spin_until(lambda: pub.get_subscription_count() > 0):
            print(
                f"voa lab label: nobody records {pub.topic_name} (is the recorder up?): the "
                "label would be lost",
                file=sys.stderr,
            )
            return 1
        msg.header.stamp = graph.node.get_clock().now().to_msg()
        pub.publish(msg)
        graph.spin(1.0)  # let the reliable writer deliver before the node goes
    finally:
        graph.close()
    eps = session.get("episodes", [])
    for e in eps:
        if e.get("id") == episode_id:
            e["label"] = {
                "category": int(cat),
                "x": float(x),
                "y": float(y),
                "yaw_deg": math.degrees(yaw),
                "nearest_pose_index": k,
                "distance_m": dist,
            }
    update_session(data_dir, episodes=eps)
    print(
        f"{episode_id}: true pose category {int(cat)}, ({x:.3f}, {y:.3f}) m, yaw "
        f"{math.degrees(yaw):.1f} deg -> pose {k} of the set ({dist * 1000:.1f} mm away); "
        f"recorded in {session.get('bag') or '(no bag)'}"
    )
    return 0


# --- recover -----------------------------------------------------------------------------------
def _confirm(args: argparse.Namespace, text: str) -> bool:
    print(f"- {text}")
    if args.yes:
        return True
    return input("  do it? [y/N] ").strip().lower() in ("y", "yes")


def _recover(args: argparse.Namespace, data_dir: Path, session: dict[str, Any]) -> int:
    from voa_core.ur5e_constants import UR5E_HOME_Q
    from voa_core.ur5e_kinematics import (
        forward_kinematics,
        matrix_to_pose_vector,
        pose_vector_to_matrix,
    )
    from voa_drivers.twofg7 import TwoFG7Client
    from voa_drivers.ur import DashboardClient, SafetyLimits, URController

    params = _actor_parameters(session)
    host = str(session.get("robot_ip") or "")
    print(
        "Recovery (docs/lab.md, 'After a stop'): every step asks first. Keep the e-stop "
        "within reach and a hand under the object."
    )
    with DashboardClient(host, int(params.get("dashboard_port", 29999))) as dash:
        safety = dash.safetystatus().value
        mode = dash.robotmode()
        print(f"controller {host}: safety {safety}, robot mode {mode}")
        if safety in ("ROBOT_EMERGENCY_STOP", "SYSTEM_EMERGENCY_STOP"):
            print("- release the emergency stop button (turn it) and clear the cause; then rerun")
            return 1
        if safety == "PROTECTIVE_STOP":
            if not _confirm(args, "the cause is cleared (collision, payload): unlock"):
                return 1
            time.sleep(UNLOCK_DELAY_S)  # e-Series: unlocking works 5 s after the stop
            # ur/ has no public power/brake calls yet (another engineer's files): _expect.
            print(f"  {dash.unlock_protective_stop()}; {dash.close_safety_popup()}")
        if mode in ("POWER_OFF", "IDLE", "POWER_ON", "BOOTING"):
            if not _confirm(args, f"robot mode {mode}: power on and release the brakes"):
                return 1
            print(f"  {dash._expect('power on', 'Powering on')}")
            print(f"  {dash._expect('brake release', 'Brake releasing')}")
            deadline = time.monotonic() + 60.0
            while dash.robotmode() != "RUNNING":
                if time.monotonic() > deadline:
                    print("  robot mode not RUNNING after 60 s: check the pendant")
                    return 1
                time.sleep(0.5)
        if dash.safetystatus().value != "NORMAL":
            print(f"  safety {dash.safetystatus().value}: clear it on the pendant, then rerun")
            return 1
    safety_params = dict(params.get("safety") or {})
    safety_params["tcp_offset"] = params.get("tcp_offset", [0.0, 0.0, 0.175, 0.0, 0.0, 0.0])
    limits = SafetyLimits.from_parameters(safety_params)
    fg = TwoFG7Client(str(session.get("gripper_ip") or ""), int(params.get("gripper_port", 41414)))
    ur = URController(
        host,
        limits=limits,
        script_port=int(params.get("script_port", 30002)),
        rtde_port=int(params.get("rtde_port", 30004)),
        dashboard_port=int(params.get("dashboard_port", 29999)),
        joint_speed=0.3,
        tool_speed=0.05,
        **(
            {"clock_drift": float(params["rtde_clock_drift"])}
            if "rtde_clock_drift" in params
            else {}
        ),
    )
    try:
        fg.connect()
        ur.connect()
        if _confirm(args, "open the gripper to release the object (hold it)"):
            print(f"  opened to {fg.release():.1f} mm")
        if _confirm(args, f"lift the tool {args.lift * 100:.0f} cm straight up (5 cm/s)"):
            # From the joints and tcp_offset (the TCP every program sets), not the controller's
            # actual_TCP_pose, which uses whatever TCP the installation had before.
            t = forward_kinematics(np.asarray(ur.state().actual_q)) @ pose_vector_to_matrix(
                limits.tcp_offset
            )
            t[2, 3] += float(args.lift)
            pose = matrix_to_pose_vector(t)
            ur.movel(pose, speed=0.05)
            print("  lifted")
        home = params.get("home_q", list(UR5E_HOME_Q))
        if _confirm(args, "move home slowly (0.3 rad/s)"):
            ur.movej(home, speed=0.3)
            print("  home")
    except Exception as exc:
        print(f"voa lab recover: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    finally:
        ur.close()
        fg.close()
    print("recovered: `voa lab check`, then the next `voa lab episode`")
    return 0


# --- status ------------------------------------------------------------------------------------
def session_summary(data_dir: Path, session: dict[str, Any]) -> str:
    """What ``voa lab status`` prints of ``session.yaml``: the set-up, the bag being recorded,
    every bag of the day's launches (the lab launch respawns the recorder into ``<bag>_r2``,
    ...) with the recorder's state, and each episode's label."""
    lines = [
        f"session {data_dir / 'session.yaml'}: {session.get('object_id')} / "
        f"{session.get('sensor_type')}, execution {session.get('execution')}, gripper "
        f"{session.get('gripper')}, started {session.get('started_utc')}",
        f"bag {session.get('bag') or '(not recording)'}"
        + (f" (recorder {session['recorder']})" if session.get("recorder") else ""),
    ]
    bags = [str(b) for b in session.get("bags") or []]
    if len(bags) > 1 or (bags and bags[0] != session.get("bag")):
        lines.append(f"bags of this session ({len(bags)}): " + ", ".join(bags))
    for e in session.get("episodes", []):
        lab = e.get("label")
        lines.append(
            f"  {e['id']}: "
            + (
                f"labelled pose {lab['nearest_pose_index']} (category {lab['category']})"
                if lab
                else "not labelled"
            )
        )
    return "\n".join(lines)


def _status(args: argparse.Namespace, data_dir: Path, session: dict[str, Any]) -> int:
    from diagnostic_msgs.msg import DiagnosticArray

    from voa_core import names

    print(session_summary(data_dir, session))
    graph = _Graph(session, args.timeout)
    try:
        diags: dict[str, Any] = {}
        graph.node.create_subscription(
            DiagnosticArray,
            names.DIAGNOSTICS_TOPIC,
            lambda m: diags.update({s.name: s for s in m.status}),
            50,
        )
        want = set(LAB_NODES) | {names.RECORDER_NODE} if session.get("bag") else set(LAB_NODES)
        graph.spin_until(lambda: want <= graph.node_names(), 5.0)
        graph.spin(2.5)
        print("nodes: " + ", ".join(sorted(graph.node_names() - {graph.node.get_name()})))
        for name, st in sorted(diags.items()):
            level = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}.get(_level(st), "?")
            print(f"  {level:5s} {name}: {st.message}")
    finally:
        graph.close()
    return 0
