"""The full URScript interpreter (urscript_vm) against hand-worked traces.

A fake host counts frames (one per 2 ms control cycle) and moves a kinematic arm exactly along
the trajectories it is given, so every trace below is fixed: ``(frame, thread, event)``.
Scheduling rule under test: in each frame every runnable thread runs, in creation order, until
it uses physical time (``sync``, ``sleep``, a motion step) or blocks in ``join``; a thread that
is started runs in the same frame after those before it; a thread inside ``enter_critical`` is
the only one that runs until it leaves.
"""

from __future__ import annotations

import math
import socket
import struct
import sys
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
    SimulatedURController,
    URScriptCompileError,
    URScriptRuntimeError,
)
from voa_sim_bridge.ur_controller.urscript_interpreter import ProgramToken
from voa_sim_bridge.ur_controller.urscript_vm import compile_vm_program

pytestmark = pytest.mark.timeout(60)
DT = 0.002
Q0 = np.array(UR5E_HOME_Q)


class FakeHost:
    """Frames advance only when the program asks (``run_frames``); motion is exact."""

    dt = DT

    def __init__(self, q0=Q0) -> None:
        self.q = np.array(q0, dtype=np.float64)
        self.qd = np.zeros(6)
        self.traj = None
        self.t = 0.0
        self.frame = 0
        self.registers: dict = {}
        self.logs: list[str] = []
        self.holds: list[int] = []
        self.tcp = np.eye(4)
        self.interrupts = 0

    # the clock: one control step after each frame
    def advance(self) -> None:
        self.frame += 1
        if self.traj is not None:
            self.t += DT
            q, qd = self.traj.evaluate(self.t)
            self.q, self.qd = q, qd
            if self.t >= self.traj.duration - 1e-12:
                self.traj = None
                self.qd = np.zeros(6)

    def vm_wait_frame(self, after, token):  # not used by run_frames
        raise AssertionError("run_frames drives the frames")

    def vm_interrupts(self) -> int:
        return self.interrupts

    def vm_follow(self, traj) -> None:
        self.traj, self.t = traj, 0.0

    def vm_moving(self) -> bool:
        return self.traj is not None

    def vm_hold(self) -> None:
        self.traj = None
        self.qd = np.zeros(6)
        self.holds.append(self.frame)

    def vm_state(self) -> dict:
        return {
            "q": self.q.copy(),
            "qd": self.qd.copy(),
            "q_ref": self.q.copy(),
            "qd_ref": self.qd.copy(),
            "tcp": self.tcp.copy(),
            "time": self.frame * DT,
        }

    def vm_read_register(self, name, default):
        return self.registers.get(name, default)

    def write_register(self, name, value) -> None:
        self.registers[name] = value

    def update_registers(self, mutate) -> None:
        mutate(self.registers)

    def set_arm_tcp(self, tcp) -> None:
        self.tcp = np.array(tcp)

    def log(self, level, text, source="Controller") -> None:
        self.logs.append(text)

    def vm_protective_stop(self, reason) -> None:
        self.logs.append(f"PSTOP {reason}")

    def rpc_proxy(self, url):
        raise URScriptRuntimeError("no rpc here")


def _run(text: str, frames: int = 1000, host: FakeHost | None = None):
    prog = compile_vm_program(text)
    prog.trace = []
    host = host or FakeHost()
    done = prog.run_frames(host, ProgramToken(), frames)
    return prog, host, done


def _msgs(prog):
    return [(f, th, ev[8:]) for f, th, ev in prog.trace if ev.startswith("textmsg ")]


# --- language ------------------------------------------------------------------------------


