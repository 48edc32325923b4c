"""Soak run (#13): simulated episodes with hardware faults injected at random steps.

    .venv/bin/python bench/soak.py --episodes 50 --seed 0 --out /tmp/soak

The script re-executes itself inside the private network namespace (``scripts/netns_run.sh``,
loopback only: it starts ROS nodes) and there in its own mount namespace, where a small tmpfs
holds the bags (so "disk nearly full" is a real file system running out of space).

The graph is the simulated lab, started as ``make demo`` starts it (separate processes, the
launch files' parameter files of :func:`voa_bringup.params.parameter_files`):

* ``sim_world`` (:mod:`soak_sim_world`: the simulator node plus a fault port) with the
  simulated UR controller and 2FG7 on loopback; its scans are remapped off the graph;
* ``lds01_driver`` (the lab's LDS-01 node with ``lab.yaml``'s parameters) on a pty fed with the
  simulator's scans as LDS-01 revolutions (:mod:`soak_lidar`): the graph's ``scan``; it is
  respawned after ``SENSOR_RESPAWN_DELAY_S`` when it exits, as ``lab.launch.py`` does;
* ``helper``, ``actor`` (``execution: ur``: the URScript/RTDE driver and 2FG7 client against
  the simulated controller), ``recorder`` (bags on the tmpfs).

Per episode one fault is drawn from a seeded RNG (kinds in balanced random order, the step and
its parameters at random) and injected through the real mechanism:

==========================  ====================================================================
``ur_socket_drop``          the controller closes the script + RTDE (or also dashboard) sockets at
                            a random point of a random grasp motion, or while the arm is idle
``ur_protective_stop``      a protective stop at a random point of a random grasp motion (the
                            soak, as the operator, unlocks it over the dashboard afterwards)
``ur_program_abort``        the running program ends with a runtime exception there
``ur_half_open``            the RTDE connection stays open, no FIN, and its packets stop there
``ur_slow_drip``            the RTDE server sends on, 10-40 bytes/s, on the open connection
``gripper_unreachable``     the 2FG7 unplugged from its Compute Box, or every XML-RPC call
                            failing, from the open, the close or the lift on
``lidar_unplug``            the LDS-01's pty vanishes at the drop, decision, placement or
                            observation, and comes back 1-12 s later
``helper_killed``           SIGKILL to the helper at a random step; restarted 2 s later
``disk_nearly_full``        a ballast file leaves less than the recorder's ``min_free_mb`` on the
                            bag file system; after the episode the ballast is removed and a new
                            recorder starts a new bag (the lab launch does not respawn it)
==========================  ====================================================================

After each episode the soak acts as the operator: clears the fault, unlocks a protective stop,
brings the arm home if it stopped elsewhere, and waits until the graph is matched again.

Report (stdout table, ``soak.json``, ``soak.md`` in ``--out``): episodes, faults of each kind
(armed / fired), episodes that ended with a ``GraspOutcome`` and a reason (or a success),
messages published (received by the soak's own subscriptions to the recorded topics; for
``scan`` also the LDS-01 driver's own count) vs recorded (read back from the bags), node
restarts, peak RSS (``VmHWM``) per node at the start and at the end. The exit code is 0 only
when every condition of :func:`soak_checks.exit_problems` holds (``--break`` breaks one on
purpose, to see it fail). ``raw.json`` keeps what the report is made of (every message the
soak received, the episodes, the bookkeeping); ``--reanalyse DIR`` makes the report again from
it and the bags.
"""

from __future__ import annotations

import argparse
import ast
import collections
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import soak_checks as checks  # noqa: E402 (bench/ on the path first)
from soak_checks import MOTIONS  # noqa: E402

FAULT_KINDS = (
    "ur_socket_drop",
    "ur_protective_stop",
    "ur_program_abort",
    "ur_half_open",
    "ur_slow_drip",
    "gripper_unreachable",
    "lidar_unplug",
    "helper_killed",
    "disk_nearly_full",
)
GRIPPER_STEPS = {"open": -1, "close": 1, "lift": 2}  # armed at: at once, approach, lift motion
LIDAR_STEPS = ("drop", "decision", "placement", "observation")
HELPER_STEPS = ("drop", "decision", "placement", "grasp")
DISK_STEPS = ("drop", "decision", "observation", "grasp")
SIM_SCAN_TOPIC = "/soak/sim_scan"
FAULT_CMD = "/soak/fault_cmd"  # soak_sim_world.FAULT_CMD_TOPIC (checked at start)
#: The kinds the simulator's fault port arms (soak_sim_world.SIM_FAULT_KINDS, checked at start).
SIM_FAULT_KINDS = (
    "ur_socket_drop",
    "ur_protective_stop",
    "ur_program_abort",
    "ur_half_open",
    "ur_slow_drip",
    "gripper_unreachable",
)

TIMEOUT_START = 120.0  # s: every node up and matched (two shared cores, MuJoCo + artifacts)
TIMEOUT_EPISODE = 240.0  # s: decision 15 + observation 30 + the grasp's motion timeouts, margin
TIMEOUT_READY = 90.0  # s: the graph matched again after restarts
HELPER_RESTART_DELAY_S = 2.0  # s between the SIGKILL and the new helper process
WINDOW_TAIL_S = 1.0  # s after the outcome still counted in the episode's message window
UNLOCK_DELAY_S = 5.0  # s: the controller refuses to unlock a protective stop sooner
RECOVERY_ATTEMPTS = 2  # the operator's recovery is tried again once after a failure
RECOVERY_RETRY_S = 3.0  # s between the two attempts
OWN_PROGRAM_WAIT_S = 5.0  # s the operator waits for its lift program to end before homing
HOME_TOL_RAD = 0.01
#: The recorder's error line when it stops on low free space (voa_recording.recorder_node):
#: bag messages, those written at the close, the stop time (system clock, ns) and the messages
#: received after it (counted, not written).
RECORDER_STOP_RE = re.compile(
    r"\[(?P<sec>\d+)\.(?P<frac>\d+)\].*recording stopped: .*the bag is closed with "
    r"(?P<n>\d+) messages \(the last (?P<b>\d+) written now\): every message received "
    r"before the stop at (?P<stop>\d+) ns \(system clock\) is in it; (?P<k>\d+) messages "
    r"received after the stop are not recorded"
)


def _respawn_delay() -> float:
    """``SENSOR_RESPAWN_DELAY_S`` of ``lab.launch.py`` (read from the file: one source)."""
    path = REPO / "ros2_ws" / "src" / "voa_bringup" / "launch" / "lab.launch.py"
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "SENSOR_RESPAWN_DELAY_S" for t in node.targets
        ):
            return float(ast.literal_eval(node.value))
    raise RuntimeError(f"no SENSOR_RESPAWN_DELAY_S in {path}")


# --------------------------------------------------------------------------------- namespaces
def _in_private_netns() -> bool:
    try:
        lines = Path("/proc/self/net/dev").read_text().splitlines()[2:]
    except OSError:
        return False
    ifaces = sorted(line.split(":", 1)[0].strip() for line in lines)
    return ifaces == ["lo"] and os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"


def _reexec(argv: list[str]) -> int:
    """Run this script again inside the private network namespace and a mount namespace."""
    env = dict(os.environ, VOA_SOAK_MNTNS="1")
    me = [sys.executable, str(Path(__file__).resolve()), *argv]
    if _in_private_netns():
        cmd = ["unshare", "-m", "--", *me]
    else:
        cmd = ["bash", str(REPO / "scripts" / "netns_run.sh"), "unshare", "-m", "--", *me]
    return subprocess.run(cmd, env=env, cwd=REPO).returncode


def _mount_tmpfs(path: Path, size_mb: int) -> None:
    path.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_mb}m,mode=0755", "soak_bags", str(path)],
        check=True,
    )


# --------------------------------------------------------------------------------- faults
@dataclass
class Fault:
    """One fault of one episode: what, where, and what happened."""

    kind: str
    step: str
    motion: int = -1  # simulator faults: the grasp motion index (-1 at once)
    fraction: float = 0.0  # of that motion's duration
    variant: str = ""
    delay_s: float = 0.0  # after the step's trigger
    duration_s: float = 0.0  # lidar: unplugged this long
    rate_bps: float = 0.0  # ur_slow_drip: the RTDE server's bytes per second
    fired: bool = False
    fired_at: float | None = None
    detail: dict[str, Any] = field(default_factory=dict)


