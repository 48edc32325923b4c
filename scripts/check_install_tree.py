"""Check a colcon install tree of ros2_ws/src against the sources (run by scripts/colcon_build.sh).

Run it inside the install tree's environment (``source install/setup.bash`` on top of the
underlay). It checks, for every package of the workspace:

- ``share/<pkg>/package.xml`` and the ament index marker
  ``share/ament_index/resource_index/packages/<pkg>`` are installed;
- every file of setup.cfg's ``[options.data_files]`` (launch files, config YAML, RViz config) is
  installed where the entry says, with the source's content (a symlink to it in symlink mode);
- every console script is ``lib/<pkg>/<exe>``, executable, its interpreter exists, and its entry
  point loads from this install tree (plain) or from the source tree (symlink), not from the
  project venv's editable installs;
- every executable a launch file starts (``Node(package=..., executable=...)``) of a workspace
  package is installed as ``lib/<pkg>/<exe>``;
- ``voa_interfaces``: its message and service definitions are installed and its Python module
  imports from this install tree.

Prints one line per problem and exits 1 if there is any, else prints a summary and exits 0.
"""

from __future__ import annotations

import argparse
import ast
import configparser
import filecmp
import glob
import importlib
import os
import sys
import xml.etree.ElementTree as ET
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path


def _cfg(pkg_dir: Path) -> configparser.ConfigParser:
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(pkg_dir / "setup.cfg")
    return cfg


def _lines(value: str) -> list[str]:
    return [v.strip() for v in value.strip().splitlines() if v.strip()]


def console_scripts(cfg: configparser.ConfigParser) -> dict[str, str]:
    """``executable -> module:function`` from ``[options.entry_points] console_scripts``."""
    pairs = (
        line.split("=", 1)
        for line in _lines(cfg.get("options.entry_points", "console_scripts", fallback=""))
    )
    return {name.strip(): target.strip() for name, target in pairs}


def launch_nodes(launch_file: Path) -> list[tuple[str, str]]:
    """``(package, executable)`` of every ``Node(...)`` with literal package and executable."""
    found = []
    for call in ast.walk(ast.parse(launch_file.read_text(), filename=str(launch_file))):
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Node":
            kw = {k.arg: k.value for k in call.keywords}
            pkg, exe = kw.get("package"), kw.get("executable")
            if isinstance(pkg, ast.Constant) and isinstance(exe, ast.Constant):
                found.append((str(pkg.value), str(exe.value)))
    return found


def _under(path: Path, root: Path) -> bool:
    return path.resolve().is_relative_to(root.resolve())


def check_package(pkg_dir: Path, install: Path, mode: str, problems: list[str]) -> int:
    """Check one package; appends to ``problems``; returns the number of executables checked."""
    name = ET.parse(pkg_dir / "package.xml").getroot().findtext("name", "").strip()
    prefix = install / name
    for rel in (f"share/{name}/package.xml", f"share/ament_index/resource_index/packages/{name}"):
        if not (prefix / rel).exists():
            problems.append(f"{name}: {rel} not installed")
    if not (pkg_dir / "setup.cfg").exists():
        return 0
    cfg = _cfg(pkg_dir)
    if cfg.has_section("options.data_files"):
        for dest, value in cfg.items("options.data_files"):
            for pattern in _lines(value):
                sources = sorted(glob.glob(str(pkg_dir / pattern)))
                if not sources:
                    problems.append(f"{name}: data_files pattern {pattern!r} matches no file")
                for src in map(Path, sources):
                    if src.is_dir():
                        continue
                    got = prefix / dest / src.name
                    if not got.exists():
                        problems.append(f"{name}: {dest}/{src.name} not installed")
                    elif mode == "symlink" and not (got.is_symlink() and got.samefile(src)):
                        problems.append(f"{name}: {dest}/{src.name} is not a symlink to {src}")
                    elif mode == "plain" and not filecmp.cmp(got, src, shallow=False):
                        problems.append(f"{name}: {dest}/{src.name} differs from {src}")
    scripts = console_scripts(cfg)
    for exe, target in scripts.items():
        path = prefix / "lib" / name / exe
        if not (path.is_file() and os.access(path, os.X_OK)):
            problems.append(f"{name}: executable lib/{name}/{exe} missing or not executable")
            continue
        shebang = path.read_text().splitlines()[0]
        interpreter = shebang[2:].split()[0] if shebang.startswith("#!") else ""
        if not os.access(interpreter, os.X_OK):
            problems.append(f"{name}: lib/{name}/{exe} runs {interpreter!r}, which does not exist")
        _check_entry_point(name, exe, target, pkg_dir, install, mode, problems)
    return len(scripts)


