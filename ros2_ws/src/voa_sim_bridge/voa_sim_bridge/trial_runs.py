"""Whole grasp-score matrices by MuJoCo grasp trials: every (pose, grasp) pair of a trial model.

:func:`run_grasp_trials_result` cuts the pairs into chunks (:mod:`voa_sim_bridge.trial_chunks`:
pool, Dask, resume), each chunk running :func:`voa_sim_bridge.grasp_trials.run_chunk`, and
returns the counts and Wilson intervals per cell; :func:`trial_setup` builds the trial model
and parameters from ``voa_core`` object-model data, :func:`execution_setup` those of the
actor's own execution (its approach and lift, the spec's pre-grasp opening, the simulator's
contact geometry: what ``voa trial`` attempts); :func:`run_scaled_grasp_trials_result` runs
that execution on objects scaled by stratified draws of the twin's scale error (one attempt a
draw), so a score says how a grasp fares on the real object of an unknown lab day; the
``mujoco`` grasp-score provider of ``voa_core`` registers itself here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from voa_core.metrics import wilson_interval
from voa_sim_bridge.grippers import TwoFG7Params
from voa_sim_bridge.scene_object import convex_decomposition
from voa_sim_bridge.trial_chunks import run_chunks
from voa_sim_bridge.trial_model import TRIAL_METHODS, TrialMethod, TrialModel, TrialParams

__all__ = [
    "MuJoCoProvider",
    "GraspTrialResult",
    "run_grasp_trials",
    "run_grasp_trials_result",
    "run_scaled_grasp_trials_result",
    "scale_draws",
    "scaled_execution_setup",
    "trial_setup",
    "execution_setup",
    "protocol_setup",
    "TRIAL_PROTOCOLS",
    "TrialParams",
]


@dataclass
class GraspTrialResult:
    """The outcome of :func:`run_grasp_trials_result`; (P, G) arrays, NaN / 0 where not run.

    Attributes
    ----------
    gamma : (P, G) float
        Success fractions.
    successes, trials, skipped : (P, G) int
        Counts per cell (``skipped``: attempts decided without physics).
    interval : (P, G, 2) float
        95 % Wilson interval of each cell's success rate.
    resumed_chunks, total_chunks : int
        Chunks read back from the chunk folder / all chunks of the run.
    """

    gamma: NDArray[np.float64]
    successes: NDArray[np.int64]
    trials: NDArray[np.int64]
    skipped: NDArray[np.int64]
    interval: NDArray[np.float64]
    resumed_chunks: int = 0
    total_chunks: int = 0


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
    method: TrialMethod = "fast",
    adaptive: float | None = None,
    chunk_pairs: int = 16,
    chunk_dir: str | None = None,
) -> NDArray[np.float64]:
    """The grasp-score matrix ``Gamma`` (P, G): success fraction of ``trials`` noisy attempts.

    Parameters
    ----------
    model : TrialModel
    trials : int
        Attempts per (pose, grasp) pair (the paper: 100; the most with ``adaptive``).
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
        Show a tqdm progress bar (pairs, with ETA).
    on_result : callable, optional
        Called with ``(pose_idx, grasp_idx, successes)`` as results arrive.
    method : {"fast", "reference"}
        See :func:`run_trial`.
    adaptive : float, optional
        Wilson-interval width at which a pair stops early (see :func:`run_pair_result`).
    chunk_pairs : int
        Pairs per task.
    chunk_dir : path, optional
        Keep every finished chunk there and resume from them (see
        :mod:`voa_sim_bridge.trial_chunks`).

    Returns
    -------
    (P, G) float64
        Success fractions in [0, 1] (NaN for pairs not run).
    """
    return run_grasp_trials_result(
        model,
        trials,
        noise,
        workers,
        scheduler,
        seed=seed,
        params=params,
        pairs=pairs,
        progress=progress,
        on_result=on_result,
        method=method,
        adaptive=adaptive,
        chunk_pairs=chunk_pairs,
        chunk_dir=chunk_dir,
    ).gamma


def run_grasp_trials_result(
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
    method: TrialMethod = "fast",
    adaptive: float | None = None,
    chunk_pairs: int = 16,
    chunk_dir: str | None = None,
) -> GraspTrialResult:
    """:func:`run_grasp_trials` with the counts and Wilson intervals of every cell."""
    if trials < 1:
        raise ValueError("trials must be >= 1")
    if not (noise >= 0 and math.isfinite(noise)):
        raise ValueError("noise must be a finite value >= 0")
    if workers < 1:
        raise ValueError("workers must be >= 1")
    if method not in TRIAL_METHODS:
        raise ValueError(f"method must be one of {TRIAL_METHODS}, got {method!r}")
    if adaptive is not None and not 0 < adaptive <= 1:
        raise ValueError("adaptive (Wilson interval width) must be in (0, 1]")
    if chunk_pairs < 1:
        raise ValueError("chunk_pairs must be >= 1")
    prm = params or TrialParams()
    todo = (
        [(p, g) for p in range(model.n_poses) for g in range(model.n_grasps)]
        if pairs is None
        else [(int(p), int(g)) for p, g in pairs]
    )
    for p, g in todo:
        if not (0 <= p < model.n_poses and 0 <= g < model.n_grasps):
            raise ValueError(f"pair ({p}, {g}) out of range")
    shape = (model.n_poses, model.n_grasps)
    succ = np.zeros(shape, dtype=np.int64)
    n = np.zeros(shape, dtype=np.int64)
    skipped = np.zeros(shape, dtype=np.int64)

    def record(rows: NDArray[np.int64]) -> None:
        for p, g, s, k, sk in rows:
            succ[p, g], n[p, g], skipped[p, g] = s, k, sk
            if on_result is not None:
                on_result(int(p), int(g), int(s))

    resumed, total = run_chunks(
        model,
        np.asarray(todo, dtype=np.int64).reshape(-1, 2),
        trials,
        noise,
        seed,
        prm,
        method,
        adaptive,
        record,
        workers=workers,
        scheduler=scheduler,
        chunk_pairs=chunk_pairs,
        chunk_dir=chunk_dir,
        progress=progress,
    )
    return _counted(succ, n, skipped, resumed, total)


def _counted(
    succ: NDArray[np.int64],
    n: NDArray[np.int64],
    skipped: NDArray[np.int64],
    resumed: int,
    total: int,
) -> GraspTrialResult:
    """The result of these counts: success fractions and Wilson intervals (NaN where n = 0)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        gamma = np.where(n > 0, succ / np.maximum(n, 1), np.nan)
    lo, hi = wilson_interval(succ, n)
    interval = np.stack([np.where(n > 0, lo, np.nan), np.where(n > 0, hi, np.nan)], axis=-1)
    return GraspTrialResult(gamma, succ, n, skipped, interval, resumed, total)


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