def draw_faults(
    n: int, rng: np.random.Generator, kinds_drawn: tuple[str, ...] = FAULT_KINDS
) -> list[Fault]:
    """``n`` faults: the kinds in balanced blocks (each block a random permutation of all
    kinds, so every kind occurs), each with a random step and parameters."""
    kinds: list[str] = []
    while len(kinds) < n:
        kinds += [kinds_drawn[i] for i in rng.permutation(len(kinds_drawn))]
    out = []
    for kind in kinds[:n]:
        if kind.startswith("ur_"):
            # a socket drop may also come while the arm is idle (before the episode): the
            # driver must reconnect before its next motion
            n_steps = len(MOTIONS) + (kind == "ur_socket_drop")
            m = int(rng.integers(n_steps))
            step = MOTIONS[m] if m < len(MOTIONS) else "idle"
            m = m if m < len(MOTIONS) else -1
            f = Fault(kind, step, motion=m, fraction=float(rng.uniform(0.1, 0.9)))
            if kind == "ur_socket_drop":
                f.variant = "all" if rng.random() < 0.5 else "script+rtde"
            elif kind == "ur_slow_drip":
                # well below the stream's ~40 kB/s: a package takes more than the driver's
                # 1 s stale limit to arrive, yet bytes keep coming
                f.rate_bps = float(rng.uniform(10.0, 40.0))
                f.variant = f"{f.rate_bps:.0f} B/s"
        elif kind == "gripper_unreachable":
            step = str(rng.choice(list(GRIPPER_STEPS)))
            f = Fault(kind, step, motion=GRIPPER_STEPS[step], fraction=float(rng.uniform(0.2, 0.9)))
            f.variant = "unplugged" if rng.random() < 0.5 else "xmlrpc_faults"
        elif kind == "lidar_unplug":
            step = str(rng.choice(LIDAR_STEPS))
            # after the goal the helper takes the first scan 0.25 s (settle_time) after the
            # sensor arrived: "observation" unplugs inside that wait
            lo, hi = {"placement": (0.0, 0.05), "observation": (0.05, 0.3)}.get(step, (0.0, 1.0))
            f = Fault(kind, step, delay_s=float(rng.uniform(lo, hi)))
            f.duration_s = float(rng.uniform(1.0, 12.0))
        elif kind == "helper_killed":
            f = Fault(kind, str(rng.choice(HELPER_STEPS)), delay_s=float(rng.uniform(0.0, 1.5)))
        else:
            f = Fault(kind, str(rng.choice(DISK_STEPS)), delay_s=float(rng.uniform(0.0, 1.0)))
        out.append(f)
    return out


# --------------------------------------------------------------------------------- helpers
def node_section(files: list[Path], node: str) -> dict[str, Any]:
    """The ``ros__parameters`` the files set for ``node`` (plain or ``/**/`` wildcard key),
    merged in order."""
    merged: dict[str, Any] = {}
    for f in files:
        data = yaml.safe_load(Path(f).read_text()) or {}
        for key, section in data.items():
            if key == node or key.split("/")[-1] == node:
                merged.update((section or {}).get("ros__parameters", {}))
    return merged


def proc_memory(pid: int) -> dict[str, float]:
    """``VmHWM`` (peak RSS) and ``VmRSS`` of a process, MB (= 2^20 bytes)."""
    out: dict[str, float] = {}
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            key, _, value = line.partition(":")
            if key in ("VmHWM", "VmRSS"):
                out[key] = int(value.split()[0]) / 1024.0
    except OSError:
        pass
    return out


def free_mb(path: Path) -> float:
    return shutil.disk_usage(path).free / 1e6


