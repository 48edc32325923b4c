"""The lab's recorder respawn (#22) under the real ``launch``: killed (SIGKILL), the recorder is
started again into a new bag next to the first; stopped by a full disk (exit code 3) it is not,
and the launch ends. The decisions on the other exit codes and at a shutdown:
test_respawn_decisions_by_exit_code. Private netns (the recorders are nodes)."""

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

from voa_bringup.lab_session import write_session
from voa_bringup.recorder_respawn import respawn_bag_path

pytestmark = pytest.mark.ros

TIMEOUT_UP = 30.0  # s: a recorder process up and its bag created, on a loaded machine
TIMEOUT_END = 30.0  # s: the launch ending on its own once no recorder is left

# The launch: generation 2 finds min_free_mb out of reach, as on a full disk (exit code 3).
_LAUNCH = """
import sys
from pathlib import Path
from launch import LaunchDescription, LaunchService
from launch.actions import ExecuteProcess
from voa_bringup.recorder_respawn import RecorderRespawner

data_dir, first = Path(sys.argv[1]), Path(sys.argv[2])

def make(bag, generation):
    min_free = 1e15 if generation >= 2 else 0.0
    return ExecuteProcess(
        cmd=[sys.executable, "-m", "voa_recording.recorder_node", "--ros-args",
             "-p", f"output:={bag}", "-p", "topics:=[/voa/test/respawn]",
             "-p", f"min_free_mb:={min_free}"],
        name=f"recorder{generation}", output="screen")

respawner = RecorderRespawner(first, make, delay=0.2, data_dir=data_dir)
service = LaunchService(noninteractive=True)
service.include_launch_description(LaunchDescription(respawner.actions()))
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


def test_respawn_bag_path_is_next_to_the_first_and_free(tmp_path: Path) -> None:
    first = tmp_path / "20260101_000000_mug_lidar"
    assert respawn_bag_path(first, 2) == tmp_path / "20260101_000000_mug_lidar_r2"
    (tmp_path / "20260101_000000_mug_lidar_r2").mkdir()
    (tmp_path / "20260101_000000_mug_lidar_r3").mkdir()
    assert respawn_bag_path(first, 2).name == "20260101_000000_mug_lidar_r4"
    with pytest.raises(ValueError):
        respawn_bag_path(first, 1)


def test_recorder_is_respawned_into_new_bags_but_not_after_a_full_disk(tmp_path: Path) -> None:
    data = tmp_path / "data"
    first = data / "20260101_000000_mug_lidar"
    write_session(data, {"bag": str(first)})
    log = tmp_path / "launch.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-c", _LAUNCH, str(data), str(first)],
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "ROS_LOG_DIR": str(tmp_path / "ros_log")},
        )
    try:
        r2, r3 = first.with_name(first.name + "_r2"), first.with_name(first.name + "_r3")
        # killed outright (no clean stop): a new recorder into <first>_r2, which finds the disk
        # full (exit code 3) and is not started again
        _wait(lambda: (first / "metadata.yaml").is_file() and _pid(log, 1), TIMEOUT_UP,
              "the first recorder's bag", proc, log)  # fmt: skip
        os.kill(_pid(log, 1), signal.SIGKILL)
        proc.wait(TIMEOUT_END)  # no recorder left, no timer pending: the launch ends itself
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = log.read_text(errors="replace")
    assert proc.returncode == 0, text[-4000:]
    assert "EXITS [(1, -9), (2, 3)]" in text, text[-4000:]
    assert "the recorder stopped on a full disk (exit code 3" in text
    assert text.count("recording again into a new bag") == 1
    assert not r2.exists() and not r3.exists()  # the second refused to start: no bag, no third
    assert sorted(p.name for p in data.iterdir() if p.is_dir()) == [first.name]
    session = yaml.safe_load((data / "session.yaml").read_text())
    assert session["bags"] == [str(first), str(r2)]
    assert session["recorder"] == "stopped: full disk (exit code 3)"
    from voa_core.bags import BagReader

    assert not BagReader(first).damage  # readable after the SIGKILL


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
    none after MAX_STARTUP_FAILURES exits with code 1 in a row (a code 2 resets the count)."""
    from launch import LaunchContext
    from launch.actions import ExecuteProcess

    from voa_bringup.recorder_respawn import MAX_STARTUP_FAILURES, RecorderRespawner

    made: list[tuple[Path, int]] = []

    def make(bag: Path, generation: int) -> ExecuteProcess:
        made.append((bag, generation))
        return ExecuteProcess(cmd=["recorder", str(bag)], name=f"recorder{generation}")

    first = tmp_path / "bag"
    r = RecorderRespawner(first, make, delay=0.0)
    ctx = LaunchContext()
    entities = r.actions()
    for code in (-9, 0, 2, 1, 2, *[1] * (MAX_STARTUP_FAILURES - 1)):
        entities = _respawned(_exit(entities, code, ctx), ctx)
    assert [g for _, g in made] == list(range(1, len(made) + 1))
    assert [b.name for b, _ in made] == ["bag"] + [f"bag_r{g}" for g in range(2, len(made) + 1)]
    assert _exit(entities, 1, ctx) is None  # MAX_STARTUP_FAILURES exits with code 1 in a row
    full = RecorderRespawner(tmp_path / "full", make, delay=0.0)
    assert _exit(full.actions(), 3, ctx) is None
    down = RecorderRespawner(tmp_path / "down", make, delay=0.0)
    pending = _exit(down.actions(), 0, ctx)
    ctx._set_is_shutdown(True)  # Ctrl-C while the timer runs: nothing new starts
    assert _respawned(pending, ctx) == []
    assert _exit(RecorderRespawner(tmp_path / "x", make).actions(), -2, ctx) is None
