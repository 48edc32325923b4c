"""The paper's Table I and Table II, and episode statistics, from recorded bags.

Dataset bags (written by ``voa collect``, or recorded in the lab) hold, per true pose ``k`` of
the artifact's pose set, a ``voa_interfaces/TruePose`` (``nearest_pose_index = k``) and, per
sensor configuration ``x``, the real observation as a ``voa_interfaces/Assistance``
(``config_index = x``) with the same ``episode_id``. Observations are read from
:data:`DATASET_OBSERVATION_TOPIC` and, for lab recordings of live episodes, also from
:data:`ASSISTANCE_TOPIC`; every observation is paired with the true pose of its episode id
(observations without one are skipped and counted). See :mod:`voa_core.dataset` for the full
format.

Table I (per configuration ``x``, over the observed poses)
    lidar: mean / min / max over poses of the per-pose mean absolute range error (mm) over the
    beams with a return in both the predicted and the real scan, range limits of the
    artifact's lidar (:func:`voa_core.metrics.lidar_abs_error_mm`); depth: mean / max / min
    IoU of the predicted and real object masks at full resolution
    (:func:`voa_core.metrics.depth_iou_stats`).

Table II (per object and update function tau1-tau6 applicable to the sensor)
    The shared prior ``beta`` is the artifact's pose-set prior, ``g_i = g_max(beta)``. The
    configuration ``x*`` is the argmax of the *predicted* VOA (artifact similarity matrix,
    lowest index on ties), taken even when no VOA is positive (the paper's protocol; the
    ``assist`` column says whether ``VOA(x*) > 0``). For every configuration ``x``, ``g_f(p)``
    is the actor's grasp after the observation of true pose ``p`` from ``x``: the *real*
    observation (variant ``real``; likelihoods ``omega(O_hat(p_j, x), O_real(p, x))``, from
    ``log omega`` scaled per row, so tau3 with a small sigma does not underflow), or the
    *predicted* one (variant ``predicted``: the artifact's matrix, i.e. the evaluation as if the
    prediction were perfect). ``delta(x)`` and ``delta_star(x)`` average over the true poses
    observed from ``x`` weighted by ``beta`` renormalised over them (all poses for a complete
    dataset; :func:`voa_core.metrics.delta`, :func:`~voa_core.metrics.delta_star`), and
    ``A = delta_star(x*) / mean_x delta_star(x)`` (:func:`~voa_core.metrics.advantage`). Zero
    denominators as the paper prints them: ``delta_star`` is NaN (``-``) where no gain was
    achievable, ``A`` is 0 where no configuration helps (mean delta* 0) and NaN if some
    ``delta_star`` is NaN. ``x*`` follows :func:`voa_core.voa.max_voa_configuration`, the same
    rule as :func:`voa_core.metrics.evaluate_configurations`. The table reports ``delta(x*)``,
    ``delta_star(x*)`` and ``A``; the average row is the NaN-ignoring mean over objects.

Episode bags (``/voa/episode``, ``/voa/sensor_choice``, ``/voa/actor_belief``,
``/voa/grasp_outcome``, optionally ``/voa/sim/true_pose``) give success rates with and without
assistance (executed grasps only) and, with the artifact and the true pose, the grasp score at
the true pose of the VOA-chosen configuration against the mean over configurations chosen at
random (counterfactual observations: the artifact's predicted ones) and against no help.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from voa_core import metrics as _metrics
from voa_core import similarity as _similarity
from voa_core.artifact import ObjectModel, array_hashes, pose_set_id
from voa_core.bags import BagDamage, BagReader
from voa_core.belief import as_belief, scaled_likelihood
from voa_core.depth_image import depth_to_metres, downsample_depth
from voa_core.names import (
    ACTOR_BELIEF_TOPIC,
    ASSISTANCE_TOPIC,
    DATASET_INFO_TOPIC,
    DATASET_OBSERVATION_TOPIC,
    EPISODE_TOPIC,
    GRASP_OUTCOME_TOPIC,
    SENSOR_CHOICE_TOPIC,
    TRUE_POSE_TOPIC,
)
from voa_core.voa import best_grasp, chosen_grasps, max_voa_configuration, voa_all

__all__ = [
    "EPISODE_TOPICS",
    "TAU_LABELS",
    "Dataset",
    "Readings",
    "dataset_drop_episode_id",
    "is_drop_episode",
    "EpisodeRecord",
    "EpisodeStats",
    "TableIRow",
    "TableIIRow",
    "artifact_hash",
    "average_rows",
    "episode_stats",
    "load_dataset",
    "load_episodes",
    "predicted_similarity",
    "real_likelihood",
    "real_similarity",
    "roman",
    "table_one",
    "table_two",
    "update_functions_for",
]

#: Topics of an episode recording that :func:`load_episodes` reads.
EPISODE_TOPICS = (
    EPISODE_TOPIC,
    SENSOR_CHOICE_TOPIC,
    ACTOR_BELIEF_TOPIC,
    GRASP_OUTCOME_TOPIC,
    TRUE_POSE_TOPIC,
)
#: Report labels of the update functions: the paper's tau1-tau6 in
#: :func:`voa_core.similarity.names` order, then the calibrated likelihoods
#: (:func:`voa_core.similarity.likelihood_names`, ``voa calibrate``).
TAU_LABELS: dict[str, str] = {
    **{n: f"tau{i + 1}" for i, n in enumerate(_similarity.names())},
    "lidar_beam_model": "beam",
    "depth_pixel_model": "pixel",
}


def roman(i: int) -> str:
    """1-based Roman numeral of configuration index ``i`` (0 -> 'I'), as in the paper."""
    n = int(i) + 1
    out = ""
    for v, s in (
        (1000, "M"),
        (900, "CM"),
        (500, "D"),
        (400, "CD"),
        (100, "C"),
        (90, "XC"),
        (50, "L"),
        (40, "XL"),
        (10, "X"),
        (9, "IX"),
        (5, "V"),
        (4, "IV"),
        (1, "I"),
    ):
        while n >= v:
            out += s
            n -= v
    return out


def artifact_hash(model: ObjectModel) -> str:
    """sha256 over the artifact's per-array hashes (those of ``model.yaml`` when loaded)."""
    hashes: dict[str, str] | None = None
    if model.path is not None and (Path(model.path) / "model.yaml").is_file():
        meta = yaml.safe_load((Path(model.path) / "model.yaml").read_text())
        hashes = (meta.get("hashes") or {}).get("arrays")
    if not hashes:
        hashes = array_hashes(model)
    return hashlib.sha256(json.dumps(hashes, sort_keys=True).encode()).hexdigest()


