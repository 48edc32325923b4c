"""``voa evaluate BAG... --out DIR [--artifact DIR ...]``: Tables I and II, episode statistics.

Each bag is a dataset bag (``/voa/dataset/observation``, or ``/voa/assistance`` paired with
``/voa/sim/true_pose``; see :mod:`voa_core.evaluation`), an episode bag (``/voa/grasp_outcome``)
or both. The artifact of a dataset is the ``--artifact`` whose object id and sensor type match
the bag's observations, else the ``artifact_dir`` named in the dataset's description or, for a
lab bag, in its ``voa_lab`` metadata (``lab.launch.py`` writes it; the true poses of a lab bag
are the operator's ``voa lab label`` messages on ``/voa/sim/true_pose``). Several
bags of the same artifact are pooled. Writes ``DIR/report.md``, ``DIR/tables.json`` and
``DIR/plots/`` (:mod:`voa_core.report`).

Exit codes: 0 success; 1 error (nothing usable); 3 some bag was truncated or corrupt: every
damaged place is printed on stderr (file and byte offset) and the readable part was evaluated.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

__all__ = ["EXIT_DAMAGED", "add_parser", "evaluate", "run"]

EXIT_DAMAGED = 3


def add_parser(subparsers: Any) -> None:
    """Register ``voa evaluate``."""
    p = subparsers.add_parser(
        "evaluate", help="Table I / Table II and episode statistics from recorded bags"
    )
    p.add_argument("bags", nargs="+", metavar="BAG", help="bag directories or .mcap/.db3 files")
    p.add_argument("--out", required=True, help="output directory (report.md, tables.json, plots)")
    p.add_argument(
        "--artifact",
        action="append",
        default=[],
        metavar="DIR",
        help="object-model artifact (repeatable; default: the one named by each dataset)",
    )
    p.add_argument(
        "--update-functions",
        default="",
        help="comma-separated similarity names (default: every one of the sensor, tau1-tau6)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars or summary")
    p.set_defaults(func=run)


def _bag_kind(path: Path) -> tuple[set[str], dict[str, Any], tuple[str, str] | None]:
    """The graph topics present (relative names), dataset description and the (object id,
    sensor type) of the first observation."""
    from voa_core.bags import BagReader
    from voa_core.names import (
        ASSISTANCE_TOPIC,
        DATASET_INFO_TOPIC,
        DATASET_OBSERVATION_TOPIC,
        GRASP_OUTCOME_TOPIC,
        TRUE_POSE_TOPIC,
    )

    r = BagReader(path)
    graph = (
        ASSISTANCE_TOPIC,
        DATASET_INFO_TOPIC,
        DATASET_OBSERVATION_TOPIC,
        GRASP_OUTCOME_TOPIC,
        TRUE_POSE_TOPIC,
    )
    topics = {t for t in graph if r.has_topic(t)}
    info: dict[str, Any] = {}
    if "voa_dataset" in r.custom_data():
        info = yaml.safe_load(r.custom_data()["voa_dataset"]) or {}
    if "voa_lab" in r.custom_data():
        # A lab bag (lab.launch.py's recorder) names its object, sensor and artifact_dir.
        lab = yaml.safe_load(r.custom_data()["voa_lab"]) or {}
        if isinstance(lab, dict):
            info = {**lab, **info}
    first: tuple[str, str] | None = None
    want = [
        t for t in (DATASET_INFO_TOPIC, DATASET_OBSERVATION_TOPIC, ASSISTANCE_TOPIC) if t in topics
    ]
    if want:
        for topic, _, msg in r.messages(want):
            if topic == DATASET_INFO_TOPIC:
                info = {**(yaml.safe_load(msg.data) or {}), **info}
            else:
                first = (str(msg.object_id), str(msg.sensor_type))
                break
    return topics, info, first


def run(args: argparse.Namespace) -> int:
    """Handler of ``voa evaluate``."""
    return evaluate(
        args.bags,
        args.out,
        artifacts=args.artifact,
        update_functions=[n for n in args.update_functions.split(",") if n] or None,
        quiet=args.quiet,
    )


def evaluate(
    bags: Sequence[str | Path],
    out: str | Path,
    *,
    artifacts: Sequence[str | Path] = (),
    update_functions: Sequence[str] | None = None,
    quiet: bool = False,
) -> int:
    """Evaluate dataset and episode bags into ``out`` (see the module docstring).

    Parameters
    ----------
    bags : sequence of path
        Bag directories or ``.mcap`` / ``.db3`` files.
    out : path
        Output directory (``report.md``, ``tables.json``, ``plots/``).
    artifacts : sequence of path
        Object-model artifacts; a dataset without a matching one uses the ``artifact_dir``
        its description names.
    update_functions : sequence of str, optional
        Similarity names for Table II (default: every one of the sensor, tau1-tau6).
    quiet : bool
        No progress bars or summary line.

    Returns
    -------
    int
        The exit code: 0, or :data:`EXIT_DAMAGED` if some bag was truncated or corrupt.

    Raises
    ------
    ValueError
        No usable bag, or a dataset whose artifact is not known.
    """
    from voa_core.artifact import ObjectModel, load_artifact
    from voa_core.evaluation import (
        artifact_hash,
        episode_stats,
        load_dataset,
        load_episodes,
        table_one,
        table_two,
    )
    from voa_core.names import (
        ASSISTANCE_TOPIC,
        DATASET_OBSERVATION_TOPIC,
        GRASP_OUTCOME_TOPIC,
        TRUE_POSE_TOPIC,
    )
    from voa_core.report import EvaluationReport, ObjectResult, write_report

    progress = not quiet
    models: dict[tuple[str, str], ObjectModel] = {}
    for art in artifacts:
        m = load_artifact(art)
        models[(m.object_id, m.sensor_type)] = m
    names = list(update_functions) if update_functions else None
    bag_paths = [Path(b) for b in bags]
    groups: dict[tuple[str, str], list[Path]] = {}
    episode_bags: list[Path] = []
    notes: list[str] = []
    for b in bag_paths:
        topics, info, first = _bag_kind(b)
        if GRASP_OUTCOME_TOPIC in topics:
            episode_bags.append(b)
            lab_key = (str(info.get("object_id", "")), str(info.get("sensor_type", "")))
            if info.get("artifact_dir") and lab_key not in models:
                # An episode bag that names its artifact: the episode statistics use it too.
                models[lab_key] = load_artifact(info["artifact_dir"])
        is_dataset = DATASET_OBSERVATION_TOPIC in topics or (
            ASSISTANCE_TOPIC in topics and TRUE_POSE_TOPIC in topics
        )
        if not is_dataset:
            continue
        key = (
            (str(info["object_id"]), str(info["sensor_type"]))
            if "object_id" in info and "sensor_type" in info
            else first
        )
        if key is None:
            notes.append(f"{b}: no observation readable; not evaluated as a dataset")
            continue
        if key not in models:
            adir = info.get("artifact_dir")
            if not adir:
                raise ValueError(
                    f"{b}: observations of {key[0]} ({key[1]}) but no matching --artifact and "
                    "the bag names no artifact_dir"
                )
            models[key] = load_artifact(adir)
        if info.get("artifact_hash") and info["artifact_hash"] != artifact_hash(models[key]):
            notes.append(
                f"{b}: collected with artifact hash {str(info['artifact_hash'])[:12]}..., the "
                f"artifact used has {artifact_hash(models[key])[:12]}... (arrays differ)"
            )
        if info.get("backend"):
            notes.append(
                f"{b}: {key[0]} ({key[1]}) observations from the '{info['backend']}' backend, "
                f"twin profile '{info.get('twin_profile', 'ideal')}', "
                f"noise std {info.get('noise_std', 0)} m, placement error std "
                f"{info.get('placement_xy_std', 0)} m / {info.get('placement_yaw_std', 0)} rad"
            )
        groups.setdefault(key, []).append(b)
    if not groups and not episode_bags:
        raise ValueError("no dataset or episode messages in " + ", ".join(map(str, bag_paths)))

    rep = EvaluationReport(bags=bag_paths, notes=notes)
    for key, paths in groups.items():
        model = models[key]
        ds = load_dataset(paths, model, progress=progress)
        rep.damage += ds.damage
        if ds.skipped:
            notes.append(f"{key[0]} ({key[1]}): observations skipped: {ds.skipped}")
        missing = model.n_configs * model.n_poses - ds.n_observed
        if missing:
            notes.append(
                f"{key[0]} ({key[1]}): {missing} of {model.n_configs * model.n_poses} "
                "(configuration, pose) pairs not observed; tables use the observed ones"
            )
        rep.objects.append(
            ObjectResult(
                model, ds, table_one(model, ds), table_two(model, ds, update_functions=names)
            )
        )
    if episode_bags:
        recs, dmg = load_episodes(episode_bags)
        rep.damage += dmg
        rep.episodes = recs
        by_obj = {m.object_id: m for m in models.values()}
        rep.episode_stats = episode_stats(recs, by_obj)
    report = write_report(out, rep)
    for d in rep.damage:
        print(f"voa evaluate: error: {d}", file=sys.stderr)
    if not quiet:
        print(f"wrote {report} ({len(rep.objects)} datasets, {len(rep.episodes)} episodes)")
    return EXIT_DAMAGED if rep.damage else 0
