"""``voa collect`` in simulation: observation backends for the dataset protocol.

For every pose ``k`` of the artifact's pose set and every sensor configuration ``x``: place the
object at pose ``k`` (exactly, at rest), move the sensor to ``x``, take the (simulated) real
observation, and write it with the true pose into a dataset bag (the format and the writer are
:mod:`voa_core.dataset`; the command line is :mod:`voa_sim_bridge.cli_collect`).

Observation backends
--------------------
``mujoco`` (default)
    The MuJoCo world of :mod:`voa_sim_bridge.scene` with the artifact's mesh: the lidar by
    ``mj_multiRay`` (:class:`voa_sim_bridge.sim_sensors.SimLidar`, the artifact's beam count and
    range limits, table hits as the artifact's ``sensor.table``), the depth camera by offscreen
    rendering (:class:`~voa_sim_bridge.sim_sensors.SimDepthCamera`, the artifact's intrinsics,
    object only). Optional Gaussian reading noise (m) and placement error (xy m and yaw rad
    std: the object of pose ``k`` is placed at ``(x + dx, y + dy, yaw + dyaw)``, one draw per
    pose, seeded by ``(seed, k)``, as an operator misplacing the object would), all seeded.
    A twin profile (:mod:`voa_sim_bridge.twin_imperfections`, ``ideal`` by default) adds the
    lab's imperfections: the real object scaled against its mesh and each configuration's
    calibration offset (one draw per seed), a hand placement error per pose ``k``, the
    sensor's repeatability per (pose, configuration) and the sensor's reading errors per
    reading, each from its own stream keyed by ``(seed, k, x)``. With ``drops`` the object is
    also dropped from the artifact's drop prior (as the ``sim_world`` node drops it, from
    :data:`~voa_sim_bridge.DEFAULT_DROP_HEIGHT_M`, drop ``i`` seeded by ``(seed, i)``) and read
    where it rests: the off-grid readings the calibration needs. The drops collide the object
    through the contact geometry ``sim_world`` and ``voa trial`` use (``collision="auto"``:
    the artifact's CoACD parts for a non-convex mesh, :func:`voa_sim_bridge.artifact_world.
    collision_parts`), so they rest where the closed loop's drops rest; on the convex hull
    (what collect used before, issue 21) HOLDER's category 5 tips into category 3 from 0.1 m,
    on the parts it stays. The sensors see the mesh itself either way (the parts are contact
    geometry only), so the grid readings do not depend on it.
``predicted``
    The artifact's own predicted observations plus seeded Gaussian noise
    (:class:`voa_core.dataset.PredictedObserver`): a physics-free stand-in (fast; for tests and
    for checking the evaluation pipeline).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from voa_core.artifact import ObjectModel
from voa_core.dataset import Observer, PredictedObserver, write_dataset
from voa_sim_bridge import DEFAULT_DROP_HEIGHT_M, OBSERVATION_BACKENDS
from voa_sim_bridge.twin_imperfections import (
    STREAM_DROP,
    STREAM_OBJECT_PLACEMENT,
    STREAM_READING,
    STREAM_SENSOR_PLACEMENT,
    SessionDraw,
    TwinProfile,
    get_profile,
    perturb_object_pose,
    perturb_sensor_pose,
    scaled_object,
    scaled_pose,
    stream,
)

__all__ = ["DropReading", "MujocoObserver", "collect_dataset", "make_observer"]

#: A drop's resting pose ``(category, yaw, x, y)``, its (4, 4) transform and nearest set pose.
DropReading = tuple[tuple[int, float, float, float], NDArray[np.float64], int]


def _placement(
    model: ObjectModel, k: int, xy_std: float, yaw_std: float, seed: int
) -> tuple[NDArray[np.float64], tuple[float, float, float]]:
    """(4, 4) object -> world of pose ``k`` with a seeded placement error, and (dx, dy, dyaw)."""
    t = np.asarray(model.pose_transforms[k], dtype=np.float64)
    if xy_std == 0 and yaw_std == 0:
        return t.copy(), (0.0, 0.0, 0.0)
    rng = np.random.default_rng([int(seed), int(k), 7])
    dx, dy = rng.normal(0.0, xy_std, 2) if xy_std > 0 else (0.0, 0.0)
    dyaw = float(rng.normal(0.0, yaw_std)) if yaw_std > 0 else 0.0
    x, y = float(model.pose_set.x[k]), float(model.pose_set.y[k])
    c, s = np.cos(dyaw), np.sin(dyaw)
    rz = np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1.0]])
    to0 = np.eye(4)
    to0[:2, 3] = [-x, -y]
    back = np.eye(4)
    back[:2, 3] = [x + dx, y + dy]
    return back @ rz @ to0 @ t, (float(dx), float(dy), dyaw)


class MujocoObserver:
    """Observations simulated in MuJoCo (see the module docstring)."""

    def __init__(
        self,
        model: ObjectModel,
        noise_std: float = 0.0,
        seed: int = 0,
        placement_xy: float = 0.0,
        placement_yaw: float = 0.0,
        profile: str | TwinProfile | None = None,
        collision: str = "hull",
    ) -> None:
        from voa_sim_bridge.artifact_world import collision_parts, object_sensor
        from voa_sim_bridge.scene import build_world
        from voa_sim_bridge.scene_object import ObjectSpec
        from voa_sim_bridge.world_config import WorldConfig

        if noise_std < 0 or placement_xy < 0 or placement_yaw < 0:
            raise ValueError("noise_std, placement_xy and placement_yaw must be >= 0")
        self.model = model
        self.seed = int(seed)
        self.placement_xy = float(placement_xy)
        self.placement_yaw = float(placement_yaw)
        self.profile = get_profile(profile)
        lidar = model.sensor_type == "lidar"
        self._planar = lidar
        self.session = SessionDraw.draw(self.profile, self.seed, model.n_configs, planar=lidar)
        self._vertices = np.asarray(model.mesh.vertices, dtype=np.float64)
        #: The object's contact geometry, ``hull`` or ``coacd`` (matters to the drops only).
        self.collision, parts = collision_parts(model, collision)
        mesh, parts = scaled_object(model.mesh, parts, self.session.mesh_scale)
        cam = None
        if model.sensor_type == "depth":
            cam = model.intrinsics
            if cam is None:
                raise ValueError("depth artifact without intrinsics")
        self.world = build_world(
            WorldConfig(
                obj=ObjectSpec(mesh, collision=self.collision, parts=parts),  # type: ignore[arg-type]
                arm=False,
                gripper=None,
                camera=cam,
                lidar=model.sensor_type == "lidar",
            )
        )
        self._lidar, self._camera = object_sensor(self.world, model, noise_std, seed, self.profile)
        self._drops: dict[int, DropReading] = {}

    def placement(self, k: int) -> tuple[NDArray[np.float64], tuple[float, float, float]]:
        """Where pose ``k`` is actually placed: (4, 4) object -> world and (dx, dy, dyaw),
        the ``--placement-*`` error and the profile's hand placement error together."""
        t, (dx, dy, dyaw) = _placement(
            self.model, k, self.placement_xy, self.placement_yaw, self.seed
        )
        if self.profile.placement.is_ideal:
            return t, (dx, dy, dyaw)
        rng = stream(self.seed, STREAM_OBJECT_PLACEMENT, k)
        t, (ex, ey, eyaw) = perturb_object_pose(t, self.profile, rng)
        return t, (dx + ex, dy + ey, dyaw + eyaw)

    def observe(self, k: int, x: int) -> NDArray[np.float32]:
        t_obj = self.placement(k)[0]
        pose = self.model.sensor_poses[x]
        if self.profile.is_ideal:
            self.world.set_object_pose(t_obj)
            if self._lidar is not None:
                out: NDArray[np.float32] = self._lidar.scan(pose)
                return out
            depth: NDArray[np.float32] = self._camera.render(pose)
            return depth
        self.world.set_object_pose(scaled_pose(t_obj, self._vertices, self.session.mesh_scale))
        real_pose = perturb_sensor_pose(
            pose,
            self.profile,
            self.session,
            x,
            stream(self.seed, STREAM_SENSOR_PLACEMENT, k, x),
            planar=self._planar,
        )
        err_rng = stream(self.seed, STREAM_READING, k, x)
        if self._lidar is not None:
            return self._lidar.scan(real_pose, errors_rng=err_rng)
        return self._camera.render(real_pose, errors_rng=err_rng)

    def drop(self, i: int) -> DropReading:
        """Drop ``i`` from the artifact's drop prior: the resting pose ``(category, yaw, x,
        y)``, its (4, 4) transform and the nearest pose of the set (cached per ``i``)."""
        from voa_sim_bridge.artifact_world import drop_from_prior, nearest_pose_index
        from voa_sim_bridge.mujoco_base import mujoco

        if i not in self._drops:
            m = self.model
            seed = int(stream(self.seed, STREAM_DROP, i).integers(0, 2**32))
            mujoco.mj_resetData(self.world.model, self.world.data)
            mujoco.mj_forward(self.world.model, self.world.data)
            point = (float(m.poi[0]), float(m.poi[1]))
            res = drop_from_prior(self.world, m, point, DEFAULT_DROP_HEIGHT_M, seed)
            tp = res.pose
            near = nearest_pose_index(m, tp.category, tp.yaw, tp.x, tp.y)
            pose = (int(tp.category), float(tp.yaw), float(tp.x), float(tp.y))
            self._drops[i] = (pose, np.asarray(tp.transform, dtype=np.float64), int(near))
        return self._drops[i]

    def observe_drop(self, i: int, x: int) -> NDArray[np.float32]:
        """The reading from configuration ``x`` of the object where drop ``i`` left it."""
        _, t_obj, _ = self.drop(i)
        self.world.set_object_pose(t_obj)
        pose = self.model.sensor_poses[x]
        err_rng = None
        if not self.profile.is_ideal:
            pose = perturb_sensor_pose(
                pose,
                self.profile,
                self.session,
                x,
                stream(self.seed, STREAM_SENSOR_PLACEMENT, i, x, 1),
                planar=self._planar,
            )
            err_rng = stream(self.seed, STREAM_READING, i, x, 1)
        if self._lidar is not None:
            return self._lidar.scan(pose, errors_rng=err_rng)
        return self._camera.render(pose, errors_rng=err_rng)

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None


