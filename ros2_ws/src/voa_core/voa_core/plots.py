"""``voa show``: a text summary of an artifact and PNG plots (matplotlib, Agg backend).

Plots written by :func:`write_plots`:

- ``stable_poses.png``: gallery of the most probable categories (mesh silhouettes seen from
  the side, world x-z projection of the faces, with P(c));
- ``grasp_scores.png``: heatmap of gamma (poses x grasps);
- ``sensor_configs.png``: top view of the sensor poses around the object at the drop point
  (lidar: laser positions and headings; depth: camera centres and optical axes) plus, for the
  depth camera, a side view;
- ``observations.png``: predicted observations for a few poses from the first configuration
  (lidar: scan points in the laser frame; depth: images);
- ``similarity_<name>.png``: the similarity matrix of the first configuration per function.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .lidar_prediction import beam_angles

__all__ = ["summary", "write_plots"]


def summary(model: Any) -> str:
    """Human-readable multi-line summary of an :class:`~voa_core.artifact.ObjectModel`."""
    lines = [
        f"object model: {model.object_id} ({model.sensor_type})"
        + (f" at {model.path}" if model.path is not None else ""),
        f"  mesh: {len(model.mesh.faces)} faces, extents "
        f"{np.round(model.mesh.extents, 4).tolist()} m, watertight={model.mesh.is_watertight}",
        f"  stable categories C={len(model.stable)}: P(c) = "
        + ", ".join(f"{p:.3f}" for p in model.stable.probabilities[:8])
        + (" ..." if len(model.stable) > 8 else ""),
        f"  poses P={model.n_poses} (weights sum {float(np.sum(model.pose_set.weights)):.3f}), "
        f"drop point {np.round(model.poi[:2], 3).tolist()} m",
        f"  grasps G={model.n_grasps} with {model.gripper.name}, widths "
        f"{np.round(model.grasps.widths, 3).tolist()} m",
        f"  grasp scores (source {model.grasp_score_source}; spec provider "
        f"{model.grasp_provider.get('provider', '?')}): mean "
        f"{float(np.mean(model.grasp_scores)):.3f}, best expected "
        f"{float(np.max(np.asarray(model.pose_set.weights) @ model.grasp_scores)):.3f}",
        f"  sensor configurations X={model.n_configs}",
        f"  observations {tuple(model.observations.shape)} {model.observations.dtype}",
    ]
    for name, s in model.similarity.items():
        lines.append(f"  similarity {name}: {tuple(s.shape)} mean {float(np.mean(s)):.3f}")
    return "\n".join(lines)


def _stable_gallery(model: Any, path: Path, max_n: int = 8) -> None:
    n = min(len(model.stable), max_n)
    fig, axes = plt.subplots(1, n, figsize=(2.2 * n, 2.6), squeeze=False)
    v, f = np.asarray(model.mesh.vertices), np.asarray(model.mesh.faces)
    for i in range(n):
        t = model.stable.transforms[i]
        w = v @ t[:3, :3].T + t[:3, 3]
        ax = axes[0, i]
        tri = w[f][:, :, [0, 2]]
        from matplotlib.collections import PolyCollection

        ax.add_collection(PolyCollection(tri, facecolor="tab:blue", edgecolor="none", alpha=0.25))
        ax.axhline(model.table_z, color="k", lw=0.8)
        ax.set_xlim(w[:, 0].min() - 0.01, w[:, 0].max() + 0.01)
        ax.set_ylim(model.table_z - 0.005, w[:, 2].max() + 0.01)
        ax.set_aspect("equal")
        ax.set_title(f"c={i}  P={model.stable.probabilities[i]:.3f}", fontsize=8)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"{model.object_id}: stable poses (side view, x-z)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _grasp_heatmap(model: Any, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(max(4, 0.4 * model.n_grasps + 2), 5))
    im = ax.imshow(
        model.grasp_scores, aspect="auto", vmin=0, vmax=1, cmap="viridis", interpolation="nearest"
    )
    ax.set_xlabel("grasp g")
    ax.set_ylabel("pose p")
    ax.set_title(f"{model.object_id}: grasp scores gamma(g, p)")
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _sensor_configs(model: Any, path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    t0 = model.pose_transforms[0]
    w = np.asarray(model.mesh.vertices) @ t0[:3, :3].T + t0[:3, 3]
    pos = model.sensor_poses[:, :3, 3]
    fwd = model.sensor_poses[:, :3, 0 if model.sensor_type == "lidar" else 2]
    for ax, (a, b), lab in ((axes[0], (0, 1), ("x", "y")), (axes[1], (0, 2), ("x", "z"))):
        ax.scatter(w[:, a], w[:, b], s=1, c="tab:gray", label="object (pose 0)")
        ax.scatter(pos[:, a], pos[:, b], c="tab:red", s=20, label=model.sensor_type)
        ax.quiver(
            pos[:, a],
            pos[:, b],
            0.08 * fwd[:, a],
            0.08 * fwd[:, b],
            color="tab:red",
            angles="xy",
            scale_units="xy",
            scale=1.0,
            width=0.004,
        )
        for i, p in enumerate(pos):
            ax.annotate(str(i), (p[a], p[b]), fontsize=7)
        ax.scatter([model.poi[a]], [model.poi[b]], marker="x", c="k", label="drop point")
        ax.set_xlabel(f"world {lab[0]} [m]")
        ax.set_ylabel(f"world {lab[1]} [m]")
        ax.set_aspect("equal")
    axes[0].legend(fontsize=7, loc="upper right")
    axes[0].set_title("top view")
    axes[1].set_title("side view")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _observations(model: Any, path: Path, n: int = 4) -> None:
    n = min(n, model.n_poses)
    obs = np.asarray(model.observations[0, :n])
    if model.sensor_type == "lidar":
        fig, ax = plt.subplots(figsize=(5.5, 5))
        if model.lidar is not None:
            ang = model.lidar.angle_min + np.arange(obs.shape[-1]) * model.lidar.angle_increment
        else:
            ang = beam_angles()
        pts = []
        for j in range(n):
            r = obs[j]
            ok = np.isfinite(r)
            xy = np.stack([r[ok] * np.cos(ang[ok]), r[ok] * np.sin(ang[ok])], axis=-1)
            pts.append(xy)
            ax.plot(xy[:, 0], xy[:, 1], ".", ms=5, label=f"pose {j} ({int(ok.sum())} beams)")
        allp = np.concatenate(pts) if pts else np.zeros((0, 2))
        if len(allp):  # zoom on the returns; the laser sits at the origin of this frame
            lo, hi = allp.min(axis=0) - 0.02, allp.max(axis=0) + 0.02
            half = 0.5 * float(np.max(hi - lo))
            mid = 0.5 * (lo + hi)
            ax.set_xlim(mid[0] - half, mid[0] + half)
            ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_aspect("equal")
        ax.set_xlabel("laser x [m] (laser at the origin)")
        ax.set_ylabel("laser y [m]")
        ax.legend(fontsize=7)
        ax.set_title(f"{model.object_id}: predicted scans, configuration 0")
    else:
        fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 2.6), squeeze=False)
        for j in range(n):
            im = axes[0, j].imshow(np.where(obs[j] > 0, obs[j], np.nan), cmap="viridis")
            axes[0, j].set_title(f"pose {j}", fontsize=8)
            fig.colorbar(im, ax=axes[0, j], fraction=0.046)
        fig.suptitle(f"{model.object_id}: predicted depth [m], configuration 0", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _similarity(model: Any, name: str, path: Path) -> None:
    s = np.asarray(model.similarity[name][0])
    fig, ax = plt.subplots(figsize=(5, 4.5))
    im = ax.imshow(s, vmin=0, vmax=1, cmap="magma", interpolation="nearest")
    ax.set_xlabel("hypothesis pose j")
    ax.set_ylabel("true pose k")
    ax.set_title(f"{name}, configuration 0")
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_plots(model: Any, out_dir: str | Path) -> list[Path]:
    """Write the PNG plots of the module docstring into ``out_dir``; returns their paths."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    paths = [
        d / "stable_poses.png",
        d / "grasp_scores.png",
        d / "sensor_configs.png",
        d / "observations.png",
    ]
    _stable_gallery(model, paths[0])
    _grasp_heatmap(model, paths[1])
    _sensor_configs(model, paths[2])
    _observations(model, paths[3])
    for name in model.similarity:
        p = d / f"similarity_{name}.png"
        _similarity(model, name, p)
        paths.append(p)
    return paths
