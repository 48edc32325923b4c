"""``voa calibrate``: fit the artifact's calibrated likelihood on dataset bags (issue 21).

The artifact's sensor decides the model: ``lidar_beam_model`` (lidar) or ``depth_pixel_model``
(depth), :mod:`voa_core.likelihood_fit`. The input is every reading of the dataset bags
(:attr:`voa_core.evaluation.Dataset.readings`: the grid's and the off-grid drops'), each
labelled with its nearest set pose ``k``. The likelihood of reading ``r`` taken from
configuration ``x`` under pose ``j`` compares ``r`` with the artifact's prediction
``O_hat(p_j, x)`` (depth: both at the artifact's similarity resolution); posteriors use the
artifact's pose-set weights as the prior.

Split (decision): **by pose**. A fraction ``holdout`` of the set poses (seeded) is held out;
every reading labelled with a held-out pose (grid reading or drop, from any configuration) is a
test reading, the others are training readings, so train and test never share a pose (a
reading-level split would test on poses whose predictions EM already saw).

Fit on the training readings:

1. EM (maximum likelihood) of the mixture parameters on the pairs (reading, prediction of its
   nearest pose), pooled over the configurations;
2. the exponent ``alpha`` by the log-loss of the true pose's posterior on readings held out
   from EM: the training poses are cut in two halves, EM on each half scores the other half
   (cross-fitting, so every training reading is used once and none is scored by an EM that saw
   its pose), and ``alpha`` minimises the loss over all of them;
3. the stored mixture parameters are EM's on all training readings, with that ``alpha``.

Option (``marginalise=M``): the true pose is continuous and the pose set is not; besides the
default (the offset inside a pose's cell absorbed by the noise: EM on the nearest pose's
prediction), the likelihood of pose ``j`` can be marginalised over ``M`` poses around it,
``p(o | j) = (1/M) sum_m p(o | O_hat(p_j + d_m, x))`` (``d_0 = 0``, the others Gaussian with
``offset_xy`` m per axis and ``offset_yaw`` rad), rendered here from the artifact's mesh
(:func:`voa_core.lidar_prediction.predict_lidar` / :func:`voa_core.depth_prediction.
predict_depth`), the exponent applied to the marginal log-likelihood and cross-fitted the same
way. It is scored on the same test readings as a comparison (``marginalised`` in the metrics);
the stored parameters stay the plain model's, which is what the actor evaluates.

The stored parameters are fitted on the training readings only, so the metrics stored with
them are held-out metrics of exactly those parameters. Every tau of the sensor stored in the
artifact (tau1-tau3 lidar, tau4-tau6 depth) is scored on the same test readings, as the actor
uses it (exponent 1), and also tempered (its own exponent fitted on the training readings) for a
fair comparison.

:func:`calibrate` returns a :class:`CalibrationResult`; :func:`store` writes it into the
artifact (:func:`voa_core.artifact.write_calibration`, in place); :func:`write_report` writes
``calibration.md`` and its plots.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core import likelihood_fit as _lf
from voa_core import similarity as _similarity
from voa_core.artifact import ObjectModel, write_calibration
from voa_core.belief import scaled_likelihood
from voa_core.depth_image import downsample_depth
from voa_core.evaluation import TAU_LABELS, Dataset, update_functions_for

__all__ = [
    "DEFAULT_HOLDOUT",
    "RELIABILITY_MIN_COUNT",
    "RELIABILITY_TOLERANCE",
    "TEMPERED_TAU_BOUNDS",
    "CalibrationResult",
    "bag_sha256",
    "calibrate",
    "hull_drops",
    "likelihood_name_for",
    "max_reliability_deviation",
    "offset_predictions",
    "pose_split",
    "predicted_matrices",
    "reading_matrices",
    "reading_log_likelihood",
    "store",
    "view_resolution",
    "voa_matrices",
    "write_report",
]

#: Default fraction of the set poses held out for the test readings.
DEFAULT_HOLDOUT = 0.3
#: Reliability bins with at least this many (reading, pose) entries are checked ...
RELIABILITY_MIN_COUNT = 30
#: ... against the diagonal with this tolerance (issue 21's acceptance).
RELIABILITY_TOLERANCE = 0.1
#: Search interval of a tempered tau's exponent (report only).
TEMPERED_TAU_BOUNDS = (1e-4, 1e4)


@dataclass(frozen=True)
class CalibrationResult:
    """A fitted likelihood with its held-out scores.

    Attributes
    ----------
    name : str
        ``lidar_beam_model`` or ``depth_pixel_model``.
    params : dict
        ``voa_core.similarity.get(name, **params)`` is the fitted model.
    metrics : PosteriorMetrics
        The fitted model on the test readings.
    tau_metrics : dict name -> PosteriorMetrics
        Every tau of the sensor stored in the artifact, on the same readings, exponent 1.
    tempered_tau : dict name -> (alpha, PosteriorMetrics)
        The same with each tau's exponent fitted on the training readings.
    test_poses : (P,) bool
        Held-out set poses.
    test_rows : (N,) bool
        Test readings (labelled with a held-out pose).
    off_grid : (N,) bool
        Drop readings (the others are grid readings).
    em : EmTrace
        EM on all training readings.
    exponent : ExponentFit
        The cross-fitted exponent (on training readings scored by an EM that held their pose
        out).
    provenance : dict
        Bags (name, sha256), counts, split, seed, date, twin profile: YAML-safe.
    marginalised : dict or None
        With ``marginalise=M``: ``{"m", "offset_xy", "offset_yaw", "alpha", "metrics"}``, the
        likelihood marginalised over M poses around each set pose, on the same test readings.
    """

    name: str
    params: dict[str, float]
    metrics: _lf.PosteriorMetrics
    tau_metrics: dict[str, _lf.PosteriorMetrics]
    tempered_tau: dict[str, tuple[float, _lf.PosteriorMetrics]]
    test_poses: NDArray[np.bool_] = field(repr=False)
    test_rows: NDArray[np.bool_] = field(repr=False)
    off_grid: NDArray[np.bool_] = field(repr=False)
    em: _lf.EmTrace = field(repr=False)
    exponent: _lf.ExponentFit = field(repr=False)
    provenance: dict[str, Any] = field(default_factory=dict)
    marginalised: dict[str, Any] | None = None

    def similarity(self) -> _similarity.Similarity:
        """The fitted model."""
        return _similarity.get(self.name, **self.params)

    def stored_metrics(self) -> dict[str, Any]:
        """The held-out metrics as stored in the artifact (plain floats / lists)."""
        out: dict[str, Any] = {
            "split": "by nearest set pose",
            "fitted": _metrics_dict(self.metrics),
            "tau": {n: _metrics_dict(m) for n, m in self.tau_metrics.items()},
            "tau_tempered": {
                n: {"alpha": float(a), **_metrics_dict(m)}
                for n, (a, m) in self.tempered_tau.items()
            },
        }
        if self.marginalised is not None:
            mg = self.marginalised
            out["marginalised"] = {
                **{k: mg[k] for k in ("m", "offset_xy", "offset_yaw", "alpha")},
                **_metrics_dict(mg["metrics"]),
            }
        return out


def hull_drops(info: dict[str, Any], model: ObjectModel) -> bool:
    """Whether a dataset's drops (its description ``info``) were simulated on the convex hull
    of a non-convex object: ``voa collect`` did so before it took the closed loop's contact
    geometry (``drop_collision`` not recorded), or ``--collision hull``. Such drops can rest
    elsewhere than ``sim_world``'s and ``voa trial``'s, which collide the CoACD parts (HOLDER:
    category 5 tips into category 3 on the hull; issue 21)."""
    if not int(info.get("drops", 0) or 0) or str(info.get("backend", "mujoco")) != "mujoco":
        return False
    if str(info.get("drop_collision", "hull")) != "hull":
        return False
    return not bool(model.mesh.is_convex)


def likelihood_name_for(sensor_type: str) -> str:
    """The calibrated likelihood of a sensor (``lidar`` / ``depth``)."""
    names = {"lidar": "lidar_beam_model", "depth": "depth_pixel_model"}
    if sensor_type not in names:
        raise ValueError(f"no calibrated likelihood for sensor {sensor_type!r}")
    return names[sensor_type]


def max_reliability_deviation(
    rel: _lf.Reliability, min_count: int = RELIABILITY_MIN_COUNT
) -> float:
    """Largest ``|frequency - mean predicted|`` over the bins with ``>= min_count`` entries
    (0 when no bin has that many)."""
    ok = rel.count >= min_count
    return float(np.max(np.abs(rel.frequency[ok] - rel.mean_predicted[ok]))) if ok.any() else 0.0


def _metrics_dict(m: _lf.PosteriorMetrics) -> dict[str, Any]:
    rel = m.reliability
    return {
        "n": int(m.n),
        "log_loss": float(m.log_loss),
        "top1": float(m.top1),
        "true_weight_median": float(m.true_weight_median),
        "true_weight_mean": float(m.true_weight_mean),
        "mean_confidence": float(m.mean_confidence),
        "ece": float(rel.ece),
        "max_reliability_deviation": max_reliability_deviation(rel),
        "n_degenerate": int(m.n_degenerate),
        "reliability": {
            "edges": [float(v) for v in rel.edges],
            "mean_predicted": [float(v) for v in rel.mean_predicted],
            "frequency": [float(v) for v in rel.frequency],
            "count": [int(v) for v in rel.count],
        },
    }


def bag_sha256(path: str | Path) -> str:
    """sha256 of a bag: of the file, or of a bag folder's files (relative names and contents,
    sorted by name), so a re-recorded or edited bag is told apart."""
    p = Path(path)
    h = hashlib.sha256()
    files = [p] if p.is_file() else sorted(f for f in p.rglob("*") if f.is_file())
    for f in files:
        if p.is_dir():
            h.update(str(f.relative_to(p)).encode() + b"\0")
        with f.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def pose_split(n_poses: int, holdout: float, seed: int) -> NDArray[np.bool_]:
    """(P,) bool mask of the held-out poses: ``round(holdout * P)`` of them (at least 1 and at
    most P - 1), drawn with ``numpy.random.default_rng(seed)``."""
    if not (math.isfinite(holdout) and 0.0 < holdout < 1.0):
        raise ValueError(f"--holdout must be in (0, 1), got {holdout!r}")
    if n_poses < 2:
        raise ValueError("a split by pose needs at least 2 poses")
    n_out = min(n_poses - 1, max(1, int(round(holdout * n_poses))))
    mask = np.zeros(n_poses, dtype=bool)
    mask[np.random.default_rng(seed).permutation(n_poses)[:n_out]] = True
    return mask


def _real_input(model: ObjectModel, obs: NDArray[Any]) -> NDArray[Any]:
    """Readings in the form the likelihoods compare: depth at the similarity resolution."""
    if model.sensor_type == "depth" and model.downsample > 1:
        return downsample_depth(obs, model.downsample)
    return np.asarray(obs)


def reading_log_likelihood(
    sim: _similarity.Similarity,
    predicted: NDArray[Any],
    observations: NDArray[Any],
    config: NDArray[np.int64],
) -> NDArray[np.float64]:
    """(N, P) ``log omega(O_hat(p_j, x_r), o_r)`` of each reading against every pose.

    Parameters
    ----------
    sim : Similarity
        Any similarity or likelihood (its ``log_matrix``: rows real, columns poses).
    predicted : (X, P, ...) array
        The artifact's ``similarity_input()``.
    observations : (N, ...) array
        Readings in the same form (depth downsampled).
    config : (N,) int
        Configuration of each reading.
    """
    out = np.empty((observations.shape[0], predicted.shape[1]), dtype=np.float64)
    for x in np.unique(config):
        rows = np.flatnonzero(config == x)
        out[rows] = sim.log_matrix(observations[rows], predicted[int(x)])
    return out


def _em(
    name: str, model: ObjectModel, real: NDArray[Any], pred_true: NDArray[Any], max_depth: float
) -> tuple[dict[str, float], _lf.EmTrace]:
    if name == "lidar_beam_model":
        assert model.lidar is not None
        return _lf.em_lidar_beam_model(
            real.astype(np.float64),
            pred_true.astype(np.float64),
            min_range=float(model.lidar.range_min),
            max_range=float(model.lidar.range_max),
        )
    return _lf.em_depth_pixel_model(
        real.astype(np.float64), pred_true.astype(np.float64), max_depth=max_depth
    )


def _max_depth(pred: NDArray[Any], real: NDArray[Any]) -> float:
    """Support of the depth model's uniform densities: 2 m, or the deepest valid depth seen
    rounded up to 0.5 m, so every reading lies inside it."""
    vals = [np.max(a[np.isfinite(a) & (a > 0)], initial=0.0) for a in (pred, real)]
    return max(2.0, math.ceil(2.0 * float(max(vals))) / 2.0)


def _tempered(
    ll_train: NDArray[np.float64],
    t_train: NDArray[np.int64],
    ll_test: NDArray[np.float64],
    t_test: NDArray[np.int64],
    prior: NDArray[np.float64],
) -> tuple[float, _lf.PosteriorMetrics] | None:
    """A tau with its own exponent (fitted on the training readings); None when no training
    reading gives its true pose a positive likelihood."""
    try:
        # Wide bounds: a tau's log-similarity is not a log density, so its best exponent can
        # be far above 1 (tau2 / tau3 are too flat), unlike the models' alpha in (0, 1].
        a = _lf.fit_exponent(ll_train, t_train, prior, TEMPERED_TAU_BOUNDS).alpha
    except ValueError:
        return None
    return a, _lf.posterior_metrics(ll_test, t_test, prior, exponent=a)


def offset_predictions(
    model: ObjectModel, m: int, offset_xy: float, offset_yaw: float, seed: int
) -> NDArray[np.float32]:
    """(X, M, P, ...) predictions at ``M`` poses around every set pose, in the form the
    likelihoods compare (depth downsampled): ``[:, 0]`` the set poses themselves, the others
    offset by Gaussian ``(dx, dy)`` (``offset_xy`` m per axis) and ``dyaw`` (``offset_yaw``
    rad), same stable category. Rendered from the artifact's mesh with its sensor settings."""
    from voa_core.poses import PoseSet
    from voa_core.stable_poses import pose_transforms

    if m < 1 or not (offset_xy >= 0 and offset_yaw >= 0):
        raise ValueError("marginalise needs M >= 1 and offsets >= 0")
    ps, n_p = model.pose_set, model.n_poses
    rng = np.random.default_rng(seed)
    d = (
        rng.normal(0.0, 1.0, (3, m, n_p))
        * np.array([offset_xy, offset_xy, offset_yaw])[:, None, None]
    )
    d[:, 0] = 0.0  # the set pose itself
    q = PoseSet(
        np.tile(ps.category, m),
        (ps.yaw[None] + d[2]).ravel(),
        (ps.x[None] + d[0]).ravel(),
        (ps.y[None] + d[1]).ravel(),
        np.full(m * n_p, 1.0 / (m * n_p)),
    )
    tp = pose_transforms(model.stable.transforms, q)
    sens = model.spec["sensor"]
    if model.sensor_type == "lidar":
        from voa_core.lidar_prediction import predict_lidar

        assert model.lidar is not None
        obs = predict_lidar(
            model.mesh,
            tp,
            model.sensor_poses,
            model=model.lidar,
            engine=sens.get("engine", "embree"),
            table_z=model.table_z if sens.get("table") else None,
        )
    else:
        from voa_core.depth_prediction import predict_depth

        assert model.intrinsics is not None
        obs = predict_depth(
            model.mesh,
            tp,
            model.sensor_poses,
            model.intrinsics,
            backend=sens.get("backend", "raycast"),
        )
        obs = _real_input(model, obs)
    return np.asarray(obs, dtype=np.float32).reshape(model.n_configs, m, n_p, *obs.shape[2:])


