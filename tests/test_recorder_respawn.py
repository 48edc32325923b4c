"""The lab's recorder respawn (#22) under the real ``launch`` and ``launch_ros``, as
``lab.launch.py`` builds it (a ``Node`` with the cell's namespace, absolute, inside a
``PushRosNamespace`` group): killed (SIGKILL), the recorder is started again into a new bag next
to the first, in the cell's namespace; at a Ctrl-C it is not. test_respawn_decisions_by_exit_code:
every decision (exit codes 0, 1, 2, 3, signals, a shutdown during the delay) through the
handlers (``launch`` only). Private netns (the recorders are nodes)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("launch", reason="launch is not installed (not on PyPI: docs/lab.md)")

from voa_bringup.lab_session import write_session
from voa_bringup.recorder_respawn import respawn_bag_path

pytestmark = pytest.mark.ros

TIMEOUT_UP = 30.0  # s: a recorder process up and its bag created, on a loaded machine
TIMEOUT_END = 30.0  # s: the launch ending on its own once no recorder is left
CELL = "cell_r"

_LAUNCH = """
import sys
from pathlib import Path
from launch import LaunchDescription, LaunchService
from launch.actions import GroupAction
from launch_ros.actions import Node, PushRosNamespace
from voa_bringup.recorder_respawn import RecorderRespawner

data_dir, first, cell = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]

def make(bag, generation):
    return Node(
        executable=sys.executable,
        arguments=["-m", "voa_recording.recorder_node"],
        exec_name=f"recorder{generation}",
        name="voa_recorder",
        namespace=f"/{cell}",  # absolute, as lab.launch.py's make_recorder
        parameters=[{
            "output": str(bag),
            "topics": ["voa/test/respawn"],
        }],
        output="screen",
    )

