"""A mistyped key in a parameter file stops the node (issue #22): the actor started as the lab
launch starts it (lab.yaml, the object's file, the gripper's file) plus an operator's
``params_file:=`` with ``joint_sped: 0.2`` exits with code 1 and names ``joint_sped`` and
``joint_speed``; rclpy alone would have kept ``joint_speed`` at 0.5 rad/s without a word. The
check runs before the artifact loads, so no artifact is needed. Marked ``ros`` (a node process)."""

from __future__ import annotations

import subprocess

import pytest
import yaml

from voa_bringup.params import parameter_files, params_file_args
from voa_bringup.processes import python_node
from voa_ros_common.node_runner import EXIT_STARTUP_FAILED

pytestmark = pytest.mark.ros

#: s: interpreter, rclpy and the node module's imports on the shared 2-core machine.
TIMEOUT_REFUSAL = 60.0


def test_the_actor_refuses_to_start_on_a_mistyped_key_naming_the_declared_one(tmp_path) -> None:
    operator = tmp_path / "my_lab.yaml"  # docs/lab.md section 7's slow first grasp, mistyped
    operator.write_text(yaml.safe_dump({"/**/voa_actor": {"ros__parameters": {"joint_sped": 0.2}}}))
    files = parameter_files("lab", "mug", "lidar", gripper="onrobot_2fg7_inward") + [operator]
    argv = python_node("voa_actor.actor_node", *params_file_args(files))
    run = subprocess.run(argv, capture_output=True, text=True, timeout=TIMEOUT_REFUSAL)
    out = run.stdout + run.stderr
    assert run.returncode == EXIT_STARTUP_FAILED, out
    assert "unknown parameter 'joint_sped' (did you mean 'joint_speed'?)" in out
    assert "cannot start" in out
    assert "Traceback" not in out  # a refusal, not a crash