# --------------------------------------------------------------------------------- the soak
class Soak:
    """The node graph, the soak's probe node, the episode loop and the bookkeeping."""

    def __init__(self, args: argparse.Namespace, out: Path, disk: Path) -> None:
        self.args = args
        self.out = out
        self.disk = disk
        self.logs = out / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.respawn_delay = _respawn_delay()
        self.procs: dict[str, Any] = {}
        self.generation: collections.Counter[str] = collections.Counter()
        self.restarts: dict[str, list[dict[str, Any]]] = collections.defaultdict(list)
        self.exits: list[dict[str, Any]] = []
        self.timers: list[tuple[float, str, Callable[[], None]]] = []
        self.bags: list[Path] = []
        #: (topic, soak receive ns, sha1, source ns, publication sequence number)
        self.published: list[tuple[str, int, str, int, int]] = []
        #: the LDS-01 driver's own count (its /diagnostics ``scans_published``) per process
        self.lds01_published: dict[int, int] = {}
        self.feed_lidar = True
        self.last_scan_t = 0.0
        self.fault_events: list[dict[str, Any]] = []
        self.inbox: dict[str, list[Any]] = collections.defaultdict(list)
        self.ballast = disk / "ballast.bin"
        self.peaks: dict[str, list[dict[str, Any]]] = collections.defaultdict(list)

    # -- processes -------------------------------------------------------------------------
    def _argv(self, name: str) -> list[str]:
        from voa_bringup.params import parameter_files, params_file_args
        from voa_bringup.processes import python_node
        from voa_core import names

        a = self.args
        sim_files = parameter_files("sim", a.object, a.sensor)
        lab_files = parameter_files("lab", a.object, a.sensor)
        common = {"artifact_dir": str(self.artifact)}
        if name == "sim_world":
            remap = ["-r", f"{names.SCAN_TOPIC}:={SIM_SCAN_TOPIC}"]
            params = {**common, "twin_profile": a.profile}
            argv = python_node("x", *params_file_args(sim_files), *remap, params=params)
            return [sys.executable, str(REPO / "bench" / "soak_sim_world.py"), *argv[3:]]
        if name == "lds01_driver":
            # lab.yaml, as lab.launch.py: its lds01_driver section; the port is the pty link
            return python_node(
                "voa_helper.lds01_node",
                *params_file_args(lab_files[:1]),
                params={"port": str(self.lidar.link)},
            )
        if name == "helper":
            return python_node(
                "voa_helper.helper_node", *params_file_args(sim_files), params=common
            )
        if name == "actor":
            # --break dry_run: the actor plans only, so its outcomes' reason is "dry_run"
            dry = {"execution": "dry_run"} if "dry_run" in a.breaks else {}
            return python_node(
                "voa_actor.actor_node", *params_file_args(sim_files), params={**common, **dry}
            )
        if name == "recorder":
            bag = self.disk / f"bag_{len(self.bags):03d}"
            self.bags.append(bag)
            return python_node(
                "voa_recording.recorder_node",
                params={"output": str(bag), "min_free_mb": float(a.min_free_mb)},
            )
        raise KeyError(name)

    def start(self, name: str, why: str = "") -> None:
        from voa_bringup.processes import NodeProcess

        gen = self.generation[name]
        log = self.logs / (f"{name}.log" if gen == 0 else f"{name}.{gen}.log")
        self.procs[name] = NodeProcess(name, self._argv(name), log).start()
        if gen > 0:
            self.restarts[name].append({"t": time.time(), "why": why, "episode": self.episode_id})
        self.generation[name] += 1

    def kill(self, name: str) -> None:
        proc = self.procs[name]
        # the peak of this process, which the end-of-run figure cannot show
        self.peaks[name].append(
            {
                "generation": self.generation[name] - 1,
                "episode": self.episode_id,
                **proc_memory(proc.pid),
            }
        )
        os.killpg(proc.pid, signal.SIGKILL)
        proc.popen.wait(10.0)

    def _check_processes(self) -> None:
        """Note every exit; respawn the LDS-01 driver as lab.launch.py does (any exit, after
        the respawn delay); restart any other node that died without the soak killing it."""
        for name, proc in list(self.procs.items()):
            if proc.alive() or getattr(proc, "_noted", False):
                continue
            proc._noted = True  # type: ignore[attr-defined]
            code = proc.popen.returncode
            planned = getattr(proc, "_planned", False)
            self.exits.append(
                {
                    "node": name,
                    "code": code,
                    "planned": planned,
                    "episode": self.episode_id,
                    "t": time.time(),
                    "log": str(proc.log_path),
                    "log_tail": "" if planned else proc.log_text()[-1500:],
                }
            )
            print(f"[soak] {name} exited with code {code} ({self.episode_id})", flush=True)
            if name == "lds01_driver":
                self.later(
                    self.respawn_delay,
                    "respawn lds01_driver",
                    lambda code=code: self.start("lds01_driver", f"respawn after exit {code}"),
                )
            elif not planned and name != "recorder":
                self.later(
                    1.0,
                    f"restart {name}",
                    lambda name=name, code=code: self.start(name, f"crashed (exit {code})"),
                )

    def later(self, delay: float, what: str, fn: Callable[[], None]) -> None:
        self.timers.append((time.monotonic() + delay, what, fn))

    def _run_timers(self) -> None:
        now = time.monotonic()
        due = [t for t in self.timers if t[0] <= now]
        self.timers = [t for t in self.timers if t[0] > now]
        for _, _, fn in due:
            fn()

    # -- ROS side ------------------------------------------------------------------------
    def _setup_probe(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import LaserScan
        from soak_sim_world import FAULT_CMD_TOPIC, FAULT_EVENTS_TOPIC, QOS_FAULTS
        from std_msgs.msg import String

        from voa_core import names
        from voa_interfaces.msg import Assistance, Episode, GraspOutcome, SensorChoice
        from voa_recording.recorder_node import (
            KNOWN_TOPICS,
            MIN_READER_DEPTH,
            known_qos,
            message_class,
        )
        from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE, QOS_SENSOR

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("voa_soak", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        n = self.node
        # Published = what the soak's own subscriptions receive on the recorded topics, with
        # the recorder's reader QoS (depth at least MIN_READER_DEPTH).
        self.recorded_topics: dict[str, str] = {}
        for topic, (typ, _) in KNOWN_TOPICS.items():
            q = known_qos(topic)
            qos = QoSProfile(
                depth=max(q.depth, MIN_READER_DEPTH),
                history=q.history,
                reliability=q.reliability,
                durability=q.durability,
            )
            sub = n.create_subscription(
                message_class(typ), topic, self._raw_cb(topic), qos, raw=True
            )
            self.recorded_topics[sub.topic_name] = typ
        self.scan_topic = n.resolve_topic_name(names.SCAN_TOPIC)
        n.create_subscription(LaserScan, SIM_SCAN_TOPIC, self._on_sim_scan, QOS_SENSOR)
        for key, typ, topic, qos in (
            ("outcome", GraspOutcome, names.GRASP_OUTCOME_TOPIC, QOS_RELIABLE),
            ("choice", SensorChoice, names.SENSOR_CHOICE_TOPIC, QOS_LATCHED),
            ("assistance", Assistance, names.ASSISTANCE_TOPIC, QOS_RELIABLE),
        ):
            n.create_subscription(typ, topic, self._inbox_cb(key), qos)
        from geometry_msgs.msg import PoseStamped

        n.create_subscription(
            PoseStamped,
            names.SENSOR_GOAL_TOPIC,
            self._inbox_cb("goal"),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
        )
        n.create_subscription(String, FAULT_EVENTS_TOPIC, self._on_fault_event, QOS_FAULTS)
        from diagnostic_msgs.msg import DiagnosticArray

        n.create_subscription(
            DiagnosticArray,
            "/diagnostics",
            self._on_diagnostics,
            QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE),
        )
        self.pub_episode = n.create_publisher(Episode, names.EPISODE_TOPIC, QOS_RELIABLE)
        assert FAULT_CMD == FAULT_CMD_TOPIC
        from soak_sim_world import SIM_FAULT_KINDS as SIM_KINDS

        assert set(SIM_KINDS) == set(SIM_FAULT_KINDS), (SIM_KINDS, SIM_FAULT_KINDS)
        self.pub_fault = n.create_publisher(String, FAULT_CMD_TOPIC, QOS_FAULTS)
        self._String = String
        self._Episode = Episode

    def _raw_cb(self, topic: str) -> Callable[[bytes], None]:
        resolved = self.node.resolve_topic_name(topic)

        def cb(data: bytes, info: Any) -> None:
            info = info if isinstance(info, dict) else {}
            self.published.append(
                (
                    resolved,
                    time.time_ns(),
                    hashlib.sha1(data).hexdigest(),
                    int(info.get("source_timestamp", 0)),
                    int(info.get("publication_sequence_number", 0)),
                )
            )
            if resolved == self.scan_topic:
                self.last_scan_t = time.monotonic()

        return cb

    def _inbox_cb(self, key: str) -> Callable[[Any], None]:
        def cb(msg: Any) -> None:
            self.inbox[key].append((time.monotonic(), msg))

        return cb

    def _on_sim_scan(self, msg: Any) -> None:
        if self.feed_lidar:
            self.lidar.write_scan(msg.ranges, msg.range_min, msg.range_max)

    def _on_diagnostics(self, msg: Any) -> None:
        """The LDS-01 driver's own count of the scans it published (publisher side)."""
        for st in msg.status:
            if st.name.endswith(": LDS-01"):
                values = {kv.key: kv.value for kv in st.values}
                if "scans_published" in values:
                    gen = self.generation["lds01_driver"] - 1
                    self.lds01_published[gen] = int(values["scans_published"])

    def _on_fault_event(self, msg: Any) -> None:
        self.fault_events.append(json.loads(msg.data))

    def spin(self, seconds: float = 0.05) -> None:
        self.ex.spin_once(timeout_sec=seconds)
        self.lidar.drain_commands()
        self._check_processes()
        self._run_timers()

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin()

    def spin_until(self, pred: Callable[[], bool], timeout: float, what: str) -> bool:
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                print(f"[soak] timed out after {timeout:.0f} s waiting for {what}", flush=True)
                return False
            self.spin()
        return True

    def _subscriber_nodes(self, topic: str) -> set[str]:
        return {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}

    def _publisher_nodes(self, topic: str) -> set[str]:
        return {i.node_name for i in self.node.get_publishers_info_by_topic(topic)}

    def _recorder_unmatched(self) -> list[str]:
        """Recorded topics on which the recorder does not yet report as many matched
        publishers as the graph has (its ``<topic>: <n> publisher(s) matched`` log lines)."""
        rec = self.procs.get("recorder")
        if rec is None or not rec.alive():
            return ["recorder not running"]
        text = rec.log_text()
        matched: dict[str, int] = {}
        for m in re.finditer(r"\]: (\S+): (\d+) publisher\(s\) matched", text):
            matched[m.group(1).lstrip("/")] = int(m.group(2))
        recording = {t.lstrip("/") for t in re.findall(r"recording (\S+) \(", text)}
        bad = []
        for topic in self.recorded_topics:
            key = topic.lstrip("/")
            # the graph's publishers, the soak's own episode publisher included (the recorder
            # matches it too)
            pubs = self.node.count_publishers(topic)
            if key not in recording or matched.get(key, 0) < pubs:
                bad.append(f"recorder on {topic}: {matched.get(key, 0)}/{pubs} publishers")
        return bad

    def not_ready(self) -> list[str]:
        """What keeps the graph from starting an episode (empty when ready)."""
        from voa_core import names

        r = self.node.resolve_topic_name
        checks = {
            "sim_world on episode": names.SIM_WORLD_NODE
            in self._subscriber_nodes(r(names.EPISODE_TOPIC)),
            "actor on episode": names.ACTOR_NODE in self._subscriber_nodes(r(names.EPISODE_TOPIC)),
            "helper on belief": names.HELPER_NODE
            in self._subscriber_nodes(r(names.ACTOR_BELIEF_TOPIC)),
            "helper choice publisher": names.HELPER_NODE
            in self._publisher_nodes(r(names.SENSOR_CHOICE_TOPIC)),
            "actor outcome publisher": names.ACTOR_NODE
            in self._publisher_nodes(r(names.GRASP_OUTCOME_TOPIC)),
            "lds01 scan publisher": names.LDS01_NODE in self._publisher_nodes(self.scan_topic),
            "helper on scan": names.HELPER_NODE in self._subscriber_nodes(self.scan_topic),
            "sim_world fault port": names.SIM_WORLD_NODE in self._subscriber_nodes(FAULT_CMD),
            "3 episode readers": self.pub_episode.get_subscription_count() >= 3,
            "scans flowing": time.monotonic() - self.last_scan_t < 1.0,
            "no pending restart": not self.timers,
            "all alive": all(p.alive() for p in self.procs.values()),
        }
        return [k for k, ok in checks.items() if not ok] + self._recorder_unmatched()

    def graph_ready(self) -> bool:
        return not self.not_ready()

    # -- operator actions ---------------------------------------------------------------
    def operator_recover(self) -> dict[str, Any]:
        """Between episodes: unlock a protective stop, stop a leftover program, bring the arm
        home if it stopped elsewhere (through the same driver as the actor)."""
        from voa_drivers.ur.dashboard import DashboardClient
        from voa_drivers.ur.motion import URController
        from voa_drivers.ur.rtde import MAX_CLOCK_DRIFT
        from voa_drivers.ur.safety import SafetyLimits

        done: dict[str, Any] = {}
        with DashboardClient("127.0.0.1", self.ports["dashboard"]) as dash:
            status = dash.safetystatus()
            if "PROTECTIVE" in str(status).upper():
                deadline = time.monotonic() + UNLOCK_DELAY_S + 10.0
                while True:
                    try:
                        dash.unlock_protective_stop()
                        dash.close_safety_popup()
                        done["unlocked_protective_stop"] = True
                        break
                    except Exception as exc:  # refused within the unlock delay: retry
                        if time.monotonic() > deadline:
                            done["unlock_failed"] = repr(exc)
                            break
                        self.spin(0.5)
            if dash.running():
                dash.stop()
                done["stopped_program"] = True
        limits = SafetyLimits(tcp_offset=np.asarray(self.actor_params["tcp_offset"], float))

        # The actor's own clock-drift allowance (sim.yaml's rtde_clock_drift): the simulated
        # controller's clock falls behind real time on a loaded machine (finding 9).
        drift = float(self.actor_params.get("rtde_clock_drift", MAX_CLOCK_DRIFT))

        def arm() -> Any:
            # one driver session per motion: its controller-clock mapping starts afresh (a
            # simulator slower than real time makes a long session's states look old)
            return URController(
                "127.0.0.1",
                limits=limits,
                script_port=self.ports["script"],
                rtde_port=self.ports["rtde"],
                dashboard_port=self.ports["dashboard"],
                clock_drift=drift,
            )

        with arm() as a:
            st = a.state()
            away = float(np.abs(st.actual_q - self.home_q).max()) > HOME_TOL_RAD
            if away:
                done["homed_from"] = [round(float(v), 3) for v in st.actual_q]
                pose = np.array(st.actual_tcp_pose, dtype=np.float64)
                try:
                    up = pose.copy()
                    up[2] = min(up[2] + 0.15, 0.6)
                    a.movel(up)
                except Exception as exc:  # out of reach or blocked: go straight home
                    done["lift_failed"] = f"{type(exc).__name__}: {exc}"[:200]
        if away:
            # the lift's program may outlive its target (a slow simulator): a new session does
            # not know it as its own, so wait for it to end before the movej home
            with DashboardClient("127.0.0.1", self.ports["dashboard"]) as dash:
                deadline = time.monotonic() + OWN_PROGRAM_WAIT_S
                while dash.running() and time.monotonic() < deadline:
                    self.spin(0.1)
            with arm() as a:
                a.movej(self.home_q)
        return done

    def _send_program(self, text: str) -> None:
        """A URScript program to the controller's script port (as any client may send)."""
        import socket

        with socket.create_connection(("127.0.0.1", self.ports["script"]), timeout=5.0) as s:
            s.sendall(text.encode())
        self.spin_for(0.5)

    def fill_disk(self) -> dict[str, Any]:
        """A ballast file leaving half of ``min_free_mb`` free on the bag file system."""
        free = free_mb(self.disk)
        size = int((free - 0.5 * self.args.min_free_mb) * 1e6)
        with open(self.ballast, "wb") as f:
            block = b"\0" * (1 << 20)
            left = size
            while left > 0:
                f.write(block[: min(left, len(block))])
                left -= len(block)
        return {"free_before_mb": round(free, 2), "free_after_mb": round(free_mb(self.disk), 2)}

    # -- the run ------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        from soak_lidar import PtyLidar

        import voa_core
        from voa_bringup.demo import ensure_artifact
        from voa_bringup.params import parameter_files
        from voa_core.artifact import load_artifact
        from voa_core.ur5e_constants import UR5E_HOME_Q

        a = self.args
        spec = Path(voa_core.__file__).parent / "specs" / f"{a.object}_{a.sensor}.yaml"
        self.artifact = ensure_artifact(spec, Path(a.artifacts).resolve() / spec.stem)
        self.model = load_artifact(self.artifact)
        sim_files = parameter_files("sim", a.object, a.sensor)
        self.actor_params = node_section(sim_files, "voa_actor")
        self.actor_params.setdefault("tcp_offset", [0.0, 0.0, 0.175, 0.0, 0.0, 0.0])
        sim = node_section(sim_files, "voa_sim_world")
        self.ports = {
            "script": int(sim.get("script_port", 30002)),
            "rtde": int(sim.get("rtde_port", 30004)),
            "dashboard": int(sim.get("dashboard_port", 29999)),
        }
        self.home_q = np.asarray(self.actor_params.get("home_q", UR5E_HOME_Q), dtype=np.float64)
        self.lidar = PtyLidar(self.out / "lds01")
        self.lidar.plug()
        self.episode_id = "start"
        rng = np.random.default_rng(a.seed)
        faults = draw_faults(a.episodes, rng, tuple(a.kinds.split(",")))
        self._setup_probe()
        t_start = time.time()
        for name in ("sim_world", "lds01_driver", "helper", "actor", "recorder"):
            self.start(name)
        episodes: list[dict[str, Any]] = []
        try:
            if not self.spin_until(self.graph_ready, TIMEOUT_START, "the graph to start"):
                raise RuntimeError("the graph did not start: " + self._why_not_ready())
            rss_start = self.memory()
            print(
                f"[soak] graph up in {time.time() - t_start:.1f} s; {a.episodes} episodes",
                flush=True,
            )
            for i, fault in enumerate(faults):
                episodes.append(self.episode(i, fault))
                e = episodes[-1]
                print(
                    f"[soak] {e['episode']}: {fault.kind}@{fault.step} fired={fault.fired} -> "
                    f"outcome={e['has_outcome']} success={e['success']} "
                    f"{e['failed_step']}: {e['reason'][:90]} [{e['wall_s']:.1f} s]",
                    flush=True,
                )
            rss_end = self.memory()
            # publisher side: stop feeding the pty, then the driver's last /diagnostics count
            self.feed_lidar = False
            self.spin_for(2.5)
        finally:
            self.shutdown()
        return {
            "episodes": episodes,
            "rss_start": rss_start,
            "rss_end": rss_end,
            "wall_s": time.time() - t_start,
        }

    def _why_not_ready(self) -> str:
        return "; ".join(self.not_ready())

    def memory(self) -> dict[str, dict[str, Any]]:
        return {
            name: {"pid": p.pid, "generation": self.generation[name] - 1, **proc_memory(p.pid)}
            for name, p in self.procs.items()
        }

    def episode(self, i: int, fault: Fault) -> dict[str, Any]:

        ep_id = f"soak-{i:03d}"
        self.episode_id = ep_id
        t_wall0 = time.time()
        ready = self.spin_until(self.graph_ready, TIMEOUT_READY, f"the graph before {ep_id}")
        not_ready = [] if ready else self.not_ready()
        if not_ready:
            print(f"[soak] {ep_id} starts on a graph not ready: {not_ready}", flush=True)
        for key in self.inbox:
            self.inbox[key].clear()
        events_before = len(self.fault_events)
        sim_fault = fault.kind in SIM_FAULT_KINDS  # the simulator's fault port arms these
        if sim_fault:
            cmd = {
                "op": "arm",
                "episode": ep_id,
                "kind": fault.kind,
                "motion": fault.motion,
                "fraction": fault.fraction,
                "variant": fault.variant,
                "rate_bps": fault.rate_bps,
            }
            if "unfired" in self.args.breaks:  # --break unfired: a motion that never comes
                cmd["motion"] = len(MOTIONS) + 10
            self.pub_fault.publish(self._String(data=json.dumps(cmd)))
            self.spin_until(
                lambda: any(
                    e["episode"] == ep_id and e["event"] == "armed"
                    for e in self.fault_events[events_before:]
                ),
                10.0,
                f"the simulator arming {fault.kind}",
            )
        msg = self._Episode(
            episode_id=ep_id,
            object_id=self.model.object_id,
            seed=int(self.args.seed * 1000 + i),
            drop_height=0.1,
        )
        msg.drop_point.x, msg.drop_point.y = float(self.model.poi[0]), float(self.model.poi[1])
        t0 = time.monotonic()
        w0 = time.time_ns()
        self.pub_episode.publish(msg)
        disk_info: dict[str, Any] = {}

        def trigger_time() -> float | None:
            """Monotonic time of the fault's step trigger, None if not reached (yet)."""
            s = fault.step
            if s == "drop":
                return t0
            if s == "decision":
                c = [t for t, m in self.inbox["choice"] if m.episode_id == ep_id]
                return c[0] if c else None
            if s in ("placement", "observation"):
                g = [t for t, _ in self.inbox["goal"] if t >= t0]
                if not g:
                    return None
                return g[0]
            if s == "grasp":
                x = [t for t, m in self.inbox["assistance"] if m.episode_id == ep_id]
                return x[0] if x else None
            return None

        def inject() -> None:
            fault.fired, fault.fired_at = True, time.time()
            if fault.kind == "lidar_unplug":
                self.lidar.unplug()
                self.later(fault.duration_s, "replug lidar", self.lidar.plug)
            elif fault.kind == "helper_killed":
                proc = self.procs["helper"]
                proc._planned = True  # type: ignore[attr-defined]
                self.kill("helper")
                self.later(
                    HELPER_RESTART_DELAY_S,
                    "restart helper",
                    lambda: self.start("helper", "restart after SIGKILL (soak fault)"),
                )
            elif fault.kind == "disk_nearly_full":
                rec = self.procs["recorder"]
                rec._planned = True  # type: ignore[attr-defined]
                self.peaks["recorder"].append(
                    {
                        "generation": self.generation["recorder"] - 1,
                        "episode": ep_id,
                        **proc_memory(rec.pid),
                    }
                )
                disk_info.update(self.fill_disk())

        def outcome() -> Any:
            o = [m for _, m in self.inbox["outcome"] if m.episode_id == ep_id]
            return o[0] if o else None

        deadline = t0 + TIMEOUT_EPISODE
        while outcome() is None and time.monotonic() < deadline:
            if not sim_fault and not fault.fired:
                tt = trigger_time()
                if tt is not None and time.monotonic() >= tt + fault.delay_s:
                    inject()
            self.spin()
        out = outcome()
        t_out = time.monotonic()
        w1 = time.time_ns()
        # the window's tail: the messages caused by the outcome reach the recorder too
        self.spin_until(lambda: time.monotonic() > t_out + WINDOW_TAIL_S, 5.0, "window tail")
        w_end = time.time_ns()
        if sim_fault:
            self.pub_fault.publish(self._String(data=json.dumps({"op": "clear", "episode": ep_id})))
            self.spin_until(
                lambda: any(
                    e["episode"] == ep_id and e["event"] == "cleared"
                    for e in self.fault_events[events_before:]
                ),
                10.0,
                "the simulator clearing the fault",
            )
            fired = [
                e
                for e in self.fault_events[events_before:]
                if e["episode"] == ep_id and e["event"] in ("fired", "failed")
            ]
            fault.fired = any(e["event"] == "fired" for e in fired)
            if fired:
                fault.fired_at = fired[0]["t"]
                fault.detail = {
                    k: v for k, v in fired[0].items() if k not in ("episode", "kind", "event", "t")
                }
        if "leftover" in self.args.breaks:  # --break leftover: a program left running
            self._send_program("def soak_leftover():\n  sleep(30.0)\nend\n")
        # operator: the lidar back in, a new bag after a full disk, the arm recovered
        if fault.kind == "lidar_unplug" and not self.lidar.plugged:
            self.timers = [t for t in self.timers if t[1] != "replug lidar"]
            self.lidar.plug()
        recorder_exit = None
        if fault.kind == "disk_nearly_full" and fault.fired:
            rec = self.procs["recorder"]
            self.spin_until(lambda: not rec.alive(), 10.0, "the recorder to stop on a full disk")
            recorder_exit = rec.popen.poll()
            disk_info["recorder_exit"] = recorder_exit
            disk_info["recorder_exit_expected"] = recorder_disk_full_exit()
            disk_info["recorder_log"] = [
                line for line in rec.log_text().splitlines() if "recording stopped" in line
            ][-1:]
            disk_info["bag"] = self.bags[-1].name
            disk_info.update(parse_recorder_stop("".join(disk_info["recorder_log"])))
            disk_info.update(read_after_stop_list(after_stop_path(self.bags[-1])))
            self.ballast.unlink(missing_ok=True)
            if rec.alive():
                rec.stop()
            self.start("recorder", "new bag after the disk was freed (soak fault)")
        self.spin_until(lambda: not self.timers, 30.0, "pending restarts")
        # the operator tries again once, a few seconds later, as one would at the pendant;
        # the first error is kept in the record, and a second failure is a failed recovery
        first_error = ""
        for attempt in range(RECOVERY_ATTEMPTS):
            try:
                recovery = self.operator_recover()
                break
            except Exception as exc:
                error = f"{type(exc).__name__}: {exc}"[:300]
                recovery = {"failed": error}
                first_error = first_error or error
                if attempt + 1 < RECOVERY_ATTEMPTS:
                    print(f"[soak] {ep_id}: recovery failed ({error[:120]}); again", flush=True)
                    self.spin_for(RECOVERY_RETRY_S)
        if first_error and "failed" not in recovery:
            recovery["retried_after"] = first_error
        actor_lines = [
            line.split("]: ", 1)[-1]
            for line in self.procs["actor"].log_text().splitlines()
            if f"episode {ep_id}" in line
        ]
        return {
            "episode": ep_id,
            "graph_ready_before": ready,
            "not_ready": not_ready,
            "fault": {k: v for k, v in fault.__dict__.items()},
            "has_outcome": out is not None,
            "success": bool(out.success) if out is not None else False,
            "executed": bool(out.executed) if out is not None else False,
            "assisted": bool(out.assisted) if out is not None else False,
            "failed_step": out.failed_step if out is not None else "",
            "reason": out.reason if out is not None else "",
            "steps_completed": list(out.steps_completed) if out is not None else [],
            "commands_sent": int(out.commands_sent) if out is not None else 0,
            "window_ns": [w0, w_end],
            "outcome_ns": w1 if out is not None else None,
            "disk": disk_info,
            "recovery": recovery,
            "actor_log": actor_lines[-6:],
            "rss": self.memory(),
            "wall_s": time.time() - t_wall0,
        }

    def shutdown(self) -> None:
        problems = []
        for name in ("recorder", "actor", "helper", "lds01_driver", "sim_world"):
            p = self.procs.get(name)
            if p is None:
                continue
            was_alive = p.alive()
            code = p.stop()
            if was_alive and code not in (0, -signal.SIGINT, 130):
                problems.append(f"{name} did not stop cleanly (exit {code})")
        self.lidar.close()
        try:
            self.node.destroy_node()
            import rclpy

            rclpy.try_shutdown(context=self.ctx)
        except Exception:
            pass
        self.shutdown_problems = problems


# --------------------------------------------------------------------------------- analysis
def recorder_disk_full_exit() -> int:
    """The exit code of a recorder stopped by low free space (its ``EXIT_DISK_FULL`` where it
    has one, else the node runner's ``EXIT_NODE_FAILED``, 2)."""
    from voa_recording import recorder_node

    return int(getattr(recorder_node, "EXIT_DISK_FULL", 2))


def after_stop_path(bag: Path) -> Path:
    """The recorder's list of the messages it took after a low-space stop (its default
    ``after_stop_log``: ``<output>.after_stop.jsonl``, next to the bag)."""
    return bag.parent / f"{bag.name}.after_stop.jsonl"


def read_after_stop_list(path: Path) -> dict[str, Any]:
    """``taken_until_ns`` and ``listed`` (``[topic, sha1, received ns, source ns]``) of the
    recorder's after-stop list; empty if there is none."""
    if not path.exists():
        return {}
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    head, taken = rows[0], rows[1:]
    return {
        "taken_until_ns": int(head["taken_until_ns"]),
        "listed_count": int(head["messages"]),
        "listed": [[t["topic"], t["sha1"], t["received_ns"], t["source_ns"]] for t in taken],
    }


def parse_recorder_stop(line: str) -> dict[str, int]:
    """The recorder's low-space stop line: ``stop_ns`` (the stop time it took, system clock
    ns: every message it received until then is in the bag), ``bag_messages`` (the bag's
    total it logged), ``written_at_close``, ``after_stop`` (messages it received after the
    stop, not written) and ``closed_ns`` (the line's log time: the bag closed). Empty if the
    line is not there or not in that form."""
    m = RECORDER_STOP_RE.search(line)
    if not m:
        return {}
    return {
        "stop_ns": int(m["stop"]),
        "bag_messages": int(m["n"]),
        "written_at_close": int(m["b"]),
        "after_stop": int(m["k"]),
        "closed_ns": int(m["sec"]) * 10**9 + int(m["frac"].ljust(9, "0")[:9]),
    }


def compare_messages(
    published: list[tuple[str, int, str]],
    bags: list[Path],
    episodes: list[dict[str, Any]],
    topics: dict[str, str],
) -> dict[str, Any]:
    """Published vs recorded per topic, over the windows of the episodes the recorder lived
    through (from the Episode to 1 s after the outcome).

    A published message is one the soak's subscription received (at soak time t); it counts as
    recorded if a message with the same CDR bytes is in a bag. A bag message is an extra if
    its recording time lies in a window and no published message has its bytes.

    ``disk_nearly_full`` episodes are reported apart: the recorder stops on purpose there. It
    logs the stop time it took (system clock ns): every message it received until then must
    be in the bag, the ones after it are counted by the recorder and not written. The soak's
    receive time of a message differs from the recorder's (its bag time, the middleware
    receive time); the run measures that skew on every message both have (recorder time
    minus soak time) and a message counts as received by the recorder before the stop when
    its soak time plus the largest skew measured is still before the stop. Messages of the
    episode between that point and the stop are "at the stop" (which side of it the recorder
    received them on is not known from outside), later ones "after the stop".
    """
    from soak_checks import disk_stop_unaccounted, duplicates

    from voa_core.bags import BagReader

    # (topic, soak ns, sha1, source ns); runs before the source time was kept: the soak's
    with_source = [(p[0], p[1], p[2], p[3] if len(p) > 3 and p[3] else p[1]) for p in published]
    published = [(p[0], p[1], p[2]) for p in published]
    recorded: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    bag_counts: dict[str, collections.Counter[tuple[str, str]]] = {}
    recorded_times: list[tuple[str, int, str, str]] = []  # (topic, bag ns, sha1, bag)
    damage = []
    per_bag = {}
    for bag in bags:
        if not bag.exists():
            per_bag[bag.name] = 0
            continue
        reader = BagReader(bag)
        n = 0
        bag_counts[bag.name] = collections.Counter()
        for m in reader.raw_messages():
            h = hashlib.sha1(m.data).hexdigest()
            recorded[m.topic][h] += 1
            bag_counts[bag.name][(m.topic, h)] += 1
            recorded_times.append((m.topic, m.timestamp, h, bag.name))
            n += 1
        per_bag[bag.name] = n
        damage += [str(d) for d in reader.damage]
    pub_hashes: dict[str, set[str]] = collections.defaultdict(set)
    pub_count: collections.Counter[tuple[str, str]] = collections.Counter()
    for topic, _, h in published:
        pub_hashes[topic].add(h)
        pub_count[(topic, h)] += 1

    # receive-time skew, recorder minus soak, over messages unique on both sides that both
    # received in the same episode window: a latched message a new recorder gets at its start
    # (long after the soak got it) is no receive-time difference
    windows = sorted(tuple(e["window_ns"]) for e in episodes)

    def window_of(t: int) -> int:
        for i, (a, b) in enumerate(windows):
            if a <= t <= b:
                return i
        return -1

    soak_time = {(t, h): ts for t, ts, h in published if pub_count[(t, h)] == 1}
    skews = [
        ts - soak_time[(t, h)]
        for t, ts, h, _ in recorded_times
        if recorded[t][h] == 1
        and (t, h) in soak_time
        and window_of(ts) >= 0
        and window_of(ts) == window_of(soak_time[(t, h)])
    ]
    skew_max = max(0, max(skews)) if skews else 0
    skew = {
        "messages": len(skews),
        "max_ms": (max(skews) / 1e6) if skews else None,
        "median_ms": float(np.median(skews) / 1e6) if skews else None,
        "min_ms": (min(skews) / 1e6) if skews else None,
        "margin_ms": skew_max / 1e6,
    }

    def disk_full(e: dict[str, Any]) -> bool:
        return e["fault"]["kind"] == "disk_nearly_full" and e["fault"]["fired"]

    compared = [tuple(e["window_ns"]) for e in episodes if not disk_full(e)]
    whole = [tuple(e["window_ns"]) for e in episodes if disk_full(e)]
    stopped = [e for e in episodes if disk_full(e) and "stop_ns" in e.get("disk", {})]
    before_stop = [(e["window_ns"][0], e["disk"]["stop_ns"] - skew_max) for e in stopped]
    at_stop = [
        (max(e["window_ns"][0], e["disk"]["stop_ns"] - skew_max + 1), e["disk"]["stop_ns"])
        for e in stopped
    ]
    after_stop = [(e["disk"]["stop_ns"] + 1, e["window_ns"][1]) for e in stopped]

    def owner(t: int) -> str:
        for e in episodes:
            if e["window_ns"][0] <= t <= e["window_ns"][1]:
                return f"{e['episode']} +{(t - e['window_ns'][0]) / 1e9:.2f} s"
        return "-"

    def in_any(t: int, ws: list[tuple[int, int]]) -> bool:
        return any(a <= t <= b for a, b in ws)

    result: dict[str, Any] = {"bags": per_bag, "damage": damage, "skew": skew}
    result["duplicates"] = duplicates(bag_counts, pub_count)
    result["scans_received"] = sum(1 for t, _, _ in published if t.endswith("/scan"))
    result["scans_in_bags"] = sum(
        n for c in bag_counts.values() for (t, _), n in c.items() if t.endswith("/scan")
    )
    for label, ws in (
        ("compared", compared),
        ("disk_full_episodes", whole),
        ("disk_full_before_stop", before_stop),
        ("disk_full_at_stop", at_stop),
        ("disk_full_after_stop", after_stop),
    ):
        rows = {}
        for topic in sorted(topics):
            pub = [(ts, h) for t, ts, h in published if t == topic and in_any(ts, ws)]
            missing = [ts for ts, h in pub if recorded[topic][h] == 0]
            extra = [
                ts
                for t, ts, h, _ in recorded_times
                if t == topic and in_any(ts, ws) and h not in pub_hashes[topic]
            ]
            rows[topic] = {
                "published": len(pub),
                "recorded": len(pub) - len(missing) + len(extra),
                "missing": len(missing),
                "extra": len(extra),
                # soak receive times (missing) / bag times (extra), ns, with their episode
                "missing_at": [(ts, owner(ts)) for ts in missing],
                "extra_at": [(ts, owner(ts)) for ts in extra],
            }
        result[label] = rows

    # per full-disk episode: the recorder's own account against the soak's and the bag's
    stops = []
    for e in episodes:
        if not disk_full(e):
            continue
        d = e.get("disk", {})
        row: dict[str, Any] = {"episode": e["episode"], "step": e["fault"]["step"]}
        row["recorder_exit"] = d.get("recorder_exit")
        row["recorder_exit_expected"] = d.get("recorder_exit_expected", 2)
        if "stop_ns" not in d:
            row["parsed"] = False
            stops.append(row)
            continue
        stop, w0, w1 = d["stop_ns"], e["window_ns"][0], e["window_ns"][1]
        mine = [(t, ts, h) for t, ts, h in published if w0 <= ts <= w1 and t in topics]
        before = [x for x in mine if x[1] <= stop - skew_max]
        at = [x for x in mine if stop - skew_max < x[1] <= stop]
        after = [x for x in mine if x[1] > stop]
        bag_msgs = [x for x in recorded_times if x[3] == d.get("bag")]
        row.update(
            parsed=True,
            bag=d.get("bag"),
            stop_s_into_episode=(stop - w0) / 1e9,
            drain_s=(d["closed_ns"] - stop) / 1e9,
            received_before_stop=len(before),
            before_stop_in_bag=sum(recorded[t][h] > 0 for t, _, h in before),
            at_stop=len(at),
            at_stop_in_bag=sum(recorded[t][h] > 0 for t, _, h in at),
            after_stop_soak=len(after),
            after_stop_until_close_soak=sum(x[1] <= d["closed_ns"] for x in after),
            after_stop_in_bag=sum(recorded[t][h] > 0 for t, _, h in after),
            after_stop_recorder=d["after_stop"],
            bag_messages_logged=d["bag_messages"],
            bag_messages_read=len(bag_msgs),
            bag_messages_after_stop=sum(ts > stop for _, ts, _, _ in bag_msgs),
        )
        # the recorder's after-stop list: every soak message published before the list's
        # taken_until_ns is in the bag or in the list, with no margin
        if "taken_until_ns" in d:
            listed = {(t, h) for t, h, *_ in d["listed"]}
            bag_set = {(t, h) for t, _, h, b in recorded_times if b == d.get("bag")}
            lost = disk_stop_unaccounted(
                [x for x in with_source if x[0] in topics],
                bag_set,
                listed,
                (w0, w1),
                d["taken_until_ns"],
            )
            row.update(
                listed=len(d["listed"]),
                listed_logged=d["listed_count"],
                listed_in_bag=len(listed & bag_set),
                taken_until_s_after_stop=(d["taken_until_ns"] - stop) / 1e9,
                soak_before_taken_until=sum(
                    1
                    for t, ts, _, src in with_source
                    if t in topics and w0 <= ts <= w1 and src <= d["taken_until_ns"]
                ),
                unaccounted=[(t, ts, owner(ts)) for t, ts, _ in lost],
            )
            row["lost"] = len(lost)
        else:
            row.update(listed=None, unaccounted=[], lost=None)
        stops.append(row)
    result["disk_stops"] = stops
    return result


def soak_state(soak: Soak) -> dict[str, Any]:
    """What the summary needs of the soak's bookkeeping, as plain data (saved in raw.json)."""
    return {
        "restarts": dict(soak.restarts),
        "exits": soak.exits,
        "peaks": dict(soak.peaks),
        "shutdown_problems": soak.shutdown_problems,
        "lds01_published": dict(soak.lds01_published),
        "lidar": {
            "revolutions_written": soak.lidar.revolutions_written,
            "revolutions_dropped": soak.lidar.revolutions_dropped,
            "plugs": soak.lidar.plugs,
            "unplugs": soak.lidar.unplugs,
            "twin_packets_lost": soak.lidar.packets_lost,
            "twin_profile": soak.args.profile,
        },
    }


def disk_stop_problems(r: dict[str, Any]) -> list[str]:
    """What is wrong with one full-disk stop (empty when the recorder's account holds): its
    stop line and after-stop list are there, every soak message published before the list's
    ``taken_until_ns`` is in the bag or the list (no margin), no message is in both, the
    bag holds the count logged and none received after the stop, the list the count logged,
    and the recorder exited with 2."""
    e = r["episode"]
    if not r["parsed"]:
        return [f"{e}: no stop line in the recorder's log"]
    out = []
    if r.get("listed") is None:
        out.append(f"{e}: no after-stop list")
    else:
        if r["lost"]:
            out.append(f"{e}: {r['lost']} soak messages in neither the bag nor the list")
        if r["listed"] != r["listed_logged"] or r["listed"] != r["after_stop_recorder"]:
            out.append(
                f"{e}: list {r['listed']} messages, its head {r['listed_logged']}, the stop "
                f"line {r['after_stop_recorder']}"
            )
        if r["listed_in_bag"]:
            out.append(f"{e}: {r['listed_in_bag']} messages both in the bag and listed")
    if r["bag_messages_read"] != r["bag_messages_logged"]:
        out.append(f"{e}: bag {r['bag_messages_read']} messages, log {r['bag_messages_logged']}")
    if r["bag_messages_after_stop"]:
        out.append(f"{e}: {r['bag_messages_after_stop']} bag messages after the stop")
    if r["recorder_exit"] != r.get("recorder_exit_expected", 2):
        out.append(
            f"{e}: recorder exit {r['recorder_exit']}, not {r.get('recorder_exit_expected', 2)}"
        )
    return out


def summarise(
    run: dict[str, Any],
    msgs: dict[str, Any],
    soak: dict[str, Any],
    mem_bound_mb: float = checks.MEM_GROWTH_BOUND_MB,
) -> dict[str, Any]:
    eps = run["episodes"]
    growth, over = checks.memory_growth(eps, mem_bound_mb)
    kinds = {
        k: {
            "armed": sum(e["fault"]["kind"] == k for e in eps),
            "fired": sum(e["fault"]["kind"] == k and e["fault"]["fired"] for e in eps),
            "steps": dict(
                collections.Counter(
                    e["fault"]["step"]
                    + (f" ({e['fault']['variant']})" if e["fault"]["variant"] else "")
                    for e in eps
                    if e["fault"]["kind"] == k
                )
            ),
        }
        for k in FAULT_KINDS
    }
    explained = [e for e in eps if e["has_outcome"] and (e["success"] or e["reason"])]
    restarts = {
        name: {
            "restarts": len(soak["restarts"].get(name, [])),
            "why": collections.Counter(r["why"] for r in soak["restarts"].get(name, [])),
        }
        for name in ("sim_world", "lds01_driver", "helper", "actor", "recorder")
    }
    unplanned = [x for x in soak["exits"] if not x["planned"]]
    compared = msgs["compared"]
    return {
        "episodes": len(eps),
        "faults": kinds,
        "with_outcome": sum(e["has_outcome"] for e in eps),
        "with_outcome_and_reason_or_success": len(explained),
        "successes": sum(e["success"] for e in eps),
        "without_outcome": [e["episode"] for e in eps if not e["has_outcome"]],
        "graph_not_ready_before": [e["episode"] for e in eps if not e["graph_ready_before"]],
        "recovery_failures": checks.failed_recoveries(eps),
        "messages_equal": all(r["missing"] == 0 and r["extra"] == 0 for r in compared.values()),
        # soak messages in neither the stopped recorder's bag nor its after-stop list
        "lost_before_disk_stop": sum(r.get("lost") or 0 for r in msgs["disk_stops"]),
        # every fired full-disk episode: the recorder logged its stop line, the bag holds the
        # messages it says, none received after the stop, and all received before it
        "disk_stop_problems": [p for r in msgs["disk_stops"] for p in disk_stop_problems(r)],
        "leftover_programs_stopped": checks.leftover_programs(eps),
        "unexplained": checks.unexplained(eps),
        "unfired_faults": checks.unfired_faults(eps),
        "motion_faults_not_failing": checks.motion_faults_not_failing(eps),
        "duplicates": msgs.get("duplicates", []),
        "unplanned": unplanned,
        "memory_growth": growth,
        "memory_over_bound": over,
        "memory_bound_mb": mem_bound_mb,
        "scans": {
            "published_by_driver": dict(soak.get("lds01_published", {})),
            "published_by_driver_total": sum(soak.get("lds01_published", {}).values()),
            "received_by_soak": msgs.get("scans_received"),
            "in_bags": msgs.get("scans_in_bags"),
        },
        "operator_actions": dict(
            collections.Counter(
                "homed" if k == "homed_from" else k for e in eps for k in e["recovery"]
            )
        ),
        "restarts": restarts,
        "exits": soak["exits"],
        "unplanned_exits": len(unplanned),
        "peaks_before_planned_exit": soak["peaks"],
        "rss_start": run["rss_start"],
        "rss_end": run["rss_end"],
        "wall_s": run["wall_s"],
        "shutdown_problems": soak["shutdown_problems"],
        "lidar": soak["lidar"],
    }


def markdown(
    summary: dict[str, Any], msgs: dict[str, Any], eps: list[dict[str, Any]], command: str
) -> str:
    s = summary
    lines = [
        "# Soak run",
        "",
        f"Command: `{command}`",
        "",
        f"* twin profile of sim_world: {s['lidar'].get('twin_profile', 'ideal (before profiles)')}"
        f"; LDS-01 packets the twin lost (not sent on the pty): "
        f"{s['lidar'].get('twin_packets_lost', 0)}",
        f"* episodes: {s['episodes']} (wall {s['wall_s'] / 60:.1f} min, "
        f"{s['wall_s'] / max(1, s['episodes']):.1f} s per episode with start-up)",
        f"* ended with a GraspOutcome: {s['with_outcome']}; with a reason (or a success): "
        f"{s['with_outcome_and_reason_or_success']}; successes {s['successes']}",
        f"* without an outcome: {', '.join(s['without_outcome']) or 'none'}",
        f"* published == recorded on every recorded topic (non-disk episodes): "
        f"{'yes' if s['messages_equal'] else 'NO'}",
        f"* full-disk stops: soak messages in neither the stopped recorder's bag nor its "
        f"after-stop list: {s['lost_before_disk_stop']}; problems: "
        f"{'; '.join(s['disk_stop_problems']) or 'none'}",
        f"* operator actions: {s['operator_actions'] or 'none'}; leftover programs stopped: "
        f"{len(s['leftover_programs_stopped'])} "
        f"({', '.join(s['leftover_programs_stopped']) or '-'})",
        f"* unplanned node exits: {s['unplanned_exits']}; operator recoveries failed: "
        f"{', '.join(s['recovery_failures']) or 'none'}",
        f"* scans: the LDS-01 driver published {s['scans']['published_by_driver_total']} (its "
        f"/diagnostics scans_published, per process {s['scans']['published_by_driver']}), the "
        f"soak received {s['scans']['received_by_soak']}, the bags hold "
        f"{s['scans']['in_bags']}",
        "* memory: VmHWM growth over the second half of each process's samples, bound "
        f"{s['memory_bound_mb']:g} MB: "
        + ", ".join(
            f"{n} {g['growth_mb']:+.1f} MB (process {g['generation']}, {g['samples']} samples)"
            for n, g in s["memory_growth"].items()
        ),
        "",
        "## Exit code",
        "",
        f"**{1 if s['exit_problems'] else 0}**. Conditions (each must hold):",
        "",
    ]
    conditions = [
        ("every outcome explained by its own fault only", s["unexplained"]),
        ("every armed fault fired", s["unfired_faults"]),
        ("every motion fault failed the step it hit", s["motion_faults_not_failing"]),
        ("published == recorded (no missing, no extra)", [] if s["messages_equal"] else ["no"]),
        ("no duplicate in a bag", s["duplicates"]),
        ("every full-disk stop accounted for (bag or list, no margin)", s["disk_stop_problems"]),
        ("no leftover program", s["leftover_programs_stopped"]),
        ("no failed recovery", s["recovery_failures"]),
        ("no unplanned exit", [f"{x['node']} {x['code']}" for x in s["unplanned"]]),
        (f"memory growth under {s['memory_bound_mb']:g} MB", s["memory_over_bound"]),
    ]
    for name, bad in conditions:
        lines.append(f"* {name}: " + ("yes" if not bad else "**NO**: " + "; ".join(bad)[:600]))
    lines += [
        "",
        "## Faults",
        "",
        "| kind | injected (armed) | fired | steps (variant) |",
        "|---|---|---|---|",
    ]
    for k, v in s["faults"].items():
        steps = ", ".join(f"{st} x{n}" for st, n in sorted(v["steps"].items()))
        lines.append(f"| {k} | {v['armed']} | {v['fired']} | {steps} |")
    lines += [
        "",
        "## Messages (episodes the recorder lived through)",
        "",
        "| topic | published | recorded | missing | extra |",
        "|---|---|---|---|---|",
    ]
    for t, r in msgs["compared"].items():
        lines.append(
            f"| {t} | {r['published']} | {r['recorded']} | {r['missing']} | {r['extra']} |"
        )
    lines += [
        "",
        "Episodes with a full disk (the recorder stops on purpose and logs the stop time it "
        "took: every message it received before it must be in the bag). Receive-time skew "
        "recorder minus soak over {messages} messages: median {median_ms} ms, max {max_ms} ms; "
        "a message counts as received before the stop when its soak time + {margin_ms:.3f} ms "
        'is before it, "at the stop" within that margin.'.format(
            **{
                k: (f"{v:.3f}" if isinstance(v, float) and k != "margin_ms" else v)
                for k, v in msgs["skew"].items()
            }
        ),
        "",
        "| episode | step | stop s into episode | received before the stop (soak time) | "
        "in the bag | of them within the margin | after the stop until the close: soak saw / "
        "recorder counted | bag messages read / logged | bag messages after the stop | "
        "listed after the stop | list taken until (s after the stop) | soak messages "
        "published before it | in neither bag nor list | exit |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in msgs["disk_stops"]:
        if not r["parsed"]:
            lines.append(f"| {r['episode']} | {r['step']} | no stop line |" + " |" * 11)
            continue
        listed = (
            f"{r['listed']} | {r['taken_until_s_after_stop']:.2f} | "
            f"{r['soak_before_taken_until']} | {r['lost']}"
            if r.get("listed") is not None
            else "no list | | |"
        )
        lines.append(
            f"| {r['episode']} | {r['step']} | {r['stop_s_into_episode']:.2f} | "
            f"{r['received_before_stop'] + r['at_stop']} | "
            f"{r['before_stop_in_bag'] + r['at_stop_in_bag']} | {r['at_stop']} | "
            f"{r['after_stop_until_close_soak']} / {r['after_stop_recorder']} | "
            f"{r['bag_messages_read']} / {r['bag_messages_logged']} | "
            f"{r['bag_messages_after_stop']} | {listed} | {r['recorder_exit']} |"
        )
    lines += [
        "",
        "Per topic over those episodes:",
        "",
        "| topic | published (episode) | recorded (episode) | received before the stop | "
        "in the bag | at the stop | after the stop |",
        "|---|---|---|---|---|---|---|",
    ]
    for t, r in msgs["disk_full_episodes"].items():
        b = msgs["disk_full_before_stop"][t]
        at = msgs["disk_full_at_stop"][t]
        af = msgs["disk_full_after_stop"][t]
        lines.append(
            f"| {t} | {r['published']} | {r['recorded']} | {b['published']} | "
            f"{b['published'] - b['missing']} | {at['published']} | {af['published']} |"
        )
    lines += [
        "",
        f"Bags: {msgs['bags']}; damage: {msgs['damage'] or 'none'}",
        "",
        "## Node restarts",
        "",
        "| node | restarts | why |",
        "|---|---|---|",
    ]
    for n, r in s["restarts"].items():
        why = "; ".join(f"{k} x{v}" for k, v in r["why"].items()) or "-"
        lines.append(f"| {n} | {r['restarts']} | {why} |")
    lines += [
        "",
        "## Peak RSS (VmHWM, MB)",
        "",
        "| node | start | end | end process |",
        "|---|---|---|---|",
    ]
    for n in s["rss_start"]:
        a, b = s["rss_start"][n], s["rss_end"].get(n, {})
        lines.append(
            f"| {n} | {a.get('VmHWM', float('nan')):.1f} | "
            f"{b.get('VmHWM', float('nan')):.1f} | generation {b.get('generation')} |"
        )
    lines += ["", "Peak RSS of processes ended by a fault (read just before), MB:", ""]
    for n, peaks in s["peaks_before_planned_exit"].items():
        vals = ", ".join(f"{p.get('VmHWM', float('nan')):.1f}" for p in peaks)
        lines.append(f"* {n}: {vals}")
    marks = sorted({0, len(eps) // 4, len(eps) // 2, 3 * len(eps) // 4, len(eps) - 1})
    lines += [
        "",
        "VmHWM after episodes " + ", ".join(str(i) for i in marks) + " (MB, "
        "generation in brackets):",
        "",
    ]
    for n in s["rss_start"]:
        vals = []
        for i in marks:
            r = eps[i]["rss"].get(n, {}) if i < len(eps) else {}
            vals.append(f"{r.get('VmHWM', float('nan')):.1f} [{r.get('generation')}]")
        lines.append(f"* {n}: " + ", ".join(vals))
    lines += [
        "",
        "## Episodes",
        "",
        "| episode | fault | step | fired | outcome | success | failed step: reason | s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in eps:
        f = e["fault"]
        reason = (e["failed_step"] + ": " if e["failed_step"] else "") + e["reason"]
        reason = reason.replace("|", "/")[:110]
        lines.append(
            f"| {e['episode']} | {f['kind']} {f['variant']} | {f['step']} | "
            f"{f['fired']} | {e['has_outcome']} | {e['success']} | {reason} | "
            f"{e['wall_s']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def print_table(summary: dict[str, Any], msgs: dict[str, Any]) -> None:
    s = summary
    print("\n==== soak ====")
    print(
        f"episodes {s['episodes']}, with GraspOutcome {s['with_outcome']}, with a reason or "
        f"success {s['with_outcome_and_reason_or_success']}, successes {s['successes']}"
    )
    print(f"{'fault kind':24s} armed fired")
    for k, v in s["faults"].items():
        print(f"{k:24s} {v['armed']:5d} {v['fired']:5d}")
    print(f"{'topic':28s} published recorded missing extra")
    for t, r in msgs["compared"].items():
        print(f"{t:28s} {r['published']:9d} {r['recorded']:8d} {r['missing']:7d} {r['extra']:5d}")
    print(f"{'node':14s} restarts  VmHWM start MB  VmHWM end MB")
    for n, r in s["restarts"].items():
        a = s["rss_start"].get(n, {}).get("VmHWM", float("nan"))
        b = s["rss_end"].get(n, {}).get("VmHWM", float("nan"))
        print(f"{n:14s} {r['restarts']:8d} {a:15.1f} {b:13.1f}")
    print(f"unplanned exits {s['unplanned_exits']}; wall {s['wall_s'] / 60:.1f} min")


def soak_main(args: argparse.Namespace, argv: list[str]) -> int:
    out = Path(args.out).resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    disk = out / "disk"
    _mount_tmpfs(disk, args.disk_mb)
    soak = Soak(args, out, disk)
    try:
        run = soak.run()
    finally:
        # the tmpfs vanishes with this mount namespace: keep the bags
        for bag in soak.bags:
            if bag.exists():
                shutil.copytree(bag, out / "bags" / bag.name)
            if after_stop_path(bag).exists():
                shutil.copy2(after_stop_path(bag), after_stop_path(out / "bags" / bag.name))
        subprocess.run(["umount", str(disk)], check=False)
    # everything the report is made of, so that --reanalyse can make it again from the files
    raw = {
        "command": ".venv/bin/python bench/soak.py " + " ".join(argv),
        "run": run,
        "published": soak.published,
        "bags": [b.name for b in soak.bags],
        "recorded_topics": soak.recorded_topics,
        "state": soak_state(soak),
    }
    (out / "raw.json").write_text(json.dumps(raw, default=str))
    return report(
        out, json.loads((out / "raw.json").read_text()), args.mem_bound_mb, tuple(args.breaks)
    )


def report(
    out: Path,
    raw: dict[str, Any],
    mem_bound_mb: float = checks.MEM_GROWTH_BOUND_MB,
    breaks: tuple[str, ...] = (),
) -> int:
    """Compare, summarise, write ``soak.json`` and ``soak.md``, print the table; the exit
    code: 0 only when :func:`soak_checks.exit_problems` finds nothing."""
    run = raw["run"]
    published = [tuple(p) for p in raw["published"]]
    bags = [out / "bags" / name for name in raw["bags"]]
    if "drop_listed" in breaks:  # --break drop_listed: the recorder's lists lose an entry
        for e in run["episodes"]:
            if e.get("disk", {}).get("listed"):
                e["disk"]["listed"] = e["disk"]["listed"][1:]
                e["disk"]["listed_count"] -= 1
    msgs = compare_messages(published, bags, run["episodes"], raw["recorded_topics"])
    summary = summarise(run, msgs, raw["state"], mem_bound_mb)
    summary["exit_problems"] = checks.exit_problems(summary)
    command = raw["command"]
    (out / "soak.json").write_text(
        json.dumps(
            {"command": command, "summary": summary, "messages": msgs, "episodes": run["episodes"]},
            indent=1,
            default=str,
        )
    )
    (out / "soak.md").write_text(markdown(summary, msgs, run["episodes"], command))
    print_table(summary, msgs)
    print(f"[soak] report: {out / 'soak.md'}")
    for problem in summary["exit_problems"]:
        print(f"[soak] FAIL {problem}")
    return 1 if summary["exit_problems"] else 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="/tmp/soak")
    ap.add_argument("--object", default="mug")
    ap.add_argument(
        "--sensor", default="lidar", choices=["lidar"], help="the LDS-01 is in the loop: lidar only"
    )
    ap.add_argument("--artifacts", default=str(REPO / "build" / "artifacts"))
    ap.add_argument(
        "--profile",
        default="lab",
        choices=["ideal", "lab", "datasheet"],
        help="the twin's imperfections in sim_world (default lab, as sim.yaml)",
    )
    ap.add_argument("--disk-mb", type=int, default=256, help="tmpfs holding the bags (MB)")
    ap.add_argument(
        "--min-free-mb",
        type=float,
        default=16.0,
        help="the recorder's min_free_mb on that tmpfs (MB)",
    )
    ap.add_argument(
        "--reanalyse",
        metavar="DIR",
        help="make the report again from DIR/raw.json and DIR/bags of an earlier run",
    )
    ap.add_argument(
        "--kinds",
        default=",".join(FAULT_KINDS),
        help="comma-separated fault kinds to draw from (default: all)",
    )
    ap.add_argument(
        "--mem-bound-mb",
        type=float,
        default=checks.MEM_GROWTH_BOUND_MB,
        help="most a process's VmHWM may grow over the second half of its samples (MB)",
    )
    ap.add_argument(
        "--break",
        dest="breaks",
        action="append",
        default=[],
        choices=["dry_run", "unfired", "leftover", "drop_listed"],
        help="break one exit condition on purpose (the exit code must then be 1): dry_run "
        "(the actor only plans), unfired (simulator faults armed at a motion that never "
        "comes), leftover (a program left running after each episode), drop_listed (the "
        "analysis drops the first entry of each after-stop list; also with --reanalyse)",
    )
    args = ap.parse_args(argv)
    unknown = set(args.kinds.split(",")) - set(FAULT_KINDS)
    if unknown:
        ap.error(f"unknown fault kinds {sorted(unknown)}")
    if args.reanalyse:
        d = Path(args.reanalyse).resolve()
        return report(
            d, json.loads((d / "raw.json").read_text()), args.mem_bound_mb, tuple(args.breaks)
        )
    if os.environ.get("VOA_SOAK_MNTNS") != "1" or not _in_private_netns():
        if os.environ.get("VOA_SOAK_MNTNS") == "1":
            print("[soak] not in the private network namespace", file=sys.stderr)
            return 2
        return _reexec(argv)
    return soak_main(args, argv)


if __name__ == "__main__":
    sys.exit(main())
