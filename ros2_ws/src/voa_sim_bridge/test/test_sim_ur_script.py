"""URScript subset semantics of the simulated controller, through its script socket."""

from __future__ import annotations

import socket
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
from voa_sim_bridge.twofg7_server import SimulatedTwoFG7
from voa_sim_bridge.ur_controller import (
    KinematicArmBackend,
    KinematicGripperBackend,
    RuntimeState,
    SimulatedURController,
    URScriptCompileError,
    compile_program,
)
from voa_sim_bridge.ur_controller.script_server import ScriptFramer

pytestmark = pytest.mark.timeout(60)

TIMEOUT_MOTION = 10.0
Q_HOME = np.array(UR5E_HOME_Q)
Q_GOAL = np.array([0.4, -1.2, 1.3, -1.7, -1.5708, 0.3])


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.9f}" for x in v) + "]"


@pytest.fixture
def controller():
    ctl = SimulatedURController(
        KinematicArmBackend(Q_HOME), script_port=0, rtde_port=None, dashboard_port=None
    )
    ctl.start()
    yield ctl
    ctl.stop()
    alive = [t.name for t in threading.enumerate() if t.name.startswith(("ur-", "twofg7-"))]
    assert not alive, f"threads left after stop(): {alive}"


def _send(ctl: SimulatedURController, text: str) -> None:
    with socket.create_connection(("127.0.0.1", ctl.script_port), timeout=5.0) as s:
        s.sendall(text.encode())


def _wait_log(ctl: SimulatedURController, needle: str, timeout: float = 5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for e in ctl.log_messages():
            if needle in e.text:
                return e
        time.sleep(0.01)
    raise TimeoutError(f"no log line containing {needle!r}: {ctl.log_messages()}")


def _wait_started(ctl: SimulatedURController) -> None:
    ctl.wait_until(
        lambda s: s.runtime_state == RuntimeState.PLAYING, TIMEOUT_MOTION, "the program to start"
    )


# --- compiler --------------------------------------------------------------------------------


def test_compile_accepts_driver_subset():
    prog = compile_program(
        "def grasp():\n"
        "  # comment\n"
        '  global g = rpc_factory("xmlrpc", "http://127.0.0.1:41414")\n'
        "  movej([0, -1.57, 1.57, -1.57, -1.57, 0], a=1.4, v=1.05)\n"
        "  movel(p[0.4, -0.1, 0.3, 0, 3.1416, 0], a=0.5, v=0.1, t=0, r=0)\n"
        "  local w = g.twofg_get_external_width(0)\n"
        "  g.twofg_grip_external(0, 40.0, 40, 50)\n"
        "  sleep(0.5)\n"
        '  textmsg("width ", w)\n'
        "end\n"
    )
    assert prog.name == "grasp" and prog.kind == "def" and len(prog.statements) == 7


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        ('  popup("hello")', "popup"),
        ("  set_digital_out(0, True)", "set_digital_out"),
        ("  if x > 1:", "if"),
        ("  movej(q_undefined)", "not defined"),
        ("  movej([0,0,0,0,0,0], speed=1)", "no parameter"),
        ("  g.twofg_stop(0)", "rpc_factory handle"),
        ("  movej(p[1, 2, 3])", "6 values"),
        ("  x = = 3", "syntax"),
    ],
)
def test_compile_rejects_outside_subset(body, reason):
    with pytest.raises(URScriptCompileError) as err:
        compile_program(f'def prog():\n  textmsg("a")\n{body}\nend\n')
    assert reason in str(err.value)
    assert err.value.line == 3
    assert str(err.value).startswith("Compile error:")


def test_compile_rejects_malformed_programs():
    with pytest.raises(URScriptCompileError):
        compile_program("movej([0,0,0,0,0,0])\n")
    with pytest.raises(URScriptCompileError):
        compile_program("def prog():\n  sleep(1)\n")  # no end
    with pytest.raises(URScriptCompileError, match="secondary"):
        compile_program("sec s():\n  movej([0,0,0,0,0,0])\nend\n")


def test_framer_splits_programs_and_handles_partial_chunks():
    f = ScriptFramer()
    text = 'def a():\n  sleep(1)\nend\ndef b():\n  textmsg("x")\nend\n'
    out = []
    for i in range(0, len(text), 5):  # arbitrary chunking
        out += f.feed(text[i : i + 5])
    assert [p.splitlines()[0] for p in out] == ["def a():", "def b():"]
    assert not f.partial
    assert f.feed("  end_not_column_1\n") != []  # a stray top-level line is its own program


# --- execution -----------------------------------------------------------------------------


def test_movej_reaches_target(controller):
    _send(controller, f"def go():\n  movej({_fmt(Q_GOAL)}, a=8.0, v=3.0)\nend\n")
    _wait_started(controller)
    controller.wait_program_finished(TIMEOUT_MOTION)
    state = controller.state()
    np.testing.assert_allclose(state.actual_q, Q_GOAL, atol=1e-9)
    np.testing.assert_allclose(state.actual_qd, 0.0, atol=1e-12)
    assert state.runtime_state == RuntimeState.STOPPED


