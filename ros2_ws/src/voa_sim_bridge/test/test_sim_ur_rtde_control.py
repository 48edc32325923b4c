"""Interop: ``ur_rtde``'s own control interface (the pinned wheel, default flags) drives the twin.

``RTDEControlInterface`` connects to the fixed ports of a real controller (RTDE 30004, dashboard
29999, URScript 30003), asks the dashboard for the PolyScope version, uploads its
``rtde_control`` program and then commands it through RTDE input registers. The controller
here binds 127.0.0.1 on 30001-30004 and 29999 (the module is skipped when one is taken). The
clients run in a subprocess (their constructors block in C++ holding the GIL, which would
starve an in-process server) that answers one ``@@``-prefixed JSON line per request.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

try:
    import voa_sim_bridge  # noqa: F401
except ImportError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from voa_core import ur5e_kinematics as kin
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_sim_bridge.ur_controller import (
    KinematicArmBackend,
    RuntimeState,
    SafetyMode,
    SimulatedURController,
)

pytest.importorskip("rtde_control")
pytestmark = pytest.mark.timeout(180)

PORTS = (30001, 30002, 30003, 30004, 29999)
TIMEOUT = 60.0
Q_HOME = np.array(UR5E_HOME_Q)
Q_A = Q_HOME + np.array([0.3, -0.1, 0.2, -0.15, 0.1, 0.25])

CLIENT = r"""
import json, math, sys, time
import rtde_control, rtde_io, rtde_receive
objs = {}
kinds = {"c": rtde_control.RTDEControlInterface, "r": rtde_receive.RTDEReceiveInterface,
         "io": rtde_io.RTDEIOInterface}
for line in sys.stdin:
    req = json.loads(line)
    try:
        op = req["op"]
        if op == "quit":
            break
        if op == "new":
            objs[req["obj"]] = kinds[req["obj"]]("127.0.0.1", *req.get("a", []))
            out = True
        elif op == "path":
            # movePath: ur_rtde uploads its program again with the path injected
            c = objs["c"]
            path = rtde_control.Path()
            E = rtde_control.PathEntry
            for kind, pos in req["entries"]:
                move = E.MoveL if kind == "L" else E.MoveJ
                ptype = E.PositionTcpPose if kind == "L" else E.PositionJoints
                path.addEntry(E(move, ptype, pos))
            out = c.movePath(path, False)
        elif op == "servo":
            # servoJ at 500 Hz for req["seconds"]: a sine on the base joint, then servoStop
            c, q0 = objs["c"], req["q0"]
            n = int(req["seconds"] * 500)
            late = 0
            t_start = time.monotonic()
            for i in range(n):
                t0 = c.initPeriod()
                q = list(q0)
                q[0] = q0[0] + 0.1 * math.sin(2 * math.pi * 0.5 * i / 500.0)
                ok = c.servoJ(q, 0.0, 0.0, 0.002, 0.1, 300)
                if not ok:
                    raise RuntimeError("servoJ returned False")
                c.waitPeriod(t0)
            wall = time.monotonic() - t_start
            out = {"stopped": c.servoStop(), "wall": wall, "last": q}
        else:
            out = getattr(objs[req["obj"]], op)(*req.get("a", []))
        if isinstance(out, tuple):
            out = list(out)
        print("@@" + json.dumps({"ok": out}), flush=True)
    except Exception as exc:
        print("@@" + json.dumps({"err": repr(exc)}), flush=True)
for o in ("c", "io", "r"):
    if o in objs:
        objs[o].disconnect()
"""


def _ports_free() -> bool:
    for port in PORTS:
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


class Client:
    """The ur_rtde interfaces in a subprocess; ``call(obj, method, *args)``."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", CLIENT],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def request(self, req: dict):
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        while True:  # ur_rtde prints its own lines ("Reconnecting..."): skip them
            line = self.proc.stdout.readline()
            assert line, f"ur_rtde client died: {self.proc.stderr.read()[-3000:]}"
            if line.startswith("@@"):
                break
        reply = json.loads(line[2:])
        if "err" in reply:
            raise RuntimeError(reply["err"])
        return reply["ok"]

    def new(self, obj: str, *args) -> None:
        self.request({"op": "new", "obj": obj, "a": list(args)})

    def call(self, obj: str, method: str, *args):
        return self.request({"op": method, "obj": obj, "a": [_plain(a) for a in args]})

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.proc.stdin.write(json.dumps({"op": "quit"}) + "\n")
                self.proc.stdin.flush()
                self.proc.wait(20)
        except (OSError, subprocess.TimeoutExpired):
            pass
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
                f.close()


