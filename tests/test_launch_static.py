"""Static checks of the launch files (launch/launch_ros are not installable on CI machines).

Every node a launch file starts must exist as a console script of its package, pointing at a
module with ``main()``, and every parameter its YAML files set must be declared by that node.
"""

from __future__ import annotations

import ast
import configparser
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
BRINGUP = SRC / "voa_bringup"
OBJECTS = ("mug", "marker", "spray_flask", "mouse", "endstop_holder")
SENSORS = ("lidar", "depth")
#: Parameters every rclpy node accepts without declaring them.
IMPLICIT = {"use_sim_time"}
DECLARED = re.compile(r"""(?:declare_parameter|_param|\bp)\(\s*["']([A-Za-z_][A-Za-z0-9_]*)["']""")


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
        scripts = _console_scripts(n["package"])
        assert n["executable"] in scripts, f"{n['package']} has no executable {n['executable']}"
        by_name[n["name"]] = _module_source(scripts[n["executable"]])
    yamls = [BRINGUP / "config" / ("sim.yaml" if "sim" in launch_file else "lab.yaml")]
    yamls += [BRINGUP / "config" / "objects" / f"{o}_{s}.yaml" for o in OBJECTS for s in SENSORS]
    for y in yamls:
        for node_name, body in yaml.safe_load(y.read_text()).items():
            if node_name not in by_name:
                continue  # e.g. depth_camera settings when the lidar is launched
            declared = set(DECLARED.findall(by_name[node_name])) | IMPLICIT
            unknown = set(body["ros__parameters"]) - declared
            assert not unknown, f"{y.name}: {node_name} does not declare {sorted(unknown)}"


@pytest.mark.parametrize("launch_file", ["sim.launch.py", "lab.launch.py"])
def test_voa_bringup_depends_on_every_package_it_launches(launch_file: str) -> None:
    launched = {n["package"] for n in _launch_nodes(BRINGUP / "launch" / launch_file)}
    assert launched <= _exec_depends("voa_bringup")


def test_the_lab_launch_needs_no_simulator() -> None:
    launched = {n["package"] for n in _launch_nodes(BRINGUP / "launch" / "lab.launch.py")}
    assert "voa_recording" in launched  # recording works in the lab
    assert "voa_sim_bridge" not in launched


def test_node_names_in_yaml_are_launched_somewhere() -> None:
    launched = {
        n["name"]
        for f in ("sim.launch.py", "lab.launch.py")
        for n in _launch_nodes(BRINGUP / "launch" / f)
    }
    for y in (BRINGUP / "config").rglob("*.yaml"):
        assert set(yaml.safe_load(y.read_text())) <= launched, f"{y} names a node never launched"


@pytest.mark.parametrize("obj", OBJECTS)
@pytest.mark.parametrize("sensor", SENSORS)
def test_object_configs_use_an_update_function_of_their_sensor(obj: str, sensor: str) -> None:
    from voa_core import similarity

    cfg = yaml.safe_load((BRINGUP / "config" / "objects" / f"{obj}_{sensor}.yaml").read_text())
    spec = yaml.safe_load(
        (SRC / "voa_core" / "voa_core" / "specs" / f"{obj}_{sensor}.yaml").read_text()
    )
    for node in ("voa_helper", "voa_actor"):
        name = cfg[node]["ros__parameters"]["update_function"]
        assert similarity.get(name).sensor == sensor
        assert name in spec["similarity"], f"{obj}_{sensor}: the spec does not precompute {name}"
