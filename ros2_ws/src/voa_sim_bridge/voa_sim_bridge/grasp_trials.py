"""Grasp trials in MuJoCo: the grasp-score matrix ``Gamma[p, g]`` by repeated noisy attempts.

Protocol (the paper's simulation, section "Evaluating grasp score"): for every pose ``p`` and
grasp ``g``, ``N`` attempts; before each attempt Gaussian noise of standard deviation ``sigma``
is added to the object's position (x and y, metres) and orientation (yaw about the table
normal, radians; the object stays in its stable category). ``Gamma[p, g]`` is the fraction of
successful attempts.

One attempt (:func:`run_trial`), with a **free-floating gripper** (the Robotiq 2F-85 or the
2FG7-like gripper on a free body welded to a kinematic mocap target, as the paper's simulation
drove the 2F-85 without the arm; the arm's reachability is a separate question, answered by
the actor's IK; the weld gives the gripper real velocities, which friction needs to carry the
object, and lets contacts push back on it):

1. the object is placed at rest at the noisy pose (``T = Trans(x, y, 0) Rz(yaw) T_stable[c]``)
   and settles briefly (``settle_time``);
2. the gripper, opened to the grasp width, starts ``approach_distance`` behind the grasp along
   its approach axis (tcp -z) and moves in a straight line to the grasp pose; the attempt
   fails if any gripper geom then touches the table (the real arm would collide there) or if
   the tcp is more than ``reach_tolerance`` from the grasp pose (blocked by the object);
3. the fingers close and the grip settles (``close_time``);
4. the gripper lifts by ``lift_height`` (>= 0.10 m) in world z and holds (``hold_time``);
5. success: the object's origin rose by at least ``success_lift`` (0.10 m) **and** both pads
   still touch the object.

A grasp ``g`` is a ``world -> tcp`` transform (see :mod:`world` for the tcp frame: z along the
approach, y the closing direction) plus an opening width (m), fixed in the world, as the
actor executes it.

Seeding: the noise of attempt ``k`` of pair ``(p, g)`` comes from
``numpy.random.SeedSequence(seed, spawn_key=(p, g, k))``, and every attempt starts from a
freshly reset simulation, so the matrix is identical whatever the number of workers or the
scheduler.

Parallelism: pairs are distributed over a :class:`concurrent.futures.ProcessPoolExecutor`
(``workers > 1``) or, with ``scheduler`` (a ``dask.distributed`` scheduler address or
``Client``), over a Dask cluster (the model is scattered once to every worker). Each worker
builds its MuJoCo world once per model and reuses it.
"""

from __future__ import annotations

import hashlib
import math
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from voa_sim_bridge.drop import pose_to_transform
from voa_sim_bridge.grippers import TwoFG7Params
from voa_sim_bridge.mujoco_base import matrix_to_pos_quat, mujoco
from voa_sim_bridge.scene import build_world
from voa_sim_bridge.scene_object import ObjectSpec, convex_decomposition
from voa_sim_bridge.sim_world import SimWorld
from voa_sim_bridge.world_config import WorldConfig

__all__ = [
    "MuJoCoProvider",
    "trial_setup",
    "noisy_pose",
    "TrialParams",
    "TrialModel",
    "TrialOutcome",
    "trial_seed",
    "run_trial",
    "run_pair",
    "run_grasp_trials",
]


