"""What a grasp trial is run on: the trial model, its parameters, one attempt's outcome and seed.

Plain data, cheap to pickle (a Dask worker or a pool process receives a :class:`TrialModel`
once): the object's mesh and stable poses, the pose set and the grasps (:class:`TrialModel`),
the timings and thresholds of one attempt (:class:`TrialParams`), the outcome of one attempt
(:class:`TrialOutcome`) and the noise of attempt ``k`` of pair ``(p, g)``
(:func:`trial_seed`, :func:`noisy_pose`). The physics of an attempt is
:mod:`voa_sim_bridge.grasp_trials`; chunks of pairs :mod:`voa_sim_bridge.trial_chunks`; whole
score matrices :mod:`voa_sim_bridge.trial_runs`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from voa_sim_bridge.grippers import TwoFG7Params

__all__ = [
    "TrialParams",
    "TrialModel",
    "TrialOutcome",
    "TrialMethod",
    "TRIAL_METHODS",
    "trial_seed",
    "noisy_pose",
]

#: Methods of :func:`voa_sim_bridge.grasp_trials.run_trial`: "fast" (default: cached gripper
#: opening, early stop, geometric skip) and "reference" (the code path before issue #16, kept
#: for comparisons).
TrialMethod = Literal["fast", "reference"]
TRIAL_METHODS: tuple[str, ...] = ("fast", "reference")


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


def noisy_pose(pose: ArrayLike, sigma: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """``[c, yaw, x, y]`` with N(0, sigma^2) added to yaw (rad), x and y (m)."""
    p = np.array(pose, dtype=np.float64)
    if sigma > 0:
        e = rng.normal(0.0, sigma, size=3)
        p[1] += e[0]
        p[2] += e[1]
        p[3] += e[2]
    return p
