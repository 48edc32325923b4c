"""Static checks of the launch files (launch/launch_ros are not installable on CI machines).

Every node a launch file starts must exist as a console script of its package, pointing at a
module with ``main()``, every parameter its YAML files set must be declared by that node (in
its parameter table, nested keys included), the
parameter files of every object resolve, a missing one (or a missing artifact) is an error, and
the simulated gripper's TCP in the sim files is the simulator's own.
"""

from __future__ import annotations

import ast
import configparser
import importlib
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from voa_bringup.params import (
    ParameterFileError,
    check_artifact,
    node_parameters,
    parameter_files,
    params_file_args,
)

SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
BRINGUP = SRC / "voa_bringup"
OBJECTS = ("mug", "marker", "spray_flask", "mouse", "endstop_holder")
SENSORS = ("lidar", "depth")
#: Parameters every rclpy node accepts without declaring them.
IMPLICIT = {"use_sim_time"}
DECLARED = re.compile(r"""(?:declare_parameter|_param|\bp)\(\s*["']([A-Za-z_][A-Za-z0-9_]*)["']""")
#: A parameter group declared name by name, ``declare_parameter(f"safety.{name}", ...)``: its
#: YAML is a nested mapping under the group's name.
DECLARED_GROUP = re.compile(r"""declare_parameter\(\s*f["']([A-Za-z_][A-Za-z0-9_]*)\.\{""")


def _console_scripts(package: str) -> dict[str, str]:
    """``name -> module:function`` of a package's console scripts (setup.cfg)."""
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(SRC / package / "setup.cfg")
    value = cfg.get("options.entry_points", "console_scripts", fallback="")
    pairs = (line.split("=", 1) for line in value.strip().splitlines() if "=" in line)
    return {name.strip(): target.strip() for name, target in pairs}


def _exec_depends(package: str) -> set[str]:
    root = ET.parse(SRC / package / "package.xml").getroot()
    return {e.text.strip() for t in ("depend", "exec_depend") for e in root.iter(t) if e.text}


def _launch_nodes(path: Path) -> list[dict[str, str]]:
    nodes = []
    for call in ast.walk(ast.parse(path.read_text())):
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Node":
            kw = {k.arg: k.value for k in call.keywords}
            nodes.append(
                {
                    k: kw[k].value
                    for k in ("package", "executable", "name")
                    if isinstance(kw.get(k), ast.Constant)
                }
            )
    return nodes


def _module_source(target: str) -> str:
    module = target.split(":")[0]
    package = module.split(".")[0]
    path = SRC / package / Path(*module.split(".")).with_suffix(".py")
    assert path.exists(), f"{target}: no module file {path}"
    source = path.read_text()
    assert re.search(r"^def main\(", source, re.M), f"{target}: module has no main()"
    return source


@pytest.mark.parametrize("launch_file", ["sim.launch.py", "lab.launch.py"])
def test_every_launched_node_exists_and_takes_its_parameters(launch_file: str) -> None:
    nodes = _launch_nodes(BRINGUP / "launch" / launch_file)
    assert len(nodes) >= 3
    by_name = {}
    for n in nodes:
        if not (SRC / n["package"]).is_dir():
            continue  # not ours (rviz2): declared as an exec_depend, checked below
        scripts = _console_scripts(n["package"])
        assert n["executable"] in scripts, f"{n['package']} has no executable {n['executable']}"
        _module_source(scripts[n["executable"]])  # the module exists and has main()
        by_name[n["name"]] = scripts[n["executable"]]
    yamls = [BRINGUP / "config" / ("sim.yaml" if "sim" in launch_file else "lab.yaml")]
    yamls += [BRINGUP / "config" / "objects" / f"{o}_{s}.yaml" for o in OBJECTS for s in SENSORS]
    if "sim" in launch_file:
        yamls += list((BRINGUP / "config" / "objects" / "sim").glob("*.yaml"))
    for y in yamls:
        for key, body in yaml.safe_load(y.read_text()).items():
            node_name = key.removeprefix("/**/")
            if node_name not in by_name:
                continue  # e.g. depth_camera settings when the lidar is launched
            target = by_name[node_name]
            table = getattr(importlib.import_module(target.split(":")[0]), "PARAMETERS", None)
            if table is None:  # a node that does not declare from a table (yet)
                source = _module_source(target)
                declared = set(DECLARED.findall(source)) | set(DECLARED_GROUP.findall(source))
                keys = set(body["ros__parameters"])
            else:  # the names rcl makes of the file's (nested) keys, against the node's table
                specs = {spec.name: spec for spec in table}
                items = _flat_items(body["ros__parameters"])
                declared, keys = set(specs), set(items)
                for key in keys & declared:  # and each value passes the node's start checks
                    value = specs[key].coerce(items[key], f"{y.name} value")
                    assert not specs[key].problem(value), f"{y.name}: {node_name}.{key}"
            unknown = keys - declared - IMPLICIT
            assert not unknown, f"{y.name}: {node_name} does not declare {sorted(unknown)}"