def update_functions_for(model: ObjectModel) -> list[str]:
    """Names of the update functions (tau1-tau6) that apply to the artifact's sensor."""
    return [n for n in _similarity.names() if _similarity.get(n).sensor == model.sensor_type]


# --------------------------------------------------------------------------------------------
# datasets
# --------------------------------------------------------------------------------------------
@dataclass
class Dataset:
    """Real observations of a dataset bag arranged on the artifact's (configuration, pose) grid.

    Attributes
    ----------
    object_id, sensor_type : str
    observations : ndarray, shape (X, P, B) or (X, P, H, W), float32
        Real observations (lidar ranges in m, REP 117; depth in m, 0 invalid); entries not
        observed are NaN (lidar) or 0 (depth) and masked out by ``observed``.
    observed : ndarray, shape (X, P), bool
    info : dict
        The dataset's description (``/voa/dataset/info`` YAML or ``custom_data``).
    bags : list of Path
    damage : list of BagDamage
        Unreadable places of the bags (the rest was used).
    skipped : dict str -> int
        Observations not used, by reason.
    duplicates : int
        Observations of an already observed (x, k) (the last one is kept).
    readings : Readings or None
        Every usable observation as a list, the grid's and the off-grid drops' (``voa collect
        --drops``, which the grid leaves out): the calibration's input.
    """

    object_id: str
    sensor_type: str
    observations: NDArray[np.float32]
    observed: NDArray[np.bool_]
    info: dict[str, Any] = field(default_factory=dict)
    bags: list[Path] = field(default_factory=list)
    damage: list[BagDamage] = field(default_factory=list)
    skipped: dict[str, int] = field(default_factory=dict)
    duplicates: int = 0
    readings: Readings | None = None
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_observed(self) -> int:
        """Number of (configuration, pose) pairs with a real observation."""
        return int(self.observed.sum())


def dataset_drop_episode_id(object_id: str, i: int) -> str:
    """Episode id of the off-grid drop ``i`` in a dataset bag (``<object>-dataset-d<i:05d>``)."""
    return f"{object_id}-dataset-d{i:05d}"


