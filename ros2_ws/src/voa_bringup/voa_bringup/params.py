"""The parameter files of a set-up: the one source of node parameters.

``sim.launch.py``, ``lab.launch.py``, ``make demo`` and the node-graph tests all start the nodes
with the files named here, in this order (a later file overrides an earlier one):

1. ``config/<setup>.yaml`` (``sim`` or ``lab``): addresses, ports, movers, timeouts;
2. ``config/objects/<object>_<sensor>.yaml``: the update function and the sensing cost;
3. simulation only: ``config/objects/sim/<object>_<sensor>.yaml``: the simulated gripper's TCP
   (the actor's ``tcp_offset``; the simulator picks the gripper from the artifact, and a test
   checks each literal against the simulator's own ``tcp_offset``);
   lab only: ``config/grippers/<gripper>.yaml``: the lab gripper's TCP for the finger mounting
   the artifact was built for (``gripper.name`` of its ``model.yaml``: the 2FG7 with fingers
   inward or outward). One file per mounting, the one source of the lab TCP.

Callers add only what must differ per run (``artifact_dir``, output paths, test ports and
timeouts) as overrides. A missing file or artifact is an error, never a warning.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "LAB_GRIPPERS",
    "OBJECTS",
    "SENSORS",
    "SETUPS",
    "ParameterFileError",
    "artifact_gripper",
    "check_artifact",
    "config_dir",
    "node_parameters",
    "node_section",
    "parameter_files",
    "params_file_args",
]

OBJECTS = ("mug", "marker", "spray_flask", "mouse", "endstop_holder")
SENSORS = ("lidar", "depth")
SETUPS = ("sim", "lab")
#: The lab's gripper mountings (spec ``gripper.name``): the OnRobot 2FG7 with its fingers
#: mounted inward (1-39 mm) or outward (35-73 mm); each has ``config/grippers/<name>.yaml``.
LAB_GRIPPERS = ("onrobot_2fg7_inward", "onrobot_2fg7")


class ParameterFileError(FileNotFoundError):
    """A parameter file or artifact a launch needs does not exist (or is not valid)."""


def config_dir() -> Path:
    """The ``config`` folder of voa_bringup: the source tree's (editable install, the tests)
    or, when the package is installed (colcon, apt), ``share/voa_bringup/config``."""
    source = Path(__file__).resolve().parents[1] / "config"
    if (source / "sim.yaml").exists():
        return source
    # Installed: the package data lives in the ament index's share folder, not next to the code.
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("voa_bringup")) / "config"


def parameter_files(
    setup: str,
    object_name: str,
    sensor: str,
    config: Path | None = None,
    gripper: str | None = None,
) -> list[Path]:
    """The YAML files of ``setup`` ("sim" or "lab") for ``object_name`` seen by ``sensor``.

    Parameters
    ----------
    setup : "sim" or "lab".
    object_name : object id, e.g. "mug" (one of the files in ``config/objects``).
    sensor : "lidar" or "depth".
    config : the config folder; default :func:`config_dir`.
    gripper : lab only: the artifact's gripper (:func:`artifact_gripper`); adds
        ``config/grippers/<gripper>.yaml`` (the lab TCP of that finger mounting). A gripper
        the lab does not have is an error naming the ones it has.

    Returns
    -------
    The existing files, in override order (later files win).

    Raises
    ------
    ParameterFileError
        If ``setup`` is unknown or a file is missing (the message lists the objects that
        have files).
    """
    if setup not in SETUPS:
        raise ParameterFileError(f"unknown set-up {setup!r} (valid: {', '.join(SETUPS)})")
    root = config_dir() if config is None else Path(config)
    stem = f"{object_name}_{sensor}"
    files = [root / f"{setup}.yaml", root / "objects" / f"{stem}.yaml"]
    if setup == "sim":
        files.append(root / "objects" / "sim" / f"{stem}.yaml")
    elif gripper is not None:
        if gripper not in LAB_GRIPPERS:
            raise ParameterFileError(
                f"the artifact of {stem} was built for the gripper {gripper!r}, which the lab "
                f"does not have (lab grippers: {', '.join(LAB_GRIPPERS)}): build the lab "
                f"artifact, `voa prepare {stem}_2fg7 --out <folder>` (docs/lab.md)"
            )
        files.append(root / "grippers" / f"{gripper}.yaml")
    missing = [f for f in files if not f.is_file()]
    if missing:
        have = sorted(p.stem for p in (root / "objects").glob("*.yaml"))
        raise ParameterFileError(
            f"no parameter file {', '.join(str(f) for f in missing)} for object "
            f"{object_name!r} with sensor {sensor!r}; object_sensor pairs with files: "
            f"{', '.join(have) or 'none'}"
        )
    return files


def check_artifact(
    path: str | Path, object_name: str | None = None, sensor: str | None = None
) -> Path:
    """``path`` if it holds an artifact (``model.yaml`` from ``voa prepare``) of
    ``object_name`` and ``sensor`` (when given), else an error naming what is there."""
    p = Path(path).expanduser()
    meta_path = p / "model.yaml"
    if not meta_path.is_file():
        raise ParameterFileError(
            f"artifact_dir {str(p)!r} holds no artifact (no model.yaml): build it with "
            f"`voa prepare <spec> --out {p}` or pass artifact_dir:=<folder>"
        )
    try:
        meta = yaml.safe_load(meta_path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ParameterFileError(f"{meta_path}: not YAML ({exc})") from exc
    if not isinstance(meta, dict):
        raise ParameterFileError(f"{meta_path}: not a mapping")
    for field, want in (("object_id", object_name), ("sensor_type", sensor)):
        have = meta.get(field)
        if want is not None and have != want:
            raise ParameterFileError(
                f"artifact_dir {str(p)!r} is an artifact of {meta.get('object_id')!r} with "
                f"sensor {meta.get('sensor_type')!r}, not {want!r} ({field}): pass the "
                f"artifact_dir of {object_name}_{sensor}"
            )
    return p


def artifact_gripper(path: str | Path) -> str:
    """The gripper name an artifact was built for (``gripper.name`` of its ``model.yaml``)."""
    meta_path = Path(path).expanduser() / "model.yaml"
    try:
        meta = yaml.safe_load(meta_path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterFileError(f"{meta_path}: unreadable ({exc})") from exc
    g = meta.get("gripper") if isinstance(meta, dict) else None
    if not isinstance(g, dict) or not isinstance(g.get("name"), str):
        raise ParameterFileError(f"{meta_path}: no gripper.name")
    return str(g["name"])


def node_parameters(files: list[Path] | list[str], node: str) -> dict[str, Any]:
    """The parameters ``files`` set for ``node`` (its section's ``ros__parameters``), merged
    in order (a later file wins), nested maps kept as they are (launch_ros flattens them to
    dotted names).

    The launch files pass these dicts instead of the file paths, so what a node gets does not
    depend on how rcl matches a file's node keys (``/**/voa_actor`` matches ``/cell1/voa_actor``;
    a plain ``voa_actor`` would only match ``/voa_actor``).

    Raises
    ------
    ParameterFileError
        If a file is not a mapping of node sections with ``ros__parameters`` mappings.
    """
    merged: dict[str, Any] = {}
    for f in files:
        data = yaml.safe_load(Path(f).read_text()) or {}
        if not isinstance(data, dict):
            raise ParameterFileError(f"{f}: not a mapping of node names")
        section = node_section(data, node)
        if section is None:
            continue
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise ParameterFileError(f"{f}: {node} has no ros__parameters mapping")
        merged.update(params)
    return merged


def node_section(data: dict[str, Any], node: str) -> Any:
    """The section of ``node`` in a parameter file's mapping: ``/**/<node>`` (our files: it
    matches the node in any namespace, so ``ros2 run ... -r __ns:=/cell1 --params-file`` applies
    them too) or a plain ``<node>`` (root namespace only, as rcl reads it); None if absent."""
    return data.get(f"/**/{node}", data.get(node))


def params_file_args(files: list[Path]) -> list[str]:
    """``--params-file`` arguments for ``--ros-args`` (files in override order)."""
    args: list[str] = []
    for f in files:
        args += ["--params-file", str(f)]
    return args