#: Trial protocols of :func:`protocol_setup`: ``paper`` (:class:`TrialParams` defaults, the
#: paper's simulation: 8 cm approach, 12 cm lift, 5 mm pre-opening per side, hull contacts) and
#: ``actor`` (:func:`execution_setup`: what the actor executes and ``voa trial`` attempts).
TRIAL_PROTOCOLS: tuple[str, ...] = ("paper", "actor")


def execution_setup(
    model: Any,
    *,
    mass: float = 0.15,
    collision: str = "auto",
    mesh: trimesh.Trimesh | None = None,
    parts: tuple[tuple[NDArray[np.float64], NDArray[np.int64]], ...] | None = None,
) -> tuple[TrialModel, TrialParams]:
    """Trial model and parameters of the actor's own execution of an artifact's grasps.

    The attempt ``voa trial`` makes (and the actor node plans): the artifact's simulated
    gripper (``artifact_world.sim_gripper``), the spec's pre-grasp opening
    (``grasps.pre_grasp_margin``, 7.5 mm by default), the actor's approach stand-off and lift
    (``voa_core.grasps.ArmReach``: 0.10 m and 0.15 m, the actor's ``GraspGeometry`` defaults),
    and the simulator's contact geometry (``collision``: ``auto`` = CoACD parts for a non-convex
    mesh, cached in the artifact folder, as ``sim_world`` collides it).

    Parameters
    ----------
    model : voa_core.artifact.ObjectModel
    mass : float
        Object mass [kg].
    collision : {"auto", "hull", "coacd"}
    mesh, parts : optional
        The object actually grasped and its contact parts (default: the artifact's mesh and
        its ``collision`` parts); the closed loop passes the twin's scaled object.
    """
    from voa_core.grasps import ArmReach
    from voa_sim_bridge.artifact_world import collision_parts, sim_gripper

    kind, _, _ = sim_gripper(model)
    if mesh is None:
        _, parts = collision_parts(model, collision)
        mesh = model.mesh
    margin = float(model.spec.get("grasps", {}).get("pre_grasp_margin", 0.0075))
    reach = ArmReach()
    trial_model, params = trial_setup(
        mesh,
        model.stable.transforms,
        model.pose_set.as_array(),
        model.grasps.poses,
        model.grasps.widths,
        model.gripper,
        gripper_choice=kind,
        pre_grasp_margin=margin,
        mass=mass,
        params=TrialParams(
            approach_distance=reach.approach_distance, lift_height=reach.lift_height
        ),
        collision="hull",
    )
    if parts is not None:
        trial_model = replace(trial_model, parts=parts)
    return trial_model, params