def test_movej_pose_target_uses_ik(controller):
    pose = kin.matrix_to_pose_vector(kin.forward_kinematics(Q_GOAL))
    _send(controller, f"def go():\n  movej(p{_fmt(pose)}, a=8.0, v=3.0)\nend\n")
    _wait_started(controller)
    controller.wait_program_finished(TIMEOUT_MOTION)
    np.testing.assert_allclose(controller.state().actual_tcp_pose[:3], pose[:3], atol=1e-5)


def test_movel_reaches_cartesian_pose_on_a_line(controller):
    start = kin.forward_kinematics(Q_HOME)
    goal = start.copy()
    goal[:3, 3] += [0.08, -0.05, -0.10]
    pose = kin.matrix_to_pose_vector(goal)
    q_expected = kin.inverse_kinematics(goal, Q_HOME)
    samples = []
    stop = threading.Event()

    def record():
        while not stop.is_set():
            samples.append(controller.state().actual_tcp_pose[:3].copy())
            time.sleep(0.01)

    rec = threading.Thread(target=record)
    rec.start()
    try:
        _send(controller, f"def line():\n  movel(p{_fmt(pose)}, a=2.0, v=0.5)\nend\n")
        _wait_started(controller)
        controller.wait_program_finished(TIMEOUT_MOTION)
    finally:
        stop.set()
        rec.join()
    state = controller.state()
    np.testing.assert_allclose(state.actual_tcp_pose[:3], goal[:3, 3], atol=1e-5)
    np.testing.assert_allclose(state.actual_q, q_expected, atol=1e-4)
    # every recorded point lies on the segment start -> goal
    p0, d = start[:3, 3], goal[:3, 3] - start[:3, 3]
    pts = np.array(samples)
    s = np.clip((pts - p0) @ d / (d @ d), 0, 1)
    dist = np.linalg.norm(pts - (p0 + s[:, None] * d), axis=1)
    assert dist.max() < 1e-4


def test_new_program_preempts_running_one(controller):
    far = Q_HOME + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    _send(
        controller,
        f'def slow():\n  movej({_fmt(far)}, a=0.5, v=0.2)\n  textmsg("slow done")\nend\n',
    )
    _wait_started(controller)
    deadline = time.monotonic() + TIMEOUT_MOTION
    while controller.state().actual_q[0] <= 1e-3:  # wait until it is moving
        assert time.monotonic() < deadline, "the slow program never moved the arm"
        time.sleep(0.01)
    assert controller.program_running()
    _send(
        controller,
        f'def fast():\n  movej({_fmt(Q_GOAL)}, a=8.0, v=3.0)\n  textmsg("fast done")\nend\n',
    )
    _wait_log(controller, "fast done", TIMEOUT_MOTION)
    controller.wait_program_finished(TIMEOUT_MOTION)
    np.testing.assert_allclose(controller.state().actual_q, Q_GOAL, atol=1e-9)
    assert not any("slow done" in e.text for e in controller.log_messages())


def test_several_programs_on_one_connection_run_in_order_of_replacement(controller):
    text = (
        'def first():\n  textmsg("first")\nend\n'
        f'def second():\n  movej({_fmt(Q_GOAL)}, a=8.0, v=3.0)\n  textmsg("second")\nend\n'
    )
    _send(controller, text)
    _wait_log(controller, "second", TIMEOUT_MOTION)
    np.testing.assert_allclose(controller.state().actual_q, Q_GOAL, atol=1e-9)


def test_unknown_function_rejected_nothing_moves(controller):
    # An unknown name is a compile error (nothing runs); a real built-in the twin does not
    # model (popup) is a runtime error instead: test_sim_urscript_vm.py.
    _send(controller, f'def bad():\n  movej({_fmt(Q_GOAL)})\n  no_such_function("hi")\nend\n')
    entry = _wait_log(controller, "Compile error")
    assert entry.level == "ERROR" and "no_such_function" in entry.text and "line 3" in entry.text
    time.sleep(0.2)
    state = controller.state()
    np.testing.assert_allclose(state.actual_q, Q_HOME, atol=0)
    assert state.runtime_state == RuntimeState.STOPPED


def test_sleep_and_textmsg(controller):
    t0 = controller.state().timestamp
    _send(controller, 'def s():\n  textmsg("a", 1)\n  sleep(0.3)\n  textmsg("b")\nend\n')
    _wait_log(controller, "b")
    times = {e.text: e.timestamp for e in controller.log_messages() if e.text in ("a1", "b")}
    assert times["b"] - times["a1"] >= 0.3 - 1e-9
    assert times["a1"] >= t0


def test_rpc_factory_calls_the_gripper(controller):
    gripper = KinematicGripperBackend(object_width=0.025)
    with SimulatedTwoFG7(gripper, port=0) as fg:
        _send(
            controller,
            "def grip():\n"
            f'  g = rpc_factory("xmlrpc", "{fg.url}")\n'
            "  g.twofg_grip_external(0, 5.0, 40, 100)\n"
            "  sleep(0.3)\n"
            "  w = g.twofg_get_external_width(0)\n"
            '  textmsg("width=", w)\n'
            "end\n",
        )
        entry = _wait_log(controller, "width=")
        assert entry.text == "width=25.0"
        assert gripper.grip_detected()
        assert ("twofg_grip_external", (0, 5.0, 40, 100)) in list(fg.calls)