def test_functions_scope_if_elif_else_while_lists_poses():
    prog, host, done = _run(
        """def prog():
  global g = 1
  def inc(x, k=2):
    g = g + x
    y = 5
    return g * k
  end
  r = inc(3)
  textmsg("r=", r)
  textmsg("g=", g)
  textmsg("named=", inc(1, k=10))
  i = 0
  while i < 5:
    i = i + 1
    if i == 1:
      textmsg("one")
    elif i == 2:
      textmsg("two")
    elif i == 4:
      break
    else:
      continue
    end
  end
  textmsg("i=", i)
  l = [1, 2, 3]
  l[1] = 7
  m = l
  m[0] = 9
  textmsg(l)
  pz = p[0.1, 0, 0, 0, 0, 0] + p[0, 0.2, 0, 0, 0, 0]
  pz[2] = 0.5
  textmsg(pz)
  textmsg(True and not False, 7 % 3)
  textmsg(-l[1] * 2 + 1)
  textmsg(1 < 2 or x_undefined)
end
"""
    )
    assert done
    assert _msgs(prog) == [
        (0, "main", "r=8"),
        (0, "main", "g=4"),
        (0, "main", "named=50"),
        (0, "main", "one"),
        (0, "main", "two"),
        (0, "main", "i=4"),
        (0, "main", "[1, 7, 3]"),
        (0, "main", "p[0.1, 0.2, 0.5, 0, 0, 0]"),
        (0, "main", "True1"),
        (0, "main", "-13"),
        (0, "main", "True"),
    ]
    assert prog.globals["g"] == 5 and "y" not in prog.globals


def test_newlines_are_white_space_as_in_ur_rtde_header():
    # ur_rtde's header reads "global a = # comment" with the value on the next line
    prog, _, done = _run(
        "def prog():\n    global a = # float register offset\n0    global b = # int\n24"
        "    textmsg(a + b)\nend\n"
    )
    assert done and _msgs(prog) == [(0, "main", "24")]


def test_local_of_a_function_is_not_visible_outside():
    with pytest.raises(URScriptRuntimeError, match="'y' is not initialized"):
        _run("def prog():\n  def f():\n    y = 1\n  end\n  f()\n  textmsg(y)\nend\n")


def test_threads_interleave_one_frame_per_sync_and_join_waits():
    prog, _, done = _run(
        """def prog():
  thread t1():
    textmsg("t1 a")
    sync()
    textmsg("t1 b")
    sync()
    textmsg("t1 c")
  end
  h = run t1()
  textmsg("main a")
  sync()
  textmsg("main b")
  join h
  textmsg("main c")
end
"""
    )
    assert done
    assert prog.trace == [
        (0, "main", "run t1"),
        (0, "main", "textmsg main a"),
        (0, "t1", "textmsg t1 a"),
        (1, "main", "textmsg main b"),
        (1, "t1", "textmsg t1 b"),
        (2, "t1", "textmsg t1 c"),
        (3, "main", "textmsg main c"),
    ]


def test_sleep_counts_frames():
    prog, _, done = _run('def prog():\n  textmsg("a")\n  sleep(0.01)\n  textmsg("b")\nend\n')
    assert done and _msgs(prog) == [(0, "main", "a"), (5, "main", "b")]


def test_critical_section_keeps_other_threads_out():
    prog, _, done = _run(
        """def prog():
  thread t():
    enter_critical
    textmsg("t in")
    sync()
    textmsg("t still")
    exit_critical
    sync()
    textmsg("t out")
  end
  h = run t()
  sync()
  textmsg("m1")
  sync()
  textmsg("m2")
  join h
end
"""
    )
    assert done
    assert _msgs(prog) == [
        (0, "t", "t in"),
        (1, "t", "t still"),
        (2, "main", "m1"),
        (2, "t", "t out"),
        (3, "main", "m2"),
    ]


def test_kill_of_a_moving_thread_stops_the_arm():
    goal = Q0 + np.array([1.0, 0, 0, 0, 0, 0])
    goal_txt = ", ".join(f"{x:.6f}" for x in goal)
    prog, host, done = _run(
        f"""def prog():
  thread mover():
    movej([{goal_txt}], a=1.0, v=1.0)
    textmsg("never")
  end
  h = run mover()
  sleep(0.01)
  kill h
  textmsg("killed")
  kill h
  kill 0
end
"""
    )
    assert done
    assert prog.trace == [
        (0, "main", "run mover"),
        (0, "mover", "movej start"),
        (5, "main", "kill mover"),
        (5, "main", "textmsg killed"),
    ]
    assert host.holds == [5] and host.traj is None
    # 5 control steps of a 1 rad/s^2 ramp: 0.5 * a * t^2 on the base joint
    assert host.q[0] - Q0[0] == pytest.approx(0.5 * 1.0 * (5 * DT) ** 2, rel=0.05)