def make_observer(
    model: ObjectModel,
    backend: str = "mujoco",
    noise_std: float = 0.0,
    seed: int = 0,
    placement_xy: float = 0.0,
    placement_yaw: float = 0.0,
    profile: str | TwinProfile | None = None,
    collision: str = "hull",
) -> Observer:
    """The observer of ``backend`` (one of :data:`voa_sim_bridge.OBSERVATION_BACKENDS`);
    ``collision`` is the MuJoCo observer's contact geometry (``auto``, ``hull``, ``coacd``).

    Raises
    ------
    ValueError
        Unknown backend, or a placement error or a twin profile other than ``ideal`` for the
        ``predicted`` backend (it cannot move the object off the pose set).
    """
    if backend == "mujoco":
        return MujocoObserver(
            model, noise_std, seed, placement_xy, placement_yaw, profile, collision=collision
        )
    if backend == "predicted":
        if placement_xy or placement_yaw:
            raise ValueError("the predicted backend has no placement error (use mujoco)")
        if not get_profile(profile).is_ideal:
            raise ValueError("the predicted backend has no twin profile but 'ideal' (use mujoco)")
        return PredictedObserver(model, noise_std, seed)
    raise ValueError(f"backend must be one of {OBSERVATION_BACKENDS}, got {backend!r}")


