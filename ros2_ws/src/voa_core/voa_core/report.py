"""Markdown report and PNG plots of an evaluation (``voa evaluate``) and of live episodes.

:func:`write_report` writes into ``OUT``:

- ``report.md``: the settings, any bag damage, Table I per object (lidar error in mm, depth
  IoU), Table II (delta, delta*, A per object and update function, real- and
  predicted-observation variants, with the AVG rows), episode statistics, and the plots;
- ``tables.json``: the same numbers, machine-readable (NaN as null);
- ``plots/*.png`` (matplotlib, Agg backend): per object the grasp-score heatmap
  (``grasp_scores_<obj>.png``), the VOA of every configuration per update function
  (``voa_<obj>.png``), per update function the similarity of the actual observations (rows)
  to the predicted ones (columns) from ``x*`` (``similarity_<obj>_<tau>.png``, the paper's
  figure) and the beliefs before and after the real observation from ``x*`` for the most
  probable true poses (``beliefs_<obj>_<tau>.png``); for episode bags the actor's belief before
  and after assistance (``beliefs_episodes.png``).

:func:`write_episode_report` writes the report of episodes run live on one artifact (``make
demo``): a table row and a plot per episode, and the episode statistics.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from voa_core.artifact import ObjectModel
from voa_core.bags import BagDamage
from voa_core.belief import bayes_update_rows
from voa_core.evaluation import (
    Dataset,
    EpisodeRecord,
    EpisodeStats,
    TableIIRow,
    TableIRow,
    average_rows,
    predicted_similarity,
    real_likelihood,
    real_similarity,
    roman,
)

__all__ = [
    "EvaluationReport",
    "ObjectResult",
    "format_number",
    "grasp_score_at_true_pose",
    "json_safe",
    "write_episode_report",
    "write_report",
]


@dataclass
class ObjectResult:
    """Everything evaluated for one artifact (object + sensor)."""

    model: ObjectModel
    dataset: Dataset | None
    table_one: list[TableIRow]
    table_two: list[TableIIRow]

    @property
    def key(self) -> str:
        """``<object>_<sensor>``, used in file names."""
        return f"{self.model.object_id}_{self.model.sensor_type}"


@dataclass
class EvaluationReport:
    """Inputs of :func:`write_report`."""

    objects: list[ObjectResult] = field(default_factory=list)
    episodes: list[EpisodeRecord] = field(default_factory=list)
    episode_stats: list[EpisodeStats] = field(default_factory=list)
    damage: list[BagDamage] = field(default_factory=list)
    bags: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    title: str = "VOA evaluation"


def format_number(v: Any, digits: int = 2) -> str:
    """Table cell text: fixed ``digits`` decimals, ``-`` for NaN/None."""
    if v is None:
        return "-"
    f = float(v)
    return "-" if not math.isfinite(f) else f"{f:.{digits}f}"


def json_safe(v: Any) -> Any:
    """``v`` with numpy scalars and arrays as plain Python, non-finite floats as None, paths
    as strings and dict keys as strings: what ``json.dumps`` writes as strict JSON."""
    if isinstance(v, np.ndarray):
        return json_safe(v.tolist())
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    if isinstance(v, dict):
        return {str(k): json_safe(x) for k, x in v.items()}
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    return v


# -- plots -------------------------------------------------------------------------------------
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grasp_heatmap(res: ObjectResult, path: Path) -> None:
    plt = _plt()
    g = np.asarray(res.model.grasp_scores)
    fig, ax = plt.subplots(
        figsize=(max(4.0, 0.25 * g.shape[1] + 2), max(3.0, 0.12 * g.shape[0] + 2))
    )
    im = ax.imshow(g, aspect="auto", vmin=0.0, vmax=1.0, cmap="viridis", interpolation="nearest")
    ax.set_xlabel("grasp g")
    ax.set_ylabel("pose p")
    ax.set_title(f"grasp scores Gamma(g, p): {res.model.object_id}")
    fig.colorbar(im, ax=ax, label="success probability")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _voa_bars(res: ObjectResult, path: Path) -> None:
    plt = _plt()
    rows = [r for r in res.table_two if r.variant == res.table_two[0].variant]
    x = np.arange(res.model.n_configs)
    width = 0.8 / max(1, len(rows))
    fig, ax = plt.subplots(figsize=(max(5.0, 0.6 * len(x) + 2), 3.5))
    for i, r in enumerate(rows):
        bars = ax.bar(x + i * width, r.voa, width, label=f"{r.tau} ({r.update_function})")
        bars[r.chosen].set_edgecolor("black")
        bars[r.chosen].set_linewidth(2.0)
    ax.set_xticks(x + width * (len(rows) - 1) / 2, [roman(int(i)) for i in x])
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_xlabel("sensor configuration x (outlined: x* = argmax VOA)")
    ax.set_ylabel("VOA_x")
    ax.set_title(f"VOA per configuration: {res.model.object_id} ({res.model.sensor_type})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _similarity_matrix(res: ObjectResult, row: TableIIRow, path: Path) -> None:
    plt = _plt()
    x = row.chosen
    if res.dataset is not None:
        s, obs = real_similarity(res.model, res.dataset, row.update_function)
        mat = np.where(obs[x][:, None], s[x], np.nan)
        what = "actual observations"
    else:
        mat = predicted_similarity(res.model, row.update_function)[x]
        what = "predicted observations"
    fig, ax = plt.subplots(figsize=(5.5, 4.8))
    im = ax.imshow(mat, vmin=0.0, vmax=1.0, cmap="magma", interpolation="nearest")
    ax.set_xlabel("predicted observation of pose j")
    ax.set_ylabel(f"{what} of true pose k")
    ax.set_title(f"{row.tau} similarity from x* = {roman(x)}: {res.model.object_id}")
    fig.colorbar(im, ax=ax, label="omega")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _beliefs(res: ObjectResult, row: TableIIRow, path: Path, n_show: int = 4) -> None:
    plt = _plt()
    prior = np.asarray(res.model.pose_set.weights, dtype=np.float64)
    prior = prior / prior.sum()
    x = row.chosen
    if res.dataset is not None:
        s, obs = real_likelihood(res.model, res.dataset, row.update_function)
        ks = np.flatnonzero(obs[x])
    else:
        s = predicted_similarity(res.model, row.update_function)
        ks = np.arange(res.model.n_poses)
    ks = ks[np.argsort(-prior[ks], kind="stable")][:n_show]
    fig, axes = plt.subplots(len(ks) or 1, 1, figsize=(7.0, 1.8 * max(1, len(ks))), squeeze=False)
    if len(ks):
        post = bayes_update_rows(prior, s[x, ks]).posterior
        for ax, k, b in zip(axes[:, 0], ks, post, strict=False):
            edges = np.arange(prior.size + 1) - 0.5
            ax.stairs(prior, edges, fill=True, color="lightgrey", label="before (prior)")
            ax.stairs(
                b,
                edges,
                fill=True,
                color="tab:blue",
                alpha=0.7,
                label=f"after observation from {roman(x)}",
            )
            ax.axvline(k, color="tab:red", ls="--", lw=1.0, label="true pose")
            ax.set_ylabel(f"k={k}")
        axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("pose index")
    fig.suptitle(f"beliefs before / after ({row.tau}, {row.variant}): {res.model.object_id}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _episode_beliefs(episodes: Sequence[EpisodeRecord], path: Path, n_show: int = 6) -> bool:
    eps = [e for e in episodes if e.prior is not None and e.posterior is not None][:n_show]
    if not eps:
        return False
    plt = _plt()
    fig, axes = plt.subplots(len(eps), 1, figsize=(7.0, 1.8 * len(eps)), squeeze=False)
    for ax, e in zip(axes[:, 0], eps, strict=False):
        assert e.prior is not None and e.posterior is not None
        edges = np.arange(e.prior.size + 1) - 0.5
        ax.stairs(e.prior, edges, fill=True, color="lightgrey", label="before")
        ax.stairs(e.posterior, edges, fill=True, color="tab:blue", alpha=0.7, label="grasped on")
        if e.true_pose is not None:
            ax.axvline(e.true_pose, color="tab:red", ls="--", lw=1.0, label="true pose")
        ax.set_ylabel(e.episode_id, fontsize=7)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("pose index")
    fig.suptitle("actor beliefs per episode")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


# -- markdown ----------------------------------------------------------------------------------
def _table_one_md(res: ObjectResult) -> list[str]:
    lidar = res.model.sensor_type == "lidar"
    head = (
        "| x | poses | Avg. Err. [mm] | Min. Err. [mm] | Max. Err. [mm] |"
        if lidar
        else "| x | poses | Avg. IoU | Max IoU | Min. IoU |"
    )
    out = [head, "|---|---|---|---|---|"]
    for r in res.table_one:
        a, b = (r.min, r.max) if lidar else (r.max, r.min)
        out.append(
            f"| {r.label} | {r.n_poses} | {format_number(r.mean)} | {format_number(a)} | "
            f"{format_number(b)} |"
        )
    return out


def _table_two_md(rows: Sequence[TableIIRow], avg: Sequence[dict[str, Any]]) -> list[str]:
    out = [
        "| object | tau | update function | x* | real delta | real delta* | real A | "
        "pred. delta | pred. delta* | pred. A |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    keyed: dict[tuple[str, str, str], dict[str, TableIIRow]] = {}
    for r in rows:
        keyed.setdefault((r.object_id, r.sensor_type, r.update_function), {})[r.variant] = r
    for (obj, _, name), v in keyed.items():
        any_row = next(iter(v.values()))
        cells = []
        for variant in ("real", "predicted"):
            row = v.get(variant)
            cells += (
                ["-", "-", "-"]
                if row is None
                else [
                    format_number(row.delta),
                    format_number(row.delta_star),
                    format_number(row.advantage),
                ]
            )
        x = roman(any_row.chosen) + ("" if any_row.assist else " (VOA<=0)")
        out.append(f"| {obj} | {any_row.tau} | {name} | {x} | " + " | ".join(cells) + " |")
    by_tau: dict[str, dict[str, dict[str, Any]]] = {}
    for entry in avg:
        by_tau.setdefault(entry["tau"], {})[entry["variant"]] = entry
    for tau, va in by_tau.items():
        cells = []
        for variant in ("real", "predicted"):
            a = va.get(variant)
            cells += (
                ["-", "-", "-"]
                if a is None
                else [format_number(a[k]) for k in ("delta", "delta_star", "advantage")]
            )
        name = next(iter(va.values()))["update_function"]
        out.append(f"| **AVG** | {tau} | {name} | | " + " | ".join(cells) + " |")
    return out


def _episode_md(stats: Sequence[EpisodeStats]) -> list[str]:
    out = [
        "| object | episodes | assisted | success rate assisted (executed) | success rate "
        "unassisted (executed) | expected score assisted | expected score unassisted | "
        "scored | Gamma at true pose: VOA choice | random configuration | no help | "
        "VOA(x*) | mean VOA |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in stats:
        out.append(
            f"| {s.object_id} | {s.n_episodes} | {s.n_assisted} | "
            f"{format_number(s.success_rate_assisted)} ({s.n_executed_assisted}) | "
            f"{format_number(s.success_rate_unassisted)} ({s.n_executed_unassisted}) | "
            f"{format_number(s.expected_assisted)} | {format_number(s.expected_unassisted)} | "
            f"{s.n_scored} | {format_number(s.score_voa)} | {format_number(s.score_random)} | "
            f"{format_number(s.score_no_help)} | {format_number(s.voa_chosen, 3)} | "
            f"{format_number(s.voa_mean, 3)} |"
        )
    return out


def write_report(out_dir: str | Path, rep: EvaluationReport) -> Path:
    """Write ``report.md``, ``tables.json`` and the plots into ``out_dir``; returns report.md."""
    out = Path(out_dir)
    plots = out / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    md: list[str] = [f"# {rep.title}", ""]
    if rep.bags:
        md += ["Bags: " + ", ".join(f"`{b}`" for b in rep.bags), ""]
    for n in rep.notes:
        md.append(f"- {n}")
    if rep.notes:
        md.append("")
    if rep.damage:
        md += ["## Damaged bags (the readable part was evaluated)", ""]
        md += [f"- {d}" for d in rep.damage]
        md.append("")
    all_rows: list[TableIIRow] = []
    for res in rep.objects:
        all_rows += res.table_two
    avg = average_rows(all_rows)
    if any(r.table_one for r in rep.objects):
        md += ["## Table I: predicted observations against real ones", ""]
        md += [
            "Lidar: mean absolute range error per pose over beams with a return in both scans, "
            "then mean / min / max over poses (mm, lower is better). Depth: IoU of the object "
            "masks (higher is better).",
            "",
        ]
        for res in rep.objects:
            if res.table_one:
                prof = (res.dataset.info or {}).get("twin_profile") if res.dataset else None
                where = f", twin profile `{prof}`" if prof else ""
                md += [f"### {res.model.object_id} ({res.model.sensor_type}){where}", ""]
                md += _table_one_md(res) + [""]
    if all_rows:
        md += ["## Table II: benefit of choosing the configuration by VOA", ""]
        md += [
            "delta, delta* and A at x* = argmax of the predicted VOA; 'real': the actor updates on "
            "the real (dataset) observations, 'pred.': on the artifact's predicted ones.",
            "",
        ]
        md += _table_two_md(all_rows, avg) + [""]
    if rep.episode_stats:
        md += ["## Episodes", ""] + _episode_md(rep.episode_stats) + [""]
    md += ["## Plots", ""]
    for res in rep.objects:
        p = plots / f"grasp_scores_{res.key}.png"
        _grasp_heatmap(res, p)
        md.append(f"![grasp scores {res.key}](plots/{p.name})")
        if res.table_two:
            p = plots / f"voa_{res.key}.png"
            _voa_bars(res, p)
            md.append(f"![VOA {res.key}](plots/{p.name})")
            first_variant = res.table_two[0].variant
            for row in res.table_two:
                if row.variant != first_variant:
                    continue
                p = plots / f"similarity_{res.key}_{row.tau}.png"
                _similarity_matrix(res, row, p)
                md.append(f"![similarity {res.key} {row.tau}](plots/{p.name})")
                p = plots / f"beliefs_{res.key}_{row.tau}.png"
                _beliefs(res, row, p)
                md.append(f"![beliefs {res.key} {row.tau}](plots/{p.name})")
    p = plots / "beliefs_episodes.png"
    if _episode_beliefs(rep.episodes, p):
        md.append(f"![episode beliefs](plots/{p.name})")
    md.append("")
    report = out / "report.md"
    report.write_text("\n".join(md))
    tables = {
        "bags": rep.bags,
        "damage": [str(d) for d in rep.damage],
        "notes": rep.notes,
        "table_one": [
            {
                "object_id": res.model.object_id,
                "sensor_type": res.model.sensor_type,
                "rows": [
                    {
                        "config": r.config,
                        "label": r.label,
                        "n_poses": r.n_poses,
                        "mean": r.mean,
                        "min": r.min,
                        "max": r.max,
                    }
                    for r in res.table_one
                ],
            }
            for res in rep.objects
            if res.table_one
        ],
        "table_two": [
            {
                "object_id": r.object_id,
                "sensor_type": r.sensor_type,
                "tau": r.tau,
                "update_function": r.update_function,
                "variant": r.variant,
                "delta": r.delta,
                "delta_star": r.delta_star,
                "advantage": r.advantage,
                "chosen": r.chosen,
                "assist": r.assist,
                "initial_grasp": r.initial_grasp,
                "voa": r.voa,
                "delta_per_config": r.delta_per_config,
                "delta_star_per_config": r.delta_star_per_config,
                "n_true_poses": r.n_true_poses,
            }
            for r in all_rows
        ],
        "table_two_average": avg,
        "episodes": [s.__dict__ for s in rep.episode_stats],
    }
    (out / "tables.json").write_text(json.dumps(json_safe(tables), indent=1))
    return report


# -- the report of live episodes (make demo) ---------------------------------------------------
def grasp_score_at_true_pose(rec: EpisodeRecord, model: ObjectModel) -> float:
    """``Gamma[k, g]`` of the grasp the episode chose at its true pose ``k`` (NaN if unknown)."""
    if rec.true_pose is None or rec.true_pose < 0 or rec.grasp_index < 0:
        return math.nan
    return float(model.grasp_scores[rec.true_pose, rec.grasp_index])


def _episode_plot(rec: EpisodeRecord, path: Path) -> None:
    """VOA per configuration (the chosen one highlighted) and the actor's beliefs."""
    plt = _plt()
    voa = [] if rec.voa is None else list(rec.voa)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
    axes[0].bar(range(len(voa)), voa, color="tab:blue")
    if rec.chosen_config >= 0:
        axes[0].bar([rec.chosen_config], [voa[rec.chosen_config]], color="tab:orange")
    axes[0].set_xlabel("sensor configuration x")
    axes[0].set_ylabel("VOA (success probability)")
    axes[0].set_title("VOA per configuration")
    axes[1].plot([] if rec.prior is None else rec.prior, label="before", lw=1)
    if rec.posterior is not None:
        axes[1].plot(rec.posterior, label="after", lw=1)
    if rec.true_pose is not None and rec.true_pose >= 0:
        axes[1].axvline(rec.true_pose, color="k", ls=":", label="true (nearest)")
    axes[1].set_xlabel("pose index")
    axes[1].set_ylabel("belief")
    axes[1].legend()
    axes[1].set_title("actor belief")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_episode_report(
    out_dir: str | Path,
    model: ObjectModel,
    records: Sequence[EpisodeRecord],
    stats: Sequence[EpisodeStats] = (),
    bag: Path | None = None,
) -> Path:
    """Report of episodes run live on one artifact (``make demo``); returns ``report.md``.

    Writes into ``out_dir``: ``report.md`` (one table row per episode: true pose, chosen
    configuration, best VOA, expected success without -> with help, grasp, its score at the
    true pose, result; the episode statistics ``stats`` as in ``voa evaluate``; a plot per
    episode), ``<episode_id>.png`` (:func:`_episode_plot`) and ``episodes.json`` (the records,
    NaN as null).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    episodes = [json_safe(asdict(r)) for r in records]
    (out / "episodes.json").write_text(json.dumps(episodes, indent=1))
    lines = [
        f"# VOA-Grasp demo: {model.object_id} with the {model.sensor_type}",
        "",
        f"Artifact: |P| = {model.n_poses} poses, |G| = {model.n_grasps} grasps, "
        f"|X| = {model.n_configs} sensor configurations. Bag: `{bag.name if bag else 'none'}`.",
        "",
        "| episode | true pose (c, yaw, x, y) | chosen x | max VOA | E[success] no help -> help "
        "| grasp | score at true pose | result |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        vmax = float(np.max(r.voa)) if r.voa is not None and len(r.voa) else math.nan
        lines.append(
            f"| {r.episode_id} | {r.true_category}, {r.true_yaw:+.2f}, {r.true_xy[0]:.3f}, "
            f"{r.true_xy[1]:.3f} | {r.chosen_config} | {vmax:.3f} | {r.expected_without_help:.3f}"
            f" -> {r.expected_with_help:.3f} | {r.grasp_index} | "
            f"{grasp_score_at_true_pose(r, model):.3f}"
            f" | {'success' if r.success else 'failed: ' + r.reason} |"
        )
    n_ok = sum(r.success for r in records)
    lines += ["", f"Grasp success: {n_ok} / {len(records)}.", ""]
    if stats:
        lines += ["## Episode statistics", ""] + _episode_md(stats) + [""]
    for r in records:
        name = f"{r.episode_id}.png"
        _episode_plot(r, out / name)
        lines += [f"## {r.episode_id}", "", f"![{r.episode_id}]({name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
