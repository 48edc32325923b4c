"""docker/compose.yaml for a lab day (#26 finding 6), checked without a Docker engine.

The rules: no ``${VAR:?}`` (compose interpolates every service, so ``run sim`` would need the
lab's addresses), the lab bags land in a mounted folder, ``ipc: host`` (Fast DDS shared memory
with the host's tools), and no ``devices:`` entry that fails when the LDS-01 is unplugged. When
a compose binary is installed (``docker-compose`` v1 from Debian, or ``docker compose``), its
``config`` must accept the file for each service without ROBOT_IP / GRIPPER_IP set.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

COMPOSE = Path(__file__).resolve().parents[1] / "docker" / "compose.yaml"


def _services() -> dict:
    return yaml.safe_load(COMPOSE.read_text())["services"]


def test_no_required_variable_stops_the_sim_service() -> None:
    code = "\n".join(line.split("#", 1)[0] for line in COMPOSE.read_text().splitlines())
    assert not re.search(r"\$\{[A-Z_]+:\?", code), "a ${VAR:?} aborts `run sim` without it"
    lab = _services()["lab"]
    script = " ".join(lab["command"])
    # The lab service checks its addresses itself, at its own start.
    assert 'test -n "$$ROBOT_IP"' in script and 'test -n "$$GRIPPER_IP"' in script
    assert "robot_ip:=$$ROBOT_IP" in script and "gripper_ip:=$$GRIPPER_IP" in script


def test_lab_bags_are_written_to_a_mounted_folder() -> None:
    lab = _services()["lab"]
    data = lab["environment"]["VOA_DATA_DIR"]
    mounts = {v.split(":")[-1]: v for v in lab["volumes"]}
    assert data in mounts, f"VOA_DATA_DIR {data} is not a mounted folder: {lab['volumes']}"
    assert "execution:=$$EXECUTION" in " ".join(lab["command"])  # EXECUTION=dry_run works


def test_host_tools_get_data_shared_memory() -> None:
    for name, svc in _services().items():
        assert svc.get("network_mode") == "host", name
        assert svc.get("ipc") == "host", f"{name}: without ipc: host, host tools get no data"


def test_an_unplugged_lidar_does_not_stop_the_container() -> None:
    lab = _services()["lab"]
    assert "devices" not in lab, "devices: /dev/lds01 fails when the LDS-01 is unplugged"
    assert "/dev:/dev" in lab["volumes"]
    assert any(r.startswith("c 188:") for r in lab["device_cgroup_rules"])  # ttyUSB*


def _compose_binary() -> list[str] | None:
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    if shutil.which("docker"):
        ok = subprocess.run(["docker", "compose", "version"], capture_output=True)
        if ok.returncode == 0:
            return ["docker", "compose"]
    return None


@pytest.mark.parametrize("service", ["sim", "lab"])
def test_compose_config_accepts_each_service_without_robot_addresses(service: str) -> None:
    binary = _compose_binary()
    if binary is None:
        pytest.skip("no compose binary installed (the rules above still ran)")
    env = {k: v for k, v in os.environ.items() if k not in ("ROBOT_IP", "GRIPPER_IP")}
    res = subprocess.run(
        [*binary, "-f", str(COMPOSE), "config", "--services"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    assert service in res.stdout.split()
    full = subprocess.run(
        [*binary, "-f", str(COMPOSE), "config"], capture_output=True, text=True, env=env
    )
    assert full.returncode == 0, full.stderr
    assert yaml.safe_load(full.stdout)["services"][service]["ipc"] == "host"