def is_drop_episode(episode_id: str) -> bool:
    """Whether a dataset episode id names an off-grid drop (:func:`dataset_drop_episode_id`)."""
    head, sep, tail = episode_id.rpartition("-dataset-d")
    return bool(sep) and bool(head) and tail.isdigit()


@dataclass(frozen=True)
class Readings:
    """Observations at known poses, one row each (N readings).

    Attributes
    ----------
    config : (N,) int
        Configuration index.
    nearest : (N,) int
        The true pose's nearest pose of the artifact's pose set (its label).
    off_grid : (N,) bool
        A dropped object's reading (true pose between the set's poses), not a grid reading.
    true_pose : (N, 4) float
        ``(category, yaw [rad], x [m], y [m])`` where the object really was.
    observations : (N, B) or (N, H, W) float32
        As on the grid (lidar ranges m, REP 117; depth m, 0 invalid).
    """

    config: NDArray[np.int64]
    nearest: NDArray[np.int64]
    off_grid: NDArray[np.bool_]
    true_pose: NDArray[np.float64]
    observations: NDArray[np.float32]

    def __len__(self) -> int:
        return int(self.config.shape[0])


def _skip(d: dict[str, int], reason: str) -> None:
    d[reason] = d.get(reason, 0) + 1


def _observation(msg: Any, model: ObjectModel) -> NDArray[np.float32]:
    if msg.sensor_type != model.sensor_type:
        raise ValueError(f"sensor_type {msg.sensor_type!r}")
    if model.sensor_type == "lidar":
        r = np.asarray(msg.scan.ranges, dtype=np.float32)
        if r.shape != model.observations.shape[2:]:
            raise ValueError(f"{r.size} beams")
        return r
    im = msg.depth
    d = depth_to_metres(im.encoding, im.width, im.height, im.step, im.is_bigendian, im.data)
    if d.shape != model.observations.shape[2:]:
        raise ValueError(f"image {d.shape[1]}x{d.shape[0]}")
    return d


def load_dataset(
    bags: str | Path | Sequence[str | Path],
    model: ObjectModel,
    *,
    topics: Iterable[str] = (DATASET_OBSERVATION_TOPIC, ASSISTANCE_TOPIC),
    progress: bool = False,
) -> Dataset:
    """Read the real observations of one object from dataset bag(s) onto the artifact's grid.

    Damaged bags are read up to (and past, where possible) the damage, which is recorded in
    ``Dataset.damage``; nothing is raised for it.

    Parameters
    ----------
    bags : path or sequence of paths
    model : ObjectModel
        The artifact the dataset was collected for (its object id, sensor and grid).
    topics : iterable of str
        Observation topics (``Assistance``).
    progress : bool
        tqdm progress bar over the messages.

    Raises
    ------
    ValueError
        The bags hold no usable observation of this object, or their pose-set id differs
        from the artifact's.
    """
    from tqdm import tqdm

    paths = [Path(bags)] if isinstance(bags, (str, Path)) else [Path(b) for b in bags]
    shape = model.observations.shape
    fill = np.nan if model.sensor_type == "lidar" else 0.0
    obs = np.full(shape, fill, dtype=np.float32)
    seen = np.zeros(shape[:2], dtype=bool)
    info: dict[str, Any] = {}
    damage: list[BagDamage] = []
    skipped: dict[str, int] = {}
    dup = 0
    obs_topics = set(topics)
    rows: list[tuple[int, int, bool, tuple[float, float, float, float], Any]] = []
    # Labels and observations are matched over all the bags: a lab recorder started again
    # after a crash (voa_bringup.recorder_respawn) puts the label of an episode under way into
    # the next bag, its observation into the earlier one.
    true_pose: dict[str, int] = {}
    real_pose: dict[str, tuple[float, float, float, float]] = {}
    pending: list[Any] = []
    for path in paths:
        reader = BagReader(path)
        if "voa_dataset" in reader.custom_data():
            info.update(yaml.safe_load(reader.custom_data()["voa_dataset"]) or {})
        want = obs_topics | {TRUE_POSE_TOPIC, DATASET_INFO_TOPIC}
        for topic, _, msg in tqdm(
            reader.messages(want), disable=not progress, desc=f"read {path.name}", unit="msg"
        ):
            if topic == DATASET_INFO_TOPIC:
                info.update(yaml.safe_load(msg.data) or {})
            elif topic == TRUE_POSE_TOPIC:
                if msg.object_id == model.object_id:
                    true_pose[msg.episode_id] = int(msg.nearest_pose_index)
                    real_pose[msg.episode_id] = (
                        float(msg.category),
                        float(msg.yaw),
                        float(msg.x),
                        float(msg.y),
                    )
            else:
                pending.append(msg)
        damage.extend(reader.damage)
    for msg in pending:
        if msg.object_id != model.object_id:
            _skip(skipped, f"other object {msg.object_id!r}")
            continue
        k = true_pose.get(msg.episode_id)
        if k is None:
            _skip(skipped, "no TruePose for its episode_id")
            continue
        x = int(msg.config_index)
        if not (0 <= k < shape[1] and 0 <= x < shape[0]):
            _skip(skipped, "pose or configuration index outside the artifact")
            continue
        try:
            o = _observation(msg, model)
        except ValueError as exc:
            _skip(skipped, f"wrong observation ({exc})")
            continue
        off = is_drop_episode(msg.episode_id)
        rows.append((x, k, off, real_pose[msg.episode_id], o))
        if off:  # a reading between the set's poses: not the grid's (Table I / II)
            continue
        dup += int(seen[x, k])
        obs[x, k] = o
        seen[x, k] = True
    want_id = info.get("pose_set_id")
    if want_id and want_id != pose_set_id(model):
        raise ValueError(
            f"{', '.join(map(str, paths))}: collected for pose set {want_id}, the artifact's is "
            f"{pose_set_id(model)} (a different artifact)"
        )
    if not seen.any():
        why = "; ".join(str(d) for d in damage) or ", ".join(skipped) or "no observations"
        raise ValueError(
            f"{', '.join(map(str, paths))}: no usable observation of {model.object_id!r} "
            f"({model.sensor_type}) ({why})"
        )
    readings = Readings(
        config=np.array([r[0] for r in rows], dtype=np.int64),
        nearest=np.array([r[1] for r in rows], dtype=np.int64),
        off_grid=np.array([r[2] for r in rows], dtype=bool),
        true_pose=np.array([r[3] for r in rows], dtype=np.float64).reshape(-1, 4),
        observations=(
            np.stack([r[4] for r in rows]).astype(np.float32)
            if rows
            else np.zeros((0, *shape[2:]), dtype=np.float32)
        ),
    )
    return Dataset(
        model.object_id,
        model.sensor_type,
        obs,
        seen,
        info,
        paths,
        damage,
        skipped,
        dup,
        readings,
    )