def test_movej_blocks_until_the_target_then_the_program_ends():
    goal = Q0 + np.array([0.1, -0.05, 0, 0, 0, 0.2])
    goal_txt = ", ".join(f"{x:.6f}" for x in goal)
    prog, host, done = _run(f'def prog():\n  movej([{goal_txt}], a=2, v=1)\n  textmsg("at")\nend\n')
    assert done
    np.testing.assert_allclose(host.q, np.round(goal, 6), atol=1e-12)
    (f_at,) = [f for f, _, m in _msgs(prog) if m == "at"]
    # the trapezoid of the leading joint (0.2 rad at a=2, v=1): 2 * sqrt(0.2 / 2) = 0.632 s
    assert f_at == pytest.approx(2 * math.sqrt(0.2 / 2) / DT, abs=3)


def test_speedj_ramps_with_the_acceleration_and_stopj_decelerates():
    prog, host, done = _run(
        """def prog():
  speedj([0.2, 0, 0, 0, 0, 0], 1.0, 0.1)
  textmsg(get_target_joint_speeds()[0])
  stopj(2.0)
  textmsg("stopped")
end
"""
    )
    assert done
    msgs = _msgs(prog)
    assert msgs[0][0] == 50  # t = 0.1 s
    # the speed ramps by a * dt per frame from frame 1; the reported target speed is the one
    # the arm executed in the last control step: 49 steps of 0.002 rad/s
    assert float(msgs[0][2]) == pytest.approx(49 * 1.0 * DT, abs=1e-9)
    assert msgs[1][2] == "stopped"
    assert host.qd[0] == 0.0 and host.traj is None


def test_pose_builtins_match_the_kinematics():
    host = FakeHost()
    prog, host, done = _run(
        """def prog():
  a = p[0.3, -0.2, 0.4, 0.1, 2.9, -0.3]
  b = p[0.01, 0.02, 0.15, 0.2, -0.1, 0.05]
  global t = pose_trans(a, b)
  global i = pose_inv(a)
  global m = interpolate_pose(a, b, 0.25)
  global q = get_inverse_kin(get_forward_kin([0.1, -1.4, 1.3, -1.5, -1.6, 0.3]))
  global d = norm([3, 4])
end
""",
        host=host,
    )
    assert done
    a = kin.pose_vector_to_matrix([0.3, -0.2, 0.4, 0.1, 2.9, -0.3])
    b = kin.pose_vector_to_matrix([0.01, 0.02, 0.15, 0.2, -0.1, 0.05])
    g = prog.globals
    np.testing.assert_allclose(kin.pose_vector_to_matrix(g["t"].v), a @ b, atol=1e-12)
    np.testing.assert_allclose(kin.pose_vector_to_matrix(g["i"].v), np.linalg.inv(a), atol=1e-12)
    np.testing.assert_allclose(g["m"].v[:3], 0.75 * a[:3, 3] + 0.25 * b[:3, 3], atol=1e-12)
    np.testing.assert_allclose(
        kin.forward_kinematics(g["q"]),
        kin.forward_kinematics([0.1, -1.4, 1.3, -1.5, -1.6, 0.3]),
        atol=1e-4,
    )
    assert g["d"] == 5.0


def test_registers_read_and_write():
    host = FakeHost()
    host.registers["input_int_register_3"] = 41
    host.registers["input_double_register_7"] = 0.5
    _, host, done = _run(
        """def prog():
  write_output_integer_register(0, read_input_integer_register(3) + 1)
  write_output_float_register(2, read_input_float_register(7) * 3)
  write_output_boolean_register(65, True)
end
""",
        host=host,
    )
    assert done
    assert host.registers["output_int_register_0"] == 42
    assert host.registers["output_double_register_2"] == 1.5
    assert host.registers["output_bit_register_65"] is True


