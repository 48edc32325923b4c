"""The object-model artifact: building it from a spec (``voa prepare``), saving and loading.

Folder layout (``schema_version`` 1)::

    DIR/model.yaml            schema_version, object id, units, frames, the normalised spec,
                              sensor / gripper / provider parameters, shapes, sha256 hashes
    DIR/arrays.npz            every array except the similarity matrices (uncompressed)
    DIR/similarity/<name>.npy float32 (X, P, P) per update function, opened memory-mapped
    DIR/mesh.ply              the object mesh in metres (object frame), for the simulation

``arrays.npz`` keys and shapes (C categories, P poses, G grasps, X sensor configurations):

- ``stable_transforms`` (C, 4, 4) f8, ``stable_probabilities`` (C,) f8
- ``pose_category`` (P,) i8, ``pose_yaw`` / ``pose_x`` / ``pose_y`` / ``pose_weights`` (P,) f8
- ``pose_transforms`` (P, 4, 4) f8: T = Trans(x, y, 0) Rz(yaw) T_stable[c] (object -> world)
- ``grasp_poses`` (G, 4, 4) f8 (TCP -> world), ``grasp_widths`` (G,) f8,
  ``grasp_categories`` (G,) i8
- ``grasp_scores`` (P, G) f8 in [0, 1]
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
import time
from dataclasses import dataclass, field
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
    "ObjectModel",
    "build_model",
    "save_artifact",
    "load_artifact",
    "array_hashes",
]

SCHEMA_VERSION = 1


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
    grasp_scores : (P, G) f8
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

    def similarity_function(self, name: str) -> _similarity.Similarity:
        """The similarity object the matrix ``name`` was computed with."""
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
    (d / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    model.path = d
    return d


def load_artifact(directory: str | Path, *, mmap: bool = True) -> ObjectModel:
    """Load an artifact folder; similarity matrices are memory-mapped unless ``mmap=False``.

    Raises
    ------
    ValueError
        Missing files or an unsupported ``schema_version``.
    """
    d = Path(directory)
    for f in ("model.yaml", "arrays.npz", "mesh.ply"):
        if not (d / f).is_file():
            raise ValueError(f"{d}: not an object-model artifact (missing {f})")
    meta = yaml.safe_load((d / "model.yaml").read_text())
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(
            f"{d}: schema_version {meta.get('schema_version')!r} unsupported "
            f"(this code reads {SCHEMA_VERSION})"
        )
    with np.load(d / "arrays.npz") as z:
        a = {k: z[k] for k in z.files}
    mesh = trimesh.load(str(d / "mesh.ply"), force="mesh", process=False)
    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"{d}: mesh.ply holds no triangle mesh")
    sims = {
        n: np.load(d / info["file"], mmap_mode="r" if mmap else None)
        for n, info in meta["similarity"].items()
    }
    g = meta["gripper"]
    lidar = (
        None
        if meta["lidar"] is None
        else LidarModel(
            n_beams=meta["lidar"]["n_beams"],
            angle_min=meta["lidar"]["angle_min"],
            range_min=meta["lidar"]["range_min"],
            range_max=meta["lidar"]["range_max"],
        )
    )
    intr = None if meta["intrinsics"] is None else CameraIntrinsics(**meta["intrinsics"])
    return ObjectModel(
        object_id=meta["object_id"],
        spec=meta["spec"],
        mesh=mesh,
        stable=StablePoses(a["stable_transforms"], a["stable_probabilities"]),
        pose_set=PoseSet(
            a["pose_category"], a["pose_yaw"], a["pose_x"], a["pose_y"], a["pose_weights"]
        ),
        pose_transforms=a["pose_transforms"],
        grasps=GraspSet(a["grasp_poses"], a["grasp_widths"], a["grasp_categories"]),
        gripper=GripperModel(**g),
        grasp_scores=a["grasp_scores"],
        sensor_type=meta["sensor_type"],
        sensor_poses=a["sensor_poses"],
        observations=a["observations"],
        similarity=sims,
        similarity_params={n: info["params"] for n, info in meta["similarity"].items()},
        poi=a["poi"],
        table_z=float(meta["table_z"]),
        lidar=lidar,
        intrinsics=intr,
        downsample=int(meta["downsample"]),
        similarity_observations=a.get("similarity_observations"),
        sensor_joints=a.get("sensor_joints"),
        sensor_scores=a.get("sensor_scores"),
        grasp_provider=meta["grasp_provider"],
        path=d,
    )