# --------------------------------------------------------------------------------------------
# Table I
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TableIRow:
    """One configuration of Table I.

    Attributes
    ----------
    config : int
    label : str
        Roman numeral (``I`` for configuration 0).
    n_poses : int
        Poses compared.
    mean, min, max : float
        Lidar: absolute range error in mm (lower is better); depth: mask IoU (higher is
        better). NaN when nothing could be compared.
    per_pose : ndarray, shape (P,)
        NaN for poses not observed.
    """

    config: int
    label: str
    n_poses: int
    mean: float
    min: float
    max: float
    per_pose: NDArray[np.float64]


def table_one(model: ObjectModel, dataset: Dataset) -> list[TableIRow]:
    """Table I: accuracy of the artifact's predicted observations against the real ones."""
    rows: list[TableIRow] = []
    for x in range(model.n_configs):
        ks = np.flatnonzero(dataset.observed[x])
        per = np.full(model.n_poses, np.nan)
        if ks.size:
            pred = np.asarray(model.observations[x, ks])
            real = dataset.observations[x, ks]
            if model.sensor_type == "lidar":
                lim = model.lidar
                st = _metrics.lidar_abs_error_mm(
                    pred,
                    real,
                    min_range=lim.range_min if lim else 0.0,
                    max_range=lim.range_max if lim else math.inf,
                )
                per[ks] = st.per_pose_mm
            else:
                per[ks] = _metrics.depth_iou_stats(pred, real).per_pose
        ok = np.isfinite(per)
        rows.append(
            TableIRow(
                x,
                roman(x),
                int(ok.sum()),
                float(per[ok].mean()) if ok.any() else math.nan,
                float(per[ok].min()) if ok.any() else math.nan,
                float(per[ok].max()) if ok.any() else math.nan,
                per,
            )
        )
    return rows