def test_rpc_fault_is_a_runtime_exception(controller):
    with SimulatedTwoFG7(port=0) as fg:
        _send(
            controller,
            "def grip():\n"
            f'  g = rpc_factory("xmlrpc", "{fg.url}")\n'
            "  g.twofg_grip_external(0, 5.0, 500, 100)\n"
            '  textmsg("not reached")\n'
            "end\n",
        )
        entry = _wait_log(controller, "Runtime exception")
        assert "force" in entry.text
        assert not any("not reached" in e.text for e in controller.log_messages())


def test_rpc_to_non_loopback_host_refused(controller):
    _send(controller, 'def g():\n  g = rpc_factory("xmlrpc", "http://192.168.1.1:41414")\nend\n')
    entry = _wait_log(controller, "Runtime exception")
    assert "not reachable" in entry.text


def test_pause_and_play_resume_motion(controller):
    _send(controller, f"def go():\n  movej({_fmt(Q_GOAL)}, a=1.0, v=0.5)\nend\n")
    _wait_started(controller)
    time.sleep(0.2)
    assert controller.pause()
    q_paused = controller.state().actual_q
    time.sleep(0.2)
    state = controller.state()
    assert state.runtime_state == RuntimeState.PAUSED
    np.testing.assert_allclose(state.actual_q, q_paused, atol=0)
    assert controller.play()
    controller.wait_program_finished(TIMEOUT_MOTION)
    np.testing.assert_allclose(controller.state().actual_q, Q_GOAL, atol=1e-9)


def test_unterminated_program_discarded_on_close(controller):
    _send(controller, f"def partial():\n  movej({_fmt(Q_GOAL)})\n")
    _wait_log(controller, "discarded")
    np.testing.assert_allclose(controller.state().actual_q, Q_HOME, atol=0)


def test_final_end_without_newline_runs_on_close(controller):
    _send(controller, 'def tail():\n  textmsg("tail ran")\nend')
    _wait_log(controller, "tail ran")


def test_movel_out_of_reach_is_runtime_exception(controller):
    text = 'def far():\n  movel(p[3.0, 0.0, 0.3, 0, 3.1416, 0])\n  textmsg("no")\nend\n'
    _send(controller, text)
    entry = _wait_log(controller, "Runtime exception")
    assert "inverse kinematics" in entry.text
    controller.wait_program_finished(TIMEOUT_MOTION)
    np.testing.assert_allclose(controller.state().actual_q, Q_HOME, atol=0)
    assert not any(e.text == "no" for e in controller.log_messages())


def test_sec_program_runs_beside_main_program(controller):
    far = Q_HOME + np.array([0.8, 0, 0, 0, 0, 0])
    _send(controller, f"def main_prog():\n  movej({_fmt(far)}, a=2.0, v=1.0)\nend\n")
    _wait_started(controller)
    _send(controller, 'sec side():\n  textmsg("side ran")\nend\n')
    _wait_log(controller, "side ran")
    assert controller.state().program_name == "main_prog"  # not replaced
    controller.wait_program_finished(TIMEOUT_MOTION)
    np.testing.assert_allclose(controller.state().actual_q, far, atol=1e-9)


def test_set_tcp_changes_the_tool_point_of_movel() -> None:
    """set_tcp (what the actor's driver sends first) moves the controlled point off tool0."""
    q0 = np.array(UR5E_HOME_Q)
    with SimulatedURController(
        KinematicArmBackend(q0),
        script_port=None,
        rtde_port=None,
        dashboard_port=None,
        realtime_factor=20.0,
    ) as ctl:
        tcp_goal = kin.forward_kinematics(q0) @ kin.pose_vector_to_matrix([0, 0, 0.2, 0, 0, 0])
        tcp_goal[2, 3] -= 0.05
        goal = kin.matrix_to_pose_vector(tcp_goal)
        ctl.submit_script(
            "def with_tcp():\n  set_tcp(p[0.0, 0.0, 0.2, 0.0, 0.0, 0.0])\n"
            f"  movel(p[{', '.join(f'{v:.9f}' for v in goal)}], a=1.0, v=0.2)\nend\n"
        )
        ctl.wait_program_finished(20.0)
        reached = kin.forward_kinematics(ctl.state().actual_q) @ kin.pose_vector_to_matrix(
            [0, 0, 0.2, 0, 0, 0]
        )
        assert np.allclose(reached[:3, 3], tcp_goal[:3, 3], atol=1e-4)
        assert np.allclose(ctl.state().actual_tcp_pose[:3], tcp_goal[:3, 3], atol=1e-4)
        ctl.submit_script("def bad_tcp():\n  set_tcp([1, 2])\nend\n")
        ctl.wait_program_finished(5.0)
        assert any("set_tcp" in e.text for e in ctl.log_messages())
