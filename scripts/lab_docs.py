#!/usr/bin/env python3
"""The generated parts of docs/lab.md: the top view of the cell and the per-object table.

    python scripts/lab_docs.py                       # docs/figures/lab_cell.png + the table
    python scripts/lab_docs.py --artifact DIR ...    # the sensor configurations of artifacts
    python scripts/lab_docs.py --check               # exit 1 if the table in lab.md is stale

Sources (nothing is typed twice): the actor arm's ``base_in_world`` from
``voa_bringup/config/lab.yaml``; each object's lab spec ``voa_core/specs/<obj>_lidar_2fg7.yaml``
(drop point, the LDS-01 ring: distance, height, count, start angle; the gripper and its
mounting) and ``<obj>_depth_2fg7.yaml`` (the camera arm's base); the TCP of each 2FG7 mounting
from ``voa_bringup/config/grippers/``; width ranges from ``voa_core.grasps.GRIPPERS``. With
``--artifact`` the sensor poses are the artifact's own (``sensor_poses``, any sensor).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "ros2_ws" / "src" / "voa_core" / "voa_core" / "specs"
CONFIG = ROOT / "ros2_ws" / "src" / "voa_bringup" / "config"
LAB_MD = ROOT / "docs" / "lab.md"
FIGURE = ROOT / "docs" / "figures" / "lab_cell.png"
OBJECTS = ("marker", "endstop_holder", "mouse", "mug", "spray_flask")
BEGIN, END = "<!-- objects:begin (scripts/lab_docs.py) -->", "<!-- objects:end -->"
#: UR5e reach (m), datasheet: 850 mm from the base axis.
UR5E_REACH_M = 0.85


def _lab_base() -> tuple[float, float, float, float]:
    lab = yaml.safe_load((CONFIG / "lab.yaml").read_text())
    bx, by, bz, yaw = lab["/**/voa_actor"]["ros__parameters"]["base_in_world"]
    return float(bx), float(by), float(bz), float(yaw)


def _tcp(mounting: str) -> list[float]:
    g = yaml.safe_load((CONFIG / "grippers" / f"{mounting}.yaml").read_text())
    return [float(v) for v in g["/**/voa_actor"]["ros__parameters"]["tcp_offset"]]


def _raw(name: str) -> dict:
    return yaml.safe_load((SPECS / f"{name}.yaml").read_text())


def _ring(spec: dict) -> dict:
    ring = {"start_angle": 0.0, **(spec["sensor"].get("ring") or {})}
    return ring


def object_table() -> str:
    """The Markdown table of the objects (lab specs against the shipped ones)."""
    from voa_core.grasps import GRIPPERS

    rows = [
        "| object | lab specs | 2FG7 mounting | width range | TCP z (tool0) | shipped specs' "
        "gripper | drop point | LDS-01 ring: n, radius, height |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for obj in OBJECTS:
        lab = _raw(f"{obj}_lidar_2fg7")
        shipped = _raw(f"{obj}_lidar")
        mount = lab["gripper"]["name"]
        g = GRIPPERS[mount]
        ring = _ring(lab)
        side = "inward" if mount.endswith("_inward") else "outward"
        rows.append(
            f"| {obj} | `{obj}_lidar_2fg7`, `{obj}_depth_2fg7` | {side} (`{mount}`) | "
            f"{g.min_width * 1000:.0f}-{g.max_width * 1000:.0f} mm | {_tcp(mount)[2]:.3f} m | "
            f"`{shipped['gripper']['name']}` | ({lab['drop_point'][0]:g}, "
            f"{lab['drop_point'][1]:g}) m | {ring['n']}, {ring['distance']:g} m, "
            f"{ring['height']:g} m |"
        )
    return "\n".join(rows)


def _configs_from_specs() -> list[tuple[str, np.ndarray, str]]:
    from voa_core.sensor_configs import lidar_ring

    out = []
    for obj in OBJECTS:
        spec = _raw(f"{obj}_lidar_2fg7")
        ring = _ring(spec)
        poses = lidar_ring(
            spec["drop_point"],
            ring["distance"],
            float(spec.get("table_z", 0.0)) + ring["height"],
            ring["n"],
            ring["start_angle"],
        )
        out.append((f"{obj} (LDS-01)", poses, "lidar"))
    return out


def _configs_from_artifacts(paths: list[str]) -> list[tuple[str, np.ndarray, str]]:
    from voa_core.artifact import load_artifact

    out = []
    for p in paths:
        m = load_artifact(p)
        label = f"{m.object_id} ({m.sensor_type}, {Path(p).name})"
        out.append((label, m.sensor_poses, m.sensor_type))
    return out


def figure(path: Path, artifacts: list[str]) -> Path:
    """The top view of the cell: world, the actor base and reach, the drop point, the sensor
    configurations with their +x heading and height, the camera arm's base."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bx, by, _bz, byaw = _lab_base()
    fig, ax = plt.subplots(figsize=(8.5, 8.5))
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    # world frame at the origin (the table surface, z up)
    ax.annotate("", (0.12, 0), (0, 0), arrowprops={"arrowstyle": "->", "color": "r", "lw": 2})
    ax.annotate("", (0, 0.12), (0, 0), arrowprops={"arrowstyle": "->", "color": "g", "lw": 2})
    ax.text(0.01, -0.04, "world (0, 0)\nx red, y green", fontsize=8)
    # actor base, its x axis and reach
    ax.plot(bx, by, "ks", ms=12)
    ax.annotate(
        "",
        (bx + 0.12 * math.cos(byaw), by + 0.12 * math.sin(byaw)),
        (bx, by),
        arrowprops={"arrowstyle": "->", "color": "k", "lw": 2},
    )
    base_label = f"actor UR5e base ({bx:g}, {by:g})\nyaw {math.degrees(byaw):.0f} deg (x axis)"
    ax.text(bx + 0.03, by - 0.06, base_label, fontsize=8)
    ax.add_patch(plt.Circle((bx, by), UR5E_REACH_M, fill=False, ls=":", color="k"))
    drops = set()
    configs = _configs_from_artifacts(artifacts) if artifacts else _configs_from_specs()
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, poses, sensor) in enumerate(configs):
        c = colors[i % len(colors)]
        xy = poses[:, :2, 3]
        heading = poses[:, :2, 0] if sensor == "lidar" else poses[:, :2, 2]  # +x / optical z
        ax.quiver(xy[:, 0], xy[:, 1], heading[:, 0], heading[:, 1], color=c, scale=18,
                  width=0.004, label=f"{label}: {len(xy)} configs, "
                  f"height {float(np.median(poses[:, 2, 3])):.3f} m")  # fmt: skip
        for k, (x, y) in enumerate(xy):
            ax.text(x, y, f" {k}", fontsize=6, color=c)
    for obj in OBJECTS:
        d = tuple(_raw(f"{obj}_lidar_2fg7")["drop_point"])
        drops.add(d)
        depth = _raw(f"{obj}_depth_2fg7")["sensor"].get("arm") or {}
        if "base_xyz" in depth:
            cx, cy = depth["base_xyz"][:2]
            ax.plot(cx, cy, "D", color="gray", ms=9)
            ax.text(cx + 0.02, cy + 0.02, f"camera arm base ({cx:g}, {cy:g})", fontsize=7)
    for d in drops:
        ax.plot(*d, "kx", ms=14, mew=2)
        ax.text(d[0] + 0.02, d[1] - 0.05, f"drop point ({d[0]:g}, {d[1]:g})", fontsize=8)
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_title("VOA-Grasp lab cell, top view (lab.yaml + lab specs; scripts/lab_docs.py)")
    ax.legend(loc="lower left", fontsize=7)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _with_table(md: str) -> str:
    if BEGIN not in md or END not in md:
        raise SystemExit(f"{LAB_MD}: markers {BEGIN!r} ... {END!r} missing")
    head, rest = md.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{object_table()}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--artifact", action="append", default=[], help="artifact folder(s)")
    ap.add_argument("--out", default=str(FIGURE), help="figure path")
    ap.add_argument("--check", action="store_true", help="only check the table in lab.md")
    args = ap.parse_args(argv)
    md = LAB_MD.read_text()
    new = _with_table(md)
    if args.check:
        if new != md:
            print(f"{LAB_MD}: the object table is stale (python scripts/lab_docs.py)")
            return 1
        return 0
    LAB_MD.write_text(new)
    print(f"wrote the object table into {LAB_MD.relative_to(ROOT)}")
    print(f"wrote {figure(Path(args.out), args.artifact)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