def _flat_items(mapping: dict, prefix: str = "") -> dict:
    """Parameters of a ``ros__parameters`` mapping: nested keys joined by dots (as rcl does)."""
    items = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            items.update(_flat_items(value, f"{prefix}{key}."))
        else:
            items[f"{prefix}{key}"] = value
    return items


@pytest.mark.parametrize("launch_file", ["sim.launch.py", "lab.launch.py"])
def test_voa_bringup_depends_on_every_package_it_launches(launch_file: str) -> None:
    launched = {n["package"] for n in _launch_nodes(BRINGUP / "launch" / launch_file)}
    assert launched <= _exec_depends("voa_bringup")


def _respawned(path: Path) -> dict[str, bool]:
    """executable -> whether its Node(...) sets ``respawn=True``."""
    out = {}
    for call in ast.walk(ast.parse(path.read_text())):
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Node":
            kw = {k.arg: k.value for k in call.keywords}
            exe = kw.get("executable")
            if isinstance(exe, ast.Constant):
                r = kw.get("respawn")
                out[exe.value] = isinstance(r, ast.Constant) and r.value is True
    return out


def test_the_lab_sensor_drivers_are_respawned_and_the_recorder_by_its_respawner() -> None:
    """A driver whose reader thread died exits with code 2 and is started again; the recorder
    not by launch's ``respawn`` (the same command: the same bag, and on a full disk too) but by
    ``voa_bringup.recorder_respawn``: a new bag, none after a full disk (exit code 3; its
    behaviour under the real launch: tests/test_recorder_respawn.py)."""
    path = BRINGUP / "launch" / "lab.launch.py"
    respawned = _respawned(path)
    assert respawned["lds01_driver"] and respawned["depth_camera"]
    assert not respawned["recorder"]
    calls = [
        c
        for c in ast.walk(ast.parse(path.read_text()))
        if isinstance(c, ast.Call) and getattr(c.func, "id", None) == "RecorderRespawner"
    ]
    assert len(calls) == 1 and [getattr(a, "id", None) for a in calls[0].args] == [
        "bag",
        "make_recorder",
    ]


def test_the_lab_launch_needs_no_simulator() -> None:
    launched = {n["package"] for n in _launch_nodes(BRINGUP / "launch" / "lab.launch.py")}
    assert "voa_recording" in launched  # recording works in the lab
    assert "voa_sim_bridge" not in launched


def test_node_names_in_yaml_are_launched_somewhere() -> None:
    launched = {
        n["name"]
        for f in ("sim.launch.py", "lab.launch.py")
        for n in _launch_nodes(BRINGUP / "launch" / f)
        if "name" in n  # a name that is not a literal (one robot_state_publisher per arm)
    }
    for y in (BRINGUP / "config").rglob("*.yaml"):
        keys = set(yaml.safe_load(y.read_text()))
        # /**/<node>: the section applies to the node in any namespace (namespace:=cell1)
        assert all(k.startswith("/**/") for k in keys), f"{y}: {keys}"
        nodes = {k.removeprefix("/**/") for k in keys}
        assert nodes <= launched, f"{y} names a node never launched"