def protocol_setup(
    model: Any,
    protocol: str,
    *,
    gripper: str = "auto",
    mass: float = 0.15,
    collision: str = "hull",
) -> tuple[TrialModel, TrialParams]:
    """:func:`trial_setup` (``paper``) or :func:`execution_setup` (``actor``) of an artifact.

    ``gripper`` applies to ``paper`` only (``actor`` simulates the artifact's gripper);
    ``collision`` is ``hull`` / ``coacd`` for ``paper`` and also ``auto`` for ``actor``.
    """
    if protocol not in TRIAL_PROTOCOLS:
        raise ValueError(f"protocol must be one of {TRIAL_PROTOCOLS}, got {protocol!r}")
    if protocol == "actor":
        return execution_setup(model, mass=mass, collision=collision)
    if collision not in ("hull", "coacd"):
        raise ValueError(f"collision must be hull or coacd for the paper protocol: {collision!r}")
    return trial_setup(
        model.mesh,
        model.stable.transforms,
        model.pose_set.as_array(),
        model.grasps.poses,
        model.grasps.widths,
        model.gripper,
        gripper_choice=gripper,
        mass=mass,
        collision=collision,  # type: ignore[arg-type]
    )


def scale_draws(spread: float, n: int) -> NDArray[np.float64]:
    """``n`` stratified draws of the real object's scale ``1 + N(0, spread^2)``.

    The normal's quantiles at ``(t + 0.5) / n``, ``t = 0 .. n-1`` (ascending; an odd ``n`` holds
    the mesh's own scale 1): a few attempts per pair then cover the scale distribution evenly
    instead of by chance. ``spread`` is relative (the twin profile's
    ``placement.mesh_scale``; ``lab``: 0.01).
    """
    from scipy.stats import norm

    if not (math.isfinite(spread) and spread >= 0):
        raise ValueError(f"scale spread must be a finite number >= 0, got {spread!r}")
    if n < 1:
        raise ValueError("need at least one scale draw")
    out = 1.0 + float(spread) * norm.ppf((np.arange(n) + 0.5) / n)
    if np.any(out <= 0):
        raise ValueError(f"scale spread {spread} gives a non-positive scale")
    return np.asarray(out, dtype=np.float64)


def scaled_execution_setup(
    model: Any, scale: float, *, mass: float = 0.15, collision: str = "auto"
) -> tuple[TrialModel, TrialParams]:
    """:func:`execution_setup` on the real object ``scale`` times the artifact's mesh (and its
    contact parts), as the closed loop builds it for a session whose ``mesh_scale`` is
    ``scale`` (``voa_trials.closed_loop``): the same attempt, bit for bit."""
    from voa_sim_bridge.artifact_world import collision_parts
    from voa_sim_bridge.twin_imperfections import scaled_object

    _, parts = collision_parts(model, collision)
    mesh, parts = scaled_object(model.mesh, parts, float(scale))
    return execution_setup(model, mass=mass, collision=collision, mesh=mesh, parts=parts)


def run_scaled_grasp_trials_result(
    model: Any,
    scales: ArrayLike,
    noise: float,
    workers: int = 1,
    scheduler: Any = None,
    *,
    seed: int = 0,
    mass: float = 0.15,
    collision: str = "auto",
    **kwargs: Any,
) -> tuple[GraspTrialResult, TrialParams]:
    """The actor's execution of every pair once on each scaled object, counts summed.

    Parameters
    ----------
    model : voa_core.artifact.ObjectModel
    scales : (T,) float
        Object scales (:func:`scale_draws`); attempt ``t`` of every pair runs on the object
        ``scales[t]`` times its mesh, with pose noise from root seed ``seed + t``.
    noise : float
        Pose noise std of every attempt (x, y [m]; yaw [rad]).
    kwargs
        ``params``-free keywords of :func:`run_grasp_trials_result` (``pairs``, ``progress``,
        ``method``, ``chunk_pairs``, ``chunk_dir``; ``adaptive`` is refused: it needs ten
        attempts of one object).

    Returns
    -------
    (GraspTrialResult, TrialParams)
        Summed counts with their Wilson intervals (chunk counts summed too), and the
        execution's parameters (the same for every scale).
    """
    sc = np.asarray(scales, dtype=np.float64).reshape(-1)
    if sc.size == 0 or not np.all(np.isfinite(sc)) or np.any(sc <= 0):
        raise ValueError("scales must be positive finite numbers, at least one")
    if kwargs.get("adaptive") is not None:
        raise ValueError("adaptive trials cannot be combined with scale draws")
    kwargs.pop("adaptive", None)
    results: list[GraspTrialResult] = []
    prm: TrialParams | None = None
    for t, s in enumerate(sc):
        tm, prm = scaled_execution_setup(model, float(s), mass=mass, collision=collision)
        results.append(
            run_grasp_trials_result(
                tm, 1, noise, workers, scheduler, seed=int(seed) + t, params=prm, **kwargs
            )
        )
    assert prm is not None
    result = _counted(
        np.sum([r.successes for r in results], axis=0),
        np.sum([r.trials for r in results], axis=0),
        np.sum([r.skipped for r in results], axis=0),
        sum(r.resumed_chunks for r in results),
        sum(r.total_chunks for r in results),
    )
    return result, prm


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
