"""URScript builder: only validated numbers, fixed identifiers and constants reach a program."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from voa_drivers.ur import urscript as us


def test_program_layout_def_and_end_in_column_one():
    prog = us.URScriptProgram("voa_grasp_1")
    prog.add(us.set_tcp([0, 0, 0.175, 0, 0, 0]))
    prog.add(us.movej(np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]), a=1.2, v=0.5))
    prog.add(us.movel([0.3, -0.2, 0.25, 0.0, 3.1416, 0.0], a=0.5, v=0.1))
    prog.extend(us.wait_while_rpc_true("twofg", "twofg_get_busy", 0, 0.05))
    prog.add(us.write_output_integer_register(24, 7), us.textmsg(us.ScriptMessage.MOTION_DONE))
    text = prog.build()
    lines = text.splitlines()
    assert lines[0] == "def voa_grasp_1():"
    assert lines[-1] == "end" and text.endswith("end\n")
    assert all(line.startswith("  ") for line in lines[1:-1])
    assert "  movej([0.0, -1.57080000, 1.57080000, -1.57080000, -1.57080000, 0.0], a=1.20000000, " \
           "v=0.50000000, t=0.0, r=0.0)" in lines  # fmt: skip
    assert "  while twofg.twofg_get_busy(0):" in lines
    assert "    sleep(0.05000000)" in lines
    assert "  write_output_integer_register(24, 7)" in lines
    assert '  textmsg("voa: motion done")' in lines


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), "1.0", True, None, 1e7])
def test_numbers_are_validated(bad):
    with pytest.raises((TypeError, ValueError)):
        us.format_number(bad)
    with pytest.raises((TypeError, ValueError)):
        us.movej([bad, 0, 0, 0, 0, 0], a=1, v=1)


def test_vectors_and_motion_parameters():
    with pytest.raises(ValueError, match="6 elements"):
        us.format_pose([1, 2, 3])
    with pytest.raises(TypeError, match="string"):
        us.format_joint_vector("0,0,0,0,0,0")
    with pytest.raises(ValueError, match="> 0"):
        us.movel([0] * 6, a=0.0, v=0.1)
    with pytest.raises(ValueError, match=">= 0"):
        us.movej([0] * 6, a=1, v=1, r=-0.01)
    assert us.format_number(np.float32(0.5)) == "0.50000000"
    assert us.format_number(-0.0) == "0.0"
    assert us.format_number(3) == "3.00000000"


@pytest.mark.parametrize(
    "name", ["", "Voa", "1abc", "voa-x", "voa x", "voa();textmsg", "a" * 32, "def", "end", "voa\n"]
)
def test_program_and_handle_names_from_fixed_regex(name):
    with pytest.raises(ValueError):
        us.URScriptProgram(name)
    with pytest.raises(ValueError):
        us.rpc_factory(name, "192.168.1.1", 41414)


def test_only_statements_can_be_added_and_blocks_balance():
    prog = us.URScriptProgram("voa_x")
    with pytest.raises(TypeError, match="Statement"):
        prog.add('popup("hi")')  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="empty body"):
        prog.build()
    prog.add(us.Statement("end", closes_block=True))
    with pytest.raises(ValueError, match="unbalanced"):
        prog.build()


def test_textmsg_only_accepts_the_whitelist():
    with pytest.raises(TypeError):
        us.textmsg("voa: motion done")  # type: ignore[arg-type]
    for msg in us.ScriptMessage:
        assert re.fullmatch(r"[a-z: ]+", msg.value)


def test_rpc_statements_take_ipv4_and_numbers_only():
    st_ = us.rpc_factory("twofg", "10.240.10.4", 41414)
    assert st_.text == 'twofg = rpc_factory("xmlrpc", "http://10.240.10.4:41414")'
    for host in ["compute-box.local", "10.0.0.1/x", '1.2.3.4"); popup("x', "::1", "256.1.1.1"]:
        with pytest.raises(ValueError, match="IPv4"):
            us.rpc_factory("twofg", host, 41414)
    with pytest.raises(ValueError):
        us.rpc_factory("twofg", "10.0.0.1", 70000)
    call = us.rpc_call(
        "twofg", "twofg_grip_external", [("int", 0), ("float", 40), ("int", 40), ("int", 50)]
    )
    assert call.text == "twofg.twofg_grip_external(0, 40.00000000, 40, 50)"
    with pytest.raises(TypeError):
        us.rpc_call("twofg", "twofg_grip_external", [("int", 1.5)])
    with pytest.raises(ValueError, match="kind"):
        us.rpc_call("twofg", "twofg_grip_external", [("str", "x")])
    with pytest.raises(ValueError):
        us.write_output_integer_register(48, 1)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(min_value=-1e5, max_value=1e5, allow_nan=False), min_size=6, max_size=6))
def test_formatted_pose_parses_back(values):
    text = us.format_pose(values)
    assert re.fullmatch(r"p\[-?\d+\.\d+(, -?\d+\.\d+){5}\]", text)
    parsed = [float(x) for x in text[2:-1].split(", ")]
    np.testing.assert_allclose(parsed, values, atol=1e-8)
