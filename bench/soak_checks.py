"""The soak's pass/fail conditions (``bench/soak.py``), as small pure functions of its records.

Each function takes the plain data the soak keeps (episode dicts as in ``raw.json``, message
tuples, counters) and returns what is wrong (empty when the condition holds), so that every
condition of the exit code can be tested without starting a node
(``tests/test_soak_checks.py``). :func:`exit_problems` gathers them: the soak exits 0 only
when it returns nothing.

An episode dict has at least ``episode``, ``has_outcome``, ``success``, ``failed_step``,
``reason``, ``recovery`` and ``fault`` (``kind``, ``step``, ``fired``, ``variant``).
"""

from __future__ import annotations

import collections
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

#: The grasp's arm motions in order (the motion index the simulator counts).
MOTIONS = ("pre_grasp", "approach", "lift", "retreat")
#: Faults of the simulated controller hooked to a point of a grasp motion: each must fail
#: the step it hit (``ur_socket_drop`` also comes while the arm is idle: no step to fail).
MOTION_FAULTS = (
    "ur_socket_drop",
    "ur_protective_stop",
    "ur_program_abort",
    "ur_half_open",
    "ur_slow_drip",
)
#: The driver errors that are the fault's own explanation (``GraspOutcome.reason`` holds the
#: exception's class name, ``voa_actor.grasp_execution.grasp_report``).
FAULT_ERRORS: dict[str, tuple[str, ...]] = {
    "ur_socket_drop": ("ConnectionLost", "ProtocolError", "MotionAborted"),
    "ur_protective_stop": ("ProtectiveStop",),
    "ur_program_abort": ("MotionAborted",),
    # no FIN: the packets stop; the driver's stale limit (1 s) or a state timeout tells
    "ur_half_open": ("ConnectionLost", "DriverTimeout", "MotionTimeout"),
    "ur_slow_drip": ("ConnectionLost", "DriverTimeout", "MotionTimeout", "ProtocolError"),
    "gripper_unreachable": (
        "GripperError",
        "ConnectionLost",
        "ConnectionFailed",
        "DriverTimeout",
        "ProtocolError",
        "CommandRejected",
    ),
}
#: The grasp's own failure (the gripper closed on nothing, or lost the object in the lift):
#: an outcome of the grasp, not of a fault, accepted wherever the fault need not end it.
GRASP_OWN_FAILURE = ("close", "lift", "no_grip_detected")
#: MB: the most a process's peak RSS (VmHWM) may grow over the second half of its samples.
MEM_GROWTH_BOUND_MB = 5.0
#: Samples a process needs (episodes it lived through) before its growth is judged.
MEM_MIN_SAMPLES = 4


def _error_in(reason: str, errors: Iterable[str]) -> bool:
    return any(re.search(rf"\b{re.escape(e)}\b", reason) for e in errors)


def fault_hits_step(fault: Mapping[str, Any]) -> bool:
    """The fault is one that must fail the step it hit (a motion or gripper fault that
    fired at a grasp step; not an idle socket drop)."""
    kind, step = fault["kind"], fault["step"]
    if kind in MOTION_FAULTS:
        return step in MOTIONS
    return kind == "gripper_unreachable"


def explanation_problem(ep: Mapping[str, Any]) -> str:
    """Why the episode's outcome is not explained by its own fault ("" when it is).

    * no ``GraspOutcome``: a problem;
    * a motion or gripper fault that fired must have failed exactly the step it hit, with one
      of the driver errors of :data:`FAULT_ERRORS` for its kind;
    * every other episode (the fault elsewhere: lidar, helper, disk, idle socket drop; or a
      fault that did not fire, counted by :func:`unfired_faults`) must be a success or the
      grasp's own failure (:data:`GRASP_OWN_FAILURE`). Any other reason (``dry_run``, a plan
      failure, a timeout of a step no fault touched) is an explanation other than the fault's.
    """
    if not ep["has_outcome"]:
        return "no GraspOutcome"
    f = ep["fault"]
    step, reason = ep["failed_step"], ep["reason"]
    got = f"failed_step={step!r}, reason={reason[:120]!r}"
    if f["fired"] and fault_hits_step(f):
        if ep["success"] or step != f["step"]:
            return f"{f['kind']} hit {f['step']} but the outcome is success={ep['success']}, {got}"
        if not _error_in(reason, FAULT_ERRORS[f["kind"]]):
            errors = FAULT_ERRORS[f["kind"]]
            return f"{f['kind']} at {f['step']}: the reason is none of {errors}: {got}"
        return ""
    if ep["success"]:
        return "" if not step and not reason else f"a success with {got}"
    own_steps, own_reason = GRASP_OWN_FAILURE[:2], GRASP_OWN_FAILURE[2]
    if step in own_steps and reason == own_reason:
        return ""
    return f"{f['kind']} at {f['step']}: not the fault's explanation: {got}"


def unexplained(episodes: Sequence[Mapping[str, Any]]) -> list[str]:
    """``episode: why`` for every episode whose outcome is not its fault's explanation."""
    return [f"{e['episode']}: {p}" for e in episodes if (p := explanation_problem(e))]


def unfired_faults(episodes: Sequence[Mapping[str, Any]]) -> list[str]:
    """Every armed fault that did not fire."""
    return [
        f"{e['episode']}: {e['fault']['kind']} at {e['fault']['step']} armed, never fired"
        for e in episodes
        if not e["fault"]["fired"]
    ]


