"""Simulated helper sensors: the LDS-01 planar lidar (ray casting) and a depth camera (rendering).

Lidar beam order
----------------
The published array follows the ``sensor_msgs/LaserScan`` meaning (REP 103): ``ranges[i]`` is
the beam at ``angle_min + i * angle_increment`` measured **counter-clockwise** (about the laser
frame's +z) from the laser's +x axis, with ``angle_min = 0``, ``angle_increment = 2 pi / 360``,
``angle_max = 2 pi - increment``. This is what the official ``hls_lfcd_lds_driver`` intends when
it stores the device's clockwise-indexed readings reversed (``ranges[359 - index]``), and the
convention ``voa_core.lidar_prediction`` uses, so simulated and predicted scans compare index by
index.

Range values follow REP 117: ``+inf`` where no surface lies within ``range_max``, ``-inf`` where
the surface is closer than ``range_min`` (the real LDS-01 driver reports 0.0 for both; our lidar
driver converts). Gaussian range noise (``noise_std``, m) is added to hits before the limits are
applied. ``LidarParams.errors`` (a :class:`~voa_sim_bridge.twin_imperfections.LidarErrorModel`)
adds the LDS-01's own errors (range bias and noise by datasheet band, packet angle jitter, lost
returns at grazing incidence and off dark patches as no return, lost packets as NaN,
millimetre quantisation); ``None`` or an all-zero model leaves the reading as before, bit for
bit.

Depth image
-----------
``SimDepthCamera.render`` returns a float32 (height, width) image of z-depth in metres along the
optical axis of ``camera_depth_optical_frame``, 0 where no surface is seen within the far clip
(the decoded-array convention of :mod:`voa_core.depth_image`; its 32FC1 message carries NaN
there, REP 118). Optional Gaussian noise (m) on valid pixels, and the D4xx's errors of a
:class:`~voa_sim_bridge.twin_imperfections.DepthErrorModel` (``errors``). Rendering uses
``mujoco.Renderer`` offscreen with ``MUJOCO_GL`` chosen by :func:`world.select_gl_backend`.
The renderer may be called from any thread (one at a time; hold ``world.lock``): with EGL its
context is released after every frame. Measured here: EGL (Mesa llvmpipe) and OSMesa both give
depth within 2e-4 m of exact ray casting on flat faces (MuJoCo reads a reversed-z float depth
buffer).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_sim_bridge.mujoco_base import GROUP_OBJECT, GROUP_ROBOT_VISUAL, GROUP_TABLE, mujoco
from voa_sim_bridge.sim_world import SimWorld
from voa_sim_bridge.twin_imperfections import (
    DepthErrorModel,
    LidarErrorModel,
    apply_depth_errors,
    apply_lidar_range_errors,
    lidar_beam_angles_jittered,
    lidar_incidence,
)

__all__ = [
    "LidarParams",
    "SimLidar",
    "SimDepthCamera",
    "lds01_beam_angles",
]


def _ensure_offscreen_gl() -> None:
    """Make ``mujoco.Renderer`` use EGL/OSMesa even if ``mujoco`` was imported before
    :func:`world.select_gl_backend` could set ``MUJOCO_GL``.

    MuJoCo fixes its GL context class when ``mujoco`` is first imported; with ``MUJOCO_GL``
    unset that is GLFW, which needs a display. When no display is available and ``MUJOCO_GL``
    now names ``egl`` or ``osmesa``, the context class the renderer looks up is replaced by
    that backend's.
    """
    import os

    from mujoco.rendering.classic import gl_context

    want = os.environ.get("MUJOCO_GL", "").lower()
    cls = getattr(gl_context, "GLContext", None)
    current = getattr(cls, "__module__", "") or ""
    if want not in ("egl", "osmesa") or want in current or os.environ.get("DISPLAY"):
        return
    if want == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.osmesa import GLContext
    gl_context.GLContext = GLContext


def _release_egl_context() -> None:
    """Unbind this thread's EGL context (EGL allows a context current in one thread only).

    ``mujoco.Renderer`` makes its context current on every ``render`` but never releases it,
    so a renderer used from several threads (a ROS executor's timer callbacks) would fail with
    ``EGL_BAD_ACCESS``; releasing after each use lets the next thread bind it.
    """
    from mujoco.rendering.classic import gl_context

    if "egl" not in (getattr(gl_context.GLContext, "__module__", "") or ""):
        return
    from mujoco import egl as mj_egl

    if mj_egl.EGL_DISPLAY is not None:
        egl = mj_egl.EGL
        egl.eglMakeCurrent(
            mj_egl.EGL_DISPLAY, egl.EGL_NO_SURFACE, egl.EGL_NO_SURFACE, egl.EGL_NO_CONTEXT
        )


def lds01_beam_angles(n_beams: int = 360, angle_min: float = 0.0) -> NDArray[np.float64]:
    """Beam angles (rad), (n_beams,): ``angle_min + i * 2 pi / n_beams``, counter-clockwise."""
    if n_beams <= 0:
        raise ValueError("n_beams must be positive")
    return np.asarray(angle_min + np.arange(n_beams) * (2.0 * np.pi / n_beams), dtype=np.float64)


@dataclass(frozen=True)
class LidarParams:
    """LDS-01 scan parameters.

    Parameters
    ----------
    n_beams : int
        Beams per revolution (360).
    range_min, range_max : float
        m (LDS-01: 0.12, 3.5).
    noise_std : float
        Gaussian range noise, m.
    hit_object, hit_table, hit_robot : bool
        Which geometry the beams see (geom groups 0, 1, 2). The sensor's own body never.
    errors : LidarErrorModel or None
        The LDS-01's reading errors (:mod:`voa_sim_bridge.twin_imperfections`); None = none.
    """

    n_beams: int = 360
    angle_min: float = 0.0
    range_min: float = 0.12
    range_max: float = 3.5
    noise_std: float = 0.0
    hit_object: bool = True
    hit_table: bool = False
    hit_robot: bool = False
    errors: LidarErrorModel | None = None

    def __post_init__(self) -> None:
        if self.n_beams <= 0:
            raise ValueError("n_beams must be positive")
        if not 0 <= self.range_min < self.range_max:
            raise ValueError("need 0 <= range_min < range_max")
        if self.noise_std < 0:
            raise ValueError("noise_std must be >= 0")

    @property
    def angle_increment(self) -> float:
        """rad."""
        return 2.0 * np.pi / self.n_beams


class SimLidar:
    """Planar 360-beam lidar on the world's ``lidar`` mocap body, by ``mj_multiRay``.

    Parameters
    ----------
    world : SimWorld
        Must have been built with ``lidar=True``.
    params : LidarParams
    seed : int or None
        Seed of the noise generator.
    """

    def __init__(self, world: SimWorld, params: LidarParams | None = None, seed: int | None = 0):
        if world.lidar_body < 0:
            raise ValueError("the world has no lidar (WorldConfig.lidar=False)")
        self.world = world
        self.params = params or LidarParams()
        p = self.params
        self.angles = lds01_beam_angles(p.n_beams, p.angle_min)
        self._local = np.stack(
            [np.cos(self.angles), np.sin(self.angles), np.zeros_like(self.angles)], axis=1
        )
        groups = np.zeros(6, dtype=np.uint8)
        groups[GROUP_OBJECT] = p.hit_object
        groups[GROUP_TABLE] = p.hit_table
        groups[GROUP_ROBOT_VISUAL] = p.hit_robot
        self._groups = groups
        self._geomid = np.zeros(p.n_beams, dtype=np.int32)
        self._dist = np.zeros(p.n_beams, dtype=np.float64)
        self._rng = np.random.default_rng(seed)

    def set_pose(self, t_world_laser: ArrayLike) -> None:
        """Move the lidar (its ``laser`` frame) to a (4, 4) pose in ``world``."""
        self.world.set_lidar_pose(t_world_laser)

    def raw_distances(
        self, angles: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
        """Noise-free hit distances (m, -1 for no hit) and hit geom ids, each (n_beams,), of the
        nominal beams or of beams at ``angles`` (rad, (n_beams,))."""
        m, d = self.world.model, self.world.data
        mujoco.mj_kinematics(m, d)
        body = self.world.lidar_body
        origin = d.xpos[body].copy()
        rot = d.xmat[body].reshape(3, 3)
        local = self._local
        if angles is not None:
            local = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        vec = np.ascontiguousarray((local @ rot.T).reshape(-1))
        mujoco.mj_multiRay(
            m,
            d,
            origin,
            vec,
            self._groups,
            1,
            body,
            self._geomid,
            self._dist,
            None,
            self.params.n_beams,
            self.params.range_max + 1.0,
        )
        return self._dist.copy(), self._geomid.copy()

    def scan(
        self,
        t_world_laser: ArrayLike | None = None,
        rng: np.random.Generator | None = None,
        errors_rng: np.random.Generator | None = None,
    ) -> NDArray[np.float32]:
        """One revolution.

        Parameters
        ----------
        t_world_laser : (4, 4) float, optional
            Move the sensor first.
        rng : numpy Generator, optional
            Noise source (default: the instance's seeded generator).
        errors_rng : numpy Generator, optional
            Source of the ``params.errors`` draws (default: ``rng``, then the instance's).

        Returns
        -------
        (n_beams,) float32
            Ranges (m) in LaserScan order, REP 117 (+inf no return, -inf below range_min,
            NaN for the beams of a lost packet).
        """
        if t_world_laser is not None:
            self.set_pose(t_world_laser)
        p = self.params
        errs = p.errors if (p.errors is not None and not p.errors.is_ideal) else None
        if errs is None:
            dist, _ = self.raw_distances()
            hit = dist >= 0
            r = np.where(hit, dist, np.inf)
            lost = None
        else:
            ge = errors_rng if errors_rng is not None else (rng if rng is not None else self._rng)
            true_angles = lidar_beam_angles_jittered(self.angles, errs, ge)
            dist, geom = self.raw_distances(true_angles)
            hit = dist >= 0
            body = self.world.model.geom_bodyid[np.maximum(geom, 0)]
            on_object = hit & (body == self.world.object_body)
            inc = lidar_incidence(true_angles, dist, geom)
            r, hit, lost = apply_lidar_range_errors(dist, hit, on_object, inc, errs, ge)
            r = np.where(hit, r, np.inf)
        if p.noise_std > 0:
            g = rng if rng is not None else self._rng
            r = np.where(hit, r + g.normal(0.0, p.noise_std, size=r.shape), r)
        r = np.where(hit & (r > p.range_max), np.inf, r)
        r = np.where(hit & (r < p.range_min), -np.inf, r)
        if lost is not None:
            r = np.where(lost, np.nan, r)
        return r.astype(np.float32)


class SimDepthCamera:
    """Depth camera on the world's ``depth_camera`` mocap body, by offscreen rendering.

    Use as a context manager or call :meth:`close` (the OSMesa backend complains at exit
    otherwise).

    Parameters
    ----------
    world : SimWorld
        Built with a ``camera`` (intrinsics from ``WorldConfig.camera``).
    noise_std : float
        Gaussian depth noise (m) on valid pixels.
    show_table, show_robot : bool
        Whether the table (group 1) and the robot visuals (group 2) appear in the image.
    seed : int or None
        Seed of the noise generator.
    errors : DepthErrorModel or None
        The D4xx's reading errors (:mod:`voa_sim_bridge.twin_imperfections`); None = none.
    """

    def __init__(
        self,
        world: SimWorld,
        noise_std: float = 0.0,
        show_table: bool = True,
        show_robot: bool = True,
        seed: int | None = 0,
        errors: DepthErrorModel | None = None,
    ) -> None:
        if world.camera_id < 0 or world.config.camera is None:
            raise ValueError("the world has no depth camera (WorldConfig.camera=None)")
        if noise_std < 0:
            raise ValueError("noise_std must be >= 0")
        self.world = world
        self.intrinsics = world.config.camera
        self.noise_std = noise_std
        self.errors = errors if (errors is not None and not errors.is_ideal) else None
        self._rng = np.random.default_rng(seed)
        k = self.intrinsics
        _ensure_offscreen_gl()
        try:
            self._renderer: mujoco.Renderer | None = mujoco.Renderer(
                world.model, height=k.height, width=k.width
            )
        except Exception as exc:  # GL context creation failures come in many types
            raise RuntimeError(
                "MuJoCo offscreen rendering failed; set MUJOCO_GL=egl or MUJOCO_GL=osmesa "
                "before importing mujoco (Debian packages libegl1 libgl1-mesa-dri / libosmesa6)"
            ) from exc
        self._renderer.enable_depth_rendering()
        _release_egl_context()
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 0
        opt.geomgroup[GROUP_OBJECT] = 1
        opt.geomgroup[GROUP_TABLE] = int(show_table)
        opt.geomgroup[GROUP_ROBOT_VISUAL] = int(show_robot)
        opt.sitegroup[:] = 0
        self._opt = opt
        self._far = world.model.vis.map.zfar * world.model.stat.extent

    def set_pose(self, t_world_optical: ArrayLike) -> None:
        """Move ``camera_depth_optical_frame`` to a (4, 4) pose in ``world``."""
        self.world.set_camera_pose(t_world_optical)

    def render(
        self,
        t_world_optical: ArrayLike | None = None,
        rng: np.random.Generator | None = None,
        errors_rng: np.random.Generator | None = None,
    ) -> NDArray[np.float32]:
        """One depth frame (``errors_rng``: source of the ``errors`` draws, default ``rng``,
        then the instance's generator).

        Returns
        -------
        (height, width) float32
            z-depth in metres (REP 118), 0 where no surface.
        """
        if self._renderer is None:
            raise RuntimeError("renderer is closed")
        if t_world_optical is not None:
            self.set_pose(t_world_optical)
        mujoco.mj_kinematics(self.world.model, self.world.data)
        mujoco.mj_camlight(self.world.model, self.world.data)
        self._renderer.update_scene(
            self.world.data, camera=self.world.camera_id, scene_option=self._opt
        )
        try:
            depth = np.array(self._renderer.render(), dtype=np.float32)
        finally:
            _release_egl_context()
        valid = depth < 0.999 * self._far
        if self.noise_std > 0:
            g = rng if rng is not None else self._rng
            depth = depth + g.normal(0.0, self.noise_std, size=depth.shape).astype(np.float32)
        out = np.where(valid, depth, np.float32(0.0)).astype(np.float32)
        if self.errors is not None:
            ge = errors_rng if errors_rng is not None else (rng if rng is not None else self._rng)
            out = apply_depth_errors(out, self.errors, ge, float(self.intrinsics.fx))
        return out

    def close(self) -> None:
        """Release the GL context (idempotent)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> SimDepthCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
