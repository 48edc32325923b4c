"""The lab rehearsal (#26): an operator's day with the documented commands only.

``lab.launch.py`` runs under the real ``launch`` / ``launch_ros`` from the colcon install tree
(``scripts/colcon_build.sh symlink``, the lab PC's build), with the LDS-01 on a pty
(``tests/nodes/fake_lds01.py``, the udev link replaced by ``lidar_port:=``) and the UR5e and the
2FG7 simulated on loopback (``python -m voa_sim_bridge.ur_controller``, 127.0.0.1 only). The
operator's commands drive everything: ``voa lab check`` (every row passes), then twice
``voa lab episode``, ``voa lab placed --yes``, the grasp, ``voa lab label ...``; Ctrl-C
(SIGINT to the process group); the first launch a dry run (``execution:=dry_run``: grasps
planned and checked, nothing sent), then the whole launch again in the same folder on the same
day with the arm executing (a second bag, no "bag exists"). Then
``voa evaluate BAG1 BAG2 --out DIR`` with no ``--artifact`` gives Table I and the episode
statistics of the four labelled episodes.

Skipped when ``launch_ros`` is not importable: it is neither on PyPI nor in Debian bookworm and
the repository does not carry its sources; a lab PC's apt ROS 2 has it, and ``make setup``
installs it from ``VOA_ROS2_LAUNCH_SRC`` (a folder outside the repository with the Jazzy
sources of launch, launch_ros and composition_interfaces; docs/lab.md "Rehearsal").
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from ros_harness import REPO_ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(1200)]

SPEC = REPO_ROOT / "tests" / "data" / "mug_lidar_2fg7_small.yaml"
PARAMS = REPO_ROOT / "tests" / "data" / "lab_rehearsal_params.yaml"
NODES = REPO_ROOT / "tests" / "nodes"
TIMEOUT_UP = 90.0  # s: the launch's nodes up (imports, artifact load) on a loaded machine
TIMEOUT_GRASP = 240.0  # s: decision, placement, observation, a real-time grasp
EPISODES_PER_LAUNCH = 2


def _install_env(tmp: Path) -> dict[str, str]:
    """The environment of ``source install/setup.bash`` on top of the venv underlay, after an
    (incremental) ``colcon build --symlink-install`` of the workspace."""
    if not _importable("launch_ros"):
        pytest.skip(
            "launch_ros is not installed (not on PyPI: source ROS 2 Jazzy, or set "
            "VOA_ROS2_LAUNCH_SRC and run make setup)"
        )
    base = Path(os.environ.get("VOA_COLCON_BASE", REPO_ROOT / "build" / "colcon" / "symlink"))
    env = {**os.environ, "VOA_COLCON_BASE": str(base)}
    subprocess.run(
        ["bash", str(REPO_ROOT / "scripts" / "colcon_build.sh"), "symlink"],
        check=True,
        env=env,
        capture_output=True,
        timeout=600,
    )
    prefix = sys.prefix
    env.update(AMENT_PREFIX_PATH=prefix, CMAKE_PREFIX_PATH=prefix)
    env["PATH"] = f"{Path(sys.executable).parent}:{env['PATH']}"
    out = subprocess.run(
        ["bash", "-c", f"source {base / 'install' / 'setup.bash'} >/dev/null && env -0"],
        check=True,
        env=env,
        capture_output=True,
    ).stdout
    sourced = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    sourced.update(VOA_DATA_DIR=str(tmp / "lab" / "data"), ROS_LOG_DIR=str(tmp / "ros_log"))
    return sourced


def _importable(module: str) -> bool:
    return (
        subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True).returncode
        == 0
    )


def _voa(env: dict[str, str], cwd: Path, *args: str, timeout: float = 300.0) -> str:
    """A documented operator command (``voa lab ...`` / ``voa evaluate``); fails on rc != 0."""
    exe = Path(sys.executable).parent / "voa"
    res = subprocess.run(
        [str(exe), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert res.returncode == 0, (
        f"voa {' '.join(args)}: rc {res.returncode}\n{res.stdout}\n{res.stderr}"
    )
    return res.stdout


def _wait_log(path: Path, text: str, timeout: float, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + timeout
    while text not in path.read_text(errors="replace"):
        if proc.poll() is not None:
            raise AssertionError(f"the launch exited ({proc.returncode}) before {text!r}:\n"
                                 + path.read_text(errors="replace")[-4000:])  # fmt: skip
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {text!r} in {path} after {timeout:.0f} s:\n"
                               + path.read_text(errors="replace")[-4000:])  # fmt: skip
        time.sleep(0.2)


def _stop(proc: subprocess.Popen, timeout: float = 60.0, *, group: bool = False) -> int:
    """SIGINT, as Ctrl-C in the operator's terminal: with ``group`` to the whole process group
    (``launch`` does not forward a SIGINT it got itself, it expects the terminal to have sent it
    to every process of the group), else to the process."""
    if proc.poll() is None:
        if group:
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def _one_launch(
    env: dict[str, str], work: Path, artifact: Path, lidar: Path, n: int, execution: str
) -> Path:
    """One launch of the day: check, two episodes (episode, placed, grasp, label), SIGINT.
    Returns the bag the launch recorded."""
    log = work / f"launch_{n}.log"
    args = [
        f"execution:={execution}",
        "object:=mug",
        "sensor:=lidar",
        "robot_ip:=127.0.0.1",
        "gripper_ip:=127.0.0.1",
        f"artifact_dir:={artifact}",
        f"lidar_port:={lidar}",
        f"params_file:={PARAMS}",
    ]
    with log.open("w") as out:
        launch = subprocess.Popen(
            [sys.executable, str(NODES / "run_launch.py"), "voa_bringup", "lab.launch.py", *args],
            cwd=work,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group, as in the operator's terminal
        )
    try:
        _wait_log(log, "actor ready", TIMEOUT_UP, launch)
        _wait_log(log, "loaded mug (lidar)", TIMEOUT_UP, launch)
        session = yaml.safe_load((work / "data" / "session.yaml").read_text())
        bag = Path(session["bag"])
        table = _voa(env, work, "lab", "check")
        assert "FAIL |" not in table and "all " in table, table
        for k in range(EPISODES_PER_LAUNCH):
            started = _voa(env, work, "lab", "episode")
            episode_id = started.split()[1]
            placed = _voa(env, work, "lab", "placed", "--yes")
            assert "height" in placed and "yaw" in placed and "confirmed" in placed, placed
            _wait_log(log, f"episode {episode_id}: grasp", TIMEOUT_GRASP, launch)
            outcome = next(
                line for line in log.read_text().splitlines()
                if f"episode {episode_id}: grasp" in line
            )  # fmt: skip
            # the dry run plans and checks the grasp and sends nothing
            assert ("executed=False" in outcome) == (execution == "dry_run"), outcome
            labelled = _voa(
                env, work, "lab", "label", "--category", "0", "--x", "0.5",
                "--y", f"{0.004 * k:.3f}", "--yaw", "0",
            )  # fmt: skip
            assert episode_id in labelled and "recorded in" in labelled, labelled
        status = _voa(env, work, "lab", "status")
        assert status.count("labelled pose") == EPISODES_PER_LAUNCH, status
    finally:
        rc = _stop(launch, group=True)
    assert rc == 0, f"lab.launch.py exited with {rc}:\n{log.read_text()[-4000:]}"
    text = log.read_text()
    assert "exists" not in text and "Traceback" not in text, text[-4000:]
    assert "failed to terminate" not in text, text[-4000:]  # Ctrl-C stops every node
    return bag


def test_an_operators_day_twice_in_one_folder_then_evaluate(tmp_path: Path) -> None:
    env = _install_env(tmp_path)
    work = tmp_path / "lab"
    work.mkdir()
    artifact = tmp_path / "mug_lidar_2fg7"
    subprocess.run(
        [sys.executable, "-m", "voa_core.cli", "prepare", str(SPEC), "--out", str(artifact),
         "--quiet"],
        check=True, env=env, capture_output=True,
    )  # fmt: skip
    lidar = tmp_path / "ttyLDS01"
    devices = [
        subprocess.Popen(
            [sys.executable, str(NODES / "fake_lds01.py"), str(lidar)],
            env=env,
            stdout=(tmp_path / "lds.log").open("w"),
            stderr=subprocess.STDOUT,
        ),
        subprocess.Popen(
            [sys.executable, "-m", "voa_sim_bridge.ur_controller", "--gripper-port", "41414"],
            env=env,
            stdout=(tmp_path / "ur.log").open("w"),
            stderr=subprocess.STDOUT,
        ),
    ]
    try:
        deadline = time.monotonic() + 30
        while not (lidar.is_symlink() and "simulated UR5e" in (tmp_path / "ur.log").read_text()):
            assert time.monotonic() < deadline, "fake LDS-01 / simulated UR5e did not start"
            time.sleep(0.1)
        # the checklist's order: a dry run first, then the arm executes
        bags = [
            _one_launch(env, work, artifact, lidar, n, execution)
            for n, execution in ((1, "dry_run"), (2, "ur"))
        ]
    finally:
        for d in devices:
            _stop(d, 10.0)
    assert bags[0] != bags[1] and bags[0].parent == bags[1].parent == work / "data"
    assert all((b / "metadata.yaml").is_file() for b in bags)
    out = tmp_path / "evaluation"
    _voa(env, work, "evaluate", *map(str, bags), "--out", str(out), "--quiet", timeout=600)
    tables = json.loads((out / "tables.json").read_text())
    assert tables["damage"] == []
    (one,) = tables["table_one"]
    assert one["object_id"] == "mug" and sum(r["n_poses"] for r in one["rows"]) >= 1
    (eps,) = tables["episodes"]
    assert eps["n_episodes"] == 2 * EPISODES_PER_LAUNCH
    assert eps["n_assisted"] == 2 * EPISODES_PER_LAUNCH and eps["n_scored"] >= 1
    assert eps["n_executed_assisted"] == EPISODES_PER_LAUNCH  # the second launch's only
    report = (out / "report.md").read_text()
    assert "## Table I" in report and "## Episodes" in report
