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

Modules: the data of a run (model, parameters, seeds) is :mod:`voa_sim_bridge.trial_model`;
this module is the physics of one attempt, of one pair and of one chunk of pairs (the task);
:mod:`voa_sim_bridge.trial_chunks` schedules the chunks (pool, Dask, resume) and
:mod:`voa_sim_bridge.trial_runs` assembles whole score matrices (``run_grasp_trials``,
``trial_setup``, the ``mujoco`` provider). None of them imports a module that imports it.

Parallelism: pairs are distributed over a :class:`concurrent.futures.ProcessPoolExecutor`
(``workers > 1``) or, with ``scheduler`` (a ``dask.distributed`` scheduler address or
``Client``), over a Dask cluster (the model is scattered once to every worker). Each worker
builds its MuJoCo world once per model and reuses it.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from voa_core.metrics import wilson_interval
from voa_sim_bridge.drop import pose_to_transform
from voa_sim_bridge.grippers import TwoFG7Params
from voa_sim_bridge.mujoco_base import matrix_to_pos_quat, mujoco
from voa_sim_bridge.scene import build_world
from voa_sim_bridge.scene_object import ObjectSpec
from voa_sim_bridge.sim_world import SimWorld
from voa_sim_bridge.trial_geometry import (
    GeomPoints,
    candidate_axes,
    cross_all,
    separated,
    separation_gap,
)
from voa_sim_bridge.trial_model import (
    TRIAL_METHODS,
    TrialMethod,
    TrialModel,
    TrialOutcome,
    TrialParams,
    noisy_pose,
    trial_seed,
)
from voa_sim_bridge.world_config import WorldConfig

__all__ = [
    "TrialParams",
    "TrialModel",
    "TrialOutcome",
    "trial_seed",
    "noisy_pose",
    "run_trial",
    "run_pair",
    "run_pair_result",
    "run_chunk",
    "certain_miss",
    "miss_gap",
    "wilson_interval",
    "PairResult",
    "TRIAL_METHODS",
]


# ----------------------------------------------------------------------------- world cache
#: Per-thread cache of trial worlds (a Dask worker runs tasks in several threads; a MuJoCo
#: MjData must never be shared between concurrent trials).
_LOCAL = threading.local()

#: Steps between two early-stop checks (20 ms at the 2 ms timestep).
_CHECK_EVERY = 10
#: Margin (m) of the test before any physics (:func:`certain_miss`): during the approach the
#: gripper lags its mocap target by a few mm (weld solref 0.01 s) and the object settles.
_MARGIN = 0.005
#: Margin (m) of the early stop: the gripper is then at rest relative to its target or lifting
#: straight up (no lateral load on the weld), the object at rest; the kinematics read are one
#: step old, which the sweep to the end of the lift already covers.
_RELEASE_MARGIN = 0.0005