@dataclass(frozen=True)
class TrialParams:
    """Timing and thresholds of one attempt (seconds, metres)."""

    gripper: Literal["2f85", "2fg7"] = "2f85"
    approach_distance: float = 0.08
    approach_time: float = 0.3
    close_time: float = 0.5
    lift_height: float = 0.12
    lift_time: float = 0.5
    hold_time: float = 0.3
    success_lift: float = 0.10
    reach_tolerance: float = 0.005
    settle_time: float = 0.05
    timestep: float = 0.002
    #: Geometry of the 2FG7-like gripper (None: ``TwoFG7Params()`` defaults).
    twofg7: TwoFG7Params | None = None

    def __post_init__(self) -> None:
        if self.lift_height < self.success_lift:
            raise ValueError("lift_height must be >= success_lift")
        for name in ("approach_time", "close_time", "lift_time", "timestep"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")


@dataclass(frozen=True)
class TrialModel:
    """What the trials need of an object model (plain arrays, cheap to pickle).

    Attributes
    ----------
    vertices : (V, 3) float
        Object mesh vertices (m, object frame).
    faces : (F, 3) int
    stable_transforms : (C, 4, 4) float
    poses : (P, 4) float
        Rows ``[category, yaw, x, y]``.
    grasps : (G, 4, 4) float
        ``world -> tcp`` grasp transforms.
    widths : (G,) float
        Opening width before closing (m).
    mass : float
        kg.
    friction : (3,) float
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]
    stable_transforms: NDArray[np.float64]
    poses: NDArray[np.float64]
    grasps: NDArray[np.float64]
    widths: NDArray[np.float64]
    mass: float = 0.15
    friction: tuple[float, float, float] = (1.0, 0.01, 0.0005)
    #: Convex parts for contacts (``world.convex_decomposition``); None: the mesh's hull.
    parts: tuple[tuple[NDArray[np.float64], NDArray[np.int64]], ...] | None = None
    token: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces, dtype=np.int64)
        s = np.asarray(self.stable_transforms, dtype=np.float64)
        p = np.asarray(self.poses, dtype=np.float64)
        g = np.asarray(self.grasps, dtype=np.float64)
        w = np.asarray(self.widths, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ValueError("vertices must be (V, 3) and faces (F, 3)")
        if s.ndim != 3 or s.shape[1:] != (4, 4) or s.shape[0] == 0:
            raise ValueError(f"stable_transforms must be (C, 4, 4), got {s.shape}")
        if p.ndim != 2 or p.shape[1] != 4 or p.shape[0] == 0:
            raise ValueError(f"poses must be (P, 4), got {p.shape}")
        if g.ndim != 3 or g.shape[1:] != (4, 4) or g.shape[0] == 0:
            raise ValueError(f"grasps must be (G, 4, 4), got {g.shape}")
        if w.shape != (g.shape[0],):
            raise ValueError(f"widths must be ({g.shape[0]},), got {w.shape}")
        if np.any(p[:, 0] < 0) or np.any(p[:, 0] >= s.shape[0]):
            raise ValueError("pose categories out of range")
        for arr in (v, s, p, g, w):
            if not np.all(np.isfinite(arr)):
                raise ValueError("non-finite values in the trial model")
        named: tuple[tuple[str, NDArray[Any]], ...] = (
            ("vertices", v),
            ("faces", f),
            ("stable_transforms", s),
            ("poses", p),
            ("grasps", g),
            ("widths", w),
        )
        for name, arr in named:
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        h = hashlib.sha1()
        extra = np.array([self.mass, *self.friction])
        for chunk in (v.tobytes(), f.tobytes(), s.tobytes(), extra.tobytes()):
            h.update(chunk)
        for pv, pf in self.parts or ():
            h.update(np.ascontiguousarray(pv, dtype=np.float64).tobytes())
            h.update(np.ascontiguousarray(pf, dtype=np.int64).tobytes())
        object.__setattr__(self, "token", h.hexdigest())

    @classmethod
    def from_mesh(
        cls,
        mesh: trimesh.Trimesh,
        stable_transforms: ArrayLike,
        poses: ArrayLike,
        grasps: ArrayLike,
        widths: ArrayLike,
        mass: float = 0.15,
        friction: tuple[float, float, float] = (1.0, 0.01, 0.0005),
        parts: tuple[tuple[NDArray[np.float64], NDArray[np.int64]], ...] | None = None,
    ) -> TrialModel:
        """Build from a trimesh mesh and arrays (see the attributes)."""
        return cls(
            np.asarray(mesh.vertices),
            np.asarray(mesh.faces),
            np.asarray(stable_transforms),
            np.asarray(poses),
            np.asarray(grasps),
            np.asarray(widths),
            mass,
            friction,
            parts,
        )

    @property
    def n_poses(self) -> int:
        return int(self.poses.shape[0])

    @property
    def n_grasps(self) -> int:
        return int(self.grasps.shape[0])


@dataclass(frozen=True)
class TrialOutcome:
    """One attempt: success, the lift of the object (m) and a reason on failure."""

    success: bool
    lift: float
    reason: str


def trial_seed(seed: int, pose_idx: int, grasp_idx: int, trial_idx: int) -> np.random.Generator:
    """The generator of one attempt, independent of scheduling."""
    return np.random.default_rng(
        np.random.SeedSequence(int(seed), spawn_key=(int(pose_idx), int(grasp_idx), int(trial_idx)))
    )


# ----------------------------------------------------------------------------- world cache
#: Per-thread cache of trial worlds (a Dask worker runs tasks in several threads; a MuJoCo
#: MjData must never be shared between concurrent trials).
_LOCAL = threading.local()


def _world_for(model: TrialModel, params: TrialParams) -> SimWorld:
    cache: dict[tuple[str, TrialParams], SimWorld] | None = getattr(_LOCAL, "worlds", None)
    if cache is None:
        cache = _LOCAL.worlds = {}
    key = (model.token, params)
    w = cache.get(key)
    if w is None:
        mesh = trimesh.Trimesh(np.array(model.vertices), np.array(model.faces), process=False)
        w = build_world(
            WorldConfig(
                obj=ObjectSpec(
                    mesh,
                    mass=model.mass,
                    friction=model.friction,
                    collision="hull" if model.parts is None else "coacd",
                    parts=model.parts,
                ),
                arm=False,
                gripper=params.gripper,
                floating_gripper=True,
                camera=None,
                lidar=False,
                timestep=params.timestep,
                twofg7=params.twofg7 or TwoFG7Params(),
            )
        )
        if len(cache) > 8:
            cache.clear()
        cache[key] = w
    return w


def _move_mocap(world: SimWorld, start: NDArray[np.float64], end: NDArray[np.float64], t: float):
    """Move the gripper's tcp in a straight line (fixed orientation) over ``t`` seconds."""
    m, d = world.model, world.data
    n = max(1, int(round(t / m.opt.timestep)))
    mid = m.body_mocapid[world.gripper_mocap_body]
    p0, q0 = matrix_to_pos_quat(start)
    p1, _ = matrix_to_pos_quat(end)
    d.mocap_quat[mid] = q0
    s = np.arange(1, n + 1) / n
    s = 0.5 - 0.5 * np.cos(np.pi * s)  # smooth start and stop
    path = p0[None, :] + s[:, None] * (p1 - p0)[None, :]
    for k in range(n):
        d.mocap_pos[mid] = path[k]
        mujoco.mj_step(m, d)


def _touches_table(world: SimWorld) -> bool:
    """Whether any gripper geom is in contact with the table now."""
    m, d = world.model, world.data
    mujoco.mj_forward(m, d)
    if d.ncon == 0 or world.gripper is None:
        return False
    g1 = d.contact.geom1[: d.ncon]
    g2 = d.contact.geom2[: d.ncon]
    grip_bodies = world.gripper.bodies
    b1 = np.isin(m.geom_bodyid[g1], grip_bodies)
    b2 = np.isin(m.geom_bodyid[g2], grip_bodies)
    hit = ((g1 == world.table_geom) & b2) | ((g2 == world.table_geom) & b1)
    return bool(np.any(hit))


def run_trial(
    model: TrialModel,
    pose: ArrayLike,
    grasp: ArrayLike,
    width: float,
    params: TrialParams | None = None,
) -> TrialOutcome:
    """One grasp attempt at an exact pose (add noise before calling).

    Parameters
    ----------
    pose : (4,) float
        ``[category, yaw, x, y]`` (rad, m).
    grasp : (4, 4) float
        ``world -> tcp``.
    width : float
        Opening before closing (m).
    """
    prm = params or TrialParams()
    world = _world_for(model, prm)
    m, d = world.model, world.data
    gr = world.gripper
    assert gr is not None
    p = np.asarray(pose, dtype=np.float64)
    g = np.asarray(grasp, dtype=np.float64)
    if p.shape != (4,) or g.shape != (4, 4):
        raise ValueError("pose must be (4,) and grasp (4, 4)")
    mujoco.mj_resetData(m, d)
    # the object first (at rest at its pose), then the gripper at the pre-grasp pose, opened
    t_obj = pose_to_transform(model.stable_transforms, int(round(p[0])), p[1], p[2], p[3])
    world.set_object_pose(t_obj)
    z0 = float(d.xpos[world.object_body][2])
    pre = g.copy()
    pre[:3, 3] -= prm.approach_distance * g[:3, 2]
    world.teleport_gripper(pre)
    gr.command_width(width)
    open_q = (gr.max_width - min(max(width, gr.min_width), gr.max_width)) / 2
    if gr.kind == "2fg7":
        fj = [
            m.joint(world.gripper_prefix + "left_finger_joint").qposadr[0],
            m.joint(world.gripper_prefix + "right_finger_joint").qposadr[0],
        ]
        d.qpos[fj] = open_q
    else:
        mujoco.mj_step(m, d, nstep=max(1, int(round(0.3 / m.opt.timestep))))  # open the linkage
        world.teleport_gripper(pre)
    n_settle = max(1, int(round(prm.settle_time / m.opt.timestep)))
    mujoco.mj_step(m, d, nstep=n_settle)
    _move_mocap(world, pre, g, prm.approach_time)
    if _touches_table(world):
        return TrialOutcome(False, 0.0, "gripper touches the table at the grasp pose")
    err = float(np.linalg.norm(world.tcp_pose()[:3, 3] - g[:3, 3]))
    if err > prm.reach_tolerance:
        return TrialOutcome(
            False, 0.0, f"gripper blocked {err * 1000:.1f} mm before the grasp pose"
        )
    gr.close()
    mujoco.mj_step(m, d, nstep=max(1, int(round(prm.close_time / m.opt.timestep))))
    up = g.copy()
    up[2, 3] += prm.lift_height
    _move_mocap(world, g, up, prm.lift_time)
    mujoco.mj_step(m, d, nstep=max(1, int(round(prm.hold_time / m.opt.timestep))))
    mujoco.mj_forward(m, d)
    lift = float(d.xpos[world.object_body][2]) - z0
    touching = gr.pad_contacts(world.object_body)
    if lift < prm.success_lift:
        return TrialOutcome(False, lift, f"object lifted only {lift * 1000:.1f} mm")
    if not np.all(touching):
        return TrialOutcome(False, lift, "object not held between both fingers")
    return TrialOutcome(True, lift, "")


def noisy_pose(pose: ArrayLike, sigma: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """``[c, yaw, x, y]`` with N(0, sigma^2) added to yaw (rad), x and y (m)."""
    p = np.array(pose, dtype=np.float64)
    if sigma > 0:
        e = rng.normal(0.0, sigma, size=3)
        p[1] += e[0]
        p[2] += e[1]
        p[3] += e[2]
    return p


def run_pair(
    model: TrialModel,
    pose_idx: int,
    grasp_idx: int,
    n_trials: int,
    sigma: float,
    seed: int,
    params: TrialParams | None = None,
) -> tuple[int, int, int]:
    """All attempts of one (pose, grasp) pair; returns ``(pose_idx, grasp_idx, successes)``."""
    if n_trials < 1:
        raise ValueError("n_trials must be >= 1")
    if sigma < 0:
        raise ValueError("sigma must be >= 0")
    succ = 0
    for k in range(n_trials):
        rng = trial_seed(seed, pose_idx, grasp_idx, k)
        p = noisy_pose(model.poses[pose_idx], sigma, rng)
        out = run_trial(model, p, model.grasps[grasp_idx], float(model.widths[grasp_idx]), params)
        succ += int(out.success)
    return pose_idx, grasp_idx, succ


# ----------------------------------------------------------------------------- process pool
_POOL_MODEL: TrialModel | None = None


def _pool_init(model: TrialModel) -> None:
    global _POOL_MODEL
    _POOL_MODEL = model


def _pool_pair(
    pose_idx: int, grasp_idx: int, n: int, sigma: float, seed: int, params: TrialParams
) -> tuple[int, int, int]:
    assert _POOL_MODEL is not None
    return run_pair(_POOL_MODEL, pose_idx, grasp_idx, n, sigma, seed, params)


def run_grasp_trials(
    model: TrialModel,
    trials: int,
    noise: float,
    workers: int = 1,
    scheduler: Any = None,
    *,
    seed: int = 0,
    params: TrialParams | None = None,
    pairs: Sequence[tuple[int, int]] | None = None,
    progress: bool = True,
    on_result: Callable[[int, int, int], None] | None = None,
) -> NDArray[np.float64]:
    """The grasp-score matrix ``Gamma`` (P, G): success fraction of ``trials`` noisy attempts.

    Parameters
    ----------
    model : TrialModel
    trials : int
        Attempts per (pose, grasp) pair (the paper: 100).
    noise : float
        Standard deviation of the pose noise (m for x, y; rad for yaw).
    workers : int
        Local processes (1 runs in this process). Ignored when ``scheduler`` is given.
    scheduler : str, dask.distributed.Client or None
        A Dask scheduler address (``"tcp://127.0.0.1:8786"``) or a connected Client.
    seed : int
        Root seed.
    pairs : sequence of (pose_idx, grasp_idx), optional
        Only these pairs (others stay NaN); default all.
    progress : bool
        Show a tqdm progress bar (per pair).
    on_result : callable, optional
        Called with ``(pose_idx, grasp_idx, successes)`` as results arrive.

    Returns
    -------
    (P, G) float64
        Success fractions in [0, 1] (NaN for pairs not run).
    """
    from tqdm.auto import tqdm

    if trials < 1:
        raise ValueError("trials must be >= 1")
    if not (noise >= 0 and math.isfinite(noise)):
        raise ValueError("noise must be a finite value >= 0")
    if workers < 1:
        raise ValueError("workers must be >= 1")
    prm = params or TrialParams()
    todo = (
        [(p, g) for p in range(model.n_poses) for g in range(model.n_grasps)]
        if pairs is None
        else [(int(p), int(g)) for p, g in pairs]
    )
    for p, g in todo:
        if not (0 <= p < model.n_poses and 0 <= g < model.n_grasps):
            raise ValueError(f"pair ({p}, {g}) out of range")
    gamma = np.full((model.n_poses, model.n_grasps), np.nan)
    bar = tqdm(total=len(todo), desc="grasp trials", unit="pair", disable=not progress)

    def record(res: tuple[int, int, int]) -> None:
        p, g, s = res
        gamma[p, g] = s / trials
        if on_result is not None:
            on_result(p, g, s)
        bar.update(1)

    try:
        if scheduler is not None:
            _run_dask(scheduler, model, todo, trials, noise, seed, prm, record)
        elif workers == 1:
            for p, g in todo:
                record(run_pair(model, p, g, trials, noise, seed, prm))
        else:
            with ProcessPoolExecutor(
                max_workers=workers, initializer=_pool_init, initargs=(model,)
            ) as ex:
                futs = [ex.submit(_pool_pair, p, g, trials, noise, seed, prm) for p, g in todo]
                for f in as_completed(futs):
                    record(f.result())
    finally:
        bar.close()
    return gamma


def _run_dask(
    scheduler: Any,
    model: TrialModel,
    todo: list[tuple[int, int]],
    trials: int,
    noise: float,
    seed: int,
    prm: TrialParams,
    record: Callable[[tuple[int, int, int]], None],
) -> None:
    from distributed import Client
    from distributed import as_completed as dask_as_completed

    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        model_f = client.scatter(model, broadcast=True)
        futs = [
            client.submit(run_pair, model_f, p, g, trials, noise, seed, prm, pure=False)
            for p, g in todo
        ]
        for f in dask_as_completed(futs):
            record(f.result())
    finally:
        if own:
            client.close()


# ----------------------------------------------------------------------------- voa_core glue
def _gripper_kind(gripper: Any, choice: str) -> Literal["2f85", "2fg7"]:
    if choice in ("2f85", "2fg7"):
        return choice  # type: ignore[return-value]
    if choice != "auto":
        raise ValueError(f"gripper must be 'auto', '2f85' or '2fg7', got {choice!r}")
    name = str(getattr(gripper, "name", "")).lower()
    if "2f85" in name or "2f-85" in name:
        return "2f85"
    if "2fg7" in name:
        return "2fg7"
    raise ValueError(f"no MuJoCo model for gripper {name!r}; pass gripper='2f85' or '2fg7'")


def trial_setup(
    mesh: trimesh.Trimesh,
    stable_transforms: ArrayLike,
    poses: ArrayLike,
    grasp_poses: ArrayLike,
    grasp_widths: ArrayLike,
    gripper: Any,
    *,
    gripper_choice: str = "auto",
    pre_grasp_margin: float = 0.005,
    mass: float = 0.15,
    friction: tuple[float, float, float] = (1.0, 0.01, 0.0005),
    params: TrialParams | None = None,
    collision: Literal["hull", "coacd"] = "hull",
) -> tuple[TrialModel, TrialParams]:
    """Trial model and parameters from ``voa_core`` object-model data.

    Parameters
    ----------
    poses : (P, 4) float
        ``[category, yaw, x, y]`` rows.
    grasp_poses : (G, 4, 4) float
        ``voa_core.grasps.GraspSet.poses`` (tcp -> world; the same tcp convention as here).
    grasp_widths : (G,) float
        Object widths between the contacts; the gripper pre-opens to
        ``min(width + 2 * pre_grasp_margin, max_width)`` as in ``voa_core.grasps``.
    gripper : voa_core.grasps.GripperModel
        The actor's gripper: a Robotiq 2F-85 is simulated with the Menagerie model, an OnRobot
        2FG7 with the parametric model sized from it.
    collision : {"hull", "coacd"}
        Object contact geometry: its convex hull, or a CoACD decomposition computed once here
        (then shipped to every worker).
    """
    kind = _gripper_kind(gripper, gripper_choice)
    base = params or TrialParams()
    if kind == "2fg7":
        g7 = (
            TwoFG7Params.from_gripper_model(gripper)
            if hasattr(gripper, "pad_length")
            else (TwoFG7Params())
        )
        base = replace(base, gripper="2fg7", twofg7=g7)
        max_w = g7.max_width
    else:
        base = replace(base, gripper="2f85", twofg7=None)
        max_w = 0.085
    widths = np.minimum(np.asarray(grasp_widths, dtype=np.float64) + 2 * pre_grasp_margin, max_w)
    if collision not in ("hull", "coacd"):
        raise ValueError(f"collision must be 'hull' or 'coacd', got {collision!r}")
    parts = convex_decomposition(mesh) if collision == "coacd" else None
    model = TrialModel.from_mesh(
        mesh,
        stable_transforms,
        poses,
        grasp_poses,
        widths,
        mass=mass,
        friction=friction,
        parts=parts,
    )
    return model, base


try:  # register as a voa_core grasp-score provider when voa_core is importable
    from voa_core.grasp_scores import GraspScoreProvider, register_provider
except ImportError:  # pragma: no cover - voa_core is a dependency of this package
    pass
else:

    class MuJoCoProvider(GraspScoreProvider):
        """``voa_core`` grasp-score provider ``'mujoco'``: :func:`run_grasp_trials`.

        Parameters: ``trials`` (attempts per pair), ``noise`` (std of x, y in m and yaw in
        rad), ``workers``, ``scheduler`` (Dask address), ``seed``, ``gripper`` ('auto',
        '2f85', '2fg7'), ``pre_grasp_margin`` (m), ``mass`` (kg), ``progress``.
        """

        name = "mujoco"

        def __init__(
            self,
            trials: int = 100,
            noise: float = 0.0,
            workers: int = 1,
            scheduler: str | None = None,
            seed: int = 0,
            gripper: str = "auto",
            pre_grasp_margin: float = 0.005,
            mass: float = 0.15,
            progress: bool = False,
            collision: str = "hull",
        ) -> None:
            if trials < 1 or noise < 0 or workers < 1:
                raise ValueError("need trials >= 1, noise >= 0, workers >= 1")
            self.trials = int(trials)
            self.noise = float(noise)
            self.workers = int(workers)
            self.scheduler = scheduler
            self.seed = int(seed)
            self.gripper = gripper
            self.pre_grasp_margin = float(pre_grasp_margin)
            self.mass = float(mass)
            self.progress = bool(progress)
            self.collision = collision

        def scores(self, geometry: Any, pose_set: Any, grasps: Any) -> NDArray[np.float64]:
            """(P, G) success fractions of the MuJoCo trials."""
            model, prm = trial_setup(
                geometry.mesh,
                geometry.stable_transforms,
                pose_set.as_array(),
                grasps.poses,
                grasps.widths,
                geometry.gripper,
                gripper_choice=self.gripper,
                pre_grasp_margin=self.pre_grasp_margin,
                mass=self.mass,
                collision=self.collision,  # type: ignore[arg-type]
            )
            return run_grasp_trials(
                model,
                self.trials,
                self.noise,
                self.workers,
                self.scheduler,
                seed=self.seed,
                params=prm,
                progress=self.progress,
            )

        def params(self) -> dict[str, Any]:
            """Plain-type parameters for the artifact's model.yaml."""
            return {
                "trials": self.trials,
                "noise": self.noise,
                "seed": self.seed,
                "gripper": self.gripper,
                "pre_grasp_margin": self.pre_grasp_margin,
                "mass": self.mass,
                "collision": self.collision,
            }

    register_provider("mujoco", MuJoCoProvider)