@pytest.mark.parametrize("obj", OBJECTS)
@pytest.mark.parametrize("sensor", SENSORS)
def test_object_configs_use_an_update_function_of_their_sensor(obj: str, sensor: str) -> None:
    from voa_core import similarity

    cfg = yaml.safe_load((BRINGUP / "config" / "objects" / f"{obj}_{sensor}.yaml").read_text())
    spec = yaml.safe_load(
        (SRC / "voa_core" / "voa_core" / "specs" / f"{obj}_{sensor}.yaml").read_text()
    )
    from voa_core.update_function import AUTO, PAPER_UPDATE_FUNCTION

    for node in ("voa_helper", "voa_actor"):
        name = cfg[f"/**/{node}"]["ros__parameters"]["update_function"]
        # auto: the calibrated likelihood once voa calibrate stored one, else the paper's
        # default, which the spec must precompute
        name = PAPER_UPDATE_FUNCTION[sensor] if name == AUTO else name
        assert similarity.get(name).sensor == sensor
        assert name in spec["similarity"], f"{obj}_{sensor}: the spec does not precompute {name}"


@pytest.mark.parametrize("setup", ["sim", "lab"])
@pytest.mark.parametrize("obj", OBJECTS)
@pytest.mark.parametrize("sensor", SENSORS)
def test_parameter_files_resolve_for_every_object(setup: str, obj: str, sensor: str) -> None:
    files = parameter_files(setup, obj, sensor)
    assert files[0] == BRINGUP / "config" / f"{setup}.yaml"
    assert files[1] == BRINGUP / "config" / "objects" / f"{obj}_{sensor}.yaml"
    # The simulated gripper's TCP is part of the sim set-up only (the lab has its own gripper).
    assert (BRINGUP / "config" / "objects" / "sim" / f"{obj}_{sensor}.yaml" in files) == (
        setup == "sim"
    )
    assert all(f.is_file() for f in files)
    assert params_file_args(files[:1]) == ["--params-file", str(files[0])]


def test_an_unknown_object_is_an_error_naming_the_known_ones() -> None:
    with pytest.raises(ParameterFileError, match="'teapot'.*mug_lidar"):
        parameter_files("sim", "teapot", "lidar")
    with pytest.raises(ParameterFileError, match="unknown set-up"):
        parameter_files("moon", "mug", "lidar")


def test_a_missing_artifact_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(ParameterFileError, match="no model.yaml"):
        check_artifact(tmp_path / "nothing")
    (tmp_path / "model.yaml").write_text("schema_version: 1\n")
    assert check_artifact(tmp_path) == tmp_path


def test_an_artifact_of_another_object_or_sensor_is_an_error(tmp_path: Path) -> None:
    """``sensor:=depth`` with the lidar artifact's folder stops the launch, naming both."""
    (tmp_path / "model.yaml").write_text("object_id: mug\nsensor_type: lidar\n")
    assert check_artifact(tmp_path, "mug", "lidar") == tmp_path
    with pytest.raises(ParameterFileError, match="'mug' with sensor 'lidar', not 'depth'"):
        check_artifact(tmp_path, "mug", "depth")
    with pytest.raises(ParameterFileError, match="not 'marker' \\(object_id\\)"):
        check_artifact(tmp_path, "marker", "lidar")