class _TrialWorld:
    """A compiled trial world plus what the fast method derives from it once.

    Attributes
    ----------
    world : SimWorld
    grip : GeomPoints
        The gripper's colliding geoms.
    obj : GeomPoints
        The object's colliding geoms (its hull or its convex parts).
    is_grip_body : (nbody,) bool
    grip_qpos, grip_dof : (k,) int
        qpos / dof addresses of the gripper's own joints (fingers, linkage), not the float.
    """

    def __init__(self, world: SimWorld) -> None:
        m = world.model
        gr = world.gripper
        assert gr is not None
        self.world = world
        self.scratch = mujoco.MjData(m)
        colliding = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        self.is_grip_body = np.zeros(m.nbody, dtype=bool)
        self.is_grip_body[gr.bodies] = True
        gb = self.is_grip_body[m.geom_bodyid]
        self.grip = GeomPoints.of(m, np.flatnonzero(colliding & gb), boxed=True)
        self.obj = GeomPoints.of(
            m, np.flatnonzero(colliding & (m.geom_bodyid == world.object_body))
        )
        joints = [j for j in range(m.njnt) if self.is_grip_body[m.jnt_bodyid[j]]]
        self.grip_qpos = np.array([m.jnt_qposadr[j] for j in joints], dtype=np.int64)
        self.grip_dof = np.array([m.jnt_dofadr[j] for j in joints], dtype=np.int64)
        # 2F-85 linkage: settles slowly after closing (0.05 rad/s after 0.15 s); the margin
        # covers what it still moves. 2FG7 slide fingers stop on their limit.
        self.finger_rest_tol = 0.1 if gr.kind == "2f85" else 1e-3
        self.slide_only = gr.kind == "2fg7"
        # 2FG7: per colliding gripper geom, its finger's slide joint (-1 for the palm): a
        # finger still closing is swept over the rest of its stroke instead of waited for.
        self.slide_joint = np.full(len(self.grip.geoms), -1, dtype=np.int64)
        if gr.kind == "2fg7":
            for i, gid in enumerate(self.grip.geoms):
                b = int(m.geom_bodyid[gid])
                if m.body_jntnum[b] == 1:
                    j = int(m.body_jntadr[b])
                    if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
                        self.slide_joint[i] = j
        self._open: dict[float, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self._tcp_points: dict[float, list[NDArray[np.float64]]] = {}
        self._obj_points: list[NDArray[np.float64]] | None = None
        self._lever: float | None = None

    # -- 2F-85 opening, computed once per width in free space ------------------------------
    def opened_linkage(self, width: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(qpos, qvel) of the gripper's joints after 0.3 s of opening to ``width`` in free
        space: the state the reference method reaches by simulating the opening every trial."""
        key = float(width)
        hit = self._open.get(key)
        if hit is None:
            w, m, d = self.world, self.world.model, self.scratch
            mujoco.mj_resetData(m, d)
            # gripper far above the table, object far away: nothing touches during the opening
            d.qpos[w.object_qpos : w.object_qpos + 3] = [5.0, 5.0, 0.5]
            t = np.diag([1.0, -1.0, -1.0, 1.0])
            t[2, 3] = 0.5
            pos, quat = matrix_to_pos_quat(t)
            mid = m.body_mocapid[w.gripper_mocap_body]
            d.mocap_pos[mid], d.mocap_quat[mid] = pos, quat
            q = w.gripper_float_qpos
            d.qpos[q : q + 3], d.qpos[q + 3 : q + 7] = pos, quat
            gr = w.gripper
            assert gr is not None
            wc = min(max(key, gr.min_width), gr.max_width)
            d.ctrl[gr.actuators] = 255.0 * (1.0 - wc / gr.F85_STROKE)
            mujoco.mj_step(m, d, nstep=max(1, int(round(0.3 / m.opt.timestep))))
            hit = (d.qpos[self.grip_qpos].copy(), d.qvel[self.grip_dof].copy())
            self._open[key] = hit
        return hit

    # -- geometry for the certainty tests --------------------------------------------------
    def lever(self) -> float:
        """Largest distance (m) of a gripper collision vertex from the tcp (tilt margin)."""
        if self._lever is None:
            w, m, d = self.world, self.world.model, self.scratch
            mujoco.mj_resetData(m, d)
            q = w.gripper_float_qpos
            d.qpos[q : q + 7] = [0, 0, 0, 1, 0, 0, 0]  # float frame = tcp frame = world
            mujoco.mj_kinematics(m, d)
            far = max(
                float(np.linalg.norm(self.grip.world(d, i)[0], axis=1).max())
                for i in range(len(self.grip.geoms))
            )
            # the fingers move relative to the tcp by at most their stroke
            self._lever = far + w.gripper.max_width  # type: ignore[union-attr]
        return self._lever

    def tcp_points(self, width: float) -> list[NDArray[np.float64]]:
        """Per gripper geom, (k, 3) vertices in the tcp frame covering the whole finger stroke
        from ``width`` to closed (2FG7: slide fingers, so the hull of both ends is exact)."""
        key = float(width)
        hit = self._tcp_points.get(key)
        if hit is None:
            w, m, d = self.world, self.world.model, self.scratch
            gr = w.gripper
            assert gr is not None and gr.kind == "2fg7"
            mujoco.mj_resetData(m, d)
            q = w.gripper_float_qpos
            d.qpos[q : q + 7] = [0, 0, 0, 1, 0, 0, 0]  # float frame = tcp frame = world
            travel = (gr.max_width - gr.min_width) / 2
            open_q = (gr.max_width - min(max(key, gr.min_width), gr.max_width)) / 2
            sets: list[list[NDArray[np.float64]]] = [[] for _ in self.grip.geoms]
            for fq in (open_q, travel):
                d.qpos[self.grip_qpos] = fq
                mujoco.mj_kinematics(m, d)
                for i in range(len(self.grip.geoms)):
                    sets[i].append(self.grip.world(d, i)[0])
            hit = [np.concatenate(s, axis=0) for s in sets]
            self._tcp_points[key] = hit
        return hit

    def object_points(self) -> list[NDArray[np.float64]]:
        """Per object collision geom, (k, 3) vertices in the object frame."""
        if self._obj_points is None:
            w, m, d = self.world, self.world.model, self.scratch
            mujoco.mj_resetData(m, d)
            d.qpos[w.object_qpos : w.object_qpos + 7] = [0, 0, 0, 1, 0, 0, 0]
            mujoco.mj_kinematics(m, d)
            self._obj_points = [self.obj.world(d, i)[0] for i in range(len(self.obj.geoms))]
        return self._obj_points


def _trial_world(model: TrialModel, params: TrialParams) -> _TrialWorld:
    cache: dict[tuple[str, TrialParams], _TrialWorld] | None = getattr(_LOCAL, "worlds", None)
    if cache is None:
        cache = _LOCAL.worlds = {}
    key = (model.token, params)
    tw = cache.get(key)
    if tw is None:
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
        tw = cache[key] = _TrialWorld(w)
    return tw


def _world_for(model: TrialModel, params: TrialParams) -> SimWorld:
    """The cached compiled world of a model and parameters (one per thread)."""
    return _trial_world(model, params).world


def _move_mocap(
    world: SimWorld,
    start: NDArray[np.float64],
    end: NDArray[np.float64],
    t: float,
    check: Callable[[], bool] | None = None,
) -> bool:
    """Move the gripper's tcp in a straight line (fixed orientation) over ``t`` seconds.

    ``check`` (fast method) is called every ``_CHECK_EVERY`` steps; the motion stops and True
    is returned as soon as it answers True.
    """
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
        if check is not None and (k + 1) % _CHECK_EVERY == 0 and check():
            return True
    return False


def _step_checked(world: SimWorld, n: int, check: Callable[[], bool] | None) -> bool:
    """``n`` physics steps (the same steps as one ``mj_step(nstep=n)``), with ``check`` every
    ``_CHECK_EVERY`` steps; True when ``check`` stopped them."""
    m, d = world.model, world.data
    if check is None:
        mujoco.mj_step(m, d, nstep=n)
        return False
    done = 0
    while done < n:
        k = min(_CHECK_EVERY, n - done)
        mujoco.mj_step(m, d, nstep=k)
        done += k
        if k == _CHECK_EVERY and check():
            return True
    return False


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


def _touches_table_fast(tw: _TrialWorld) -> bool:
    """:func:`_touches_table` with the gripper's body mask precomputed (same answer)."""
    w = tw.world
    m, d = w.model, w.data
    mujoco.mj_forward(m, d)
    nc = d.ncon
    if nc == 0:
        return False
    g1 = d.contact.geom1[:nc]
    g2 = d.contact.geom2[:nc]
    b1 = tw.is_grip_body[m.geom_bodyid[g1]]
    b2 = tw.is_grip_body[m.geom_bodyid[g2]]
    return bool(np.any(((g1 == w.table_geom) & b2) | ((g2 == w.table_geom) & b1)))


def _quat_angle(q1: NDArray[np.float64], q2: NDArray[np.float64]) -> float:
    """Rotation angle (rad) between two unit quaternions."""
    c = abs(float(np.dot(q1, q2)))
    return 2.0 * math.acos(min(1.0, c))


class _ReleaseCheck:
    """Early stop of the fast method: the object is released for good.

    Fires when, at two consecutive checks, (1) no gripper geom touches anything outside the
    gripper (neither the object nor the table), (2) the gripper's own joints are at rest (the
    2F-85's linkage) or closing (the 2FG7's slide fingers), (3) the object is at rest, and (4)
    the hull of every gripper geom, swept along the rest of its motion (to the end of the
    lift, a translation, plus for a 2FG7 finger the rest of its stroke to the limit), is
    ``_RELEASE_MARGIN`` plus the tilt allowance away from every object collision geom along a
    separating axis. Then nothing can touch the object again: it stays on the table and the
    attempt fails (lift < ``success_lift``), whatever the rest of the simulation does.
    Reads the kinematics of the last step (one 2 ms step old), never calls ``mj_forward``,
    so checking does not change the trajectory.
    """

    def __init__(self, tw: _TrialWorld, final_tcp: NDArray[np.float64]) -> None:
        self.tw = tw
        self.final = np.asarray(final_tcp[:3, 3], dtype=np.float64)
        self.passes = 0
        self.fired_at = -1.0
        self.wait = 0  # checks to skip the sweep test after it found no separation

    def cheap(self) -> bool:
        """Conditions (1)-(3) (a few microseconds)."""
        tw = self.tw
        w = tw.world
        m, d = w.model, w.data
        od = w.object_dof
        v = d.qvel[od : od + 6]
        lin = float(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        ang = float(v[3] * v[3] + v[4] * v[4] + v[5] * v[5])
        if lin > 0.005**2 or ang > 0.05**2:
            return False
        nc = d.ncon
        if nc:
            gb = tw.is_grip_body
            b1 = gb[m.geom_bodyid[d.contact.geom1[:nc]]]
            b2 = gb[m.geom_bodyid[d.contact.geom2[:nc]]]
            if (b1 != b2).any():
                return False
        if len(tw.grip_dof):
            qv = d.qvel[tw.grip_dof]
            if tw.slide_only:
                if qv.min() < -tw.finger_rest_tol:  # a finger opening
                    return False
            elif np.abs(qv).max() > tw.finger_rest_tol:
                return False
        return True

    def separated(self) -> bool:
        tw = self.tw
        w = tw.world
        d = w.data
        rem = self.final - d.site_xpos[w.tcp_site]
        mid = w.model.body_mocapid[w.gripper_mocap_body]
        tq = np.empty(4)
        mujoco.mju_mat2Quat(tq, d.site_xmat[w.tcp_site])
        # the weld turns a tilted gripper back onto its target: allow for that motion too
        margin = _RELEASE_MARGIN + tw.lever() * _quat_angle(tq, d.mocap_quat[mid])
        rn = float(np.linalg.norm(rem))
        rhat = rem / rn if rn > 1e-9 else np.zeros(3)
        objs = [tw.obj.world(d, j) for j in range(len(tw.obj.geoms))]
        m = w.model
        for i in range(len(tw.grip.geoms)):
            gpts, grot = tw.grip.world(d, i)
            moves = [rem]
            j = tw.slide_joint[i]
            if j >= 0:  # the rest of the finger's stroke, towards its closing limit
                left = max(0.0, float(m.jnt_range[j][1] - d.qpos[m.jnt_qposadr[j]]))
                stroke = left * d.xaxis[j]
                moves = [rem, stroke, rem + stroke]
            sweep = np.concatenate([gpts] + [gpts + v[None, :] for v in moves], axis=0)
            # the sweep's edges: the geom's edges and the motion's direction
            gedges = np.concatenate([tw.grip.edges[i] @ grot.T, rhat[None, :]])
            for j, (opts, orot) in enumerate(objs):
                faces = np.concatenate(
                    [
                        tw.grip.normals[i] @ grot.T,
                        tw.obj.normals[j] @ orot.T,
                        cross_all(rhat[None, :], tw.grip.edges[i] @ grot.T),
                    ]
                )
                axes = candidate_axes(gedges, tw.obj.edges[j] @ orot.T, extra=faces)
                if not separated(sweep, opts, axes, margin):
                    return False
        return True

    def __call__(self) -> bool:
        if not self.cheap():
            self.passes = 0
            return False
        self.passes += 1
        if self.passes < 2:
            return False
        if self.wait > 0:
            self.wait -= 1
            return False
        if self.separated():
            self.fired_at = float(self.tw.world.data.time)
            return True
        self.wait = 4  # the geometry changes little in 20 ms: test again in 100 ms
        return False


def miss_gap(
    model: TrialModel,
    pose: ArrayLike,
    grasp: ArrayLike,
    width: float,
    params: TrialParams | None = None,
) -> float:
    """Clearance (m) between the object at rest at ``pose`` and the gripper's whole attempt.

    The smallest, over every gripper collision geom and object collision geom, of the largest
    separating-axis gap between the object geom's hull and the hull of the gripper geom swept
    over the pre-grasp, grasp and lifted tcp poses with the fingers anywhere between the
    opening ``width`` and closed (2FG7 slide fingers: that hull contains every position the
    geom takes). Positive: that far apart; negative: they overlap. 2FG7 only (-inf for the
    2F-85, whose linkage turns its fingers on arcs that this hull need not contain).
    """
    prm = params or TrialParams()
    if prm.gripper != "2fg7":
        return -math.inf
    tw = _trial_world(model, prm)
    p = np.asarray(pose, dtype=np.float64)
    g = np.asarray(grasp, dtype=np.float64)
    t_obj = pose_to_transform(model.stable_transforms, int(round(p[0])), p[1], p[2], p[3])
    rg = g[:3, :3]
    pre = g[:3, 3] - prm.approach_distance * g[:3, 2]
    up = g[:3, 3] + np.array([0.0, 0.0, prm.lift_height])
    ro = t_obj[:3, :3]
    objs = [pts @ ro.T + t_obj[:3, 3] for pts in tw.object_points()]
    motion = np.array([g[:3, 2], [0.0, 0.0, 1.0]])  # approach, lift
    worst = math.inf
    for i, local in enumerate(tw.tcp_points(width)):
        rot_pts = local @ rg.T
        sweep = np.concatenate([rot_pts + pre, rot_pts + g[:3, 3], rot_pts + up], axis=0)
        # the finger stroke is along the tcp y axis, already a box edge direction
        gedges = np.concatenate([tw.grip.edges[i] @ rg.T, motion])
        for j, opts in enumerate(objs):
            faces = np.concatenate(
                [
                    tw.grip.normals[i] @ rg.T,
                    tw.obj.normals[j] @ ro.T,
                    cross_all(motion, gedges),
                ]
            )
            axes = candidate_axes(gedges, tw.obj.edges[j] @ ro.T, extra=faces)
            worst = min(worst, separation_gap(sweep, opts, axes))
            if worst < -0.05:  # deep overlap: no need to look at the other geoms
                return worst
    return worst


def certain_miss(
    model: TrialModel,
    pose: ArrayLike,
    grasp: ArrayLike,
    width: float,
    params: TrialParams | None = None,
) -> bool:
    """Whether an attempt fails for certain without simulating it (2FG7 only).

    True when :func:`miss_gap` exceeds ``_MARGIN``: nothing of the gripper comes within 5 mm
    of the object during the attempt, so nothing touches the object, it stays on the table
    and the attempt fails (lift < ``success_lift``).
    """
    return miss_gap(model, pose, grasp, width, params) > _MARGIN


class _PairSkip:
    """Which seeded attempts of one pair :func:`certain_miss` decides, cheaply.

    The gap at the nominal pose is computed once. A trial's noise moves every object point
    by at most ``delta = |(dx, dy)| + |dyaw| * r`` (``r``: the object's largest horizontal
    distance from its yaw axis), so its gap lies within ``gap0 +- delta`` for a fixed axis set:
    ``gap0 - delta > margin`` proves the miss without another test; ``gap0 + delta`` below
    the margin makes the full test pointless (it could only answer "not certain"); only the
    trials in between get the full test.
    """

    def __init__(self, model: TrialModel, pose_idx: int, grasp_idx: int, prm: TrialParams):
        self.model, self.prm = model, prm
        self.grasp = model.grasps[grasp_idx]
        self.width = float(model.widths[grasp_idx])
        self.nominal = np.asarray(model.poses[pose_idx], dtype=np.float64)
        self.active = prm.gripper == "2fg7"
        if self.active:
            self.gap0 = miss_gap(model, self.nominal, self.grasp, self.width, prm)
            c = int(round(self.nominal[0]))
            tw = _trial_world(model, prm)
            st = model.stable_transforms[c]
            pts = np.concatenate(tw.object_points()) @ st[:3, :3].T + st[:3, 3]
            self.radius = float(np.max(np.linalg.norm(pts[:, :2], axis=1)))

    def __call__(self, pose: NDArray[np.float64]) -> bool:
        if not self.active:
            return False
        d = pose - self.nominal
        delta = float(math.hypot(d[2], d[3]) + abs(d[1]) * self.radius)
        if self.gap0 - delta > _MARGIN:
            return True
        if self.gap0 + delta < _MARGIN:
            return False
        return certain_miss(self.model, pose, self.grasp, self.width, self.prm)


def run_trial(
    model: TrialModel,
    pose: ArrayLike,
    grasp: ArrayLike,
    width: float,
    params: TrialParams | None = None,
    *,
    method: TrialMethod = "fast",
    early_stop: bool = True,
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
    method : {"fast", "reference"}
        "reference" is the code path before issue #16: it simulates the 2F-85's opening
        (0.3 s) in every attempt and always runs the whole protocol. "fast" opens the 2F-85
        from a state computed once per width and stops early (``early_stop``) when the object
        is released for good (:class:`_ReleaseCheck`). Timestep, solver, contact geometry and
        the protocol's timings are the same; for the 2FG7 the two simulate identical steps up
        to the early stop.
    early_stop : bool
        Fast method only: stop as soon as the failure is certain (False: always the whole
        protocol, for checking the early stop).
    """
    if method not in TRIAL_METHODS:
        raise ValueError(f"method must be one of {TRIAL_METHODS}, got {method!r}")
    prm = params or TrialParams()
    tw = _trial_world(model, prm)
    world = tw.world
    m, d = world.model, world.data
    gr = world.gripper
    assert gr is not None
    p = np.asarray(pose, dtype=np.float64)
    g = np.asarray(grasp, dtype=np.float64)
    if p.shape != (4,) or g.shape != (4, 4):
        raise ValueError("pose must be (4,) and grasp (4, 4)")
    fast = method == "fast"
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
    elif fast:
        qpos, qvel = tw.opened_linkage(width)
        d.qpos[tw.grip_qpos] = qpos
        d.qvel[tw.grip_dof] = qvel
        mujoco.mj_forward(m, d)
    else:
        mujoco.mj_step(m, d, nstep=max(1, int(round(0.3 / m.opt.timestep))))  # open the linkage
        world.teleport_gripper(pre)
    n_settle = max(1, int(round(prm.settle_time / m.opt.timestep)))
    mujoco.mj_step(m, d, nstep=n_settle)
    _move_mocap(world, pre, g, prm.approach_time)
    if _touches_table_fast(tw) if fast else _touches_table(world):
        return TrialOutcome(False, 0.0, "gripper touches the table at the grasp pose")
    err = float(np.linalg.norm(world.tcp_pose()[:3, 3] - g[:3, 3]))
    if err > prm.reach_tolerance:
        return TrialOutcome(
            False, 0.0, f"gripper blocked {err * 1000:.1f} mm before the grasp pose"
        )
    up = g.copy()
    up[2, 3] += prm.lift_height
    check = _ReleaseCheck(tw, up) if (fast and early_stop) else None
    gr.close()
    stopped = _step_checked(world, max(1, int(round(prm.close_time / m.opt.timestep))), check)
    stopped = stopped or _move_mocap(world, g, up, prm.lift_time, check)
    stopped = stopped or _step_checked(
        world, max(1, int(round(prm.hold_time / m.opt.timestep))), check
    )
    if stopped:
        assert check is not None
        lift = float(d.xpos[world.object_body][2]) - z0
        return TrialOutcome(
            False,
            lift,
            f"object lifted only {lift * 1000:.1f} mm (released for good at "
            f"t = {check.fired_at:.2f} s: stopped early)",
        )
    mujoco.mj_forward(m, d)
    lift = float(d.xpos[world.object_body][2]) - z0
    touching = gr.pad_contacts(world.object_body)
    if lift < prm.success_lift:
        return TrialOutcome(False, lift, f"object lifted only {lift * 1000:.1f} mm")
    if not np.all(touching):
        return TrialOutcome(False, lift, "object not held between both fingers")
    return TrialOutcome(True, lift, "")


@dataclass(frozen=True)
class PairResult:
    """The attempts of one (pose, grasp) pair: counts of successes, attempts, and attempts
    decided without physics (:func:`certain_miss`)."""

    pose_idx: int
    grasp_idx: int
    successes: int
    trials: int
    skipped: int = 0


def run_pair_result(
    model: TrialModel,
    pose_idx: int,
    grasp_idx: int,
    n_trials: int,
    sigma: float,
    seed: int,
    params: TrialParams | None = None,
    *,
    method: TrialMethod = "fast",
    adaptive: float | None = None,
    min_trials: int = 10,
) -> PairResult:
    """The attempts of one pair, in order ``k = 0, 1, ...`` (each seeded by
    :func:`trial_seed`), so the result never depends on scheduling.

    Parameters
    ----------
    adaptive : float, optional
        Stop before ``n_trials`` once at least ``min_trials`` were run and the 95 % Wilson
        interval of the success rate is narrower than this width.
    method : {"fast", "reference"}
        See :func:`run_trial`; "fast" also decides certain misses without physics.
    """
    if n_trials < 1:
        raise ValueError("n_trials must be >= 1")
    if sigma < 0:
        raise ValueError("sigma must be >= 0")
    if adaptive is not None and not 0 < adaptive <= 1:
        raise ValueError("adaptive (Wilson interval width) must be in (0, 1]")
    prm = params or TrialParams()
    grasp = model.grasps[grasp_idx]
    width = float(model.widths[grasp_idx])
    skip = _PairSkip(model, pose_idx, grasp_idx, prm) if method == "fast" else None
    succ = skipped = n = 0
    for k in range(n_trials):
        rng = trial_seed(seed, pose_idx, grasp_idx, k)
        p = noisy_pose(model.poses[pose_idx], sigma, rng)
        if skip is not None and skip(p):
            skipped += 1
        else:
            succ += int(run_trial(model, p, grasp, width, prm, method=method).success)
        n = k + 1
        if adaptive is not None and n >= min_trials and n < n_trials:
            lo, hi = wilson_interval(succ, n)
            if float(hi - lo) < adaptive:
                break
    return PairResult(int(pose_idx), int(grasp_idx), succ, n, skipped)


def run_pair(
    model: TrialModel,
    pose_idx: int,
    grasp_idx: int,
    n_trials: int,
    sigma: float,
    seed: int,
    params: TrialParams | None = None,
    *,
    method: TrialMethod = "fast",
) -> tuple[int, int, int]:
    """All attempts of one (pose, grasp) pair; returns ``(pose_idx, grasp_idx, successes)``."""
    r = run_pair_result(model, pose_idx, grasp_idx, n_trials, sigma, seed, params, method=method)
    return r.pose_idx, r.grasp_idx, r.successes


def run_chunk(
    model: TrialModel,
    pairs: NDArray[np.int64],
    n_trials: int,
    sigma: float,
    seed: int,
    params: TrialParams | None = None,
    method: TrialMethod = "fast",
    adaptive: float | None = None,
    min_trials: int = 10,
) -> NDArray[np.int64]:
    """One task: the pairs of a chunk. Returns (k, 5) int rows ``[pose, grasp, successes,
    trials, skipped]`` (see :func:`run_pair_result`)."""
    out = np.zeros((len(pairs), 5), dtype=np.int64)
    for r, (p, g) in enumerate(np.asarray(pairs, dtype=np.int64).reshape(-1, 2)):
        res = run_pair_result(
            model,
            int(p),
            int(g),
            n_trials,
            sigma,
            seed,
            params,
            method=method,
            adaptive=adaptive,
            min_trials=min_trials,
        )
        out[r] = (res.pose_idx, res.grasp_idx, res.successes, res.trials, res.skipped)
    return out