def _plain(a):
    if isinstance(a, np.ndarray):
        return [float(x) for x in a]
    return a


@pytest.fixture(scope="module")
def ctl():
    if not _ports_free():
        pytest.skip(f"one of the ports {PORTS} on 127.0.0.1 is busy")
    c = SimulatedURController(
        KinematicArmBackend(Q_HOME),
        script_port=30002,
        rtde_port=30004,
        dashboard_port=29999,
        extra_script_ports=(30001, 30003),
        unlock_delay=0.0,
    )
    with c:
        yield c
    alive = [t.name for t in threading.enumerate() if t.name.startswith("ur-")]
    assert not alive, f"threads left after stop(): {alive}"


@pytest.fixture
def client(ctl):
    cl = Client()
    yield cl
    cl.close()
    # leave the controller idle for the next test
    ctl.stop_program()
    if ctl.state().safety_mode == SafetyMode.PROTECTIVE_STOP:
        assert ctl.unlock_protective_stop()


def _connect(cl: Client) -> None:
    cl.new("c")
    cl.new("r")


def _wait_rtde_q(cl: Client, q, atol: float = 1e-9) -> None:
    """RTDEReceiveInterface's cache trails the controller by a package or two."""
    deadline = time.monotonic() + 5.0
    got = cl.call("r", "getActualQ")
    while not np.allclose(got, q, atol=atol) and time.monotonic() < deadline:
        time.sleep(0.02)
        got = cl.call("r", "getActualQ")
    np.testing.assert_allclose(got, q, atol=atol)


def test_connect_movej_blocking_and_stop_script(ctl, client):
    _connect(client)
    assert client.call("c", "isConnected") is True
    assert client.call("c", "isProgramRunning") is True
    assert ctl.program_state() == (RuntimeState.PLAYING, "rtde_control")
    assert "PolyscopeVersion" in ctl.dashboard_server.commands_received
    assert any(p.startswith("def rtde_control():") for p in ctl.programs_received)
    assert client.call("c", "moveJ", Q_A, 1.05, 1.4) is True
    np.testing.assert_allclose(ctl.state().actual_q, Q_A, atol=1e-9)
    _wait_rtde_q(client, Q_A)
    # reconnect: new connections, the program uploaded again, and it moves again. (disconnect
    # first: a bare reconnect() races ur_rtde's own receive thread, which then reads a closed
    # socket, "available: Bad file descriptor", and the client process dies now and then.)
    n_programs = len(ctl.programs_received)
    client.call("c", "disconnect")
    assert client.call("c", "isConnected") is False
    assert client.call("c", "reconnect") is True
    assert len(ctl.programs_received) == n_programs + 1
    assert client.call("c", "isProgramRunning") is True
    assert client.call("c", "moveJ", Q_HOME, 1.05, 1.4) is True
    np.testing.assert_allclose(ctl.state().actual_q, Q_HOME, atol=1e-9)
    # stopScript ends the program (its own "stop script" command, cmd 255)
    client.call("c", "stopScript")
    ctl.wait_until(lambda s: s.runtime_state == RuntimeState.STOPPED, TIMEOUT, "the script end")
    assert any("RTDE Control Script Terminated" in e.text for e in ctl.log_messages())
    assert client.call("c", "isProgramRunning") is False
    client.call("c", "disconnect")
    # a new interface after the stop connects and moves
    client.new("c")
    assert client.call("c", "moveJ", Q_A, 1.05, 1.4) is True
    np.testing.assert_allclose(ctl.state().actual_q, Q_A, atol=1e-9)