respawner = RecorderRespawner(first, make, delay=0.2, data_dir=data_dir)
service = LaunchService(noninteractive=True)
service.include_launch_description(
    LaunchDescription([GroupAction([PushRosNamespace(cell), *respawner.actions()])])
)
code = service.run()
print("EXITS", respawner.exits, flush=True)
sys.exit(code)
"""


def _wait(pred, timeout: float, what: str, proc: subprocess.Popen, log: Path) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if proc.poll() is not None and not pred():
            raise AssertionError(f"the launch ended ({proc.returncode}) before {what}:\n"
                                 + log.read_text(errors="replace")[-4000:])  # fmt: skip
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {what} after {timeout:.0f} s:\n"
                               + log.read_text(errors="replace")[-4000:])  # fmt: skip
        time.sleep(0.05)


def _pid(log: Path, generation: int) -> int | None:
    m = re.search(rf"\[recorder{generation}-\d+\]: process started with pid \[(\d+)\]",
                  log.read_text(errors="replace"))  # fmt: skip
    return None if m is None else int(m.group(1))


def _recording(log: Path, bag: Path) -> list[str] | None:
    """The topic patterns the recorder of ``bag`` logged it records (once subscribed)."""
    m = re.search(rf"recording \[([^\]]*)\] into {re.escape(str(bag))} ",
                  log.read_text(errors="replace"))  # fmt: skip
    return None if m is None else [t.strip(" '") for t in m.group(1).split(",")]


def test_respawn_bag_path_is_next_to_the_first_and_free(tmp_path: Path) -> None:
    first = tmp_path / "20260101_000000_mug_lidar"
    assert respawn_bag_path(first, 2) == tmp_path / "20260101_000000_mug_lidar_r2"
    (tmp_path / "20260101_000000_mug_lidar_r2").mkdir()
    (tmp_path / "20260101_000000_mug_lidar_r3").mkdir()
    assert respawn_bag_path(first, 2).name == "20260101_000000_mug_lidar_r4"
    with pytest.raises(ValueError):
        respawn_bag_path(first, 1)


def test_a_killed_recorder_records_again_in_its_namespace_and_not_after_ctrl_c(
    tmp_path: Path,
) -> None:
    pytest.importorskip("launch_ros", reason="launch_ros is not installed (docs/lab.md)")
    data = tmp_path / "data"
    first = data / "20260101_000000_mug_lidar"
    r2, r3 = first.with_name(first.name + "_r2"), first.with_name(first.name + "_r3")
    write_session(data, {"bag": str(first)})
    log = tmp_path / "launch.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-c", _LAUNCH, str(data), str(first), CELL],
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "ROS_LOG_DIR": str(tmp_path / "ros_log")},
        )
    try:
        # killed outright (no clean stop): a new recorder into <first>_r2
        _wait(lambda: _recording(log, first) and _pid(log, 1), TIMEOUT_UP,
              "the first recorder recording", proc, log)  # fmt: skip
        os.kill(_pid(log, 1), signal.SIGKILL)
        _wait(lambda: _recording(log, r2) and _pid(log, 2), TIMEOUT_UP,
              "the second recorder recording", proc, log)  # fmt: skip
        assert yaml.safe_load((data / "session.yaml").read_text())["bag"] == str(r2)
        # Ctrl-C in the operator's terminal: SIGINT to the whole process group
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(TIMEOUT_END)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = log.read_text(errors="replace")
    assert "EXITS [(1, -9), (2, 0)]" in text, text[-4000:]  # nothing started after the Ctrl-C
    assert text.count("recording again into a new bag") == 1, text[-4000:]
    # both ran in the cell's namespace (a respawned node starts outside the group)
    assert _recording(log, first) == _recording(log, r2) == [f"/{CELL}/voa/test/respawn"], text
    assert not r3.exists()
    assert sorted(p.name for p in data.iterdir() if p.is_dir()) == [first.name, r2.name]
    session = yaml.safe_load((data / "session.yaml").read_text())
    assert session["bags"] == [str(first), str(r2)] and session["recorder"] == "recording"
    from voa_core.bags import BagReader

    for bag in (first, r2):  # both readable, SIGKILL included
        assert not BagReader(bag).damage


def _exit(entities: list, code: int, context) -> list | None:
    """What the launch does when the process of ``entities`` (from ``_start``) exits."""
    from launch.events.process import ProcessExited

    register, action = entities
    event = ProcessExited(
        returncode=code, action=action, name="recorder", cmd=["recorder"], cwd=None, env=None,
        pid=1,
    )  # fmt: skip
    handler = register.event_handler
    assert handler.matches(event)
    context.register_event_handler(handler)  # as RegisterEventHandler's execute does
    return handler.handle(event, context)


def _respawned(out: list, context) -> list:
    """The entities the respawn timer starts (the OpaqueFunction run at its end)."""
    from launch.actions import TimerAction

    (timer,) = out
    assert isinstance(timer, TimerAction)
    (fn,) = timer.actions
    return fn.execute(context)


def test_respawn_decisions_by_exit_code(tmp_path: Path) -> None:
    """Any exit but a full disk (3) starts a new recorder into a new bag; none at a shutdown;
    none after MAX_STARTUP_FAILURES exits with code 1 in a row (a code 2 resets the count), nor
    after MAX_QUICK_EXITS recorders in a row that ended at once."""
    from launch import LaunchContext
    from launch.actions import ExecuteProcess

    from voa_bringup.recorder_respawn import (
        MAX_QUICK_EXITS,
        MAX_STARTUP_FAILURES,
        RecorderRespawner,
    )

    made: list[tuple[Path, int]] = []

    def make(bag: Path, generation: int) -> ExecuteProcess:
        made.append((bag, generation))
        return ExecuteProcess(cmd=["recorder", str(bag)], name=f"recorder{generation}")

    first = tmp_path / "bag"
    now = [0.0]

    def clock() -> float:  # every recorder lives a minute: no quick exits here
        now[0] += 30.0
        return now[0]

    r = RecorderRespawner(first, make, delay=0.0, clock=clock)
    ctx = LaunchContext()
    entities = r.actions()
    for code in (-9, 0, 2, 1, 2, *[1] * (MAX_STARTUP_FAILURES - 1)):
        entities = _respawned(_exit(entities, code, ctx), ctx)
    assert [g for _, g in made] == list(range(1, len(made) + 1))
    assert [b.name for b, _ in made] == ["bag"] + [f"bag_r{g}" for g in range(2, len(made) + 1)]
    assert _exit(entities, 1, ctx) is None  # MAX_STARTUP_FAILURES exits with code 1 in a row
    quick = RecorderRespawner(tmp_path / "quick", make, delay=0.0, clock=lambda: 0.0)
    entities = quick.actions()
    codes = [2, -9, 0, 2]  # any exit but 3, each at once after its start
    assert len(codes) == MAX_QUICK_EXITS - 1
    for code in codes:
        entities = _respawned(_exit(entities, code, ctx), ctx)
    assert _exit(entities, 2, ctx) is None  # MAX_QUICK_EXITS in a row, each at once
    assert len(quick.bags) == MAX_QUICK_EXITS
    full = RecorderRespawner(tmp_path / "full", make, delay=0.0)
    assert _exit(full.actions(), 3, ctx) is None
    down = RecorderRespawner(tmp_path / "down", make, delay=0.0)
    pending = _exit(down.actions(), 0, ctx)
    ctx._set_is_shutdown(True)  # Ctrl-C while the timer runs: nothing new starts
    assert _respawned(pending, ctx) == []
    assert _exit(RecorderRespawner(tmp_path / "x", make).actions(), -2, ctx) is None