# --------------------------------------------------------------------------------------------
# Table II
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TableIIRow:
    """One (object, update function, variant) row of Table II.

    Attributes
    ----------
    object_id, sensor_type, update_function : str
    tau : str
        ``tau1`` .. ``tau6``.
    variant : {"real", "predicted"}
    delta, delta_star, advantage : float
        At ``x*`` (see the module docstring).
    chosen : int
        ``x*``.
    assist : bool
        ``VOA(x*) > 0``.
    initial_grasp : int
        ``g_i``.
    voa : ndarray, shape (X,)
        Predicted VOA per configuration.
    delta_per_config, delta_star_per_config : ndarray, shape (X,)
    n_true_poses : ndarray, shape (X,), int
        True poses evaluated per configuration.
    final_grasp : ndarray, shape (X, P), int
        ``g_f`` per configuration and true pose (-1 where not observed).
    """

    object_id: str
    sensor_type: str
    update_function: str
    tau: str
    variant: str
    delta: float
    delta_star: float
    advantage: float
    chosen: int
    assist: bool
    initial_grasp: int
    voa: NDArray[np.float64]
    delta_per_config: NDArray[np.float64]
    delta_star_per_config: NDArray[np.float64]
    n_true_poses: NDArray[np.int64]
    final_grasp: NDArray[np.int64]


def _similarity_for(model: ObjectModel, name: str) -> _similarity.Similarity:
    if name in model.similarity_params:
        return model.similarity_function(name)
    return _similarity.get(name)


def predicted_similarity(model: ObjectModel, name: str) -> NDArray[np.float64]:
    """(X, P, P) ``S[x, k, j] = omega(O_hat(p_j, x), O_hat(p_k, x))``: the artifact's stored
    matrix when it has ``name``, else computed from the predicted observations."""
    if name in model.similarity:
        return np.asarray(model.similarity[name], dtype=np.float64)
    fn = _similarity.get(name)
    src = model.similarity_input()
    return np.stack([fn.matrix(src[x], src[x]) for x in range(model.n_configs)])


