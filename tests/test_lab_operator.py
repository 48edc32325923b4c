"""The operator's first day (#26), without ROS processes: the launch file's arguments, the lab
TCP and base, the session and bag names, the lab specs, the generated docs, and what the
documents say. The ROS side (the commands against a running lab.launch.py) is
``tests/test_lab_rehearsal.py``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from voa_bringup.lab_operator import Check, format_table, session_summary
from voa_bringup.lab_session import (
    SessionError,
    new_bag_path,
    new_episode_id,
    read_session,
    update_session,
    write_session,
)
from voa_bringup.params import (
    LAB_GRIPPERS,
    ParameterFileError,
    artifact_gripper,
    node_parameters,
    parameter_files,
)

ROOT = Path(__file__).resolve().parents[1]
BRINGUP = ROOT / "ros2_ws" / "src" / "voa_bringup"
LAB_LAUNCH = BRINGUP / "launch" / "lab.launch.py"
LAB_MD = ROOT / "docs" / "lab.md"
OBJECTS = ("mug", "marker", "spray_flask", "mouse", "endstop_holder")


def _launch_args() -> dict[str, str]:
    out = {}
    for c in ast.walk(ast.parse(LAB_LAUNCH.read_text())):
        if isinstance(c, ast.Call) and getattr(c.func, "id", None) == "DeclareLaunchArgument":
            kw = {k.arg: k.value for k in c.keywords}
            d = kw.get("default_value")
            out[c.args[0].value] = d.value if isinstance(d, ast.Constant) else None
    return out


# --- finding 1: nothing starts an episode; finding 7: pre-flight, dry run, recovery --------
def test_voa_lab_is_a_voa_command_with_every_step() -> None:
    from voa_core.cli import build_parser

    parser = build_parser()
    for step in ("check", "episode", "placed", "label", "recover", "status"):
        args = parser.parse_args(["lab", step])
        assert args.lab_command == step and callable(args.func)


def test_the_check_table_marks_failures() -> None:
    table = format_table([Check("UR dashboard", True, "ok"), Check("2FG7", False, "down")])
    assert "| UR dashboard | PASS | ok |" in table and "| 2FG7 | FAIL | down |" in table


def test_lab_launch_has_a_dry_run_argument() -> None:
    args = _launch_args()
    assert args["execution"] == "ur"
    source = LAB_LAUNCH.read_text()
    assert '"execution": execution' in source and '("ur", "dry_run")' in source


# --- finding 4: a second launch records nothing ----------------------------------------------
def test_every_launch_gets_a_new_bag_under_the_data_dir(tmp_path: Path) -> None:
    args = _launch_args()
    assert args["bag"] == "" and "data_dir" in args
    assert "voa_lab_bag" not in LAB_LAUNCH.read_text()
    now = 1_797_900_000.0
    first = new_bag_path(tmp_path, "mug", "lidar", now)
    first.mkdir()
    second = new_bag_path(tmp_path, "mug", "lidar", now)  # the same second: a new name
    assert second != first and second.parent == tmp_path and second.name.endswith("_2")
    assert first.name.startswith("20261222_") and first.name.endswith("_mug_lidar")


def test_a_new_session_keeps_the_previous_one(tmp_path: Path) -> None:
    with pytest.raises(SessionError, match="start the lab first"):
        read_session(tmp_path)
    write_session(tmp_path, {"bag": str(tmp_path / "a"), "object_id": "mug"})
    update_session(tmp_path, episodes=[{"id": "mug-lab-1"}])
    write_session(tmp_path, {"bag": str(tmp_path / "b"), "object_id": "mug"})
    assert read_session(tmp_path)["episodes"] == []
    kept = yaml.safe_load((tmp_path / "sessions" / "a.yaml").read_text())
    assert kept["episodes"] == [{"id": "mug-lab-1"}]
    assert new_episode_id("mug", {"mug-lab-20261222-030000"}, 1_797_908_400.0).endswith("-2")


# --- finding 3: TCP and base have no place in lab.yaml ---------------------------------------
def test_the_lab_tcp_comes_from_the_artifacts_gripper_mounting() -> None:
    from voa_core.grasps import GRIPPERS

    for g in LAB_GRIPPERS:
        assert g in GRIPPERS
        files = parameter_files("lab", "mug", "lidar", gripper=g)
        assert files[-1] == BRINGUP / "config" / "grippers" / f"{g}.yaml"
        actor = node_parameters(files, "voa_actor")
        assert len(actor["tcp_offset"]) == 6 and 0.05 < actor["tcp_offset"][2] < 0.35
        assert len(actor["base_in_world"]) == 4  # lab.yaml's documented key
    with pytest.raises(ParameterFileError, match="robotiq_2f85.*lab does not have"):
        parameter_files("lab", "mug", "lidar", gripper="robotiq_2f85")
    # the sim files never take a lab gripper file
    assert all("grippers" not in str(f) for f in parameter_files("sim", "mug", "lidar"))


def test_the_artifact_names_its_gripper(tmp_path: Path) -> None:
    (tmp_path / "model.yaml").write_text("gripper: {name: onrobot_2fg7_inward}\n")
    assert artifact_gripper(tmp_path) == "onrobot_2fg7_inward"
    (tmp_path / "model.yaml").write_text("object_id: mug\n")
    with pytest.raises(ParameterFileError, match="no gripper.name"):
        artifact_gripper(tmp_path)


def test_lab_md_names_only_parameters_some_node_declares() -> None:
    """docs/lab.md named safety.tcp_offset, tool_index, fallback_width_range_mm and
    done_register as if they were node parameters; it now says they are driver arguments."""
    text = LAB_MD.read_text()
    assert "are not node parameters" in text
    for name in ("tool_index", "fallback_width_range_mm", "done_register"):
        assert f"`{name}`" in text
    assert "not\n`safety.tcp_offset`" in text or "not `safety.tcp_offset`" in text


# --- finding 9: objects and their grippers; grasps wider than the gripper --------------------
def test_the_lab_specs_are_generated_and_use_the_lab_gripper() -> None:
    from voa_core.spec import load_spec, shipped_spec_path

    res = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "make_lab_specs.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stdout
    for obj in OBJECTS:
        for sensor in ("lidar", "depth"):
            spec = load_spec(shipped_spec_path(f"{obj}_{sensor}_2fg7"))
            assert spec.gripper.name in LAB_GRIPPERS, (obj, sensor)
            shipped = load_spec(shipped_spec_path(f"{obj}_{sensor}"))  # still loads
            assert shipped.object_id == spec.object_id


def test_the_object_table_in_lab_md_is_current() -> None:
    res = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "lab_docs.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    text = LAB_MD.read_text()
    assert "| mug | `mug_lidar_2fg7`" in text and "`robotiq_2f85`" in text
    assert "![top view of the cell](figures/lab_cell.png)" in text
    assert (ROOT / "docs" / "figures" / "lab_cell.png").is_file()


# --- findings 2, 5, 6, 7, 8, 9 in the documents ---------------------------------------------
@pytest.mark.parametrize(
    ("finding", "needle"),
    [
        ("2: the placement service", "/voa_helper/sensor_placed"),
        ("2: height and yaw of a placement", "yaw of its +x"),
        ("2: what a time-out does", "then declines"),
        ("5: nmcli needs con up", "nmcli con up <con>"),
        ("5: brltty on Ubuntu 24.04", "sudo apt remove brltty"),
        ("5: one LDS-01 driver", "One driver per port"),
        ("5: the lab venv, not .venv", "~/voa_venv/bin/python -m pytest"),
        ("6: no data from Docker", "ipc: host"),
        ("7: pre-flight", "voa lab check"),
        ("7: dry run", "execution:=dry_run"),
        ("7: protective stop recovery", "Release the object safely"),
        ("7: e-stop recovery", "brake release"),
        ("8: lab evaluation", "`--artifact` is needed only"),
        ("9: drop point is not the origin", "The **drop point** of every shipped spec is (0.5, 0)"),
        ("9: LDS-01 +x", "Which side of the housing is +x"),
        ("3: three TCP values", "Three TCP values appear"),
        ("3: the TCP warning", "it measures the arm's kinematic calibration"),
        ("6/4: bag exists row", "bag:=... exists"),
    ],
)
def test_lab_md_covers_the_finding(finding: str, needle: str) -> None:
    assert needle in LAB_MD.read_text(), finding


def test_the_readme_starts_no_second_lidar_driver_and_prepares_before_launching() -> None:
    text = (ROOT / "README.md").read_text()
    block = text[text.index("## Building on a lab PC") : text.index("## Layout")]
    assert "ros2 run voa_helper lds01_driver" not in block
    prepare = block.index("voa prepare")
    assert prepare < block.index("lab.launch.py") and prepare < block.index("sim.launch.py")


def test_status_names_every_bag_of_the_session_and_the_recorders_state(tmp_path):
    """After a respawn the day's data is in several bags: ``voa lab status`` names them all
    and says whether the recorder is still recording (a full disk stops it for good)."""
    session = {
        "object_id": "mug", "sensor_type": "lidar", "execution": "ur", "gripper": "2fg7",
        "started_utc": "2026-12-22T08:00:00Z", "bag": str(tmp_path / "bag_r2"),
        "bags": [str(tmp_path / "bag"), str(tmp_path / "bag_r2")],
        "recorder": "stopped: full disk (exit code 3)",
        "episodes": [{"id": "e1", "label": {"nearest_pose_index": 4, "category": 1}}],
    }  # fmt: skip
    text = session_summary(tmp_path, session)
    assert f"bag {tmp_path / 'bag_r2'} (recorder stopped: full disk (exit code 3))" in text
    assert f"bags of this session (2): {tmp_path / 'bag'}, {tmp_path / 'bag_r2'}" in text
    assert "e1: labelled pose 4 (category 1)" in text
    one = {**session, "bags": [session["bag"]], "recorder": "recording"}
    assert "bags of this session" not in session_summary(tmp_path, one)
    assert "bag (not recording)" in session_summary(tmp_path, {"episodes": []})