def test_movel_blocking_and_asynchronous_with_progress(ctl, client):
    _connect(client)
    assert client.call("c", "moveJ", Q_HOME, 1.05, 1.4) is True
    pose0 = np.array(client.call("r", "getActualTCPPose"))
    target = pose0 + np.array([0.05, -0.04, -0.06, 0, 0, 0])
    assert client.call("c", "moveL", target, 0.25, 1.2) is True
    np.testing.assert_allclose(ctl.state().actual_tcp_pose[:3], target[:3], atol=2e-5)  # IK tol
    # asynchronous: returns at once, progress >= 0 while moving, < 0 when done
    assert client.call("c", "moveL", pose0, 0.05, 0.5, True) is True
    seen_running = False
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        prog = client.call("c", "getAsyncOperationProgress")
        if prog >= 0:
            seen_running = True
        elif seen_running:
            break
        time.sleep(0.05)
    assert seen_running
    assert client.call("c", "getAsyncOperationProgress") < 0
    np.testing.assert_allclose(ctl.state().actual_tcp_pose[:3], pose0[:3], atol=2e-5)
    # asynchronous movej, then stopJ part-way: the arm stops short of the target
    assert client.call("c", "moveJ", Q_A, 0.5, 1.0, True) is True
    time.sleep(0.4)
    client.call("c", "stopJ", 2.0)
    time.sleep(0.3)
    st = ctl.state()
    assert not np.allclose(st.actual_q, Q_A, atol=1e-3)
    np.testing.assert_allclose(st.actual_qd, 0.0, atol=1e-9)
    assert client.call("c", "isProgramRunning") is True


def test_speedj_then_speed_stop(ctl, client):
    _connect(client)
    assert client.call("c", "moveJ", Q_HOME, 1.05, 1.4) is True
    qd = [0.2, 0.0, 0.0, 0.0, 0.0, -0.1]
    t0 = ctl.state().timestamp
    assert client.call("c", "speedJ", qd, 0.5, 0.0) is True
    # the ramp takes 0.4 s (simulated) at 0.5 rad/s^2; wait for 1 s of simulated time
    st = ctl.wait_until(lambda s: s.timestamp > t0 + 1.0, TIMEOUT, "1 s of speedJ")
    np.testing.assert_allclose(st.target_qd, qd, atol=1e-9)
    client.call("c", "speedStop", 2.0)
    t1 = ctl.state().timestamp
    st2 = ctl.wait_until(
        lambda s: s.timestamp > t1 + 0.3 and not np.any(s.actual_qd), TIMEOUT, "the stop"
    )
    moved = st2.actual_q - Q_HOME
    # base at 0.2 rad/s for (t1 - t0) minus the ramps; wrist 3 at half that speed, backwards
    # (an upper bound: t0 and t1 are read around the ur_rtde calls, whose commands take effect
    # some cycles later)
    expect = 0.2 * (t1 - t0 - 0.4) + 0.2 * 0.4 / 2 + 0.2**2 / (2 * 2.0)
    assert expect - 0.06 < moved[0] < expect + 0.005
    assert moved[5] == pytest.approx(-moved[0] / 2, abs=1e-6)
    np.testing.assert_allclose(moved[1:5], 0.0, atol=1e-9)
    assert client.call("c", "isProgramRunning") is True


def test_servoj_500hz_for_2s(ctl, client):
    _connect(client)
    assert client.call("c", "moveJ", Q_HOME, 1.05, 1.4) is True
    n_frames = ctl.state().timestamp
    out = client.request({"op": "servo", "q0": list(Q_HOME), "seconds": 2.0})
    assert out["stopped"] is True
    st = ctl.state()
    assert out["wall"] >= 1.99  # 1000 servoJ calls paced by initPeriod/waitPeriod
    assert st.timestamp - n_frames > 1.0  # the simulated clock ran (slower under load)
    # the arm followed the servo target: it ends at (near) the last commanded point
    # servoStop decelerates from the last servo speed (<= 0.32 rad/s): a few mrad further on
    np.testing.assert_allclose(st.actual_q, out["last"], atol=1e-2)
    assert abs(st.actual_q[0] - Q_HOME[0]) < 0.11
    assert client.call("c", "isProgramRunning") is True
    assert client.call("c", "moveJ", Q_HOME, 1.05, 1.4) is True


