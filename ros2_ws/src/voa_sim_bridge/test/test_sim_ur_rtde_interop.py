"""Interop: the independent ``ur_rtde`` client reads the simulated controller over RTDE.

``rtde_receive.RTDEReceiveInterface`` takes no port argument (it always uses 30004), so the
controller binds 127.0.0.1:30004 here and the test is skipped when that port is taken. The
client runs in a subprocess: its constructor blocks in C++ while holding the GIL, which would
starve an in-process server.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

try:
    import voa_sim_bridge  # noqa: F401
except ImportError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

pytest.importorskip("rtde_receive")
pytestmark = pytest.mark.timeout(90)

RTDE_PORT = 30004
TIMEOUT_CLIENT = 45.0
Q_TEST = [0.25, -1.3, 1.1, -1.4, -1.55, 0.6]

Q_MOVED = [0.5, -1.2, 1.0, -1.3, -1.5, 0.9]

# Prints one JSON line per line read on stdin ("read"), exits on "quit".
CLIENT = r"""
import json, sys, time
import rtde_receive
r = rtde_receive.RTDEReceiveInterface("127.0.0.1", 125.0)
for line in sys.stdin:
    if line.strip() == "quit":
        break
    time.sleep(0.1)
    print(json.dumps({
        "q": list(r.getActualQ()),
        "tcp": list(r.getActualTCPPose()),
        "robot_mode": r.getRobotMode(),
        "safety_mode": r.getSafetyMode(),
        "runtime_state": r.getRuntimeState(),
        "timestamp": r.getTimestamp(),
        "connected": r.isConnected(),
    }), flush=True)
r.disconnect()
"""


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _ask(proc: subprocess.Popen) -> dict:
    proc.stdin.write("read\n")
    proc.stdin.flush()
    line = proc.stdout.readline()
    assert line, f"ur_rtde client died: {proc.stderr.read()[-2000:]}"
    return json.loads(line)


def test_ur_rtde_reads_actual_q():
    if not _port_free(RTDE_PORT):
        pytest.skip(f"127.0.0.1:{RTDE_PORT} is busy")
    arm = KinematicArmBackend(Q_TEST)
    ctl = SimulatedURController(arm, script_port=0, rtde_port=RTDE_PORT, dashboard_port=None)
    with ctl:
        proc = subprocess.Popen(
            [sys.executable, "-c", CLIENT],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            got = _ask(proc)
            state = ctl.state()
            np.testing.assert_allclose(got["q"], arm.joint_positions(), atol=1e-12)
            np.testing.assert_allclose(got["q"], Q_TEST, atol=1e-12)
            np.testing.assert_allclose(got["tcp"], state.actual_tcp_pose, atol=1e-9)
            assert (got["robot_mode"], got["safety_mode"], got["runtime_state"]) == (7, 1, 1)
            assert got["connected"] is True
            assert got["timestamp"] > 0.0
            assert ctl.rtde_server.output_setups[0][0] == 125.0  # the frequency ur_rtde asked
            # move the arm with a program; the client follows the live joint state
            q_txt = ", ".join(f"{x:.6f}" for x in Q_MOVED)
            with socket.create_connection(("127.0.0.1", ctl.script_port), timeout=5.0) as s:
                s.sendall(f"def move():\n  movej([{q_txt}], a=8.0, v=3.0)\nend\n".encode())
            ctl.wait_until(
                lambda st: np.allclose(st.actual_q, Q_MOVED, atol=1e-9),
                TIMEOUT_CLIENT,
                "the arm to reach Q_MOVED",
            )
            ctl.wait_program_finished(TIMEOUT_CLIENT)
            got2 = _ask(proc)
            np.testing.assert_allclose(got2["q"], arm.joint_positions(), atol=1e-12)
            np.testing.assert_allclose(got2["q"], Q_MOVED, atol=1e-9)
            assert got2["timestamp"] > got["timestamp"]
            proc.stdin.write("quit\n")
            proc.stdin.flush()
            assert proc.wait(TIMEOUT_CLIENT) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            for f in (proc.stdin, proc.stdout, proc.stderr):
                f.close()
    alive = [t.name for t in threading.enumerate() if t.name.startswith("ur-")]
    assert not alive, f"threads left after stop(): {alive}"
