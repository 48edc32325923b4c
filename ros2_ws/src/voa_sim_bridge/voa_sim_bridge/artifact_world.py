"""The MuJoCo world of an artifact as the simulator builds it: contact geometry, gripper, the
prior drop and the nearest pose of the pose set.

ROS-free, so that the ``sim_world`` node and the closed-loop trials (``voa trial``, package
``voa_trials``) drop, classify and grasp with the same functions.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from voa_core.artifact import ObjectModel
from voa_core.poses import wrap_angle
from voa_sim_bridge.drop import DropResult, classify_pose, place_object, settle
from voa_sim_bridge.grippers import TwoFG7Params, tcp_offset
from voa_sim_bridge.scene_object import convex_decomposition
from voa_sim_bridge.sim_world import SimWorld

__all__ = [
    "NEAREST_POSITION_SCALE_M",
    "NEAREST_YAW_SCALE_RAD",
    "collision_parts",
    "drop_from_prior",
    "object_sensor",
    "nearest_pose_index",
    "sim_gripper",
]

#: Scales of the nearest-pose search: 1 cm of position weighs like 0.2 rad of yaw.
NEAREST_POSITION_SCALE_M = 0.01
NEAREST_YAW_SCALE_RAD = 0.2


def nearest_pose_index(model: ObjectModel, category: int, yaw: float, x: float, y: float) -> int:
    """Closest pose of the artifact's pose set in the same category, -1 if none.

    Distance: ``hypot(dx, dy) / 1 cm + |wrap(dyaw)| / 0.2 rad``; yaw is ignored for
    categories whose resting shape is a body of revolution about the table normal.
    """
    ps = model.pose_set
    same = np.flatnonzero(ps.category == category)
    if same.size == 0:
        return -1
    d_pos = np.hypot(ps.x[same] - x, ps.y[same] - y) / NEAREST_POSITION_SCALE_M
    free_yaw = getattr(model.stable, "free_yaw", None)
    if free_yaw is not None and bool(np.asarray(free_yaw)[category]):
        d_yaw = 0.0
    else:
        d_yaw = np.abs(wrap_angle(ps.yaw[same] - yaw)) / NEAREST_YAW_SCALE_RAD
    return int(same[np.argmin(d_pos + d_yaw)])


def collision_parts(model: ObjectModel, mode: str) -> tuple[str, Any]:
    """Contact geometry of the object: ``("hull", None)`` or ``("coacd", parts)``.

    ``auto`` decomposes non-convex meshes (MuJoCo collides a mesh through its convex hull, so
    a mug's cavity would be solid and grasps across its wall impossible); the parts are cached
    as ``collision_coacd.npz`` in the artifact folder, keyed by the mesh's hash.
    """
    if mode not in ("auto", "hull", "coacd"):
        raise ValueError(f"collision must be auto, hull or coacd, got {mode!r}")
    mesh = model.mesh
    if mode == "hull" or (mode == "auto" and mesh.is_convex):
        return "hull", None
    key = hashlib.sha256(
        np.ascontiguousarray(mesh.vertices).tobytes() + np.ascontiguousarray(mesh.faces).tobytes()
    ).hexdigest()[:16]
    cache = model.path / "collision_coacd.npz" if model.path is not None else None
    if cache is not None and cache.exists():
        with np.load(cache) as z:
            if str(z["key"]) == key:
                n = int(z["n"])
                return "coacd", tuple((z[f"v{i}"], z[f"f{i}"]) for i in range(n))
    try:
        parts = convex_decomposition(mesh)
    except ValueError:
        if mode == "coacd":
            raise
        # CoACD 1.0.14 aborts natively on some meshes (e.g. spray_flask): contacts on the hull.
        return "hull", None
    if cache is not None:
        arrays = {f"v{i}": v for i, (v, _) in enumerate(parts)}
        arrays.update({f"f{i}": f for i, (_, f) in enumerate(parts)})
        np.savez(cache, key=key, n=len(parts), **arrays)
    return "coacd", parts


def sim_gripper(model: ObjectModel) -> tuple[str, Any, np.ndarray]:
    """The simulated gripper for an artifact's gripper model: kind, parameters, and the TCP
    in the flange (``tool0``) frame as a (4, 4) transform (the actor's ``tcp_offset``)."""
    kind = "2f85" if model.gripper.name.startswith("robotiq") else "2fg7"
    params = TwoFG7Params.from_gripper_model(model.gripper) if kind == "2fg7" else TwoFG7Params()
    return kind, params, tcp_offset(kind, params)


def drop_from_prior(
    world: SimWorld, model: ObjectModel, point: tuple[float, float], height: float, seed: int
) -> DropResult:
    """Release the object ``height`` m above a pose drawn from the artifact's drop prior.

    A low drop from a known orientation (what the artifact's prior models): the category,
    yaw and the offset from the prior's drop point (m, in ``world``) come from a pose of the
    pose set drawn by its weights (``numpy.random.default_rng(seed)``); the object then
    falls, settles and is classified like any drop.
    """
    ps = model.pose_set
    rng = np.random.default_rng(seed)
    k = int(rng.choice(len(ps), p=np.asarray(ps.weights)))
    dx = float(ps.x[k] - model.poi[0])
    dy = float(ps.y[k] - model.poi[1])
    t0 = place_object(
        world,
        model.stable.transforms,
        int(ps.category[k]),
        float(ps.yaw[k]),
        point[0] + dx,
        point[1] + dy,
    )
    t0 = t0.copy()
    t0[2, 3] += height
    world.set_object_pose(t0)
    settled, sim_time = settle(world)
    pose = classify_pose(world.object_pose(), model.stable.transforms, model.mesh)
    return DropResult(pose=pose, settled=settled, sim_time=sim_time, initial_transform=t0)


def object_sensor(
    world: SimWorld,
    model: ObjectModel,
    noise_std: float,
    seed: int | None,
    profile: Any = None,
) -> tuple[Any, Any]:
    """The artifact's sensor in ``world``, seeing the object only (no robot; the table only
    where the lidar spec says ``sensor.table``), as ``voa collect`` observes.

    Returns
    -------
    (SimLidar or None, SimDepthCamera or None)
        One of the two, by ``model.sensor_type``; Gaussian reading noise ``noise_std`` [m]
        and the reading errors of the twin profile ``profile`` (a name or a
        :class:`~voa_sim_bridge.twin_imperfections.TwinProfile`; None = ``ideal``).

    Raises
    ------
    ValueError
        A lidar artifact without its lidar model, or a depth artifact without intrinsics.
    """
    from voa_sim_bridge.sim_sensors import LidarParams, SimDepthCamera, SimLidar
    from voa_sim_bridge.twin_imperfections import get_profile

    prof = get_profile(profile)
    if model.sensor_type == "lidar":
        lm = model.lidar
        if lm is None:
            raise ValueError("lidar artifact without a lidar model")
        params = LidarParams(
            n_beams=lm.n_beams,
            angle_min=lm.angle_min,
            range_min=lm.range_min,
            range_max=lm.range_max,
            noise_std=noise_std,
            hit_table=bool((model.spec.get("sensor") or {}).get("table", False)),
            hit_robot=False,
            errors=prof.lidar,
        )
        return SimLidar(world, params, seed=seed), None
    if model.intrinsics is None:
        raise ValueError("depth artifact without intrinsics")
    camera = SimDepthCamera(
        world,
        noise_std=noise_std,
        show_table=False,
        show_robot=False,
        seed=seed,
        errors=prof.depth,
    )
    return None, camera