def test_rtde_io_digital_outputs(ctl, client):
    client.new("io")
    client.new("r")
    assert client.call("io", "setStandardDigitalOut", 3, True) is True
    deadline = time.monotonic() + 10
    while not client.call("r", "getDigitalOutState", 3) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert client.call("r", "getDigitalOutState", 3) is True
    assert client.call("io", "setStandardDigitalOut", 3, False) is True
    deadline = time.monotonic() + 10
    while client.call("r", "getDigitalOutState", 3) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert client.call("r", "getDigitalOutState", 3) is False


def _driver(ctl):
    pytest.importorskip("voa_drivers.ur")  # a test-only use: no test_depend (colcon cycle)
    from voa_drivers.ur import MotionTimeouts, SafetyLimits, URController

    return URController(
        "127.0.0.1",
        rtde_port=ctl.rtde_port,
        script_port=ctl.script_port,
        dashboard_port=None,
        limits=SafetyLimits(),
        timeouts=MotionTimeouts(start=5.0),
        allow_replace_running=True,
        clock_drift=1.0,  # the simulated clock falls behind on a loaded machine (sim.yaml)
    )


def test_protective_stop_during_movel_seen_by_ur_rtde_and_our_driver(ctl, client):
    pytest.importorskip("voa_drivers.ur")
    _connect(client)
    assert client.call("c", "moveJ", Q_HOME, 1.05, 1.4) is True
    pose0 = np.array(client.call("r", "getActualTCPPose"))
    target = pose0 + np.array([0.0, 0.0, -0.1, 0, 0, 0])
    ctl.when_motion_reaches(0.4, lambda: ctl.trigger_protective_stop("test: during moveL"))
    with _driver(ctl) as ur:
        assert client.call("c", "moveL", target, 0.1, 0.5, True) is True
        ctl.wait_until(
            lambda s: s.safety_mode == SafetyMode.PROTECTIVE_STOP, TIMEOUT, "the protective stop"
        )
        deadline = time.monotonic() + 10
        while not client.call("r", "isProtectiveStopped") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert client.call("r", "isProtectiveStopped") is True
        assert client.call("r", "getSafetyMode") == 3
        st = ur.state()
        assert st.protective_stopped
        z = ctl.state().actual_tcp_pose[2]
        assert target[2] + 0.01 < z < pose0[2] - 0.01  # stopped part-way
        assert ctl.program_state()[0] == RuntimeState.PAUSED


def test_final_positions_equal_our_driver(ctl, client):
    pytest.importorskip("voa_drivers.ur")
    from voa_drivers.ur import SafetyLimits

    limits = SafetyLimits()
    tcp_pose = np.asarray(limits.tcp_offset, dtype=np.float64)
    tcp_m = kin.pose_vector_to_matrix(tcp_pose)
    _connect(client)
    assert client.call("c", "moveJ", Q_HOME, 1.05, 1.4) is True
    assert client.call("c", "setTcp", tcp_pose) is True
    q_j = Q_HOME + np.array([0.2, -0.1, 0.15, -0.1, 0.1, 0.2])
    assert client.call("c", "moveJ", q_j, 0.5, 1.0) is True
    q_rtde_j = ctl.state().actual_q.copy()
    pose = ctl.state().actual_tcp_pose.copy()
    target = pose + np.array([0.03, 0.02, -0.05, 0, 0, 0])
    assert client.call("c", "moveL", target, 0.1, 0.5) is True
    q_rtde_l = ctl.state().actual_q.copy()
    client.call("c", "stopScript")
    ctl.wait_until(lambda s: s.runtime_state == RuntimeState.STOPPED, TIMEOUT, "the script end")
    with _driver(ctl) as ur:
        ur.movej(Q_HOME, speed=1.0, acc=1.4)
        ur.movej(q_j, speed=0.5, acc=1.0)
        q_drv_j = ctl.state().actual_q.copy()
        ur.movel(target, speed=0.1, acc=0.5)
        q_drv_l = ctl.state().actual_q.copy()
    np.testing.assert_allclose(q_rtde_j, q_drv_j, atol=1e-4)
    np.testing.assert_allclose(q_rtde_l, q_drv_l, atol=1e-4)
    np.testing.assert_allclose(
        kin.matrix_to_pose_vector(kin.forward_kinematics(q_rtde_l) @ tcp_m)[:3],
        target[:3],
        atol=1e-4,
    )