def motion_faults_not_failing(episodes: Sequence[Mapping[str, Any]]) -> list[str]:
    """Motion faults (fired at a grasp motion) whose episode did not fail that motion."""
    out = []
    for e in episodes:
        f = e["fault"]
        if f["kind"] in MOTION_FAULTS and f["step"] in MOTIONS and f["fired"]:
            if e["success"] or e["failed_step"] != f["step"]:
                out.append(
                    f"{e['episode']}: {f['kind']} hit {f['step']}, failed step "
                    f"{e['failed_step'] or '(none: success)'}"
                )
    return out


def leftover_programs(episodes: Sequence[Mapping[str, Any]]) -> list[str]:
    """Episodes after which the operator found a program still running."""
    return [e["episode"] for e in episodes if e["recovery"].get("stopped_program")]


def failed_recoveries(episodes: Sequence[Mapping[str, Any]]) -> list[str]:
    """Episodes after which the operator's recovery failed (an exception, or a protective
    stop that would not unlock)."""
    return [
        f"{e['episode']}: {e['recovery'].get('failed') or e['recovery'].get('unlock_failed')}"
        for e in episodes
        if "failed" in e["recovery"] or "unlock_failed" in e["recovery"]
    ]


def duplicates(
    bag_counts: Mapping[str, Mapping[tuple[str, str], int]],
    soak_counts: Mapping[tuple[str, str], int],
) -> list[str]:
    """Messages a bag holds more often than the soak received them: ``bag_counts`` per bag
    name, ``(topic, sha1) -> count``; ``soak_counts`` the soak's receipts over the whole run.
    A latched message a new recorder gets again lands in another bag: no duplicate."""
    out = []
    for bag, counts in bag_counts.items():
        for (topic, h), n in counts.items():
            got = soak_counts.get((topic, h), 0)
            if n > 1 and n > got:
                out.append(f"{bag}: {topic} {h[:10]} written {n} times, received {got}")
    return out


def memory_growth(
    episodes: Sequence[Mapping[str, Any]],
    bound_mb: float = MEM_GROWTH_BOUND_MB,
    min_samples: int = MEM_MIN_SAMPLES,
) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Growth of each process's peak RSS over the second half of its samples (VmHWM after each
    episode it lived through, ``ep["rss"][node]`` with ``generation``), per node its longest
    lived process; and the processes that grew more than ``bound_mb``. A process with fewer
    than ``min_samples`` samples is not judged (its first decisions' working set is no leak)."""
    samples: dict[tuple[str, int], list[float]] = collections.defaultdict(list)
    for e in episodes:
        for node, r in e.get("rss", {}).items():
            if "VmHWM" in r:
                samples[(node, int(r.get("generation") or 0))].append(float(r["VmHWM"]))
    per_node: dict[str, dict[str, Any]] = {}
    over = []
    for (node, gen), vals in sorted(samples.items()):
        if len(vals) < min_samples:
            continue
        growth = vals[-1] - vals[len(vals) // 2]
        if node not in per_node or len(vals) > per_node[node]["samples"]:
            per_node[node] = {"generation": gen, "samples": len(vals), "growth_mb": growth}
        if growth > bound_mb:
            over.append(
                f"{node} (process {gen}): VmHWM +{growth:.1f} MB over its last "
                f"{len(vals) - len(vals) // 2} samples, bound {bound_mb:g} MB"
            )
    return per_node, over


def disk_stop_unaccounted(
    soak_msgs: Iterable[tuple[str, int, str, int]],
    bag_hashes: Iterable[tuple[str, str]],
    listed: Iterable[tuple[str, str]],
    window: tuple[int, int],
    taken_until_ns: int,
) -> list[tuple[str, int, str]]:
    """The soak's messages of a full-disk episode that are neither in the stopped recorder's
    bag nor in its after-stop list, with no margin: every message the soak received in the
    episode ``window`` (its receive times, ns) and published (source time, ns) before the
    recorder's ``taken_until_ns`` must be in one of them. ``soak_msgs``: ``(topic, receive
    ns, sha1, source ns)``; ``bag_hashes`` / ``listed``: ``(topic, sha1)``."""
    have = set(bag_hashes) | set(listed)
    w0, w1 = window
    return [
        (topic, ts, h)
        for topic, ts, h, src in soak_msgs
        if w0 <= ts <= w1 and src <= taken_until_ns and (topic, h) not in have
    ]


def exit_problems(summary: Mapping[str, Any]) -> list[str]:
    """Every condition of the exit code that does not hold (the soak exits 0 when none):
    episodes explained by their own fault only, every armed fault fired, every motion fault
    failed its step, published == recorded with no duplicates, every full-disk stop
    accounted for with no margin, no leftover program, no failed recovery, no unplanned
    exit, memory growth under the bound."""
    s = summary
    checks = {
        "outcome not the fault's explanation": s["unexplained"],
        "armed fault never fired": s["unfired_faults"],
        "motion fault did not fail its step": s["motion_faults_not_failing"],
        "published != recorded": [] if s["messages_equal"] else ["missing or extra messages"],
        "duplicate in a bag": s["duplicates"],
        "full-disk stop not accounted for": s["disk_stop_problems"],
        "leftover program": s["leftover_programs_stopped"],
        "failed recovery": s["recovery_failures"],
        "unplanned node exit": [f"{x['node']} exit {x['code']}" for x in s["unplanned"]],
        "memory growth over the bound": s["memory_over_bound"],
    }
    return [f"{k}: {'; '.join(map(str, v))}" for k, v in checks.items() if v]
