"""``sim_world`` with a fault port for the soak run (``bench/soak.py``).

The node is :class:`voa_sim_bridge.sim_world_node.SimWorldNode` itself (same parameters, same
name, same simulated UR controller and 2FG7 on loopback); this module only adds two topics
outside the recorded graph, through which the soak process arms the faults of the simulated
hardware at a chosen point of the grasp:

* ``/soak/fault_cmd`` (``std_msgs/String``, JSON, reliable): ``{"op": "arm", "episode": id,
  "kind": k, "motion": m, "fraction": f, "variant": v}`` or ``{"op": "clear", "episode": id}``;
* ``/soak/fault_events`` (``std_msgs/String``, JSON, reliable): ``armed``, ``fired`` (with the
  controller's or gripper's answer), ``cleared`` (with what was restored).

Motion points: ``motion`` m counts the arm programs of the grasp after its open (the first 2FG7
grip command after arming; a drop move before it is not counted): 0 pre-grasp movej, 1
approach movel, 2 lift movel, 3 retreat movej; the fault fires through
:meth:`SimulatedURController.when_motion_reaches` once that program's motion has run
``fraction`` of its duration. ``motion = -1`` fires at once. Kinds (all the controller's or
the 2FG7's own fault API, nothing else):

==========================  ======================================================================
``ur_socket_drop``          ``drop_connections``: ``script`` + ``rtde`` (or also ``dashboard``)
``ur_protective_stop``      ``trigger_protective_stop`` (the soak unlocks it over the dashboard)
``ur_program_abort``        ``abort_program`` (a runtime exception ends the program)
``ur_half_open``            ``silence_rtde()``: the RTDE connection stays open and no FIN comes,
                            the packets just stop (a pulled cable, a switch gone)
``ur_slow_drip``            ``drip_rtde(rate)``: the RTDE server still sends, ``rate`` bytes/s
                            (variant ``<rate> B/s``), on the open connection
``gripper_unreachable``     ``set_device_connected(False)`` (variant ``unplugged``) or
                            ``fail_calls`` of every 2FG7 method (variant ``xmlrpc_faults``)
==========================  ======================================================================

``clear`` disarms a fault that has not fired (a grasp that stopped before its motion point),
plugs the gripper back in and ends an RTDE silence or drip (``resume_rtde``).

Run like the node: ``python bench/soak_sim_world.py --ros-args --params-file ...``.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from typing import Any

from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from voa_ros_common.node_runner import run_node
from voa_sim_bridge.sim_world_node import SimWorldNode
from voa_sim_bridge.twofg7_server import XMLRPC_METHODS as TWOFG7_METHODS

FAULT_CMD_TOPIC = "/soak/fault_cmd"
FAULT_EVENTS_TOPIC = "/soak/fault_events"
SIM_FAULT_KINDS = (
    "ur_socket_drop",
    "ur_protective_stop",
    "ur_program_abort",
    "ur_half_open",
    "ur_slow_drip",
    "gripper_unreachable",
)
QOS_FAULTS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
WATCH_PERIOD_S = 0.002  # poll of the programs received while waiting for the motion point


def _motion_programs(programs: list[str]) -> int:
    """Arm motion programs among the texts the script port received (the driver names them
    ``voa_movej_<n>`` / ``voa_movel_<n>``)."""
    return sum(1 for p in programs if "def voa_movej_" in p or "def voa_movel_" in p)


class SoakSimWorldNode(SimWorldNode):
    """:class:`SimWorldNode` plus the soak's fault port (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__()
        self._fault_lock = threading.Lock()
        self._armed: dict[str, Any] | None = None  # the live fault (one at a time)
        self._gripper_faulted = False
        self._rtde_faulted = False
        self.pub_fault_events = self.create_publisher(String, FAULT_EVENTS_TOPIC, QOS_FAULTS)
        self.create_subscription(String, FAULT_CMD_TOPIC, self._on_fault_cmd, QOS_FAULTS)

    def _event(self, episode: str, kind: str, event: str, **detail: Any) -> None:
        body = {"episode": episode, "kind": kind, "event": event, "t": time.time(), **detail}
        self.pub_fault_events.publish(String(data=json.dumps(body)))
        self.get_logger().warning(f"soak fault {event}: {body}")

    def _on_fault_cmd(self, msg: String) -> None:
        cmd = json.loads(msg.data)
        if cmd["op"] == "arm":
            self._arm(cmd)
        elif cmd["op"] == "clear":
            self._clear(cmd["episode"])
        else:
            self.get_logger().error(f"unknown soak fault command {cmd!r}")

    def _arm(self, cmd: dict[str, Any]) -> None:
        kind = cmd["kind"]
        if kind not in SIM_FAULT_KINDS:
            self.get_logger().error(f"not a simulator fault: {kind!r}")
            return
        live = {"cmd": cmd, "fired": False}
        with self._fault_lock:
            self._armed = live
        self._event(cmd["episode"], kind, "armed", motion=cmd["motion"], fraction=cmd["fraction"])
        if int(cmd["motion"]) < 0:
            self._fire(live)
            return
        calls = list(self.twofg7.calls)
        threading.Thread(
            target=self._watch,
            args=(live, int(cmd["motion"]), calls[-1] if calls else None),
            name="soak-fault",
            daemon=True,
        ).start()

    def _watch(self, live: dict[str, Any], motion: int, last_call: Any) -> None:
        """Wait for the grasp's open (its first 2FG7 grip command after arming: a drop move
        before it, when the gripper may still hold the object, is no grasp motion), then for
        the chosen motion program after it, then hook the fault on its motion."""
        target: int | None = None
        while True:
            with self._fault_lock:
                if self._armed is not live:
                    return  # cleared: the grasp never got there
            if target is None:
                calls = list(self.twofg7.calls)
                ids = [id(c) for c in calls]
                new = calls[ids.index(id(last_call)) + 1 :] if id(last_call) in ids else calls
                if calls:
                    last_call = calls[-1]
                if any(name.startswith("twofg_grip") for name, _ in new):
                    base = _motion_programs(list(self.controller.programs_received))
                    target = base + motion + 1
            elif _motion_programs(list(self.controller.programs_received)) >= target:
                break
            time.sleep(WATCH_PERIOD_S)
        self.controller.when_motion_reaches(
            float(live["cmd"]["fraction"]), lambda: self._fire(live)
        )

    def _fire(self, live: dict[str, Any]) -> None:
        with self._fault_lock:
            if self._armed is not live or live["fired"]:
                return  # cleared meanwhile: a stale hook of an earlier episode
            live["fired"] = True
        cmd = live["cmd"]
        kind, variant = cmd["kind"], cmd.get("variant", "")
        ctl = self.controller
        try:
            if kind == "ur_socket_drop":
                servers = (
                    ("script", "rtde", "dashboard") if variant == "all" else ("script", "rtde")
                )
                detail: Any = {"connections_closed": ctl.drop_connections(*servers)}
            elif kind == "ur_protective_stop":
                ctl.trigger_protective_stop(f"soak fault, episode {cmd['episode']}")
                detail = {}
            elif kind == "ur_program_abort":
                ctl.abort_program(f"soak fault, episode {cmd['episode']}")
                detail = {}
            elif kind == "ur_half_open":
                self._rtde_faulted = True
                ctl.silence_rtde(None)  # open connections, no FIN, no packets
                detail = {"rtde_connections_open": ctl.rtde_server.connection_count()}
            elif kind == "ur_slow_drip":
                self._rtde_faulted = True
                ctl.drip_rtde(float(cmd["rate_bps"]))
                detail = {"rtde_connections_open": ctl.rtde_server.connection_count()}
            else:  # gripper_unreachable
                if variant == "xmlrpc_faults":
                    self.twofg7.fail_calls(*TWOFG7_METHODS, text="soak fault: Compute Box fails")
                else:
                    self.twofg7.set_device_connected(False)
                self._gripper_faulted = True
                detail = {}
            state, program = ctl.program_state()
            self._event(
                cmd["episode"],
                kind,
                "fired",
                variant=variant,
                runtime_state=state.name,
                program=program,
                **detail,
            )
        except Exception as exc:  # say so: the soak counts a fault that could not be made
            self._event(cmd["episode"], kind, "failed", error=repr(exc))

    def _clear(self, episode: str) -> None:
        with self._fault_lock:
            live, self._armed = self._armed, None
        restored = []
        if self._gripper_faulted:
            self.twofg7.fail_calls()
            self.twofg7.set_device_connected(True)
            self._gripper_faulted = False
            restored.append("gripper")
        if self._rtde_faulted:
            self.controller.resume_rtde()
            self._rtde_faulted = False
            restored.append("rtde")
        kind = live["cmd"]["kind"] if live is not None else ""
        fired = bool(live and live["fired"])
        self._event(episode, kind, "cleared", fired=fired, restored=restored)


def main(args: list[str] | None = None) -> int:
    """The node's process, as ``sim_world``'s ``main`` (three executor threads)."""
    return run_node(SoakSimWorldNode, args=args, executor_threads=3)


if __name__ == "__main__":
    sys.exit(main())