def test_move_path_runs_the_injected_moves(ctl, client):
    _connect(client)
    assert client.call("c", "moveJ", Q_HOME, 1.05, 1.4) is True
    n_programs = len(ctl.programs_received)
    pose = np.array(client.call("r", "getActualTCPPose"))
    via = pose + np.array([0.03, 0.0, -0.05, 0, 0, 0])
    entries = [["L", list(via) + [0.1, 0.5, 0.0]], ["J", list(Q_A) + [0.5, 1.0, 0.0]]]
    assert client.request({"op": "path", "entries": entries}) is True
    assert len(ctl.programs_received) == n_programs + 1  # re-uploaded with the path
    assert "movel(p[" in ctl.programs_received[-1].split("# inject move path")[1][:400]
    np.testing.assert_allclose(ctl.state().actual_q, Q_A, atol=1e-9)
    texts = [e.text for e in ctl.log_messages()]
    assert "move_path done" in texts


def test_kinematics_tcp_and_status_queries(ctl, client):
    _connect(client)
    assert client.call("c", "setTcp", [0.0] * 6) is True  # the TCP outlives programs
    assert client.call("c", "moveJ", Q_A, 1.05, 1.4) is True
    fk = np.asarray(client.call("c", "getForwardKinematics"))
    np.testing.assert_allclose(
        fk, kin.matrix_to_pose_vector(kin.forward_kinematics(Q_A)), atol=1e-9
    )
    q_ik = np.asarray(client.call("c", "getInverseKinematics", fk, Q_A))
    np.testing.assert_allclose(q_ik, Q_A, atol=1e-4)
    assert client.call("c", "getInverseKinematicsHasSolution", fk) is True
    off = [0.0, 0.0, 0.1, 0.0, 0.0, 0.0]
    pt = np.asarray(client.call("c", "poseTrans", fk, off))
    expect = kin.forward_kinematics(Q_A) @ kin.pose_vector_to_matrix(off)
    np.testing.assert_allclose(kin.pose_vector_to_matrix(pt), expect, atol=1e-9)
    assert client.call("c", "setTcp", [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]) is True
    np.testing.assert_allclose(client.call("c", "getTCPOffset"), [0, 0, 0.15, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(
        ctl.state().actual_tcp_pose[:3], pt[:3] + expect[:3, 2] * 0.05, atol=1e-9
    )
    assert client.call("c", "setTcp", [0.0] * 6) is True
    assert client.call("c", "isSteady") is True
    assert client.call("c", "isJointsWithinSafetyLimits", Q_A) is True
    assert client.call("c", "setPayload", 0.5, [0.0, 0.0, 0.05]) is True
    assert client.call("c", "moveJ_IK", fk, 1.05, 1.4) is True
    np.testing.assert_allclose(ctl.state().actual_q, Q_A, atol=1e-4)
    assert client.call("c", "setWatchdog", 1.0) is True  # logged, not enforced
    assert client.call("c", "triggerProtectiveStop") is True
    ctl.wait_until(
        lambda s: s.safety_mode == SafetyMode.PROTECTIVE_STOP, TIMEOUT, "the protective stop"
    )
    assert "protective_stop() called by the program" in ctl.protective_stop_reason


def test_an_unmodelled_ur_rtde_function_stops_the_program_with_a_runtime_error(ctl, client):
    _connect(client)
    # forceMode is a real URScript function the twin does not model: runtime error, not a no-op
    client.call("c", "forceMode", [0.0] * 6, [0, 0, 1, 0, 0, 0], [0, 0, 5, 0, 0, 0], 2, [2] * 6)
    ctl.wait_until(lambda s: s.runtime_state == RuntimeState.STOPPED, TIMEOUT, "the stop")
    (err,) = [e.text for e in ctl.log_messages() if "Runtime exception" in e.text][-1:]
    assert "force_mode() is not supported by the simulated controller" in err
    assert ctl.program_state()[0] == RuntimeState.STOPPED
