"""The object-model artifact: building it from a spec (``voa prepare``), saving and loading.

Folder layout (``schema_version`` 1)::

    DIR/model.yaml            schema_version, object id, units, frames, the normalised spec,
                              sensor / gripper / provider parameters, shapes, sha256 hashes
    DIR/arrays.npz            every array except the similarity matrices (uncompressed)
    DIR/similarity/<name>.npy float32 (X, P, P) per update function, opened memory-mapped
    DIR/mesh.ply              the object mesh in metres (object frame), for the simulation

``model.yaml`` ``calibration`` (optional, written by ``voa calibrate`` through
:func:`write_calibration`): ``{version, sha256, likelihoods: {name: {params, provenance,
metrics}}}`` per calibrated likelihood (:func:`voa_core.similarity.likelihood_names`): its
fitted keyword parameters (exactly those of ``similarity.get(name, **params)``), where they come
from (bags and their sha256, readings, split seed, date, twin profile) and the held-out metrics.
``sha256`` is over the canonical JSON of ``likelihoods``. A calibrated name also has its
``similarity.<name>`` entry (the same params) and matrix, so ``model.similarity_function(name)``
and the VOA planner use it like tau1-tau6. :func:`load_calibration` returns ``{name: params}``.

``model.yaml`` ``grasp_scores`` (optional, written by ``voa grasp-scores``; absent: the scores
are the spec provider's, ``grasp_provider``): ``{version, source, sha256, mujoco: {params,
prior, prior_strength, provenance}}``. ``source`` (``analytic`` | ``mujoco``) says which matrix
``grasp_scores`` is: the spec's scores (kept as ``grasp_scores_analytic``) or the MuJoCo trial
counts ``grasp_score_successes`` / ``grasp_score_trials`` smoothed towards them
(:mod:`voa_core.grasp_source`: ``(s + K a) / (n + K)``, ``K = prior_strength``). ``sha256`` is
over the canonical JSON of ``{source, mujoco}``; the loader recomputes the active matrix from
the counts and raises :class:`ArtifactError` when ``grasp_scores`` is not it.
:func:`select_grasp_scores` switches the source in place.

``arrays.npz`` keys and shapes (C categories, P poses, G grasps, X sensor configurations):

- ``stable_transforms`` (C, 4, 4) f8, ``stable_probabilities`` (C,) f8
- ``pose_category`` (P,) i8, ``pose_yaw`` / ``pose_x`` / ``pose_y`` / ``pose_weights`` (P,) f8
- ``pose_transforms`` (P, 4, 4) f8: T = Trans(x, y, 0) Rz(yaw) T_stable[c] (object -> world)
- ``grasp_poses`` (G, 4, 4) f8 (TCP -> world), ``grasp_widths`` (G,) f8,
  ``grasp_categories`` (G,) i8
- ``grasp_scores`` (P, G) f8 in [0, 1]: the active scores (``grasp_scores.source``)
- with MuJoCo scores: ``grasp_score_successes`` / ``grasp_score_trials`` (P, G) i8,
  ``grasp_scores_analytic`` (P, G) f8 (the spec's); ``grasp_score_interval`` (P, G, 2) f8
- ``sensor_poses`` (X, 4, 4) f8: laser frame or camera optical frame -> world
- ``sensor_joints`` (X, 6) f8 and ``sensor_scores`` (X,) f8 (H(x)): depth only
- ``observations``: lidar (X, P, B) f4 ranges (m, +-inf per REP 117); depth (X, P, H, W) f4
  z-depth (m, 0 = none)
- ``similarity_observations``: the observations the similarity matrices were computed from
  (depth: downsampled by ``sensor.downsample``; lidar: absent, identical to ``observations``)
- ``poi`` (3,) f8: point of interest (drop point on the table) in ``world``

Similarity convention: ``S[x, k, j] = omega(O_hat(p_j, x), O_hat(p_k, x))`` = row k is the
observation of true pose k (``sim.matrix(pred, pred)``).

Reproducibility: every random step is seeded from the spec, so the same spec gives identical
arrays; ``model.yaml`` records a sha256 per array to check it.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import math
import os
import time
import zipfile
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
import yaml
from numpy.typing import NDArray

from . import similarity as _similarity
from .depth_image import CameraIntrinsics, downsample_depth
from .depth_prediction import predict_depth
from .grasp_scores import ObjectGeometry, get_provider
from .grasp_source import GRASP_SCORES_VERSION, GRASP_SOURCES, MujocoScores
from .grasps import (
    ArmReach,
    GraspSet,
    GripperModel,
    generate_grasps,
    generate_grasps_at,
    grasp_frame,
)
from .lidar_prediction import LidarModel, predict_lidar
from .objects import builtin_mesh, load_mesh
from .pose_sets import explicit_pose_set, sampled_pose_set
from .poses import PoseSet
from .sensor_configs import depth_camera_configs, lidar_ring
from .spec import Spec, SpecError
from .stable_poses import (
    StablePoses,
    compute_stable_poses,
    override_probabilities,
    pose_transforms,
    rotation_z,
    stable_poses_from_transforms,
)

__all__ = [
    "SCHEMA_VERSION",
    "ArtifactError",
    "ObjectModel",
    "build_model",
    "save_artifact",
    "load_artifact",
    "array_hashes",
    "CALIBRATION_VERSION",
    "calibration_hash",
    "likelihood_parameters",
    "load_calibration",
    "write_calibration",
    "grasp_scores_hash",
    "select_grasp_scores",
]

SCHEMA_VERSION = 1
#: Version of the ``model.yaml`` ``calibration`` section (see the module docstring).
CALIBRATION_VERSION = 1


@dataclass
class ObjectModel:
    """Everything the helper and actor need about one object + sensor (see the module docstring).

    Attributes
    ----------
    object_id : str
    spec : dict, the normalised spec
    mesh : trimesh.Trimesh, metres, object frame
    stable : StablePoses, C categories
    pose_set : PoseSet, P poses (world) with prior weights
    pose_transforms : (P, 4, 4) f8 object -> world
    grasps : GraspSet, G world-frame grasps
    gripper : GripperModel
    grasp_scores : (P, G) f8, the active scores (``grasp_score_source``'s)
    sensor_type : 'lidar' or 'depth'
    sensor_poses : (X, 4, 4) f8
    observations : (X, P, B) or (X, P, H, W) f4
    similarity : dict name -> (X, P, P) f4 (numpy memmaps after :func:`load_artifact`)
    similarity_params : dict name -> parameters for :func:`voa_core.similarity.get`
    poi : (3,) f8
    table_z : float
    lidar : LidarModel or None
    intrinsics : CameraIntrinsics or None (of ``observations``)
    downsample : int, depth reduction factor for the similarity
    similarity_observations : (X, P, h, w) f4 for depth (None for lidar)
    sensor_joints, sensor_scores : depth only, (X, 6) and (X,)
    grasp_provider : dict {provider, params}
    grasp_score_trials : (P, G) i8 or None, attempts behind each score (MuJoCo trials)
    grasp_score_interval : (P, G, 2) f8 or None, 95 % Wilson interval of each score
    calibration : dict name -> {params, provenance, metrics}, the calibrated likelihoods
        (``model.yaml`` ``calibration.likelihoods``; empty when not calibrated)
    grasp_score_source : 'analytic' or 'mujoco', where ``grasp_scores`` comes from
    mujoco_scores : MujocoScores or None, the MuJoCo trial counts and the spec's scores
    path : Path of the artifact folder, when loaded or saved
    """

    object_id: str
    spec: dict[str, Any]
    mesh: trimesh.Trimesh
    stable: StablePoses
    pose_set: PoseSet
    pose_transforms: NDArray[np.float64]
    grasps: GraspSet
    gripper: GripperModel
    grasp_scores: NDArray[np.float64]
    sensor_type: str
    sensor_poses: NDArray[np.float64]
    observations: NDArray[np.float32]
    similarity: dict[str, NDArray[np.float32]]
    similarity_params: dict[str, dict[str, Any]]
    poi: NDArray[np.float64]
    table_z: float = 0.0
    lidar: LidarModel | None = None
    intrinsics: CameraIntrinsics | None = None
    downsample: int = 1
    similarity_observations: NDArray[np.float32] | None = None
    sensor_joints: NDArray[np.float64] | None = None
    sensor_scores: NDArray[np.float64] | None = None
    grasp_provider: dict[str, Any] = field(default_factory=dict)
    grasp_score_trials: NDArray[np.int64] | None = None
    grasp_score_interval: NDArray[np.float64] | None = None
    calibration: dict[str, dict[str, Any]] = field(default_factory=dict)
    grasp_score_source: str = "analytic"
    mujoco_scores: MujocoScores | None = None
    path: Path | None = None

    @property
    def n_poses(self) -> int:
        """|P|."""
        return len(self.pose_set)

    @property
    def n_grasps(self) -> int:
        """|G|."""
        return len(self.grasps)

    @property
    def n_configs(self) -> int:
        """|X|."""
        return int(self.sensor_poses.shape[0])

    def similarity_input(self) -> NDArray[np.float32]:
        """Observations in the form the similarity functions compare (depth: downsampled)."""
        return (
            self.observations
            if self.similarity_observations is None
            else (self.similarity_observations)
        )

    @property
    def calibration_params(self) -> dict[str, dict[str, float]]:
        """``{name: params}`` of the calibrated likelihoods: ``similarity.get(name, **params)``."""
        return {n: dict(c["params"]) for n, c in self.calibration.items()}

    def similarity_function(self, name: str) -> _similarity.Similarity:
        """The similarity object the matrix ``name`` was computed with (a calibrated
        likelihood: built with its fitted parameters).

        Raises
        ------
        KeyError
            When the artifact has neither a matrix nor a calibration called ``name``.
        """
        if name not in self.similarity_params and name in self.calibration:
            return _similarity.get(name, **self.calibration[name]["params"])
        return _similarity.get(name, **self.similarity_params[name])


def pose_set_id(model: ObjectModel) -> str:
    """Content hash of the pose set (``PoseBelief.pose_set_id``): 16 hex digits, so a belief can
    be matched to the artifact whose poses it weighs."""
    h = hashlib.sha256(np.ascontiguousarray(model.pose_set.as_array()).tobytes())
    return h.hexdigest()[:16]


def _progress(total: int, enabled: bool, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, disable=not enabled, desc=desc, unit="step")


def _mesh(spec: Spec) -> trimesh.Trimesh:
    if spec.mesh_path is None:
        return builtin_mesh(spec.data["object"]["builtin"])
    return load_mesh(spec.mesh_path, spec.mesh_scale, source="object.mesh")


def _stable(spec: Spec, mesh: trimesh.Trimesh) -> StablePoses:
    sp = spec.data["stable_poses"]
    if "transforms" in sp:
        return stable_poses_from_transforms(mesh, sp["transforms"], sp.get("probabilities"))
    st = compute_stable_poses(
        mesh,
        threshold=sp["threshold"],
        merge_angle=sp["merge_angle"],
        min_probability=sp["min_probability"],
    )
    if "probabilities" in sp:
        if len(sp["probabilities"]) != len(st):
            raise SpecError(
                f"stable_poses.probabilities: {len(sp['probabilities'])} values given but the "
                f"mesh has {len(st)} stable categories"
            )
        st = override_probabilities(st, sp["probabilities"])
    return st


def _pose_set(spec: Spec, st: StablePoses) -> PoseSet:
    ps = spec.data["pose_set"]
    if ps["mode"] == "sampled":
        return sampled_pose_set(
            st.probabilities,
            spec.drop_point,
            ps["n"],
            seed=ps["seed"],
            mu_yaw=ps["mu_yaw"],
            kappa=ps["kappa"],
            cov_xy=ps["cov_xy"],
        )
    try:
        return explicit_pose_set(
            ps["poses"],
            len(st),
            prior=ps["prior"],
            category_probs=st.probabilities,
            drop_point_xy=spec.drop_point,
            mu_yaw=ps.get("mu_yaw"),
            kappa=ps.get("kappa"),
            cov_xy=ps.get("cov_xy"),
        )
    except ValueError as exc:
        raise SpecError(f"pose_set.{exc}") from exc


def _generation_poses(ps: PoseSet, n: int) -> NDArray[np.int64]:
    """Indices of up to n poses: the first pose of every category first, then the rest."""
    cat = np.asarray(ps.category)
    _, first = np.unique(cat, return_index=True)
    first = np.sort(first)
    rest = np.setdiff1d(np.arange(len(cat)), first)
    return np.concatenate([first, rest])[:n].astype(np.int64)


def _category_yaw_grid(
    n_categories: int, n_yaw: int, yaw_span: float, mu_yaw: float
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Generation poses of ``at: category_yaw``: every category x ``n_yaw`` yaws (rad).

    The yaws are the centres of ``n_yaw`` equal bins of ``yaw_span`` centred on ``mu_yaw``
    (the full circle: evenly spaced with no duplicate at +-pi). Returns (C * n_yaw,) category
    indices (category-major) and yaws.
    """
    k = np.arange(n_yaw, dtype=np.float64)
    yaw = mu_yaw + yaw_span * ((k + 0.5) / n_yaw - 0.5)
    cats = np.repeat(np.arange(n_categories, dtype=np.int64), n_yaw)
    return cats, np.tile(yaw, n_categories)


def _grasps(
    spec: Spec, mesh: trimesh.Trimesh, st: StablePoses, ps: PoseSet, tp: NDArray[np.float64]
) -> GraspSet:
    g = spec.data["grasps"]
    if g["mode"] == "explicit":
        pos = np.array([it["position"] for it in g["list"]])
        rot = []
        for it in g["list"]:
            if "rotation" in it:
                rot.append(np.asarray(it["rotation"]))
            else:
                rot.append(grasp_frame(np.zeros(3), it["closing"], it["approach"])[:3, :3])
        t = np.tile(np.eye(4), (len(pos), 1, 1))
        t[:, :3, :3] = np.stack(rot)
        t[:, :3, 3] = pos
        return GraspSet(t, np.array([it["width"] for it in g["list"]]))
    kw: dict[str, Any] = dict(
        n_samples=g["n_samples"],
        seed=g["seed"],
        friction=g["friction"],
        pre_grasp_margin=g["pre_grasp_margin"],
        table_z=spec.table_z,
        table_clearance=g["table_clearance"],
    )
    if "approach_sweep" in g:
        kw["approach_sweep"] = g["approach_sweep"]
    if g.get("horizontal_candidates"):
        kw["horizontal_candidates"] = True
    if "width_clearance" in g:
        kw["width_clearance"] = g["width_clearance"]
    if "approach_tilts" in g:
        kw["approach_tilts"] = tuple(g["approach_tilts"])
    if g.get("reachability") is not None:
        r = g["reachability"]
        kw["reach"] = ArmReach(
            base_xyz=tuple(r["base_xyz"]),
            base_yaw=r["base_yaw"],
            tcp_offset=tuple(r["tcp_offset"]),
            home_q=tuple(r["home_q"]),
            approach_distance=r["approach_distance"],
            lift_height=r["lift_height"],
            ik_max_iter=r.get("ik_max_iter", ArmReach.ik_max_iter),
        )
    try:
        if g["at"] == "category_yaw":
            cats, yaws = _category_yaw_grid(
                len(st), g["n_yaw"], g["yaw_span"], spec.data["pose_set"].get("mu_yaw", 0.0)
            )
            st_t = st.transforms.copy()
            st_t[:, 2, 3] += spec.table_z
            tc = rotation_z(yaws) @ st_t[cats]
            tc[:, :2, 3] += spec.drop_point
            return generate_grasps_at(mesh, tc, cats, spec.gripper, per_pose=g["per_pose"], **kw)
        if g["at"] == "pose_set":
            idx = _generation_poses(ps, g["n_poses"])
            return generate_grasps_at(
                mesh, tp[idx], ps.category[idx], spec.gripper, per_pose=g["per_pose"], **kw
            )
        cats = np.arange(min(g["n_poses"], len(st)))
        st_t = st.transforms.copy()
        st_t[:, 2, 3] += spec.table_z
        return generate_grasps(
            mesh,
            st_t,
            spec.drop_point,
            spec.gripper,
            categories=cats,
            per_category=g["per_pose"],
            **kw,
        )
    except ValueError as exc:
        raise SpecError(f"grasps: {exc}") from exc


def _base_pose(arm: dict[str, Any]) -> NDArray[np.float64]:
    t = rotation_z(arm["base_yaw"])
    t[:3, 3] = arm["base_xyz"]
    return t


def build_model(spec: Spec, *, progress: bool = False) -> ObjectModel:
    """Compute every piece of the artifact from a validated spec (seeded, reproducible).

    Raises
    ------
    SpecError
        When the spec is valid in form but impossible for this object (no grasp fits, no
        camera configuration sees the point of interest, wrong probability count, ...).
    """
    sens = spec.data["sensor"]
    n_steps = 7 + len(spec.similarity)
    bar = _progress(n_steps, progress, f"voa prepare {spec.object_id}/{spec.sensor_type}")
    try:
        bar.set_postfix_str("mesh")
        mesh = _mesh(spec)
        bar.update()
        bar.set_postfix_str("stable poses")
        st = _stable(spec, mesh)
        st_world = StablePoses(st.transforms.copy(), st.probabilities)
        st_world.transforms[:, 2, 3] += spec.table_z
        bar.update()
        bar.set_postfix_str("pose set")
        ps = _pose_set(spec, st)
        tp = pose_transforms(st_world.transforms, ps)
        bar.update()
        bar.set_postfix_str("grasps")
        grasps = _grasps(spec, mesh, st, ps, tp)
        bar.update()
        bar.set_postfix_str("grasp scores")
        gsp = spec.data["grasp_scores"]
        try:
            provider = get_provider(gsp["provider"], **gsp["params"])
        except ValueError as exc:
            raise SpecError(f"grasp_scores.params: {exc}") from exc
        geom = ObjectGeometry(mesh, st_world.transforms, spec.gripper, spec.table_z, spec.object_id)
        try:
            scores = np.asarray(provider.scores(geom, ps, grasps), dtype=np.float64)
        except ValueError as exc:
            raise SpecError(f"grasp_scores: {exc}") from exc
        bar.update()
        bar.set_postfix_str("sensor configurations")
        poi = np.array([spec.drop_point[0], spec.drop_point[1], spec.table_z])
        lidar = intr = None
        joints = hscores = None
        sim_obs: NDArray[np.float32] | None = None
        if spec.sensor_type == "lidar":
            ring = sens["ring"]
            poses = lidar_ring(
                spec.drop_point,
                ring["distance"],
                spec.table_z + ring["height"],
                ring["n"],
                ring["start_angle"],
            )
            lidar = LidarModel(sens["n_beams"], 0.0, sens["range_min"], sens["range_max"])
            bar.update()
            bar.set_postfix_str("predicted scans")
            obs = predict_lidar(
                mesh,
                tp,
                poses,
                model=lidar,
                engine=sens["engine"],
                table_z=spec.table_z if sens["table"] else None,
            )
        else:
            arm = sens["arm"]
            intr = spec.intrinsics
            assert intr is not None
            try:
                cfg = depth_camera_configs(
                    poi,
                    intr,
                    k=arm["k"],
                    n_samples=arm["n_samples"],
                    seed=arm["seed"],
                    base_pose=_base_pose(arm),
                    camera_offset=np.asarray(arm["camera_offset"]),
                    d_max=arm["d_max"],
                    d_min=arm["d_min"],
                    r_ref=arm["r_ref"],
                    table_z=spec.table_z,
                    min_clearance=arm["min_clearance"],
                )
            except ValueError as exc:
                raise SpecError(f"sensor.arm: {exc}") from exc
            poses, joints, hscores = cfg.camera_poses, cfg.joints, cfg.scores
            bar.update()
            bar.set_postfix_str("predicted depth")
            obs = predict_depth(mesh, tp, poses, intr, backend=sens["backend"])
            if sens["downsample"] > 1:
                sim_obs = downsample_depth(obs, sens["downsample"])
        bar.update()
        sims: dict[str, NDArray[np.float32]] = {}
        src = obs if sim_obs is None else sim_obs
        for name, params in spec.similarity:
            bar.set_postfix_str(f"similarity {name}")
            fn = _similarity.get(name, **params)
            sims[name] = np.stack([fn.matrix(src[x], src[x]) for x in range(src.shape[0])]).astype(
                np.float32
            )
            bar.update()
    finally:
        bar.close()
    return ObjectModel(
        object_id=spec.object_id,
        spec=spec.data,
        mesh=mesh,
        stable=st_world,
        pose_set=ps,
        pose_transforms=tp,
        grasps=grasps,
        gripper=spec.gripper,
        grasp_scores=scores,
        sensor_type=spec.sensor_type,
        sensor_poses=poses,
        observations=obs,
        similarity=sims,
        similarity_params={n: p for n, p in spec.similarity},
        poi=poi,
        table_z=spec.table_z,
        lidar=lidar,
        intrinsics=intr,
        downsample=int(sens.get("downsample", 1)),
        similarity_observations=sim_obs,
        sensor_joints=joints,
        sensor_scores=hscores,
        grasp_provider={"provider": gsp["provider"], "params": provider.params()},
    )


def _arrays(model: ObjectModel) -> dict[str, NDArray[Any]]:
    a: dict[str, NDArray[Any]] = {
        "stable_transforms": model.stable.transforms,
        "stable_probabilities": model.stable.probabilities,
        "pose_category": np.asarray(model.pose_set.category, dtype=np.int64),
        "pose_yaw": np.asarray(model.pose_set.yaw, dtype=np.float64),
        "pose_x": np.asarray(model.pose_set.x, dtype=np.float64),
        "pose_y": np.asarray(model.pose_set.y, dtype=np.float64),
        "pose_weights": np.asarray(model.pose_set.weights, dtype=np.float64),
        "pose_transforms": model.pose_transforms,
        "grasp_poses": model.grasps.poses,
        "grasp_widths": model.grasps.widths,
        "grasp_categories": model.grasps.categories,
        "grasp_scores": model.grasp_scores,
        "sensor_poses": model.sensor_poses,
        "observations": np.asarray(model.observations, dtype=np.float32),
        "poi": model.poi,
    }
    if model.sensor_joints is not None:
        a["sensor_joints"] = model.sensor_joints
    if model.sensor_scores is not None:
        a["sensor_scores"] = model.sensor_scores
    if model.similarity_observations is not None:
        a["similarity_observations"] = np.asarray(model.similarity_observations, np.float32)
    if model.grasp_score_trials is not None:
        a["grasp_score_trials"] = np.asarray(model.grasp_score_trials, dtype=np.int64)
    if model.grasp_score_interval is not None:
        a["grasp_score_interval"] = np.asarray(model.grasp_score_interval, dtype=np.float64)
    if model.mujoco_scores is not None:
        a["grasp_score_successes"] = model.mujoco_scores.successes
        a["grasp_score_trials"] = model.mujoco_scores.trials
        a["grasp_scores_analytic"] = model.mujoco_scores.prior
    return a


def _sha(a: NDArray[Any]) -> str:
    arr = np.ascontiguousarray(a)
    h = hashlib.sha256()
    h.update(str(arr.dtype).encode())
    h.update(str(arr.shape).encode())
    h.update(arr.tobytes())
    return h.hexdigest()


def array_hashes(model: ObjectModel) -> dict[str, str]:
    """sha256 of every stored array (dtype, shape and bytes), similarity as ``similarity/<n>``."""
    out = {k: _sha(v) for k, v in _arrays(model).items()}
    for name, s in model.similarity.items():
        out[f"similarity/{name}"] = _sha(np.asarray(s, dtype=np.float32))
    return out


def _mesh_hash(mesh: trimesh.Trimesh) -> str:
    return (
        _sha(np.asarray(mesh.vertices, np.float64)) + ":" + _sha(np.asarray(mesh.faces, np.int64))
    )


def save_artifact(directory: str | Path, model: ObjectModel) -> Path:
    """Write ``model`` to ``directory`` (created; existing artifact files are replaced)."""
    d = Path(directory)
    (d / "similarity").mkdir(parents=True, exist_ok=True)
    arrays = _arrays(model)
    np.savez(d / "arrays.npz", **arrays)  # type: ignore[arg-type]
    for old in (d / "similarity").glob("*.npy"):
        if old.stem not in model.similarity:
            old.unlink()
    for name, s in model.similarity.items():
        np.save(d / "similarity" / f"{name}.npy", np.asarray(s, dtype=np.float32))
    model.mesh.export(d / "mesh.ply", encoding="binary")
    meta: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "object_id": model.object_id,
        "units": {"length": "m", "angle": "rad", "range": "m", "depth": "m"},
        "frames": {
            "world": "table surface, z up (REP 103)",
            "pose": "(category, yaw, x, y) in world; T = Trans(x, y, 0) Rz(yaw) T_stable[c]",
            "grasp": "TCP -> world; z approach, y closing axis, origin between the pads",
            "sensor": "laser frame (lidar) or camera optical frame z fwd, y down (depth) -> world",
        },
        "sensor_type": model.sensor_type,
        "sizes": {
            "categories": len(model.stable),
            "poses": model.n_poses,
            "grasps": model.n_grasps,
            "configs": model.n_configs,
        },
        "lidar": None if model.lidar is None else model.lidar.to_dict(),
        "intrinsics": None if model.intrinsics is None else model.intrinsics.to_dict(),
        "downsample": int(model.downsample),
        "table_z": float(model.table_z),
        "gripper": model.gripper.to_dict(),
        "grasp_provider": model.grasp_provider,
        "similarity": {
            n: {"params": p, "file": f"similarity/{n}.npy"}
            for n, p in model.similarity_params.items()
        },
        "spec": model.spec,
        "hashes": {"mesh": _mesh_hash(model.mesh), "arrays": array_hashes(model)},
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    if model.calibration:
        meta["calibration"] = _calibration_section(model.calibration)
    if model.mujoco_scores is not None:
        meta["grasp_scores"] = _grasp_scores_section(model.grasp_score_source, model.mujoco_scores)
    (d / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    model.path = d
    return d


# -- calibration section --------------------------------------------------------------------------


def calibration_hash(likelihoods: dict[str, Any]) -> str:
    """sha256 of the canonical JSON (sorted keys, no spaces) of ``calibration.likelihoods``.

    Floats are written by ``repr`` in both YAML and JSON, so a value read back from
    ``model.yaml`` hashes the same as the one written; any edited value changes the hash.
    """
    text = json.dumps(likelihoods, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _calibration_section(calibration: dict[str, dict[str, Any]]) -> dict[str, Any]:
    # A YAML round trip first, so the hash is taken over exactly what the file will hold
    # (numpy floats become plain floats, tuples lists).
    lik = yaml.safe_load(yaml.safe_dump(_plain(calibration), sort_keys=True))
    return {"version": CALIBRATION_VERSION, "sha256": calibration_hash(lik), "likelihoods": lik}


def _plain(v: Any) -> Any:
    """numpy scalars / arrays and tuples as plain YAML-safe Python values."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v


def likelihood_parameters(name: str) -> tuple[str, ...]:
    """Keyword parameters of the calibrated likelihood ``name`` (its constructor's)."""
    cls = type(_similarity.get(name))
    sig = inspect.signature(cls.__init__)
    return tuple(p.name for p in sig.parameters.values() if p.kind is p.KEYWORD_ONLY)


def _check_calibration(
    section: Any, yaml_path: Path, sensor_type: str | None
) -> dict[str, dict[str, Any]]:
    """Validate a ``calibration`` section (module docstring) and return its ``likelihoods``.

    Raises
    ------
    ArtifactError
        Bad version, a sha256 that does not match, an unknown likelihood name, a likelihood of
        another sensor, missing / extra / non-numeric / non-finite parameters, parameters the
        model refuses, or ``provenance`` / ``metrics`` that are not mappings.
    """
    f = "calibration"
    if not isinstance(section, dict):
        raise ArtifactError(yaml_path, f, "must be a mapping")
    version = section.get("version")
    if isinstance(version, bool) or version != CALIBRATION_VERSION:
        raise ArtifactError(
            yaml_path,
            f"{f}.version",
            f"{version!r} unsupported (this code reads {CALIBRATION_VERSION})",
        )
    lik = section.get("likelihoods")
    if not isinstance(lik, dict) or not lik:
        raise ArtifactError(yaml_path, f"{f}.likelihoods", "must be a non-empty mapping")
    want_sha = section.get("sha256")
    if not isinstance(want_sha, str):
        raise ArtifactError(yaml_path, f"{f}.sha256", "missing or not a string")
    got_sha = calibration_hash(lik)
    if got_sha != want_sha:
        raise ArtifactError(
            yaml_path,
            f"{f}.sha256",
            f"the likelihoods hash to {got_sha}, not the stored {want_sha} (edited?)",
        )
    valid = _similarity.likelihood_names()
    out: dict[str, dict[str, Any]] = {}
    for name, entry in lik.items():
        q = f"{f}.likelihoods.{name}"
        if name not in valid:
            raise ArtifactError(
                yaml_path, q, f"unknown calibrated likelihood (valid: {', '.join(valid)})"
            )
        if not isinstance(entry, dict):
            raise ArtifactError(yaml_path, q, "must be a mapping")
        for key in ("params", "provenance", "metrics"):
            if not isinstance(entry.get(key), dict):
                raise ArtifactError(yaml_path, f"{q}.{key}", "missing or not a mapping")
        params = entry["params"]
        want = set(likelihood_parameters(name))
        missing, extra = sorted(want - set(params)), sorted(set(params) - want)
        if missing:
            raise ArtifactError(yaml_path, f"{q}.params.{missing[0]}", "missing")
        if extra:
            raise ArtifactError(yaml_path, f"{q}.params.{extra[0]}", "not a parameter of it")
        for k, v in params.items():
            # bool is an int in Python but never a parameter value here.
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ArtifactError(yaml_path, f"{q}.params.{k}", f"must be a finite number: {v!r}")
        try:
            sim = _similarity.get(str(name), **params)
        except (TypeError, ValueError) as exc:
            raise ArtifactError(yaml_path, f"{q}.params", str(exc)) from exc
        if sensor_type is not None and sim.sensor != sensor_type:
            raise ArtifactError(
                yaml_path, q, f"a {sim.sensor} likelihood in a {sensor_type} artifact"
            )
        out[str(name)] = {
            "params": {str(k): float(v) for k, v in params.items()},
            "provenance": entry["provenance"],
            "metrics": entry["metrics"],
        }
    return out


def load_calibration(directory: str | Path) -> dict[str, dict[str, float]]:
    """The calibrated likelihoods of an artifact: ``{name: params}``, ready for
    ``voa_core.similarity.get(name, **params)``.

    Reads and validates only ``model.yaml`` (its ``calibration`` section, module docstring);
    :func:`load_artifact` also verifies the arrays. An artifact never calibrated gives ``{}``.

    Raises
    ------
    ArtifactError
        Not an artifact, or an invalid ``calibration`` section (see :func:`load_artifact`).
    """
    d = Path(directory)
    if not (d / "model.yaml").is_file():
        raise ArtifactError(d, None, "not an object-model artifact (missing model.yaml)")
    meta = _read_meta(d)
    if meta.get("calibration") is None:
        return {}
    sensor = meta.get("sensor_type")
    cal = _check_calibration(
        meta["calibration"], d / "model.yaml", sensor if isinstance(sensor, str) else None
    )
    return {n: dict(c["params"]) for n, c in cal.items()}


def _atomic_write(path: Path, write: Any) -> None:
    """``write(tmp_path)`` then rename over ``path``: a reader sees the old or the new file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_calibration(
    directory: str | Path,
    name: str,
    params: dict[str, Any],
    matrices: NDArray[Any],
    *,
    provenance: dict[str, Any],
    metrics: dict[str, Any],
) -> Path:
    """Store a calibrated likelihood in an existing artifact folder, in place.

    Writes ``similarity/<name>.npy`` (float32 ``(X, P, P)``, the same convention as tau1-tau6:
    ``S[x, k, j] = sim.matrix(O_hat(., x), O_hat(., x))[k, j]``, the scaled likelihood of the
    prediction of pose k under pose j), its ``similarity`` entry and sha256 in ``hashes.arrays``,
    and the ``calibration`` section (other calibrated names are kept, ``name`` replaced). The
    other files are not touched. ``model.yaml`` is replaced atomically after the matrix, so a
    reader never sees the new entry without its file.

    Parameters
    ----------
    directory : path
        The artifact folder (:func:`save_artifact`).
    name : str
        One of :func:`voa_core.similarity.likelihood_names` of the artifact's sensor.
    params : dict
        Exactly the keyword parameters of ``similarity.get(name, **params)``.
    matrices : array_like, shape (X, P, P)
        Values in [0, 1] (stored as float32).
    provenance, metrics : dict
        YAML-safe mappings (numpy scalars are converted).

    Returns
    -------
    Path
        The folder. Raises :class:`ArtifactError` when the folder is not a valid artifact or
        the calibration would not validate on load.
    """
    d = Path(directory)
    yaml_path = d / "model.yaml"
    if not yaml_path.is_file():
        raise ArtifactError(d, None, "not an object-model artifact (missing model.yaml)")
    meta = _read_meta(d)
    sizes = meta.get("sizes") or {}
    want = (sizes.get("configs"), sizes.get("poses"), sizes.get("poses"))
    mat = np.asarray(matrices, dtype=np.float32)
    if mat.shape != want:
        raise ArtifactError(yaml_path, f"similarity.{name}", f"matrix {mat.shape}, need {want}")
    if not np.all(np.isfinite(mat)) or mat.min() < 0 or mat.max() > 1:
        raise ArtifactError(yaml_path, f"similarity.{name}", "matrix values must be in [0, 1]")
    lik = dict((meta.get("calibration") or {}).get("likelihoods") or {})
    lik[name] = {"params": dict(params), "provenance": provenance, "metrics": metrics}
    section = _calibration_section(lik)
    # Validate before anything is written: the file must load afterwards.
    _check_calibration(section, yaml_path, meta.get("sensor_type"))
    rel = f"similarity/{name}.npy"
    (d / "similarity").mkdir(exist_ok=True)

    def save_npy(t: Path) -> None:
        with t.open("wb") as fh:  # a file object: np.save would append .npy to the tmp name
            np.save(fh, mat)

    _atomic_write(d / rel, save_npy)
    meta.setdefault("similarity", {})[name] = {
        # A copy: the same dict twice would be written as a YAML alias (one value for both).
        "params": dict(section["likelihoods"][name]["params"]),
        "file": rel,
    }
    hashes = meta.setdefault("hashes", {})
    if isinstance(hashes, dict) and isinstance(hashes.get("arrays"), dict):
        hashes["arrays"][f"similarity/{name}"] = _sha(mat)
    meta["calibration"] = section
    text = yaml.safe_dump(meta, sort_keys=False)
    _atomic_write(yaml_path, lambda t: t.write_text(text))
    return d


# -- grasp_scores section (the score source) -------------------------------------------------------


def grasp_scores_hash(body: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of ``{source, mujoco}`` of the ``grasp_scores`` section."""
    return calibration_hash(body)


def _grasp_scores_section(source: str, ms: MujocoScores) -> dict[str, Any]:
    mujoco: dict[str, Any] = {
        "params": ms.params,
        "prior": "analytic" if ms.prior_map is None else "calibrated",
        "prior_strength": float(ms.prior_strength),
        "provenance": ms.provenance,
    }
    if ms.prior_map is not None:
        mujoco["prior_map"] = {"analytic": list(ms.prior_map[0]), "mean": list(ms.prior_map[1])}
    body = yaml.safe_load(yaml.safe_dump(_plain({"source": source, "mujoco": mujoco})))
    return {"version": GRASP_SCORES_VERSION, "sha256": grasp_scores_hash(body), **body}


def _check_grasp_scores(
    meta: dict[str, Any],
    provider: dict[str, Any],
    yaml_path: Path,
    npz: Path,
    a: dict[str, NDArray[Any]],
) -> tuple[str, MujocoScores | None]:
    """Validate ``model.yaml`` ``grasp_scores`` against the arrays: ``(source, counts)``."""
    sec = meta.get("grasp_scores")
    if sec is None:
        # Written before the section existed: the provider's matrix (``voa grasp-scores`` used
        # to write MuJoCo fractions there, with provider ``mujoco``).
        return ("mujoco" if provider.get("provider") == "mujoco" else "analytic"), None
    f = "grasp_scores"
    if not isinstance(sec, dict):
        raise ArtifactError(yaml_path, f, "must be a mapping")
    version = sec.get("version")
    if isinstance(version, bool) or version != GRASP_SCORES_VERSION:
        raise ArtifactError(
            yaml_path,
            f"{f}.version",
            f"{version!r} unsupported (this code reads {GRASP_SCORES_VERSION})",
        )
    source = sec.get("source")
    if source not in GRASP_SOURCES:
        raise ArtifactError(yaml_path, f"{f}.source", f"{source!r} is not one of {GRASP_SOURCES}")
    mj = sec.get("mujoco")
    if not isinstance(mj, dict):
        raise ArtifactError(yaml_path, f"{f}.mujoco", "missing or not a mapping")
    sha = sec.get("sha256")
    if not isinstance(sha, str):
        raise ArtifactError(yaml_path, f"{f}.sha256", "missing or not a string")
    if grasp_scores_hash({"source": source, "mujoco": mj}) != sha:
        raise ArtifactError(yaml_path, f"{f}.sha256", "does not match the section (edited?)")
    for key in ("params", "provenance"):
        if not isinstance(mj.get(key), dict):
            raise ArtifactError(yaml_path, f"{f}.mujoco.{key}", "missing or not a mapping")
    for name in ("grasp_score_successes", "grasp_score_trials", "grasp_scores_analytic"):
        if name not in a:
            raise ArtifactError(npz, name, "missing array (model.yaml grasp_scores.mujoco)")
    prior_kind = mj.get("prior", "analytic")
    prior_map: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    if prior_kind == "calibrated":
        pm = mj.get("prior_map")
        if not (
            isinstance(pm, dict)
            and isinstance(pm.get("analytic"), list)
            and isinstance(pm.get("mean"), list)
        ):
            raise ArtifactError(
                yaml_path, f"{f}.mujoco.prior_map", "missing or not {analytic: [...], mean: [...]}"
            )
        prior_map = (tuple(pm["analytic"]), tuple(pm["mean"]))
    elif prior_kind != "analytic":
        raise ArtifactError(
            yaml_path, f"{f}.mujoco.prior", f"{prior_kind!r} is not analytic or calibrated"
        )
    try:
        ms = MujocoScores(
            successes=a["grasp_score_successes"],
            trials=a["grasp_score_trials"],
            prior=a["grasp_scores_analytic"],
            prior_strength=mj.get("prior_strength"),  # type: ignore[arg-type]
            params=mj["params"],
            provenance=mj["provenance"],
            prior_map=prior_map,
        )
    except (TypeError, ValueError) as exc:
        raise ArtifactError(npz, "grasp_score_successes", str(exc)) from exc
    want = ms.for_source(source)
    if not np.allclose(np.asarray(a["grasp_scores"], dtype=np.float64), want, rtol=0, atol=1e-12):
        raise ArtifactError(
            npz, "grasp_scores", f"is not the {source} matrix that model.yaml grasp_scores states"
        )
    return str(source), ms


def select_grasp_scores(directory: str | Path, source: str) -> ObjectModel:
    """Make ``source`` (``analytic`` | ``mujoco``) the artifact's active grasp scores, in place.

    Raises :class:`ArtifactError` when the artifact does not hold that source (``mujoco``
    without trial counts; ``analytic`` when the only scores are MuJoCo's of an old artifact).
    Returns the model as saved.
    """
    if source not in GRASP_SOURCES:
        raise ValueError(f"grasp score source must be one of {GRASP_SOURCES}, got {source!r}")
    model = load_artifact(directory, mmap=False)
    if model.mujoco_scores is None:
        if source != model.grasp_score_source:
            raise ArtifactError(
                Path(directory) / "model.yaml",
                "grasp_scores",
                f"the artifact holds no {source} scores (run voa grasp-scores first)",
            )
        return model
    new = replace(
        model, grasp_scores=model.mujoco_scores.for_source(source), grasp_score_source=source
    )
    save_artifact(directory, new)
    return new


class ArtifactError(ValueError):
    """A malformed or incomplete artifact folder, naming the file and the field.

    Attributes
    ----------
    path : Path
        The offending file (or the artifact folder when the folder itself is wrong).
    field : str or None
        The key in ``model.yaml`` (dotted, e.g. ``similarity.lidar_exp_norm.file``) or the
        array name in ``arrays.npz``; None when the whole file is unreadable.
    problem : str
        What is wrong, one line.
    """

    def __init__(self, path: str | Path, field: str | None, problem: str) -> None:
        self.path = Path(path)
        self.field = field
        # One line whatever the underlying library wrote (YAML errors span several lines).
        self.problem = " ".join(str(problem).split())
        where = f"{self.path}" if field is None else f"{self.path}: {field}"
        super().__init__(f"{where}: {self.problem}")


#: Arrays of ``arrays.npz``: dtype kind ('f' float, 'i' integer, or an exact dtype name) and
#: shape, with letters for the sizes (C, P, G, X from ``model.yaml`` ``sizes``; ``obs`` = the
#: observation shape of the sensor model). Optional arrays are checked when present.
_ARRAYS: dict[str, tuple[str, tuple[Any, ...]]] = {
    "stable_transforms": ("f", ("C", 4, 4)),
    "stable_probabilities": ("f", ("C",)),
    "pose_category": ("i", ("P",)),
    "pose_yaw": ("f", ("P",)),
    "pose_x": ("f", ("P",)),
    "pose_y": ("f", ("P",)),
    "pose_weights": ("f", ("P",)),
    "pose_transforms": ("f", ("P", 4, 4)),
    "grasp_poses": ("f", ("G", 4, 4)),
    "grasp_widths": ("f", ("G",)),
    "grasp_categories": ("i", ("G",)),
    "grasp_scores": ("f", ("P", "G")),
    "sensor_poses": ("f", ("X", 4, 4)),
    "observations": ("float32", ("X", "P", "obs")),
    "poi": ("f", (3,)),
}
_OPTIONAL_ARRAYS: dict[str, tuple[str, tuple[Any, ...]]] = {
    "sensor_joints": ("f", ("X", 6)),
    "sensor_scores": ("f", ("X",)),
    "similarity_observations": ("float32", ("X", "P", "sim_obs")),
    "grasp_score_trials": ("i", ("P", "G")),
    "grasp_score_interval": ("f", ("P", "G", 2)),
    "grasp_score_successes": ("i", ("P", "G")),
    "grasp_scores_analytic": ("f", ("P", "G")),
}
_SIZE_KEYS = {"C": "categories", "P": "poses", "G": "grasps", "X": "configs"}


def _meta_field(meta: dict[str, Any], key: str, types: Any, yaml_path: Path) -> Any:
    if key not in meta:
        raise ArtifactError(yaml_path, key, "missing")
    value = meta[key]
    # bool is an int in Python, but never a valid size, count or coordinate here.
    if isinstance(value, bool) or not isinstance(value, types):
        raise ArtifactError(yaml_path, key, f"has type {type(value).__name__}")
    return value


def _read_meta(d: Path) -> dict[str, Any]:
    path = d / "model.yaml"
    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ArtifactError(path, None, f"invalid YAML: {exc}") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ArtifactError(path, None, f"unreadable: {exc}") from exc
    if not isinstance(meta, dict):
        raise ArtifactError(path, None, f"must be a mapping, got {type(meta).__name__}")
    version = meta.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ArtifactError(
            path, "schema_version", f"{version!r} unsupported (this code reads {SCHEMA_VERSION})"
        )
    return meta


def _read_arrays(d: Path) -> dict[str, NDArray[Any]]:
    path = d / "arrays.npz"
    key: str | None = None
    try:
        with np.load(path) as z:
            a: dict[str, NDArray[Any]] = {}
            for key in z.files:
                a[key] = z[key]
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, zlib.error) as exc:
        # A truncated or corrupt zip (BadZipFile), a member cut short (EOFError, ValueError)
        # or pickled objects (ValueError: never loaded).
        raise ArtifactError(path, key, f"unreadable: {type(exc).__name__}: {exc}") from exc
    return a


def _check_array(
    path: Path, name: str, arr: NDArray[Any], kind: str, shape: tuple[Any, ...], sizes: dict
) -> None:
    ok_dtype = (
        arr.dtype.kind in ("i", "u")
        if kind == "i"
        else (arr.dtype.kind == "f" if kind == "f" else arr.dtype == np.dtype(kind))
    )
    if not ok_dtype:
        want = {"i": "an integer dtype", "f": "a float dtype"}.get(kind, kind)
        raise ArtifactError(path, name, f"dtype {arr.dtype}, expected {want}")
    want_shape: list[int] = []
    for dim in shape:
        if isinstance(dim, int):
            want_shape.append(dim)
        elif isinstance(sizes.get(dim), tuple):
            want_shape.extend(sizes[dim])
        elif dim in sizes:
            want_shape.append(int(sizes[dim]))
        else:  # the first array that has this size defines it
            sizes[dim] = int(arr.shape[len(want_shape)]) if arr.ndim > len(want_shape) else -1
            want_shape.append(sizes[dim])
    if tuple(arr.shape) != tuple(want_shape):
        raise ArtifactError(path, name, f"shape {arr.shape}, expected {tuple(want_shape)}")


def _observation_shape(meta: dict[str, Any], yaml_path: Path) -> tuple[int, ...]:
    sensor = meta["sensor_type"]
    if sensor == "lidar":
        lidar = _meta_field(meta, "lidar", dict, yaml_path)
        n = lidar.get("n_beams")
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ArtifactError(yaml_path, "lidar.n_beams", f"must be a positive int, got {n!r}")
        return (n,)
    intr = _meta_field(meta, "intrinsics", dict, yaml_path)
    h, w = intr.get("height"), intr.get("width")
    if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in (h, w)):
        raise ArtifactError(yaml_path, "intrinsics", f"height {h!r} / width {w!r} not positive")
    return (int(h), int(w))


def _similarity_file(d: Path, name: str, info: Any, yaml_path: Path) -> Path:
    field_name = f"similarity.{name}"
    if not isinstance(info, dict) or not isinstance(info.get("file"), str):
        raise ArtifactError(yaml_path, f"{field_name}.file", "missing or not a string")
    if not isinstance(info.get("params"), dict):
        raise ArtifactError(yaml_path, f"{field_name}.params", "missing or not a mapping")
    rel = Path(info["file"])
    root = d.resolve()
    target = (d / rel).resolve()
    # A matrix is read only from inside the artifact folder: an entry that points elsewhere
    # (absolute, '..', a symlink out) is refused, not followed.
    if rel.is_absolute() or not target.is_relative_to(root):
        raise ArtifactError(
            yaml_path, f"{field_name}.file", f"{info['file']!r} points outside the artifact {d}"
        )
    if not target.is_file():
        raise ArtifactError(target, None, f"missing (model.yaml {field_name}.file)")
    return target


def _verify_hashes(
    meta: dict[str, Any],
    yaml_path: Path,
    npz: Path,
    arrays: dict[str, NDArray[Any]],
    sim_paths: dict[str, Path],
    sims: dict[str, NDArray[np.float32]],
) -> None:
    """Check every loaded array against ``model.yaml`` ``hashes.arrays`` (written by
    :func:`save_artifact`); an artifact without ``hashes`` is not checked."""
    hashes = meta.get("hashes")
    if hashes is None:
        return
    stored = hashes.get("arrays") if isinstance(hashes, dict) else None
    if not isinstance(stored, dict):
        raise ArtifactError(yaml_path, "hashes.arrays", "must be a mapping of array name to sha256")
    loaded: dict[str, tuple[Path, str, NDArray[Any]]] = {k: (npz, k, v) for k, v in arrays.items()}
    loaded.update(
        {f"similarity/{n}": (sim_paths[n], f"similarity/{n}", v) for n, v in sims.items()}
    )
    missing = sorted(set(stored) - set(loaded))
    if missing:
        raise ArtifactError(yaml_path, f"hashes.arrays.{missing[0]}", "hashed array is missing")
    for key, (path, name, arr) in loaded.items():
        if key not in stored:
            raise ArtifactError(path, name, "no sha256 for it in model.yaml hashes.arrays")
        if _sha(arr) != stored[key]:
            raise ArtifactError(
                path, name, f"content does not match its sha256 in model.yaml ({stored[key]})"
            )


def load_artifact(directory: str | Path, *, mmap: bool = True) -> ObjectModel:
    """Load an artifact folder; similarity matrices are memory-mapped unless ``mmap=False``.

    Every file and field is checked before use: ``model.yaml`` parses to a mapping with the
    supported ``schema_version`` and the keys the loader reads, every array of ``arrays.npz``
    is present with the documented dtype and a shape consistent with ``sizes`` and the sensor
    model, each similarity matrix is a float32 ``(X, P, P)`` file inside the folder, and every
    array and similarity matrix matches its sha256 in ``model.yaml`` ``hashes.arrays`` (when
    the file has them).

    Raises
    ------
    ArtifactError
        (a ``ValueError``) naming the file and the field: a missing file, invalid YAML, an
        unsupported ``schema_version``, a missing or wrong-typed field, a missing array, a
        wrong shape or dtype, a truncated or corrupt ``arrays.npz`` or ``.npy``, a similarity
        entry pointing outside the folder, an unreadable mesh, an array whose content does not
        match its stored sha256 (or that has none), an invalid ``calibration`` section (bad
        version or sha256, unknown likelihood, missing / extra / non-finite parameters) or a
        calibrated likelihood whose ``similarity`` entry is missing or has other parameters.
    """
    d = Path(directory)
    if not d.is_dir():
        raise ArtifactError(d, None, "not an object-model artifact (no such folder)")
    for f in ("model.yaml", "arrays.npz", "mesh.ply"):
        if not (d / f).is_file():
            raise ArtifactError(d / f, None, f"not an object-model artifact (missing {f})")
    yaml_path = d / "model.yaml"
    meta = _read_meta(d)
    object_id = _meta_field(meta, "object_id", str, yaml_path)
    sensor_type = _meta_field(meta, "sensor_type", str, yaml_path)
    if sensor_type not in ("lidar", "depth"):
        raise ArtifactError(yaml_path, "sensor_type", f"{sensor_type!r} is not lidar or depth")
    spec = _meta_field(meta, "spec", dict, yaml_path)
    g = _meta_field(meta, "gripper", dict, yaml_path)
    provider = _meta_field(meta, "grasp_provider", dict, yaml_path)
    similarity_meta = _meta_field(meta, "similarity", dict, yaml_path)
    table_z = float(_meta_field(meta, "table_z", (int, float), yaml_path))
    downsample = _meta_field(meta, "downsample", int, yaml_path)
    if downsample < 1:
        raise ArtifactError(yaml_path, "downsample", f"must be >= 1, got {downsample}")
    sizes_meta = meta.get("sizes", {})
    if not isinstance(sizes_meta, dict):
        raise ArtifactError(yaml_path, "sizes", "must be a mapping")
    sizes: dict[str, Any] = {}
    for letter, key in _SIZE_KEYS.items():
        if key in sizes_meta:
            v = sizes_meta[key]
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ArtifactError(yaml_path, f"sizes.{key}", f"must be an int >= 0, got {v!r}")
            sizes[letter] = v
    sizes["obs"] = _observation_shape(meta, yaml_path)
    if sensor_type == "depth":
        h, w = sizes["obs"]
        sizes["sim_obs"] = (h // downsample, w // downsample) if downsample > 1 else (h, w)

    npz = d / "arrays.npz"
    a = _read_arrays(d)
    for name, (kind, shape) in _ARRAYS.items():
        if name not in a:
            raise ArtifactError(npz, name, "missing array")
        _check_array(npz, name, a[name], kind, shape, sizes)
    for name, (kind, shape) in _OPTIONAL_ARRAYS.items():
        if name in a:
            _check_array(npz, name, a[name], kind, shape, sizes)
    if sensor_type == "depth" and "sensor_joints" not in a:
        raise ArtifactError(npz, "sensor_joints", "missing array (a depth artifact needs it)")

    try:
        mesh = trimesh.load(str(d / "mesh.ply"), force="mesh", process=False)
    except Exception as exc:  # trimesh raises assorted types for a corrupt file
        raise ArtifactError(d / "mesh.ply", None, f"unreadable: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ArtifactError(d / "mesh.ply", None, "holds no triangle mesh")

    n_x, n_p = int(a["sensor_poses"].shape[0]), int(a["pose_category"].shape[0])
    sims: dict[str, NDArray[np.float32]] = {}
    sim_paths: dict[str, Path] = {}
    for n, info in similarity_meta.items():
        path = _similarity_file(d, str(n), info, yaml_path)
        try:
            s_arr = np.load(path, mmap_mode="r" if mmap else None)
        except (OSError, EOFError, ValueError) as exc:
            raise ArtifactError(path, None, f"unreadable: {type(exc).__name__}: {exc}") from exc
        if s_arr.dtype != np.float32 or s_arr.shape != (n_x, n_p, n_p):
            raise ArtifactError(
                path,
                None,
                f"{s_arr.dtype} {s_arr.shape}, expected float32 {(n_x, n_p, n_p)} "
                f"(model.yaml similarity.{n})",
            )
        sims[str(n)] = s_arr
        sim_paths[str(n)] = path
    _verify_hashes(meta, yaml_path, npz, a, sim_paths, sims)
    calibration: dict[str, dict[str, Any]] = {}
    if meta.get("calibration") is not None:
        calibration = _check_calibration(meta["calibration"], yaml_path, sensor_type)
        for n, c in calibration.items():
            # The planner's matrix and the actor's likelihood must be the same model.
            got = similarity_meta.get(n, {}).get("params") if n in similarity_meta else None
            if got is None:
                raise ArtifactError(yaml_path, f"similarity.{n}", "calibrated but no matrix")
            if {k: float(v) for k, v in got.items()} != c["params"]:
                raise ArtifactError(
                    yaml_path, f"similarity.{n}.params", "differ from calibration.likelihoods"
                )

    source, mujoco_scores = _check_grasp_scores(meta, provider, yaml_path, npz, a)

    try:
        gripper = GripperModel(**g)
    except (TypeError, ValueError) as exc:
        raise ArtifactError(yaml_path, "gripper", str(exc)) from exc
    lidar = None
    if sensor_type == "lidar" or meta.get("lidar") is not None:
        lm = _meta_field(meta, "lidar", dict, yaml_path)
        try:
            lidar = LidarModel(
                n_beams=lm["n_beams"],
                angle_min=lm["angle_min"],
                range_min=lm["range_min"],
                range_max=lm["range_max"],
            )
        except KeyError as exc:
            raise ArtifactError(yaml_path, f"lidar.{exc.args[0]}", "missing") from exc
    intr = None
    if meta.get("intrinsics") is not None:
        try:
            intr = CameraIntrinsics(**meta["intrinsics"])
        except (TypeError, ValueError) as exc:
            raise ArtifactError(yaml_path, "intrinsics", str(exc)) from exc
    try:
        stable = StablePoses(a["stable_transforms"], a["stable_probabilities"])
        pose_set = PoseSet(
            a["pose_category"], a["pose_yaw"], a["pose_x"], a["pose_y"], a["pose_weights"]
        )
        grasps = GraspSet(a["grasp_poses"], a["grasp_widths"], a["grasp_categories"])
    except ValueError as exc:
        raise ArtifactError(npz, None, f"inconsistent arrays: {exc}") from exc
    return ObjectModel(
        object_id=object_id,
        spec=spec,
        mesh=mesh,
        stable=stable,
        pose_set=pose_set,
        pose_transforms=a["pose_transforms"],
        grasps=grasps,
        gripper=gripper,
        grasp_scores=a["grasp_scores"],
        sensor_type=sensor_type,
        sensor_poses=a["sensor_poses"],
        observations=a["observations"],
        similarity=sims,
        similarity_params={str(n): info["params"] for n, info in similarity_meta.items()},
        poi=a["poi"],
        table_z=table_z,
        lidar=lidar,
        intrinsics=intr,
        downsample=downsample,
        similarity_observations=a.get("similarity_observations"),
        sensor_joints=a.get("sensor_joints"),
        sensor_scores=a.get("sensor_scores"),
        grasp_provider=provider,
        grasp_score_trials=a.get("grasp_score_trials"),
        grasp_score_interval=a.get("grasp_score_interval"),
        calibration=calibration,
        grasp_score_source=source,
        mujoco_scores=mujoco_scores,
        path=d,
    )