def collect_dataset(
    model: ObjectModel,
    out: str | Path,
    *,
    backend: str = "mujoco",
    noise_std: float = 0.0,
    placement_xy: float = 0.0,
    placement_yaw: float = 0.0,
    seed: int = 0,
    profile: str | TwinProfile | None = None,
    drops: int = 0,
    collision: str = "auto",
    progress: bool = False,
) -> Path:
    """Observe every pose from every configuration with ``backend`` into the bag ``out``.

    Parameters
    ----------
    model : ObjectModel
    out : path
        Dataset bag directory to create (must not exist).
    backend : {"mujoco", "predicted"}
        Observation source (:func:`make_observer`).
    noise_std : float
        Gaussian reading noise std [m], >= 0.
    placement_xy, placement_yaw : float
        Object placement error std [m], [rad] (``mujoco`` only), >= 0.
    seed : int
        Noise and placement seed.
    profile : str or TwinProfile, optional
        The twin's imperfections (:data:`voa_sim_bridge.twin_imperfections.PROFILES`);
        default ``ideal``.
    drops : int
        Off-grid readings after the grid: the object dropped from the drop prior ``drops``
        times and read from every configuration where it rests (``mujoco`` only).
    collision : {"auto", "hull", "coacd"}
        The drops' contact geometry (:func:`voa_sim_bridge.artifact_world.collision_parts`;
        ``auto``, the default: as ``sim_world`` and ``voa trial`` drop). Without drops the
        object never moves, so the hull is used (no decomposition is computed) whatever this
        says; the readings are the same.
    progress : bool
        tqdm progress bar.

    Returns
    -------
    Path of the bag.
    """
    prof = get_profile(profile)
    if collision not in ("auto", "hull", "coacd"):
        raise ValueError(f"collision must be auto, hull or coacd, got {collision!r}")
    obs = make_observer(
        model,
        backend,
        noise_std,
        seed,
        placement_xy,
        placement_yaw,
        prof,
        collision=collision if drops and backend == "mujoco" else "hull",
    )
    try:
        return write_dataset(
            model,
            out,
            obs,
            backend_name=backend,
            noise_std=noise_std,
            seed=seed,
            placement=(placement_xy, placement_yaw),
            twin_profile=prof.as_dict(),
            drops=int(drops),
            progress=progress,
        )
    finally:
        obs.close()