def _check_entry_point(
    name: str, exe: str, target: str, pkg_dir: Path, install: Path, mode: str, problems: list[str]
) -> None:
    try:
        dist = distribution(name)
    except PackageNotFoundError:
        problems.append(f"{name}: no distribution metadata on the path (is setup.bash sourced?)")
        return
    meta = Path(str(dist.locate_file("")))
    if not _under(meta, install / name) and not _under(meta, install.parent / "build" / name):
        problems.append(f"{name}: metadata found at {meta}, not in this build")
    eps = [ep for ep in dist.entry_points if ep.group == "console_scripts" and ep.name == exe]
    if not eps or eps[0].value.replace(" ", "") != target.replace(" ", ""):
        problems.append(f"{name}: console script {exe} -> {target} not in the installed metadata")
        return
    try:
        module = importlib.import_module(eps[0].module)
        eps[0].load()
    except Exception as exc:  # any import error is the finding itself
        problems.append(f"{name}: {exe} does not load: {type(exc).__name__}: {exc}")
        return
    where = Path(module.__file__ or "")
    expected = install / name if mode == "plain" else pkg_dir
    # symlink mode: the module file is the source itself, or a symlink into it.
    if not (_under(where, expected) or (mode == "plain" and where.is_relative_to(install))):
        problems.append(f"{name}: {exe} loads {eps[0].module} from {where}, not from {expected}")


def check_interfaces(src: Path, install: Path, problems: list[str]) -> None:
    pkg = src / "voa_interfaces"
    for kind in ("msg", "srv"):
        for definition in sorted((pkg / kind).glob(f"*.{kind}")):
            rel = Path("share/voa_interfaces") / kind / definition.name
            if not (install / "voa_interfaces" / rel).exists():
                problems.append(f"voa_interfaces: {rel} not installed")
    for module in ("voa_interfaces.msg", "voa_interfaces.srv"):
        try:
            where = Path(importlib.import_module(module).__file__ or "")
        except Exception as exc:  # the finding itself
            problems.append(f"voa_interfaces: {module} does not import: {exc}")
            continue
        if not where.is_relative_to(install / "voa_interfaces"):
            problems.append(f"voa_interfaces: {module} imports from {where}, not the install tree")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--install", type=Path, required=True, help="colcon install base")
    ap.add_argument("--src", type=Path, required=True, help="the workspace's src folder")
    ap.add_argument("--mode", choices=("plain", "symlink"), required=True)
    a = ap.parse_args(argv)
    install, src = a.install.absolute(), a.src.absolute()
    problems: list[str] = []
    packages = sorted(p for p in src.iterdir() if (p / "package.xml").is_file())
    if not packages:
        problems.append(f"no package in {src}")
    executables = sum(check_package(p, install, a.mode, problems) for p in packages)
    check_interfaces(src, install, problems)
    workspace = {p.name for p in packages}
    launched = []
    for launch_file in sorted((install / "voa_bringup/share/voa_bringup/launch").glob("*.py")):
        for pkg, exe in launch_nodes(launch_file):
            if pkg not in workspace:
                continue  # e.g. rviz2: the ROS install's, not this workspace's
            launched.append(f"{pkg}/{exe}")
            if not os.access(install / pkg / "lib" / pkg / exe, os.X_OK):
                problems.append(f"{launch_file.name}: {pkg} {exe}: lib/{pkg}/{exe} not installed")
    if not launched:
        problems.append("no launch file of voa_bringup installed, or none starts a node")
    for p in problems:
        print(f"[install-tree] {p}")
    if problems:
        return 1
    print(
        f"[install-tree] {a.mode}: {len(packages)} packages, {executables} executables load, "
        f"launch files start {len(set(launched))} of them ({', '.join(sorted(set(launched)))})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