def _marginal_log_likelihood(
    sim: _similarity.Similarity,
    offsets: NDArray[Any],
    observations: NDArray[Any],
    config: NDArray[np.int64],
) -> NDArray[np.float64]:
    """(N, P) ``log (1/M) sum_m omega(O_hat(p_j + d_m, x_r), o_r)`` (``offsets`` (X, M, P, ...))."""
    from scipy.special import logsumexp

    m = offsets.shape[1]
    lls = [reading_log_likelihood(sim, offsets[:, i], observations, config) for i in range(m)]
    return np.asarray(logsumexp(np.stack(lls), axis=0) - math.log(m), dtype=np.float64)


def calibrate(
    model: ObjectModel,
    dataset: Dataset,
    *,
    holdout: float = DEFAULT_HOLDOUT,
    seed: int = 0,
    marginalise: int = 0,
    offset_xy: float = 0.0015,
    offset_yaw: float = 0.01,
) -> CalibrationResult:
    """Fit the artifact's calibrated likelihood on a dataset (module docstring).

    Parameters
    ----------
    model : ObjectModel
        The artifact the dataset was collected for.
    dataset : Dataset
        :func:`voa_core.evaluation.load_dataset` of the bags (its ``readings``).
    holdout : float
        Fraction of the set poses whose readings are held out for the metrics, in (0, 1).
    seed : int
        Seed of the pose split and of the cross-fitting halves.
    marginalise : int
        0: no comparison; M >= 1: also score the likelihood marginalised over M poses around
        each set pose (module docstring).
    offset_xy, offset_yaw : float
        Standard deviations of those offsets (m per axis, rad); the defaults are the scale of
        the lab profile's placement and configuration errors.

    Raises
    ------
    ValueError
        No readings, a dataset of another object or sensor, or a split that leaves no
        training or no test reading.
    """
    if (dataset.object_id, dataset.sensor_type) != (model.object_id, model.sensor_type):
        raise ValueError(
            f"the dataset is of {dataset.object_id} ({dataset.sensor_type}), the artifact of "
            f"{model.object_id} ({model.sensor_type})"
        )
    rd = dataset.readings
    if rd is None or len(rd) == 0:
        raise ValueError("the dataset holds no readings")
    name = likelihood_name_for(model.sensor_type)
    pred = np.asarray(model.similarity_input())
    real = _real_input(model, rd.observations)
    prior = np.asarray(model.pose_set.weights, dtype=np.float64)
    label = np.asarray(rd.nearest, dtype=np.int64)
    config = np.asarray(rd.config, dtype=np.int64)
    test_poses = pose_split(model.n_poses, holdout, seed)
    test = test_poses[label]
    train = ~test
    if not train.any() or not test.any():
        raise ValueError(
            f"the split by pose (holdout {holdout}, seed {seed}) leaves "
            f"{int(train.sum())} training and {int(test.sum())} test readings; need both "
            "(more poses observed, or another --holdout / --seed)"
        )
    pred_true = pred[config, label]
    max_depth = _max_depth(pred, real) if name == "depth_pixel_model" else 2.0

    # Cross-fitted exponent: two halves of the training poses, each scored by EM on the other.
    train_poses = np.flatnonzero(~test_poses & np.isin(np.arange(model.n_poses), label))
    half = np.zeros(model.n_poses, dtype=bool)
    rng = np.random.default_rng(seed + 1)
    half[rng.permutation(train_poses)[: max(1, train_poses.size // 2)]] = True
    fold = half[label]
    ll_train = np.empty((int(train.sum()), model.n_poses), dtype=np.float64)
    train_idx = np.flatnonzero(train)
    offsets = (
        offset_predictions(model, marginalise, offset_xy, offset_yaw, seed) if marginalise else None
    )
    ll_train_marg = np.empty_like(ll_train) if offsets is not None else None
    for side in (True, False):
        fit_rows, score_rows = train & (fold == side), train & (fold != side)
        if not fit_rows.any() or not score_rows.any():
            # One training pose only: score it in-sample (nothing else to hold out).
            fit_rows, score_rows = train, train & (fold == side)
            if not score_rows.any():
                continue
        prm_half, _ = _em(name, model, real[fit_rows], pred_true[fit_rows], max_depth)
        sim1 = _similarity.get(name, **prm_half)
        ll_rows = reading_log_likelihood(sim1, pred, real[score_rows], config[score_rows])
        at = np.searchsorted(train_idx, np.flatnonzero(score_rows))
        ll_train[at] = ll_rows
        if offsets is not None and ll_train_marg is not None:
            ll_train_marg[at] = _marginal_log_likelihood(
                sim1, offsets, real[score_rows], config[score_rows]
            )
    exponent = _lf.fit_exponent(ll_train, label[train], prior)

    params, trace = _em(name, model, real[train], pred_true[train], max_depth)
    params["alpha"] = float(exponent.alpha)
    fitted = _similarity.get(name, **params)
    metrics = _lf.posterior_metrics(
        reading_log_likelihood(fitted, pred, real[test], config[test]), label[test], prior
    )

    marginalised: dict[str, Any] | None = None
    if offsets is not None and ll_train_marg is not None:
        a_marg = _lf.fit_exponent(ll_train_marg, label[train], prior).alpha
        sim_marg = _similarity.get(name, **{**params, "alpha": 1.0})
        ll_te = _marginal_log_likelihood(sim_marg, offsets, real[test], config[test])
        marginalised = {
            "m": int(marginalise),
            "offset_xy": float(offset_xy),
            "offset_yaw": float(offset_yaw),
            "alpha": float(a_marg),
            "metrics": _lf.posterior_metrics(ll_te, label[test], prior, exponent=a_marg),
        }

    tau_metrics: dict[str, _lf.PosteriorMetrics] = {}
    tempered: dict[str, tuple[float, _lf.PosteriorMetrics]] = {}
    taus = [n for n in update_functions_for(model) if n in model.similarity_params]
    for n in taus:
        sim = model.similarity_function(n)
        ll_te = reading_log_likelihood(sim, pred, real[test], config[test])
        tau_metrics[n] = _lf.posterior_metrics(ll_te, label[test], prior)
        ll_tr = reading_log_likelihood(sim, pred, real[train], config[train])
        tt = _tempered(ll_tr, label[train], ll_te, label[test], prior)
        if tt is not None:
            tempered[n] = tt

    # Where the drops came to rest, per stable category, against the prior's category mass
    # (the report's check that the bags' drops are the closed loop's; issue 21).
    pose_cat = np.asarray(model.pose_set.category, dtype=np.int64)
    drop_cat = np.asarray(rd.true_pose[np.asarray(rd.off_grid, dtype=bool), 0], dtype=np.int64)
    n_cat = int(max(pose_cat.max(initial=-1), drop_cat.max(initial=-1)) + 1)
    cat_mass = np.bincount(pose_cat, weights=prior / prior.sum(), minlength=n_cat)
    bags = [{"name": Path(b).name, "sha256": bag_sha256(b)} for b in dataset.bags]
    provenance: dict[str, Any] = {
        "bags": bags,
        "n_readings": len(rd),
        "n_off_grid": int(rd.off_grid.sum()),
        "n_train": int(train.sum()),
        "n_test": int(test.sum()),
        "n_test_poses": int(test_poses.sum()),
        "holdout": float(holdout),
        "seed": int(seed),
        "split": "by nearest set pose; exponent cross-fitted over two halves of the training poses",
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "twin_profile": str(dataset.info.get("twin_profile", "unknown")),
        "object_id": model.object_id,
        "sensor_type": model.sensor_type,
        "em_iterations": int(trace.n_iter),
        "em_converged": bool(trace.converged),
        "exponent_log_loss": float(exponent.log_loss),
        "exponent_log_loss_at_one": float(exponent.log_loss_at_one),
        "drop_collision": str(dataset.info.get("drop_collision", "not recorded")),
        "drop_categories": {
            "prior_mass": [float(v) for v in cat_mass],
            "drop_readings": [int(v) for v in np.bincount(drop_cat, minlength=n_cat)],
        },
    }
    return CalibrationResult(
        name=name,
        params={k: float(v) for k, v in params.items()},
        metrics=metrics,
        tau_metrics=tau_metrics,
        tempered_tau=tempered,
        test_poses=test_poses,
        test_rows=test,
        off_grid=np.asarray(rd.off_grid, dtype=bool),
        em=trace,
        exponent=exponent,
        provenance=provenance,
        marginalised=marginalised,
    )


def predicted_matrices(model: ObjectModel, sim: _similarity.Similarity) -> NDArray[np.float32]:
    """(X, P, P) float32 ``S[x, k, j] = sim.matrix(O_hat(., x), O_hat(., x))[k, j]``: the
    scaled likelihood of pose k's prediction under pose j, the convention (and scaled, [0, 1]
    form) of the artifact's tau1-tau6 matrices that the VOA planner reads."""
    src = model.similarity_input()
    return np.stack([sim.matrix(src[x], src[x]) for x in range(model.n_configs)]).astype(np.float32)


def reading_matrices(
    model: ObjectModel, sim: _similarity.Similarity, dataset: Dataset
) -> NDArray[np.float32]:
    """(X, P, P) float32 VOA matrices from the calibration's own grid readings: row ``k`` of
    configuration ``x`` is the likelihood of the real reading of pose ``k`` from ``x`` under
    every pose ``j`` (the prediction where the dataset has no such reading), scaled to a
    maximum of 1 over the poses the prior supports.

    Why not the noise-free predictions (:func:`predicted_matrices`): a calibrated likelihood
    is sharp, and scored on O_hat itself every pose recognises itself, so the helper predicts
    a VOA the readings never deliver (about 0.45 for every lidar configuration of HOLDER). The
    real readings carry the spread the actor meets: one draw of it per pose and configuration,
    which the VOA averages over the poses.
    """
    src = model.similarity_input()
    real = _real_input(model, dataset.observations)
    prior = np.asarray(model.pose_set.weights, dtype=np.float64)
    out = np.empty((model.n_configs, model.n_poses, model.n_poses), dtype=np.float32)
    for x in range(model.n_configs):
        seen = dataset.observed[x]
        shape = (-1,) + (1,) * (src[x].ndim - 1)
        rows = np.where(seen.reshape(shape), real[x], src[x])
        out[x] = scaled_likelihood(sim.log_matrix(rows, src[x]), prior).astype(np.float32)
    return out


def view_resolution(matrices: ArrayLike, prior: ArrayLike) -> NDArray[np.float64]:
    """What each configuration can resolve, by the helper's own model of its readings.

    Row ``k`` of ``matrices[x]`` is the (scaled) likelihood of a reading of pose ``k`` from
    configuration ``x`` under every pose (:func:`reading_matrices`); with the prior it gives
    the posterior that reading leaves, and its entry ``k`` the weight of the true pose.

    Parameters
    ----------
    matrices : (X, P, P) float
        VOA matrices (rows: the pose read; columns: the pose scored).
    prior : (P,) float
        Pose-set weights.

    Returns
    -------
    (X, 2) float
        Per configuration: the median over the poses the prior supports of the true pose's
        posterior weight, and its prior-weighted mean. A view whose median stays below 0.5
        leaves most poses sharing their posterior with a look-alike, however good the
        likelihood (two poses with one scan cannot be told apart by any model).
    """
    s = np.asarray(matrices, dtype=np.float64)
    w = np.asarray(prior, dtype=np.float64)
    if s.ndim != 3 or s.shape[1] != s.shape[2] or w.shape != (s.shape[1],):
        raise ValueError(f"need (X, P, P) matrices and a (P,) prior, got {s.shape}, {w.shape}")
    joint = s * w[None, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        post = joint / joint.sum(axis=2, keepdims=True)
    own = np.nan_to_num(np.diagonal(post, axis1=1, axis2=2))  # (X, P)
    support = w > 0
    wn = w[support] / w[support].sum()
    return np.stack([np.median(own[:, support], axis=1), own[:, support] @ wn], axis=1)


def voa_matrices(
    model: ObjectModel, result: CalibrationResult, dataset: Dataset | None = None
) -> NDArray[np.float32]:
    """The fit's (X, P, P) VOA matrices: from ``dataset``'s grid readings
    (:func:`reading_matrices`) when given, else from the noise-free predictions
    (:func:`predicted_matrices`)."""
    sim = result.similarity()
    if dataset is not None:
        return reading_matrices(model, sim, dataset)
    return predicted_matrices(model, sim)


def store(
    model: ObjectModel,
    result: CalibrationResult,
    dataset: Dataset | None = None,
    matrices: NDArray[np.float32] | None = None,
) -> Path:
    """Write the fit into the artifact folder ``model.path`` (in place), with its VOA
    matrices (``matrices``, default :func:`voa_matrices` of ``dataset``)."""
    if model.path is None:
        raise ValueError("the model has no artifact folder (load it with load_artifact)")
    if matrices is None:
        matrices = voa_matrices(model, result, dataset)
    return write_calibration(
        model.path,
        result.name,
        result.params,
        matrices,
        provenance=result.provenance,
        metrics=result.stored_metrics(),
    )


# -- report -----------------------------------------------------------------------------------


def _label(name: str) -> str:
    return f"{TAU_LABELS.get(name, name)} ({name})"


def _fmt(v: float, nd: int = 3) -> str:
    return "inf" if v == math.inf else ("-" if not math.isfinite(v) else f"{v:.{nd}f}")


def _plots(out: Path, result: CalibrationResult) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [(result.name, result.metrics)] + list(result.tau_metrics.items())
    labels = [TAU_LABELS.get(n, n) for n, _ in rows]
    paths: list[Path] = []
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    panels = (
        ("held-out log-loss (nats / reading)", "log_loss"),
        ("top-1 pose accuracy", "top1"),
        ("median posterior of the true pose", "true_weight_median"),
    )
    for ax, (title, key) in zip(axes, panels, strict=True):
        vals = [float(getattr(m, key)) for _, m in rows]
        tmp = [
            float(getattr(result.tempered_tau[n][1], key)) if n in result.tempered_tau else np.nan
            for n, _ in rows
        ]
        finite = [v for v in vals + tmp if math.isfinite(v)]
        cap = 1.1 * max(finite) if finite else 1.0
        xs = np.arange(len(rows))
        shown = [v if math.isfinite(v) else cap for v in vals]
        bars = ax.bar(xs - 0.2, shown, 0.4, color=["C0"] + ["C7"] * (len(rows) - 1))
        # An infinite log-loss is drawn at the cap; a tau without a tempered fit not at all.
        tmp_shown = [0.0 if math.isnan(v) else (v if math.isfinite(v) else cap) for v in tmp]
        ax.bar(xs + 0.2, tmp_shown, 0.4, color="C1", alpha=0.7)
        for b, v in zip(bars, vals, strict=True):
            ax.annotate(
                _fmt(v, 2),
                (b.get_x() + b.get_width() / 2, b.get_height()),
                ha="center",
                va="bottom",
                fontsize=7,
            )
        ax.set_xticks(xs, labels)
        ax.set_title(title, fontsize=9)
    axes[0].legend(
        [plt.Rectangle((0, 0), 1, 1, color="C0"), plt.Rectangle((0, 0), 1, 1, color="C1")],
        ["as used (fitted / tau)", "tau tempered"],
        fontsize=7,
    )
    fig.tight_layout()
    p = out / "metrics.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    n = len(rows)
    fig, axes = plt.subplots(1, n, figsize=(3.4 * n, 3.6), squeeze=False)
    for ax, (name, m) in zip(axes[0], rows, strict=True):
        rel = m.reliability
        ok = rel.count > 0
        big = rel.count >= RELIABILITY_MIN_COUNT
        ax.plot([0, 1], [0, 1], "k--", lw=0.8)
        ax.fill_between(
            [0, 1],
            [-RELIABILITY_TOLERANCE, 1 - RELIABILITY_TOLERANCE],
            [RELIABILITY_TOLERANCE, 1 + RELIABILITY_TOLERANCE],
            color="0.9",
        )
        ax.plot(rel.mean_predicted[ok & big], rel.frequency[ok & big], "o-", color="C0")
        ax.plot(
            rel.mean_predicted[ok & ~big], rel.frequency[ok & ~big], "o", mfc="none", color="C3"
        )
        for mp, fr, c in zip(rel.mean_predicted[ok], rel.frequency[ok], rel.count[ok], strict=True):
            ax.annotate(
                str(int(c)), (mp, fr), fontsize=6, xytext=(3, -8), textcoords="offset points"
            )
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("predicted posterior (bin mean)")
        ax.set_title(
            f"{TAU_LABELS.get(name, name)}: max dev {max_reliability_deviation(rel):.3f}",
            fontsize=9,
        )
    axes[0][0].set_ylabel("frequency of the true pose")
    fig.suptitle(
        f"reliability (counts per bin; open red: < {RELIABILITY_MIN_COUNT} entries; "
        f"grey band +-{RELIABILITY_TOLERANCE})",
        fontsize=9,
    )
    fig.tight_layout()
    p = out / "reliability.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


def write_report(
    out: str | Path,
    model: ObjectModel,
    result: CalibrationResult,
    resolution: NDArray[np.float64] | None = None,
) -> Path:
    """Write ``out/calibration.md`` with ``out/metrics.png`` and ``out/reliability.png``;
    ``resolution`` (:func:`view_resolution` of the stored VOA matrices) adds a table per
    configuration."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    plots = _plots(d, result)
    m = result.metrics
    pv = result.provenance
    taus = result.tau_metrics
    best_tau = min((t.log_loss for t in taus.values()), default=math.inf)
    dev = max_reliability_deviation(m.reliability)
    lines = [
        f"# Calibration of {_label(result.name)}: {model.object_id} ({model.sensor_type})",
        "",
        f"Artifact `{model.path}`; bags "
        + ", ".join(f"`{b['name']}` (sha256 {b['sha256'][:12]}...)" for b in pv["bags"])
        + f"; twin profile `{pv['twin_profile']}`; {pv['date']}.",
        "",
        f"Readings: {pv['n_readings']} ({pv['n_off_grid']} off-grid drops). Split by nearest "
        f"set pose: {pv['n_test_poses']} of {model.n_poses} poses held out (holdout "
        f"{pv['holdout']}, seed {pv['seed']}): {pv['n_train']} training, {pv['n_test']} test "
        "readings. EM on the training readings; the exponent by the log-loss of training "
        "readings scored by an EM that held their pose out (two halves of the training "
        "poses). Posterior prior: the artifact's pose-set weights.",
        "",
        "## Acceptance (held-out readings)",
        "",
        f"- log-loss {_fmt(m.log_loss)} against the best tau's {_fmt(best_tau)}: "
        + ("**beats every tau**" if m.log_loss < best_tau else "**does not beat every tau**"),
        f"- reliability: largest |frequency - predicted| over bins with >= "
        f"{RELIABILITY_MIN_COUNT} entries {dev:.3f}: "
        + (
            f"**within {RELIABILITY_TOLERANCE}**"
            if dev <= RELIABILITY_TOLERANCE
            else f"**outside {RELIABILITY_TOLERANCE}** (by {dev - RELIABILITY_TOLERANCE:.3f})"
        ),
        "",
        "## Held-out metrics",
        "",
        "| model | log-loss | top-1 | median true-pose weight | mean confidence | ECE | "
        "max reliability dev |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, pm in [(result.name, m), *taus.items()]:
        lines.append(
            f"| {_label(name)} | {_fmt(pm.log_loss)} | {_fmt(pm.top1)} | "
            f"{_fmt(pm.true_weight_median)} | {_fmt(pm.mean_confidence)} | "
            f"{_fmt(pm.reliability.ece, 4)} | {_fmt(max_reliability_deviation(pm.reliability))} |"
        )
    if result.marginalised is not None:
        mg = result.marginalised
        pm = mg["metrics"]
        lines.append(
            f"| {_label(result.name)} marginalised over {mg['m']} poses (std "
            f"{1000 * mg['offset_xy']:.3g} mm, {mg['offset_yaw']:.3g} rad; alpha "
            f"{mg['alpha']:.4g}) | {_fmt(pm.log_loss)} | {_fmt(pm.top1)} | "
            f"{_fmt(pm.true_weight_median)} | {_fmt(pm.mean_confidence)} | "
            f"{_fmt(pm.reliability.ece, 4)} | {_fmt(max_reliability_deviation(pm.reliability))} |"
        )
    for name, (a, pm) in result.tempered_tau.items():
        lines.append(
            f"| {_label(name)} tempered (alpha {a:.4g}) | {_fmt(pm.log_loss)} | "
            f"{_fmt(pm.top1)} | {_fmt(pm.true_weight_median)} | {_fmt(pm.mean_confidence)} | "
            f"{_fmt(pm.reliability.ece, 4)} | {_fmt(max_reliability_deviation(pm.reliability))} |"
        )
    lines += [
        "",
        "log-loss: mean -log posterior of the nearest set pose (nats per reading; inf when a "
        "reading gives it 0). Tempered: the tau's log-likelihood times an exponent fitted on "
        "the training readings (not how the actor uses it).",
        "",
        "## Reliability of the fitted model",
        "",
        "Every (reading, pose) posterior entry, binned by its value; frequency = fraction of "
        "the bin's entries that are the true pose.",
        "",
        "| bin | mean predicted | frequency | count | |dev| |",
        "|---|---|---|---|---|",
    ]
    rel = m.reliability
    for i in range(rel.count.size):
        lines.append(
            f"| [{rel.edges[i]:.1f}, {rel.edges[i + 1]:.1f}) | {_fmt(rel.mean_predicted[i])} | "
            f"{_fmt(rel.frequency[i])} | {int(rel.count[i])} | "
            f"{_fmt(abs(rel.frequency[i] - rel.mean_predicted[i]))} |"
        )
    dc = pv.get("drop_categories")
    if dc and sum(dc["drop_readings"]):
        n_drop = sum(dc["drop_readings"])
        lines += [
            "",
            "## Drops against the prior",
            "",
            f"Where the bags' drops came to rest (drop contact geometry "
            f"`{pv.get('drop_collision', 'not recorded')}`), per stable category, against the "
            "category mass of the posterior's prior (the artifact's pose-set weights). The "
            "closed loop (`sim_world`, `voa trial`) drops on the CoACD parts of a non-convex "
            "mesh; drops on its hull can rest elsewhere (issue 21).",
            "",
            "| category | prior mass | drop readings | fraction |",
            "|---|---|---|---|",
            *[
                f"| {c} | {pm:.3f} | {n} | {n / n_drop:.3f} |"
                for c, (pm, n) in enumerate(zip(dc["prior_mass"], dc["drop_readings"], strict=True))
            ],
        ]
    if resolution is not None:
        lines += [
            "",
            "## What each configuration can resolve",
            "",
            "The true pose's posterior weight after one reading from each configuration, by the "
            "VOA matrices just stored (the helper's model of that view's readings: the bags' "
            "grid readings scored against every pose): median over the poses, and the "
            "prior-weighted mean. Below 0.5, most poses share their posterior with a "
            "look-alike from that view.",
            "",
            "| configuration | median true-pose weight | mean |",
            "|---|---|---|",
            *[f"| {x} | {r[0]:.3f} | {r[1]:.3f} |" for x, r in enumerate(resolution)],
        ]
    lines += [
        "",
        "## Fitted parameters",
        "",
        f"`similarity.get('{result.name}', **params)`, stored in the artifact's `calibration` "
        "section (`voa_core.artifact.load_calibration`):",
        "",
        "| parameter | value |",
        "|---|---|",
        *[f"| {k} | {v:.6g} |" for k, v in result.params.items()],
        "",
        f"EM: {result.em.n_iter} iterations, converged {result.em.converged}. Exponent: "
        f"cross-fitted log-loss {result.exponent.log_loss:.3f} (at alpha 1: "
        f"{result.exponent.log_loss_at_one:.3f}) on {result.exponent.n_rows} readings.",
        "",
        "## Plots",
        "",
        *[f"![{p.stem}]({p.name})" for p in plots],
        "",
    ]
    path = d / "calibration.md"
    path.write_text("\n".join(lines))
    return path