def _real_log_similarity(
    model: ObjectModel, dataset: Dataset, name: str
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(X, P, P) ``log omega(O_hat(p_j, x), O_real(p_k, x))`` (unobserved rows ``-inf``) and
    the (X, P) observed mask; cached on the dataset (callers must not modify them)."""
    key = f"real_log_similarity/{name}"
    if key not in dataset._cache:
        fn = _similarity_for(model, name)
        pred = model.similarity_input()
        real = dataset.observations
        if model.sensor_type == "depth" and model.downsample > 1:
            real = downsample_depth(real, model.downsample)
        n = model.n_poses
        out = np.full((model.n_configs, n, n), -np.inf)
        for x in range(model.n_configs):
            ks = np.flatnonzero(dataset.observed[x])
            if ks.size:
                out[x, ks] = fn.log_matrix(real[x, ks], pred[x])
        dataset._cache[key] = (out, dataset.observed.copy())
    log_s, observed = dataset._cache[key]
    return log_s, observed


def real_similarity(
    model: ObjectModel, dataset: Dataset, name: str
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(X, P, P) ``S[x, k, j] = omega(O_hat(p_j, x), O_real(p_k, x))`` (rows: actual
    observations, columns: predicted) and the (X, P) mask of rows that were observed
    (unobserved rows are 0). For Bayes updates use :func:`real_likelihood`: ``omega`` of an
    exponential similarity (tau3 with a small sigma) can underflow to 0 for every pose."""
    log_s, observed = _real_log_similarity(model, dataset, name)
    return np.exp(log_s), observed.copy()


def real_likelihood(
    model: ObjectModel, dataset: Dataset, name: str
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The actor's likelihood rows of the real observations, from ``log omega`` scaled per row
    to a maximum of 1 over the poses the artifact's prior supports
    (:func:`voa_core.belief.scaled_likelihood` with the prior: a maximum at a pose of zero
    weight must not round the supported entries to 0): the same posteriors as
    :func:`real_similarity` wherever that does not underflow, and a row is all 0 (a degenerate
    update) only when ``omega`` is exactly 0 for every supported pose. Returns (X, P, P) and the
    (X, P) observed mask (unobserved rows 0)."""
    log_s, observed = _real_log_similarity(model, dataset, name)
    prior = np.asarray(model.pose_set.weights, dtype=np.float64)
    return scaled_likelihood(log_s, prior), observed.copy()


def _per_config(
    prior: NDArray[np.float64],
    gamma: NDArray[np.float64],
    s: NDArray[np.float64],
    rows: NDArray[np.bool_],
) -> tuple[float, float, NDArray[np.int64]]:
    gi, _ = best_grasp(prior, gamma)
    gf = np.full(prior.shape[0], -1, dtype=np.int64)
    ks = np.flatnonzero(rows)
    w = prior[ks]
    if ks.size == 0 or w.sum() <= 0:
        return math.nan, math.nan, gf
    gf[ks] = chosen_grasps(prior, gamma, s[ks])[0]
    b = as_belief(w)
    sub = gamma[ks]
    d = _metrics.delta(b, sub, gi, gf[ks])
    ds = _metrics.delta_star(b, sub, gi, gf[ks])
    return d, ds, gf


def table_two(
    model: ObjectModel,
    dataset: Dataset | None,
    *,
    update_functions: Sequence[str] | None = None,
    variants: Sequence[str] = ("real", "predicted"),
) -> list[TableIIRow]:
    """Table II rows of one object (see the module docstring).

    Parameters
    ----------
    model : ObjectModel
    dataset : Dataset or None
        Needed for the ``real`` variant (skipped when None).
    update_functions : sequence of str, optional
        Default: every function of the artifact's sensor (:func:`update_functions_for`).
    variants : sequence of {"real", "predicted"}
    """
    bad = set(variants) - {"real", "predicted"}
    if bad:
        raise ValueError(f"unknown variants {sorted(bad)} (real, predicted)")
    names = list(update_functions) if update_functions is not None else update_functions_for(model)
    for n in names:
        if _similarity.get(n).sensor != model.sensor_type:
            raise ValueError(f"{n} is not an update function for the {model.sensor_type} sensor")
    prior = as_belief(model.pose_set.weights)
    gamma = np.asarray(model.grasp_scores, dtype=np.float64)
    gi, _ = best_grasp(prior, gamma)
    out: list[TableIIRow] = []
    for name in names:
        s_pred = predicted_similarity(model, name)
        voa = voa_all(prior, gamma, s_pred)
        chosen = max_voa_configuration(voa)
        for variant in variants:
            if variant == "real":
                if dataset is None:
                    continue
                s, rows = real_likelihood(model, dataset, name)
            else:
                s, rows = s_pred, np.ones((model.n_configs, model.n_poses), dtype=bool)
            res = [_per_config(prior, gamma, s[x], rows[x]) for x in range(model.n_configs)]
            d = np.array([r[0] for r in res])
            ds = np.array([r[1] for r in res])
            gf = np.stack([r[2] for r in res])
            adv = _metrics.advantage(ds, chosen)
            out.append(
                TableIIRow(
                    model.object_id,
                    model.sensor_type,
                    name,
                    TAU_LABELS[name],
                    variant,
                    float(d[chosen]),
                    float(ds[chosen]),
                    float(adv),
                    chosen,
                    bool(voa[chosen] > 0),
                    int(gi),
                    voa,
                    d,
                    ds,
                    rows.sum(axis=1).astype(np.int64),
                    gf,
                )
            )
    return out


def average_rows(rows: Sequence[TableIIRow]) -> list[dict[str, Any]]:
    """The AVG rows of Table II: per (tau, variant), NaN-ignoring means over the objects.

    Returns
    -------
    list of dict
        Keys ``tau``, ``update_function``, ``variant``, ``delta``, ``delta_star``,
        ``advantage``, ``n_objects``; in tau order, then variant.
    """
    groups: dict[tuple[str, str], list[TableIIRow]] = {}
    for r in rows:
        groups.setdefault((r.update_function, r.variant), []).append(r)
    # tau1-tau6, then the calibrated likelihoods (TAU_LABELS' order).
    order = {n: i for i, n in enumerate(TAU_LABELS)}
    out = []
    for (name, variant), rs in sorted(groups.items(), key=lambda kv: (order[kv[0][0]], kv[0][1])):

        def mean(vals: list[float]) -> float:
            a = np.asarray(vals, dtype=np.float64)
            return float(np.nanmean(a)) if np.isfinite(a).any() else math.nan

        out.append(
            {
                "tau": TAU_LABELS[name],
                "update_function": name,
                "variant": variant,
                "delta": mean([r.delta for r in rs]),
                "delta_star": mean([r.delta_star for r in rs]),
                "advantage": mean([r.advantage for r in rs]),
                "n_objects": len({r.object_id for r in rs}),
            }
        )
    return out


# --------------------------------------------------------------------------------------------
# episodes
# --------------------------------------------------------------------------------------------
@dataclass
class EpisodeRecord:
    """One episode (from its messages; missing parts are None / -1 / NaN).

    Filled from bags by :func:`load_episodes` and from live messages by the demo
    (``voa_bringup.demo``); :mod:`voa_core.report` writes both.

    Attributes
    ----------
    episode_id, object_id : str
    assisted, executed, success : bool
        From the actor's ``GraspOutcome`` (``assisted``: it grasped after an observation).
    grasp_index, config_index : int
    expected_score : float
        ``GraspOutcome.expected_score``: the chosen grasp's expected success.
    reason : str
        ``GraspOutcome.reason`` (why a grasp failed or was not executed).
    voa : ndarray (X,) or None
        From the helper's ``SensorChoice``.
    chosen_config : int
        ``SensorChoice.config_index`` (-1: no assistance / no decision recorded).
    assist : bool
        ``SensorChoice.assist``: the helper decided to sense.
    expected_without_help, expected_with_help : float
        ``SensorChoice`` expected grasp success without / with the chosen observation.
    decision_time_s : float
        ``SensorChoice.decision_time`` [s].
    update_function : str
    seed : int
        ``Episode.seed`` (-1: not recorded).
    true_pose : int or None
        ``TruePose.nearest_pose_index`` when recorded.
    true_category : int
    true_yaw : float
        [rad]
    true_xy : (float, float)
        [m]; ``TruePose`` category, yaw, x and y where the object actually came to rest.
    prior, posterior : ndarray (P,) or None
        The actor's belief with source ``prior`` and its last belief (the one grasped on).
    wall_time_s : float
        Episode start to outcome as timed by a live runner [s]; NaN from bags.
    bag : Path or None
    """

    episode_id: str
    object_id: str = ""
    assisted: bool = False
    executed: bool = False
    success: bool = False
    grasp_index: int = -1
    config_index: int = -1
    expected_score: float = math.nan
    voa: NDArray[np.float64] | None = None
    chosen_config: int = -1
    update_function: str = ""
    true_pose: int | None = None
    prior: NDArray[np.float64] | None = None
    posterior: NDArray[np.float64] | None = None
    bag: Path | None = None
    has_outcome: bool = False
    reason: str = ""
    assist: bool = False
    expected_without_help: float = math.nan
    expected_with_help: float = math.nan
    decision_time_s: float = math.nan
    seed: int = -1
    true_category: int = -1
    true_yaw: float = math.nan
    true_xy: tuple[float, float] = (math.nan, math.nan)
    wall_time_s: float = math.nan


def load_episodes(
    bags: str | Path | Sequence[str | Path],
) -> tuple[list[EpisodeRecord], list[BagDamage]]:
    """Episodes of episode bags (ordered by first appearance) and any damage found."""
    paths = [Path(bags)] if isinstance(bags, (str, Path)) else [Path(b) for b in bags]
    recs: dict[str, EpisodeRecord] = {}
    damage: list[BagDamage] = []
    for path in paths:
        reader = BagReader(path)
        for topic, _, msg in reader.messages(EPISODE_TOPICS):
            eid = str(msg.episode_id)
            r = recs.setdefault(eid, EpisodeRecord(eid, bag=path))
            if getattr(msg, "object_id", ""):
                r.object_id = str(msg.object_id)
            if topic == EPISODE_TOPIC:
                r.seed = int(msg.seed)
            elif topic == SENSOR_CHOICE_TOPIC:
                r.voa = np.asarray(msg.voa, dtype=np.float64)
                r.chosen_config = int(msg.config_index)
                r.update_function = str(msg.update_function)
                r.assist = bool(msg.assist)
                r.expected_without_help = float(msg.expected_score_without_help)
                r.expected_with_help = float(msg.expected_score_with_help)
                r.decision_time_s = float(msg.decision_time)
            elif topic == ACTOR_BELIEF_TOPIC:
                w = np.asarray(msg.weights, dtype=np.float64)
                if msg.source == "prior":
                    r.prior = w
                r.posterior = w
            elif topic == GRASP_OUTCOME_TOPIC:
                r.has_outcome = True
                r.assisted, r.executed = bool(msg.assisted), bool(msg.executed)
                r.success, r.grasp_index = bool(msg.success), int(msg.grasp_index)
                r.config_index, r.expected_score = int(msg.config_index), float(msg.expected_score)
                r.reason = str(msg.reason)
                if len(msg.belief):
                    r.posterior = np.asarray(msg.belief, dtype=np.float64)
            elif topic == TRUE_POSE_TOPIC:
                r.true_pose = int(msg.nearest_pose_index) if msg.nearest_pose_index >= 0 else None
                r.true_category, r.true_yaw = int(msg.category), float(msg.yaw)
                r.true_xy = (float(msg.x), float(msg.y))
        damage.extend(reader.damage)
    return [r for r in recs.values() if r.has_outcome], damage


@dataclass(frozen=True)
class EpisodeStats:
    """Episode statistics of one object.

    Attributes
    ----------
    object_id : str
    n_episodes, n_assisted, n_executed_assisted, n_executed_unassisted : int
    success_rate_assisted, success_rate_unassisted : float
        Over executed grasps (NaN without any).
    expected_assisted, expected_unassisted : float
        Mean expected score (the actor's confidence) of the chosen grasps.
    n_scored : int
        Episodes with a true pose and the artifact (the next three need them).
    score_voa : float
        Mean grasp score ``Gamma[k, g]`` at the true pose of the grasp actually chosen
        (after the VOA-chosen configuration's observation, or without help).
    score_random : float
        Mean over episodes of the mean over configurations ``x`` of ``Gamma[k, g_x(k)]``,
        ``g_x(k)`` the grasp after the predicted observation of ``k`` from ``x``.
    score_no_help : float
        Mean ``Gamma[k, g_max(prior)]``.
    voa_chosen, voa_mean : float
        Mean predicted VOA of the chosen configuration, and over all configurations.
    """

    object_id: str
    n_episodes: int
    n_assisted: int
    n_executed_assisted: int
    n_executed_unassisted: int
    success_rate_assisted: float
    success_rate_unassisted: float
    expected_assisted: float
    expected_unassisted: float
    n_scored: int
    score_voa: float
    score_random: float
    score_no_help: float
    voa_chosen: float
    voa_mean: float


def _mean(v: Sequence[float]) -> float:
    return float(np.mean(v)) if len(v) else math.nan


def episode_stats(
    records: Sequence[EpisodeRecord], models: dict[str, ObjectModel] | None = None
) -> list[EpisodeStats]:
    """Per-object statistics of episodes (see :class:`EpisodeStats`)."""
    models = models or {}
    by_obj: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        by_obj.setdefault(r.object_id, []).append(r)
    out = []
    for obj, rs in sorted(by_obj.items()):
        ea = [r for r in rs if r.assisted and r.executed]
        eu = [r for r in rs if not r.assisted and r.executed]
        model = models.get(obj)
        sv, sr, sn, vc, vm = [], [], [], [], []
        cache: dict[str, NDArray[np.float64]] = {}
        for r in rs:
            if r.voa is not None and r.voa.size:
                vm.append(float(r.voa.mean()))
                vc.append(float(r.voa[r.chosen_config]) if r.chosen_config >= 0 else 0.0)
            if model is None or r.true_pose is None or r.grasp_index < 0:
                continue
            k = r.true_pose
            gamma = np.asarray(model.grasp_scores, dtype=np.float64)
            prior = as_belief(model.pose_set.weights if r.prior is None else r.prior)
            g0, _ = best_grasp(prior, gamma)
            usable = update_functions_for(model)
            name = (
                r.update_function
                if r.update_function in usable
                else (sorted(model.similarity) or usable)[0]
            )
            if name not in cache:
                cache[name] = predicted_similarity(model, name)
            # row x: the predicted observation of pose k from configuration x
            gx = chosen_grasps(prior, gamma, cache[name][:, k, :])[0]
            sv.append(float(gamma[k, r.grasp_index]))
            sr.append(float(gamma[k, gx].mean()))
            sn.append(float(gamma[k, g0]))
        out.append(
            EpisodeStats(
                obj,
                len(rs),
                sum(r.assisted for r in rs),
                len(ea),
                len(eu),
                _mean([float(r.success) for r in ea]),
                _mean([float(r.success) for r in eu]),
                _mean([r.expected_score for r in rs if r.assisted]),
                _mean([r.expected_score for r in rs if not r.assisted]),
                len(sv),
                _mean(sv),
                _mean(sr),
                _mean(sn),
                _mean(vc),
                _mean(vm),
            )
        )
    return out