# --- errors ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("def prog():\n  no_such(1)\nend\n", "name 'no_such' is not defined"),
        ("def prog():\n  if True:\n    textmsg(1)\nend\n", "missing"),
        ("def prog():\n  def f():\n  end\n  h = run f()\nend\n", "is not a thread"),
        ("def prog():\n  x = = 1\nend\n", "unexpected"),
        ("sec s():\n  movej([0, 0, 0, 0, 0, 0])\nend\n", "secondary"),
        ("def prog():\n  textmsg(p[1, 2, 3])\nend\n", "6 values"),
    ],
)
def test_compile_errors(text, reason):
    with pytest.raises(URScriptCompileError) as err:
        compile_vm_program(text)
    assert reason in str(err.value) and str(err.value).startswith("Compile error:")


def test_unsupported_builtin_stops_the_program():
    with pytest.raises(URScriptRuntimeError, match=r"popup\(\) is not supported"):
        _run('def prog():\n  textmsg("before")\n  popup("hi")\n  textmsg("after")\nend\n')


def test_infinite_loop_detected():
    with pytest.raises(URScriptRuntimeError, match="Infinite loop detected"):
        _run("def prog():\n  x = 0\n  while True:\n    x = x + 1\n  end\nend\n")


def _rtde_text_messages(port: int, seconds: float) -> list[bytes]:
    """A minimal RTDE v2 client: outputs 'timestamp' at 10 Hz; returns text messages seen."""
    out = []
    with socket.create_connection(("127.0.0.1", port), timeout=5.0) as s:

        def send(cmd, payload=b""):
            s.sendall(struct.pack(">HB", len(payload) + 3, cmd) + payload)

        def recv():
            head = b""
            while len(head) < 3:
                head += s.recv(3 - len(head))
            size, cmd = struct.unpack(">HB", head)
            body = b""
            while len(body) < size - 3:
                body += s.recv(size - 3 - len(body))
            return cmd, body

        send(86, struct.pack(">H", 2))
        recv()
        send(79, struct.pack(">d", 10.0) + b"timestamp")
        recv()
        send(83)
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            cmd, body = recv()
            if cmd == 77:
                out.append(body)
    return out


def test_unsupported_builtin_through_the_controller_is_logged_and_sent_on_rtde():
    ctl = SimulatedURController(
        KinematicArmBackend(Q0), script_port=0, rtde_port=0, dashboard_port=None
    )
    with ctl:
        import threading

        got: list[bytes] = []
        reader = threading.Thread(
            target=lambda: got.extend(_rtde_text_messages(ctl.rtde_port, 2.0))
        )
        reader.start()
        time.sleep(0.5)
        ctl.submit_script(
            'def prog():\n  textmsg("before")\n  popup("hi")\n  textmsg("after")\nend\n'
        )
        ctl.wait_program_finished(10.0)
        reader.join(10.0)
        texts = [e.text for e in ctl.log_messages()]
        assert "before" in texts and "after" not in texts
        (err,) = [t for t in texts if "Runtime exception" in t]
        assert "popup() is not supported" in err and "'prog'" in err
        assert ctl.state().runtime_state == RuntimeState.STOPPED
        assert any(b"popup() is not supported" in m for m in got)


def test_secondary_program_runs_without_a_main_program():
    ctl = SimulatedURController(
        KinematicArmBackend(Q0), script_port=None, rtde_port=None, dashboard_port=None
    )
    with ctl:
        ctl.submit_script(
            "sec s():\n  i = 0\n  while i < 3:\n    i = i + 1\n  end\n"
            "  write_output_integer_register(5, i)\nend\n"
        )
        deadline = time.monotonic() + 5.0
        while ctl.read_registers().get("output_int_register_5") != 3:
            assert time.monotonic() < deadline, ctl.log_messages()
            time.sleep(0.01)
        assert ctl.state().runtime_state == RuntimeState.STOPPED


def test_halt_in_a_thread_ends_the_program():
    prog, _, done = _run(
        """def prog():
  thread t():
    sync()
    halt
  end
  h = run t()
  while True:
    textmsg("main")
    sync()
  end
end
"""
    )
    assert done
    assert _msgs(prog) == [(0, "main", "main"), (1, "main", "main")]
