"""A lab day's files: the data folder, one bag per launch, the session file (no ROS).

``lab.launch.py`` writes ``<data_dir>/session.yaml`` when it starts (the bag it records, the
artifact, object, sensor, namespace, device addresses, execution mode); the operator's
``voa lab`` commands read it, so they need no arguments, and add the episodes they start and
the true poses they label. A second launch on the same day gets a new bag folder (a UTC time
stamp, ``_2``, ``_3``, ... if two launches share a second) and a new session file; the previous
session is kept as ``sessions/<bag name>.yaml``.

``data_dir``: the ``data_dir:=`` launch argument, else ``$VOA_DATA_DIR``, else ``~/voa_data``.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "DATA_DIR_ENV",
    "SESSION_FILE",
    "SessionError",
    "default_data_dir",
    "new_bag_path",
    "new_episode_id",
    "read_session",
    "update_session",
    "write_session",
]

DATA_DIR_ENV = "VOA_DATA_DIR"
SESSION_FILE = "session.yaml"


class SessionError(FileNotFoundError):
    """No session file (nothing launched with this data folder) or an unreadable one."""


def default_data_dir(value: str | os.PathLike[str] | None = None) -> Path:
    """``value`` if given, else ``$VOA_DATA_DIR``, else ``~/voa_data`` (expanded)."""
    chosen = str(value) if value else os.environ.get(DATA_DIR_ENV) or "~/voa_data"
    return Path(chosen).expanduser()


def _stamp(now: float | None) -> time.struct_time:
    return time.gmtime(time.time() if now is None else now)


def new_bag_path(data_dir: Path, obj: str, sensor: str, now: float | None = None) -> Path:
    """A bag folder under ``data_dir`` that does not exist yet:
    ``<data_dir>/<YYYYmmdd_HHMMSS>_<object>_<sensor>`` (UTC), with ``_2``, ``_3``, ... when
    that name is taken (two launches in one second)."""
    base = f"{time.strftime('%Y%m%d_%H%M%S', _stamp(now))}_{obj}_{sensor}"
    path = Path(data_dir) / base
    k = 2
    while path.exists():
        path = Path(data_dir) / f"{base}_{k}"
        k += 1
    return path


def new_episode_id(obj: str, taken: set[str] | list[str], now: float | None = None) -> str:
    """``<object>-lab-<YYYYmmdd>-<HHMMSS>`` (UTC), with ``-2``, ``-3``, ... if taken."""
    base = f"{obj}-lab-{time.strftime('%Y%m%d-%H%M%S', _stamp(now))}"
    have = set(taken)
    out, k = base, 2
    while out in have:
        out, k = f"{base}-{k}", k + 1
    return out


def write_session(data_dir: Path, info: dict[str, Any]) -> Path:
    """Start a new session file (the previous one is kept under ``sessions/``)."""
    data_dir = Path(data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    path = data_dir / SESSION_FILE
    if path.is_file():
        try:
            old = yaml.safe_load(path.read_text()) or {}
            name = Path(str(old.get("bag") or "session")).name
        except yaml.YAMLError:
            name = "unreadable"
        keep = data_dir / "sessions"
        keep.mkdir(exist_ok=True)
        target, k = keep / f"{name}.yaml", 2
        while target.exists():
            target, k = keep / f"{name}_{k}.yaml", k + 1
        path.replace(target)
    body = {"episodes": [], **info}
    _write(path, body)
    return path


def read_session(data_dir: Path) -> dict[str, Any]:
    """The current session of ``data_dir``."""
    path = Path(data_dir) / SESSION_FILE
    if not path.is_file():
        raise SessionError(
            f"no session in {data_dir} ({SESSION_FILE} missing): start the lab first "
            f"(`ros2 launch voa_bringup lab.launch.py ...`) with the same data_dir "
            f"(default ${DATA_DIR_ENV} or ~/voa_data), or pass --data-dir"
        )
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise SessionError(f"{path}: not YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise SessionError(f"{path}: not a mapping")
    data.setdefault("episodes", [])
    return data


def update_session(data_dir: Path, **changes: Any) -> dict[str, Any]:
    """Read, apply ``changes`` (top-level keys), write back; returns the new session."""
    data = read_session(data_dir)
    data.update(changes)
    _write(Path(data_dir) / SESSION_FILE, data)
    return data


def _write(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(data, sort_keys=False))
    tmp.replace(path)