@pytest.mark.parametrize("launch_file", ["sim.launch.py", "lab.launch.py"])
def test_launch_files_stop_on_missing_files_and_take_rviz_and_namespace(launch_file: str) -> None:
    """The launch files resolve their parameter files and the artifact through the checked
    functions (an exception in an OpaqueFunction ends ``ros2 launch`` with the message), start
    rviz2 with the shipped config, and push every node into the ``namespace`` argument."""
    source = (BRINGUP / "launch" / launch_file).read_text()
    tree = ast.parse(source)
    calls = [c for c in ast.walk(tree) if isinstance(c, ast.Call)]
    called = {c.func.id for c in calls if isinstance(c.func, ast.Name)}
    assert {"parameter_files", "check_artifact", "PushRosNamespace", "GroupAction"} <= called
    assert "get_parameter" not in source and "warn" not in source.lower()
    # Parameters go to the nodes as dicts, never as file paths: rcl would match a file's
    # ``voa_actor:`` key against ``/voa_actor`` only, and drop it under ``namespace:=``.
    assert "*files" not in source and source.count("node_parameters(files, ") >= 3
    args = {
        c.args[0].value
        for c in calls
        if getattr(c.func, "id", None) == "DeclareLaunchArgument"
        and isinstance(c.args[0], ast.Constant)
    }
    assert {"object", "sensor", "artifact_dir", "rviz", "namespace"} <= args
    rviz = [n for n in _launch_nodes(BRINGUP / "launch" / launch_file) if n["package"] == "rviz2"]
    assert rviz and rviz[0]["executable"] == "rviz2"
    assert '"voa.rviz"' in source and (BRINGUP / "rviz" / "voa.rviz").is_file()
    assert "share/voa_bringup/rviz = rviz/*.rviz" in (BRINGUP / "setup.cfg").read_text()


def test_every_parameter_file_is_installed() -> None:
    """colcon installs what setup.cfg's data_files name: each config folder must be listed."""
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(BRINGUP / "setup.cfg")
    data = cfg["options.data_files"]
    for folder in {y.parent for y in (BRINGUP / "config").rglob("*.yaml")}:
        rel = folder.relative_to(BRINGUP).as_posix()
        assert data.get(f"share/voa_bringup/{rel}") == f"{rel}/*.yaml", f"{rel} not installed"


@pytest.mark.parametrize("obj", OBJECTS)
@pytest.mark.parametrize("sensor", SENSORS)
def test_sim_tcp_offset_is_the_simulated_grippers(obj: str, sensor: str) -> None:
    """The actor's tcp_offset in the sim files is the TCP of the gripper the simulator mounts
    for this object (the artifact's gripper), computed by the simulator itself."""
    from types import SimpleNamespace

    import numpy as np

    from voa_core.spec import load_spec, shipped_spec_path
    from voa_core.ur5e_kinematics import pose_vector_to_matrix
    from voa_sim_bridge.sim_world_node import sim_gripper

    spec = load_spec(shipped_spec_path(f"{obj}_{sensor}"))
    _, _, tcp = sim_gripper(SimpleNamespace(gripper=spec.gripper))
    merged = node_parameters(parameter_files("sim", obj, sensor), "voa_actor")
    assert "tcp_offset" in merged, f"{obj}_{sensor}: the sim files set no tcp_offset"
    got = pose_vector_to_matrix(np.asarray(merged["tcp_offset"], dtype=np.float64))
    assert np.allclose(got, tcp, atol=1e-9), (obj, sensor, merged["tcp_offset"])


def test_node_parameters_merge_the_files_in_order(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("n:\n  ros__parameters:\n    x: 1\n    y: [1.0, 2.0]\n    s: {k: 1}\nm: {}\n")
    b.write_text("n:\n  ros__parameters:\n    x: 2\n")
    assert node_parameters([a, b], "n") == {"x": 2, "y": [1.0, 2.0], "s": {"k": 1}}
    assert node_parameters([a, b], "other") == {}
    with pytest.raises(ParameterFileError, match="m has no ros__parameters"):
        node_parameters([a], "m")
    sim = node_parameters(parameter_files("sim", "mug", "lidar"), "voa_actor")
    assert sim["execution"] == "ur" and sim["update_function"] == "auto"
