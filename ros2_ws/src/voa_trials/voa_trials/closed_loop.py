"""Closed-loop trials: simulated episodes per assistance policy, on the same drops (``voa trial``).

One episode, for every policy, on the same simulated drop:

1. **Drop** (the simulator node's code): the MuJoCo world is reset and the object released
   ``drop_height`` above a pose drawn from the artifact's drop prior with
   ``numpy.random.default_rng(episode_seed)``
   (:func:`voa_sim_bridge.artifact_world.drop_from_prior`, the node's own drop, on this
   module's world; ``drop_mode="random"``: :func:`voa_sim_bridge.drop.drop_object`, as the
   node with ``drop_mode: random``). It settles and is classified into the true pose
   ``(c, yaw, x, y)`` and its nearest pose ``t`` of the pose set
   (:func:`voa_sim_bridge.artifact_world.nearest_pose_index`).
2. **Decision** (the helper's code): :meth:`voa_helper.planner.VoaPlanner.decide` on the actor's
   prior (the artifact's pose-set weights), or the policy's own rule (below).
3. **Observation** (the simulator's sensors, as ``voa collect``): the object at its resting pose,
   the sensor at ``sensor_poses[x]``; lidar by :class:`voa_sim_bridge.sim_sensors.SimLidar`
   (``mj_multiRay``), depth by :class:`~voa_sim_bridge.sim_sensors.SimDepthCamera` (offscreen
   rendering, object only), then the actor's downsampling to the similarity resolution
   (:func:`voa_core.depth_image.downsample_depth`). Gaussian reading noise ``noise_std`` [m].
4. **Update and grasp choice** (the actor's code): :class:`voa_actor.belief_tracker.ActorBelief`
   (``reset``, ``update`` with its validation, ``choose_grasp`` = :func:`voa_core.voa.best_grasp`).
5. **Execution**: :func:`voa_actor.grasp_planning.plan_grasp` (the actor's IK reachability check:
   a grasp it cannot plan fails, as ``plan_failed`` in the node), then one MuJoCo grasp attempt
   at the true pose with the grasp-trial protocol (:func:`voa_sim_bridge.grasp_trials.run_trial`:
   free-floating gripper of the artifact's gripper model, the actor's 0.10 m approach and 0.15 m
   lift, success = lifted >= 0.10 m and held between both pads).

Policies (:data:`POLICIES`)
---------------------------
``no_help``
    The actor grasps on its prior (no observation).
``voa``
    The helper's choice: ``x* = argmax_x VOA_x`` when ``VOA_x* > sensing_cost``, else no
    observation (:func:`voa_core.voa.choose_assistance`, the node's rule).
``random``
    A configuration drawn uniformly from the ``X`` configurations (always one observation).
``sequential``
    The helper senses again while it pays (one-step lookahead, at most ``budget``
    observations): after every observation the VOA of every configuration is computed again on
    the actor's posterior (:meth:`VoaPlanner.decide`, shared belief) and the next configuration
    taken by :func:`voa_core.sequential.next_observation` (``argmax VOA_x - sensing_cost`` while
    positive). Its first step is the ``voa`` policy's choice. A repeated configuration gives a
    new reading (new noise).
``helper_model``
    The helper decides with its own model: the general VOA (helper's belief = the prior, its
    stochastic sensor model = Gaussian reading noise of ``helper_noise_std``, by default the
    simulator's ``noise_std``; the actor's literal update) estimated by
    :class:`voa_core.helper_voa.OwnModelVoa` with ``helper_samples`` Monte Carlo samples per
    configuration, seeded per episode; then ``choose_assistance`` as the ``voa`` policy. Depth
    noise in the model is ``helper_noise_std / downsample`` (the noise of the block mean the
    actor compares). With the shared belief and a noise-free model (``noise_std`` 0, the default
    under a non-ideal twin profile, and no ``helper_noise_std``) its VOA *is* the ``voa``
    policy's and so is its choice; a ``helper_noise_std`` (e.g. the size of the twin's reading
    errors) is a helper whose model differs from the shared one.
``oracle``
    The best option in hindsight, over the same options as ``voa`` (no observation, or one of
    the ``X`` configurations). Each option's grasp is the actor's choice after that option's
    observation (the very observations the other policies get). The options are ranked by the
    grasp-score matrix at the true pose, ``Gamma[t, g]`` (descending; ties: no observation first,
    then the lowest ``x``), and their distinct grasps executed in that order until one
    succeeds; the oracle takes the first success, or the top-ranked option when none succeeds.
    Its physical success is therefore that of the best option in hindsight: per episode, at
    least that of ``no_help``, ``voa``, ``random`` and ``helper_model`` (the one-observation
    policies; ``sequential`` may observe more than once and can beat it).
``voa_continuous``
    The helper searches the sensor poses it can reach for the best VOA instead of taking the
    best of the fixed set (issue #23): :func:`voa_core.view_search.search_lidar_view` /
    :func:`~voa_core.view_search.search_depth_view` on the prior, within the limits of
    :func:`voa_core.view_search.view_limits_from_model` (the helper's defaults), starting from
    the fixed configurations (their VOA from the artifact's stack, so the searched VOA is never
    below the best fixed VOA), with one seed per run (a node's fixed parameter: the same belief
    gives the same view; the decision time is the search's, cached or not); then the ``voa``
    policy's rule on the searched VOA. The chosen
    pose is checked as a mover checks it (``LidarArea.check_pose`` /
    ``ArmViewLimits.check_joints`` with the camera pose): a refusal is counted and the best
    fixed configuration taken instead. When the search keeps a fixed configuration, the
    observation is that configuration's (the ``voa`` policy's reading); a searched pose is read
    by the simulator's sensor at that pose (under a non-ideal twin profile with a calibration
    offset drawn from the same distribution as a configuration's, seeded per episode and step,
    plus the placement and reading errors), and the actor updates with
    :class:`~voa_actor.belief_tracker.ActorBelief` on the observations predicted at that pose
    (:func:`voa_core.view_search.predicted_observations`).
``sequential_continuous``
    ``sequential`` with the search: after every observation the helper searches again on the
    actor's posterior and senses from the searched pose while ``next_observation`` says it pays
    (at most ``budget`` observations). Its first step is ``voa_continuous``'s.
``full_information``
    The ceiling any sensing can reach: the grasp of maximal score at the true pose's nearest
    set pose, ``argmax_g Gamma[t, g]`` (lowest index on ties, :func:`voa_core.voa.best_grasp` on
    the belief that puts all weight on ``t``), attempted once in MuJoCo. It differs from the
    oracle, which can only pick among the grasps the actor would choose after one reading.

Every policy reports the configurations it observed from, its grasp, the physical success, the
model score ``Gamma[t, g]`` at the true pose, the actor's expected score, the helper's
predicted VOA of what it did (``VOA_x`` under the prior; 0 without an observation) and the
decision time (wall clock, s; NaN for the oracle, which is no decision a helper could make).

Seeds and determinism
---------------------
Everything random in episode ``i`` comes from ``numpy.random.SeedSequence(seed, spawn_key=(i,
stream, ...))`` and depends on neither the policy nor the worker: the drop
(:func:`episode_seed`, also a valid ``Episode.seed`` for the node graph), the reading noise of
the ``j``-th observation from configuration ``x`` (``(i, STREAM_NOISE, x, j)``: every policy that
observes from ``x`` gets the same reading), the random policy's draw and the helper-model
policy's Monte Carlo seed. Each episode resets the
MuJoCo state before the drop, and a grasp attempt starts from a reset simulation, so a grasp's
outcome at a true pose is a deterministic function of the episode; it is simulated once per
episode and shared by the policies that choose that grasp. Results are identical whatever the
number of workers or the scheduler (timings aside).

Why this equals the node graph
------------------------------
The ROS nodes are thin adapters (message <-> arrays) around the same functions: the drop is the
simulator node's method, the helper's decision :class:`~voa_helper.planner.VoaPlanner`, the
actor's belief :class:`~voa_actor.belief_tracker.ActorBelief` and its grasp plan
:func:`~voa_actor.grasp_planning.plan_grasp`, the sensors the simulator node's classes with the
artifact's beam count and range limits. What is left out is transport (DDS messages whose
float32 ranges and 32FC1 depths carry the same values), the sensor arm's motion (the simulated
mover teleports the sensor, as here), and the UR5e arm: the node graph executes the grasp through
the URScript driver on the simulated arm; here the gripper floats to the grasp as in the
grasp-trial protocol that defines the grasp scores (the arm's reachability is checked by the
actor's IK, as in the node). The arm is not in the drop world: it waits at home, away from the
drop, and the sensors do not see it (``hit_robot=False``, ``show_robot=False`` in the node).

Parallelism: episodes are independent tasks, run in this process (``workers=1``), in local
processes (``workers > 1``, spawn start method) or on a Dask cluster (``scheduler``: an
address or a ``distributed.Client``; the workers must read the artifact at the same path, its
hash is checked there). Each worker builds its MuJoCo worlds once.
"""

from __future__ import annotations

import math
import multiprocessing
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from voa_actor.belief_tracker import ActorBelief, ObservationRejected
from voa_actor.grasp_planning import GraspGeometry, plan_grasp
from voa_core.artifact import ObjectModel, load_artifact
from voa_core.depth_image import downsample_depth
from voa_core.evaluation import artifact_hash
from voa_core.helper_voa import OwnModelVoa
from voa_core.metrics import WILSON_Z_95
from voa_core.metrics import wilson_interval as wilson_bounds
from voa_core.sensor_noise import StochasticSensorModel
from voa_core.sequential import next_observation
from voa_core.transforms import yaw_matrix
from voa_core.update_function import AUTO, PAPER_UPDATE_FUNCTION, resolve_update_function
from voa_core.ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD, UR5E_HOME_Q
from voa_core.ur5e_kinematics import matrix_to_pose_vector
from voa_core.view_limits import ViewLimitError
from voa_core.voa import best_grasp, choose_assistance
from voa_helper.planner import VoaPlanner
from voa_sim_bridge import DEFAULT_DROP_HEIGHT_M, DEFAULT_OBJECT_MASS_KG

__all__ = [
    "DEFAULT_UPDATE_FUNCTION",
    "ALL_POLICIES",
    "POLICIES",
    "SEARCH_POLICIES",
    "STREAM_DROP",
    "STREAM_HELPER",
    "STREAM_NOISE",
    "STREAM_RANDOM",
    "WILSON_Z",
    "EpisodeResult",
    "EpisodeRunner",
    "PairedDifference",
    "PolicyOutcome",
    "PolicySummary",
    "TrialSettings",
    "episode_seed",
    "paired_difference",
    "run_episodes",
    "search_summary",
    "summarise",
    "wilson_interval",
]

#: The policies this module runs, in report order.
POLICIES: tuple[str, ...] = (
    "no_help",
    "voa",
    "random",
    "oracle",
    "sequential",
    "helper_model",
    "full_information",
)
#: The policies that search the reachable sensor poses (issue #23); not run unless asked for
#: (each decision is a view search: ~0.1-0.5 s lidar, ~1-2 s depth).
SEARCH_POLICIES: tuple[str, ...] = ("voa_continuous", "sequential_continuous")
#: Every policy :class:`TrialSettings` accepts, in report order.
ALL_POLICIES: tuple[str, ...] = POLICIES[:2] + SEARCH_POLICIES + POLICIES[2:]
#: Evaluation budget of one view search per sensor (``search_evaluations = 0``); the depth
#: search ranks on the coarse surrogate (``search_coarse``) and re-scores the best two exactly.
DEFAULT_SEARCH_EVALUATIONS = {"lidar": 32, "depth": 16}

#: The paper's update function per sensor, what ``update_function: auto`` (the launch files'
#: object YAML, voa_bringup config/objects/<object>_<sensor>.yaml) gives the actor and the
#: helper when the artifact holds no calibrated likelihood
#: (:func:`voa_core.update_function.resolve_update_function`).
DEFAULT_UPDATE_FUNCTION = PAPER_UPDATE_FUNCTION

#: Spawn-key streams of an episode's randomness (see the module docstring).
STREAM_DROP = 0
STREAM_NOISE = 1
STREAM_RANDOM = 2
STREAM_HELPER = 3
STREAM_TWIN_PLACEMENT = 4
STREAM_TWIN_READING = 5
#: Streams of a searched view (issue #23): the search's seed (one per run, as a node's
#: parameter), and the reading noise, twin calibration offset, placement and reading errors of
#: the observation from a searched pose, keyed by the decision step.
STREAM_SEARCH = 6
STREAM_SEARCH_NOISE = 7
STREAM_SEARCH_OFFSET = 8
STREAM_SEARCH_PLACEMENT = 9
STREAM_SEARCH_READING = 10

#: Two-sided 95 % standard-normal quantile of the Wilson interval.
WILSON_Z = WILSON_Z_95


@dataclass(frozen=True)
class TrialSettings:
    """Everything an episode depends on (hashable: it keys the per-worker runner cache).

    Attributes
    ----------
    artifact : str
        Object-model artifact directory.
    update_function : str
        The actor's (and the helper's) similarity; "" = ``auto``, as the launch files: the
        artifact's calibrated likelihood if it holds one, else :data:`DEFAULT_UPDATE_FUNCTION`.
    noise_std : float
        Gaussian reading noise [m] (lidar ranges, depth pixels).
    seed : int
        Root seed.
    policies : tuple of str
        Subset of :data:`ALL_POLICIES` (``oracle`` also needs nothing else).
    sensing_cost : float
        The VOA policy senses only when the best VOA exceeds it (success probability).
    drop_mode : {"prior", "random"}
        As the simulator node's ``drop_mode``.
    drop_height : float
        Release height above the table [m].
    object_mass : float
        [kg], in the drop and the grasp attempt.
    collision : {"auto", "hull", "coacd"}
        Object contact geometry (the simulator node's ``collision``; auto: CoACD parts for a
        non-convex mesh, cached in the artifact folder).
    budget : int
        Most observations of the ``sequential`` policy, >= 1.
    helper_samples : int
        Monte Carlo samples per configuration of the ``helper_model`` policy, >= 1.
    artifact_sha : str
        :func:`voa_core.evaluation.artifact_hash` of the artifact; checked by every worker when
        given ("" = not checked).
    twin_profile : str
        The twin's imperfections (:data:`voa_sim_bridge.twin_imperfections.PROFILES`): the
        object scaled against its mesh and the configurations' calibration offsets (drawn from
        ``seed``), the sensor's placement error and reading errors per reading (drawn from
        ``(seed, i, x, j)``). ``ideal`` = the exact twin (``voa trial`` defaults to ``lab``).
    helper_noise_std : float or None
        The ``helper_model`` policy's own sensor model: Gaussian reading noise std [m]
        (``P_h``); None = ``noise_std``.
    search_evaluations : int
        Evaluation budget of one view search of the continuous policies (0: the sensor's
        :data:`DEFAULT_SEARCH_EVALUATIONS`).
    search_coarse : int
        Depth only: the search ranks on one ray per ``(downsample * search_coarse)^2`` pixels
        and re-scores its best two exactly (0: exact throughout).
    """

    artifact: str
    update_function: str = ""
    noise_std: float = 0.0
    seed: int = 0
    policies: tuple[str, ...] = POLICIES
    sensing_cost: float = 0.0
    drop_mode: str = "prior"
    drop_height: float = DEFAULT_DROP_HEIGHT_M
    object_mass: float = DEFAULT_OBJECT_MASS_KG
    collision: str = "auto"
    budget: int = 3
    helper_samples: int = 32
    artifact_sha: str = ""
    twin_profile: str = "ideal"
    helper_noise_std: float | None = None
    search_evaluations: int = 0
    search_coarse: int = 2

    def __post_init__(self) -> None:
        bad = [p for p in self.policies if p not in ALL_POLICIES]
        if bad or not self.policies:
            raise ValueError(f"policies must be a non-empty subset of {ALL_POLICIES}, got {bad}")
        if self.search_evaluations < 0 or self.search_coarse < 0:
            raise ValueError("search_evaluations and search_coarse must be >= 0")
        if len(set(self.policies)) != len(self.policies):
            raise ValueError("policies must not repeat")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0):
            raise ValueError("noise_std must be a finite value >= 0")
        if self.drop_mode not in ("prior", "random"):
            raise ValueError(f"drop_mode must be prior or random, got {self.drop_mode!r}")
        if not self.drop_height > 0 or not self.object_mass > 0:
            raise ValueError("drop_height and object_mass must be positive")
        if not math.isfinite(self.sensing_cost):
            raise ValueError("sensing_cost must be finite")
        if self.helper_noise_std is not None and not (
            math.isfinite(self.helper_noise_std) and self.helper_noise_std >= 0
        ):
            raise ValueError("helper_noise_std must be None or a finite value >= 0")
        if self.budget < 1 or self.helper_samples < 1:
            raise ValueError("budget and helper_samples must be >= 1")
        if self.collision not in ("auto", "hull", "coacd"):
            raise ValueError(f"collision must be auto, hull or coacd, got {self.collision!r}")
        from voa_sim_bridge.twin_imperfections import get_profile

        get_profile(self.twin_profile)  # an unknown name fails here, not in a worker


@dataclass(frozen=True)
class PolicyOutcome:
    """What one policy did in one episode.

    Attributes
    ----------
    policy : str
    configs : tuple of int
        Configurations observed from, in order (empty: no observation).
    grasp : int
        The actor's grasp (index into the artifact's grasps).
    success : bool
        Physical outcome of the MuJoCo attempt at the true pose.
    reason : str
        Why the attempt failed ("" on success).
    model_score : float
        ``Gamma[t, grasp]`` at the true pose's nearest pose ``t`` (NaN without one).
    expected_score : float
        The actor's expected score of its grasp under its final belief.
    predicted_voa : float
        The helper's predicted VOA of what the policy did (``VOA_x`` under the prior, 0
        without an observation; ``sequential``: the sum of its steps' VOA, each on the belief
        of that step; ``helper_model``: its own estimate).
    decision_time_s : float
        Wall-clock time of the decision [s] (NaN: the oracle).
    rejected : int
        Observations the actor rejected (its validation; the belief stayed unchanged).
    degenerate : int
        Accepted observations no pose explained (degenerate update: prior kept).
    true_pose_weight : float
        The actor's final belief at the true pose's nearest set pose ``t`` (the prior's weight
        without an observation; NaN without a nearest pose, and for ``full_information``,
        which is no belief).
    views : tuple of tuple of float
        The continuous policies: the view parameters of every observation, in order (laser
        ``(x, y)`` in world m, or the camera arm's six joints in rad); its ``configs`` entry is
        the fixed configuration when the search kept one, else -1. Empty for the others.
    search_voa, search_fixed_voa : tuple of float
        The continuous policies, per view search (the final declining one included): the
        searched view's VOA and the best fixed configuration's VOA on the same belief.
    refusals : int
        Searched poses the limit checks of a mover refused (the best fixed configuration was
        taken instead).
    """

    policy: str
    configs: tuple[int, ...]
    grasp: int
    success: bool
    reason: str
    model_score: float
    expected_score: float
    predicted_voa: float
    decision_time_s: float
    rejected: int = 0
    degenerate: int = 0
    true_pose_weight: float = math.nan
    views: tuple[tuple[float, ...], ...] = ()
    search_voa: tuple[float, ...] = ()
    search_fixed_voa: tuple[float, ...] = ()
    refusals: int = 0

    @property
    def n_observations(self) -> int:
        return len(self.configs)


@dataclass(frozen=True)
class EpisodeResult:
    """One episode: the drop and every policy's outcome.

    Attributes
    ----------
    episode : int
        Index ``i``.
    episode_seed : int
        :func:`episode_seed` ``(seed, i)``: the drop's seed (``Episode.seed`` of the node graph).
    true_pose : tuple of 4 float
        ``(category, yaw [rad], x [m], y [m])`` where the object came to rest.
    nearest_pose : int
        Nearest pose of the pose set (-1: the category is not in the pose set).
    settled : bool
        The drop came to rest within the simulator's time limit.
    no_help_grasp : int
        ``g0 = g_max(prior)``.
    no_help_score : float
        ``Gamma[t, g0]`` (NaN without a nearest pose).
    no_help_success : bool
        Physical outcome of ``g0`` at the true pose (the baseline of every gain).
    outcomes : dict of str to PolicyOutcome
    attempts : tuple of (int, bool, float)
        Every grasp attempted in MuJoCo in this episode (once each, shared by the policies that
        chose it), ascending: ``(grasp, success, Gamma[t, grasp])``; for the calibration of the
        grasp-score model against the physics.
    wall_time_s : float
        Wall-clock time of the whole episode [s].
    """

    episode: int
    episode_seed: int
    true_pose: tuple[float, float, float, float]
    nearest_pose: int
    settled: bool
    no_help_grasp: int
    no_help_score: float
    no_help_success: bool
    outcomes: dict[str, PolicyOutcome]
    attempts: tuple[tuple[int, bool, float], ...]
    wall_time_s: float

    def comparable(self) -> dict[str, Any]:
        """Everything but the wall-clock timings (what must not depend on the workers)."""
        d = asdict(self)
        d.pop("wall_time_s")
        for o in d["outcomes"].values():
            o.pop("decision_time_s")
            # NaN != NaN: an undefined value compares as None (equal in both runs)
            for k, v in o.items():
                if isinstance(v, float) and math.isnan(v):
                    o[k] = None
        return d


def episode_seed(seed: int, episode: int) -> int:
    """The drop seed of episode ``episode`` (uint32, a valid ``voa_interfaces/Episode.seed``)."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(episode), STREAM_DROP))
    return int(ss.generate_state(1, np.uint32)[0])


def _stream(seed: int, episode: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(
        np.random.SeedSequence(int(seed), spawn_key=(int(episode), *(int(k) for k in key)))
    )


# ------------------------------------------------------------------------------- the episode
class EpisodeRunner:
    """The worlds, the actor and the helper of one artifact; runs episodes (one thread).

    Parameters
    ----------
    settings : TrialSettings
    """

    def __init__(self, settings: TrialSettings) -> None:
        from voa_sim_bridge.artifact_world import collision_parts, object_sensor, sim_gripper
        from voa_sim_bridge.scene import build_world
        from voa_sim_bridge.scene_object import ObjectSpec
        from voa_sim_bridge.trial_runs import TrialParams, trial_setup
        from voa_sim_bridge.twin_imperfections import SessionDraw, get_profile, scaled_object
        from voa_sim_bridge.world_config import WorldConfig

        self.settings = settings
        model = load_artifact(settings.artifact)
        if settings.artifact_sha and artifact_hash(model) != settings.artifact_sha:
            raise ValueError(
                f"the artifact at {settings.artifact} is not the one the trials were started "
                "with (hash differs)"
            )
        self.model: ObjectModel = model
        fn_name = resolve_update_function(model, settings.update_function or AUTO)
        self.update_function = fn_name
        self.gamma = np.asarray(model.grasp_scores, dtype=np.float64)
        self.prior = np.asarray(model.pose_set.weights, dtype=np.float64)
        self.actor = ActorBelief(
            self.prior,
            self.gamma,
            model.similarity_input(),
            model.similarity_function(fn_name),
        )
        self.planner = VoaPlanner(self.gamma, model.similarity[fn_name], settings.sensing_cost)
        self.no_help_grasp = int(best_grasp(self.prior, self.gamma)[0])
        self._own_model: OwnModelVoa | None = None
        self._view_limits: Any = None
        self._predicted_at: dict[bytes, NDArray[np.float32]] = {}
        self._searches: dict[bytes, tuple[Any, float]] = {}

        collision, parts = collision_parts(model, settings.collision)
        self.profile = get_profile(settings.twin_profile)
        self.session = SessionDraw.draw(
            self.profile, settings.seed, model.n_configs, planar=model.sensor_type == "lidar"
        )
        # the real object: its mesh scaled by the session's draw, in the drop, the readings and
        # the grasp attempts alike (the actor predicts with the artifact's mesh)
        real_mesh, real_parts = scaled_object(model.mesh, parts, self.session.mesh_scale)
        cam = model.intrinsics if model.sensor_type == "depth" else None
        self.world = build_world(
            WorldConfig(
                obj=ObjectSpec(
                    mesh=real_mesh,
                    mass=settings.object_mass,
                    collision=collision,  # type: ignore[arg-type]
                    parts=real_parts,
                ),
                arm=False,
                gripper=None,
                camera=cam,
                lidar=model.sensor_type == "lidar",
            )
        )
        self._lidar, self._camera = object_sensor(
            self.world, model, settings.noise_std, None, self.profile
        )

        kind, _, t_tool0_tcp = sim_gripper(model)
        margin = float(model.spec.get("grasps", {}).get("pre_grasp_margin", 0.0075))
        # the actor node's defaults: stand-off and lift of GraspGeometry
        self.geometry = GraspGeometry(
            base_in_world=yaw_matrix(*DEFAULT_ACTOR_BASE_IN_WORLD),
            tcp_offset=matrix_to_pose_vector(t_tool0_tcp),
            home_q=np.asarray(UR5E_HOME_Q, dtype=np.float64),
            open_margin_mm=2000.0 * margin,
        )
        self.trial_model, self.trial_params = trial_setup(
            mesh=real_mesh,
            stable_transforms=model.stable.transforms,
            poses=model.pose_set.as_array(),
            grasp_poses=model.grasps.poses,
            grasp_widths=model.grasps.widths,
            gripper=model.gripper,
            gripper_choice=kind,
            pre_grasp_margin=margin,
            mass=settings.object_mass,
            params=TrialParams(
                approach_distance=self.geometry.approach_distance,
                lift_height=self.geometry.lift_height,
            ),
            collision="hull",
        )
        if real_parts is not None:
            # the simulator's cached CoACD parts (trial_setup would decompose the mesh again)
            self.trial_model = replace(self.trial_model, parts=real_parts)

    @property
    def n_configs(self) -> int:
        return int(self.model.n_configs)

    @property
    def own_model(self) -> OwnModelVoa:
        """The helper's own-model VOA (built on first use: it precomputes per configuration)."""
        if self._own_model is None:
            m = self.model
            hn = self.settings.helper_noise_std
            sd = self.settings.noise_std if hn is None else hn
            noise = (
                StochasticSensorModel(range_noise_std=sd)
                if m.sensor_type == "lidar"
                else StochasticSensorModel(depth_noise_std=sd / max(1, int(m.downsample)))
            )
            self._own_model = OwnModelVoa(
                self.gamma,
                m.similarity_input(),
                self.actor.similarity,
                noise,
                deterministic_likelihood=m.similarity[self.update_function],
            )
        return self._own_model

    @property
    def view_limits(self) -> Any:
        """Where a searched view may be (:func:`voa_core.view_search.view_limits_from_model`:
        a LidarArea or the camera arm's ArmViewLimits), the limits every mover checks."""
        if self._view_limits is None:
            from voa_core.view_search import view_limits_from_model

            self._view_limits = view_limits_from_model(self.model)
        return self._view_limits

    def search(self, belief: NDArray[np.float64], seed: int) -> Any:
        """The helper's view search on ``belief`` (a ViewSearchResult), seeded."""
        from voa_core.view_search import search_depth_view, search_lidar_view

        s, m = self.settings, self.model
        evals = s.search_evaluations or DEFAULT_SEARCH_EVALUATIONS[m.sensor_type]
        if m.sensor_type == "lidar":
            return search_lidar_view(
                m, self.update_function, belief, self.view_limits, max_evaluations=evals, seed=seed
            )
        return search_depth_view(
            m,
            self.update_function,
            belief,
            self.view_limits,
            coarse=s.search_coarse,
            max_evaluations=evals,
            seed=seed,
        )

    def cached_search(self, belief: NDArray[np.float64]) -> tuple[Any, float]:
        """:meth:`search` on ``belief`` with the run's one search seed (as a helper node with a
        fixed ``sensor_search`` seed: the same belief gives the same view), and the wall time
        it took when computed; cached per belief (every episode starts from the prior)."""
        key = bytes(np.asarray(belief, dtype=np.float64).tobytes())
        hit = self._searches.get(key)
        if hit is None:
            ss = np.random.SeedSequence(self.settings.seed, spawn_key=(STREAM_SEARCH,))
            t0 = time.perf_counter()
            res = self.search(belief, int(ss.generate_state(1, np.uint32)[0]))
            hit = (res, time.perf_counter() - t0)
            if len(self._searches) >= 256:
                self._searches.clear()
            self._searches[key] = hit
        return hit

    def check_view(self, result: Any) -> None:
        """Refuse a searched view as a mover does (raises ViewLimitError): the laser pose
        against the area, or the joints and the camera pose they must give against the arm's
        limits."""
        if self.model.sensor_type == "lidar":
            self.view_limits.check_pose(result.sensor_pose)
        else:
            self.view_limits.check_joints(result.params, result.sensor_pose)

    def predicted_at(self, pose: NDArray[np.float64]) -> NDArray[np.float32]:
        """``O_hat(p, x)`` of every set pose at a searched sensor pose (cached)."""
        from voa_core.view_search import predicted_observations

        key = bytes(np.round(np.asarray(pose, dtype=np.float64), 12).tobytes())
        if key not in self._predicted_at:
            if len(self._predicted_at) > 64:
                self._predicted_at.clear()
            self._predicted_at[key] = predicted_observations(self.model, pose)
        return self._predicted_at[key]

    def observe_pose(
        self,
        pose: NDArray[np.float64],
        rng: np.random.Generator,
        offset_seed: int,
        placement_rng: np.random.Generator | None = None,
        errors_rng: np.random.Generator | None = None,
    ) -> NDArray[np.float32]:
        """The reading from a searched sensor pose (4, 4), as :meth:`observe` from a
        configuration: under a non-ideal profile the pose gets a calibration offset drawn from
        the configurations' distribution (``offset_seed``), then the placement error."""
        from voa_sim_bridge.twin_imperfections import SessionDraw, perturb_sensor_pose

        t = np.array(pose, dtype=np.float64)
        planar = self.model.sensor_type == "lidar"
        if not self.profile.is_ideal:
            off = SessionDraw.draw(self.profile, int(offset_seed), 1, planar).config_offsets[0]
            t = perturb_sensor_pose(t @ off, self.profile, None, -1, placement_rng, planar)
        if self._lidar is not None:
            out: NDArray[np.float32] = self._lidar.scan(t, rng=rng, errors_rng=errors_rng)
            return out
        depth = self._camera.render(t, rng=rng, errors_rng=errors_rng)
        ds = int(self.model.downsample)
        return downsample_depth(depth, ds) if ds > 1 else depth

    def close(self) -> None:
        """Release the renderer (idempotent)."""
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    # -- steps -----------------------------------------------------------------------------
    def drop(self, seed: int) -> Any:
        """Reset the world and drop the object as the simulator node does; a DropResult."""
        from voa_sim_bridge.artifact_world import drop_from_prior
        from voa_sim_bridge.drop import drop_object
        from voa_sim_bridge.mujoco_base import mujoco

        m = self.model
        mujoco.mj_resetData(self.world.model, self.world.data)
        mujoco.mj_forward(self.world.model, self.world.data)
        point = (float(m.poi[0]), float(m.poi[1]))
        if self.settings.drop_mode == "random":
            return drop_object(
                self.world,
                m.stable.transforms,
                drop_point=point,
                height=self.settings.drop_height,
                seed=int(seed),
            )
        # the sim_world node's own drop (voa_sim_bridge.artifact_world.drop_from_prior)
        return drop_from_prior(self.world, m, point, self.settings.drop_height, int(seed))

    def observe(
        self,
        x: int,
        rng: np.random.Generator,
        placement_rng: np.random.Generator | None = None,
        errors_rng: np.random.Generator | None = None,
    ) -> NDArray[np.float32]:
        """The reading from configuration ``x`` of the object where it rests, at the actor's
        resolution: (B,) ranges [m] or (H', W') depth [m] (0 = invalid). ``rng``: the Gaussian
        reading noise; ``placement_rng`` / ``errors_rng``: the twin profile's sensor placement
        and reading errors (unused under ``ideal``)."""
        from voa_sim_bridge.twin_imperfections import perturb_sensor_pose

        pose = self.model.sensor_poses[int(x)]
        if not self.profile.is_ideal:
            pose = perturb_sensor_pose(
                pose,
                self.profile,
                self.session,
                int(x),
                placement_rng,
                planar=self.model.sensor_type == "lidar",
            )
        if self._lidar is not None:
            out: NDArray[np.float32] = self._lidar.scan(pose, rng=rng, errors_rng=errors_rng)
            return out
        depth = self._camera.render(pose, rng=rng, errors_rng=errors_rng)
        ds = int(self.model.downsample)
        return downsample_depth(depth, ds) if ds > 1 else depth

    def run(self, episode: int) -> EpisodeResult:
        """Episode ``episode`` for every policy of the settings."""
        from voa_sim_bridge.artifact_world import nearest_pose_index

        t_start = time.perf_counter()
        s = self.settings
        e_seed = episode_seed(s.seed, episode)
        drop = self.drop(e_seed)
        tp = drop.pose
        t = nearest_pose_index(self.model, tp.category, tp.yaw, tp.x, tp.y)
        ep = _Episode(self, episode, tp.as_array(), t)
        outcomes: dict[str, PolicyOutcome] = {}
        for name in s.policies:
            outcomes[name] = _POLICY_FUNCS[name](ep)
        g0 = self.no_help_grasp
        base_success = ep.execute(g0)[0]
        return EpisodeResult(
            episode=int(episode),
            episode_seed=e_seed,
            true_pose=(float(tp.category), float(tp.yaw), float(tp.x), float(tp.y)),
            nearest_pose=int(t),
            settled=bool(drop.settled),
            no_help_grasp=g0,
            no_help_score=ep.score(g0),
            no_help_success=bool(base_success),
            outcomes=outcomes,
            attempts=tuple(
                (int(g), bool(ok), ep.score(g)) for g, (ok, _) in sorted(ep.executed.items())
            ),
            wall_time_s=time.perf_counter() - t_start,
        )


@dataclass
class _ActorResult:
    grasp: int
    expected: float
    rejected: int
    degenerate: int
    true_weight: float = math.nan


@dataclass
class _Episode:
    """Per-episode caches shared by the policies: readings, actor choices, grasp outcomes."""

    runner: EpisodeRunner
    index: int
    true_pose: NDArray[np.float64]
    nearest: int
    readings: dict[tuple[int, int], NDArray[np.float32]] = field(default_factory=dict)
    executed: dict[int, tuple[bool, str]] = field(default_factory=dict)
    _decision: Any = None
    searched_readings: dict[tuple[int, bytes], NDArray[np.float32]] = field(default_factory=dict)

    def reading(self, x: int, j: int = 0) -> NDArray[np.float32]:
        """The ``j``-th reading from configuration ``x`` in this episode (seeded, cached)."""
        key = (int(x), int(j))
        if key not in self.readings:
            seed = self.runner.settings.seed
            rng = _stream(seed, self.index, STREAM_NOISE, x, j)
            self.readings[key] = self.runner.observe(
                x,
                rng,
                _stream(seed, self.index, STREAM_TWIN_PLACEMENT, x, j),
                _stream(seed, self.index, STREAM_TWIN_READING, x, j),
            )
        return self.readings[key]

    def decision(self) -> Any:
        """The helper's VOA decision on the prior (computed once, timed)."""
        if self._decision is None:
            self._decision = self.runner.planner.decide(self.runner.prior)
        return self._decision

    def actor_after(self, configs: Sequence[int]) -> _ActorResult:
        """The actor's grasp after observations from ``configs`` (in order) since the prior."""
        actor = self.runner.actor
        actor.reset()
        rejected = degenerate = 0
        seen: dict[int, int] = {}
        sensor = self.runner.model.sensor_type
        for x in configs:
            j = seen.get(int(x), 0)
            seen[int(x)] = j + 1
            try:
                out = actor.update(self.reading(x, j), int(x), sensor)
            except ObservationRejected:
                rejected += 1
                continue
            degenerate += int(out.degenerate)
        g, expected = actor.choose_grasp()
        weight = float(actor.belief[self.nearest]) if self.nearest >= 0 else math.nan
        return _ActorResult(int(g), float(expected), rejected, degenerate, weight)

    def searched_reading(self, pose: NDArray[np.float64], step: int) -> NDArray[np.float32]:
        """The reading from a searched pose at decision step ``step`` (seeded, cached)."""
        key = (int(step), bytes(np.round(pose, 12).tobytes()))
        if key not in self.searched_readings:
            seed, i = self.runner.settings.seed, self.index
            ss = np.random.SeedSequence(seed, spawn_key=(i, STREAM_SEARCH_OFFSET, int(step)))
            self.searched_readings[key] = self.runner.observe_pose(
                pose,
                _stream(seed, i, STREAM_SEARCH_NOISE, step),
                int(ss.generate_state(1, np.uint32)[0]),
                _stream(seed, i, STREAM_SEARCH_PLACEMENT, step),
                _stream(seed, i, STREAM_SEARCH_READING, step),
            )
        return self.searched_readings[key]

    def search(self, belief: NDArray[np.float64]) -> tuple[Any, float]:
        """The helper's view search on ``belief`` and its wall time (:meth:`EpisodeRunner.
        cached_search`)."""
        return self.runner.cached_search(belief)

    def actor_after_views(self, views: Sequence[tuple[int, Any]]) -> _ActorResult:
        """The actor's grasp after observations from ``views`` since the prior: ``(x, None)``
        a fixed configuration's reading, ``(step, pose)`` the reading from a searched pose at
        that decision step (:meth:`ActorBelief.update_at_view` on the observations predicted
        there, as the actor node does)."""
        r = self.runner
        actor = r.actor
        belief = r.prior.copy()
        rejected = degenerate = 0
        seen: dict[int, int] = {}
        sensor = r.model.sensor_type
        for key, pose in views:
            try:
                if pose is None:
                    x = int(key)
                    j = seen.get(x, 0)
                    seen[x] = j + 1
                    actor.reset(belief)
                    out = actor.update(self.reading(x, j), x, sensor)
                    belief = actor.belief.copy()
                else:  # the actor node's update for a searched view
                    actor.reset(belief)
                    obs = self.searched_reading(pose, int(key))
                    out = actor.update_at_view(obs, r.predicted_at(pose), sensor)
                    belief = actor.belief.copy()
            except ObservationRejected:
                rejected += 1
                continue
            degenerate += int(out.degenerate)
        actor.reset(belief)
        g, expected = actor.choose_grasp()
        weight = float(actor.belief[self.nearest]) if self.nearest >= 0 else math.nan
        return _ActorResult(int(g), float(expected), rejected, degenerate, weight)

    def score(self, g: int) -> float:
        """``Gamma[t, g]`` at the true pose's nearest pose (NaN without one)."""
        return float(self.runner.gamma[self.nearest, g]) if self.nearest >= 0 else math.nan

    def execute(self, g: int) -> tuple[bool, str]:
        """Plan (actor IK) and attempt grasp ``g`` at the true pose, once per episode."""
        from voa_sim_bridge.grasp_trials import run_trial

        if g not in self.executed:
            r = self.runner
            try:
                plan_grasp(r.model.grasps.poses[g], float(r.model.grasps.widths[g]), r.geometry)
            except ValueError as exc:
                self.executed[g] = (False, f"plan_failed: {exc}")
                return self.executed[g]
            out = run_trial(
                model=r.trial_model,
                pose=self.true_pose,
                grasp=r.trial_model.grasps[g],
                width=float(r.trial_model.widths[g]),
                params=r.trial_params,
            )
            self.executed[g] = (bool(out.success), str(out.reason))
        return self.executed[g]

    def outcome(
        self,
        policy: str,
        configs: Sequence[int],
        predicted_voa: float,
        decision_time: float,
        actor: _ActorResult | None = None,
        **search: Any,
    ) -> PolicyOutcome:
        a = actor if actor is not None else self.actor_after(configs)
        success, reason = self.execute(a.grasp)
        return PolicyOutcome(
            **search,
            policy=policy,
            configs=tuple(int(x) for x in configs),
            grasp=a.grasp,
            success=success,
            reason=reason,
            model_score=self.score(a.grasp),
            expected_score=a.expected,
            predicted_voa=float(predicted_voa),
            decision_time_s=float(decision_time),
            rejected=a.rejected,
            degenerate=a.degenerate,
            true_pose_weight=a.true_weight,
        )


def _no_help(ep: _Episode) -> PolicyOutcome:
    return ep.outcome("no_help", (), 0.0, 0.0)


def _voa(ep: _Episode) -> PolicyOutcome:
    d = ep.decision()
    if d.config_index is None:
        return ep.outcome("voa", (), 0.0, d.decision_time)
    x = int(d.config_index)
    return ep.outcome("voa", (x,), float(d.voa[x]), d.decision_time)


def _random(ep: _Episode) -> PolicyOutcome:
    t0 = time.perf_counter()
    rng = _stream(ep.runner.settings.seed, ep.index, STREAM_RANDOM)
    x = int(rng.integers(ep.runner.n_configs))
    dt = time.perf_counter() - t0
    return ep.outcome("random", (x,), float(ep.decision().voa[x]), dt)


def _oracle(ep: _Episode) -> PolicyOutcome:
    voa = ep.decision().voa
    options: list[tuple[tuple[int, ...], _ActorResult]] = [((), ep.actor_after(()))]
    options += [((x,), ep.actor_after((x,))) for x in range(ep.runner.n_configs)]
    scores = np.array([ep.score(a.grasp) for _, a in options])
    # stable sort: ties keep the option order (no observation first, then the lowest x)
    order = np.argsort(-np.nan_to_num(scores, nan=0.0), kind="stable")
    chosen = int(order[0])
    for i in order:
        if ep.execute(options[int(i)][1].grasp)[0]:
            chosen = int(i)
            break
    configs, actor = options[chosen]
    pred = float(voa[configs[0]]) if configs else 0.0
    return ep.outcome("oracle", configs, pred, math.nan, actor=actor)


def _sequential(ep: _Episode) -> PolicyOutcome:
    r = ep.runner
    configs: list[int] = []
    predicted = decision_time = 0.0
    decision = ep.decision()
    while True:
        if configs:
            decision = r.planner.decide(r.actor.belief)
        decision_time += decision.decision_time
        step = next_observation(
            decision.voa, r.settings.sensing_cost, len(configs), r.settings.budget
        )
        if not step.assist:
            break
        x = int(step.config_index)  # type: ignore[arg-type]
        predicted += float(decision.voa[x])
        configs.append(x)
        ep.actor_after(configs)  # leaves the actor's belief after these observations
    return ep.outcome("sequential", configs, predicted, decision_time)


def _helper_model(ep: _Episode) -> PolicyOutcome:
    r = ep.runner
    t0 = time.perf_counter()
    ss = np.random.SeedSequence(r.settings.seed, spawn_key=(ep.index, STREAM_HELPER))
    est = r.own_model.estimate(
        r.prior, n_samples=r.settings.helper_samples, seed=int(ss.generate_state(1, np.uint64)[0])
    )
    x = choose_assistance(est.voa, r.settings.sensing_cost)
    dt = time.perf_counter() - t0
    if x is None:
        return ep.outcome("helper_model", (), 0.0, dt)
    return ep.outcome("helper_model", (int(x),), float(est.voa[x]), dt)


def _continuous(ep: _Episode, policy: str, budget: int) -> PolicyOutcome:
    """``voa_continuous`` (``budget`` 1, the one-shot rule) and ``sequential_continuous``."""
    r = ep.runner
    cost = r.settings.sensing_cost
    belief = r.prior.copy()
    views: list[tuple[int, Any]] = []
    configs: list[int] = []
    params: list[tuple[float, ...]] = []
    voas: list[float] = []
    fixed_voas: list[float] = []
    predicted = decision_time = 0.0
    refusals = 0
    while len(views) < budget:  # at the budget the stop rule says budget_spent: no search
        res, dt = ep.search(belief)
        decision_time += dt
        voas.append(float(res.voa))
        fixed_voas.append(float(res.best_fixed_voa))
        if budget == 1:  # the voa policy's rule
            assist = choose_assistance(np.array([res.voa]), cost) is not None
        else:
            assist = next_observation(np.array([res.voa]), cost, len(views), budget).assist
        if not assist:
            break
        v, pose = float(res.voa), np.asarray(res.sensor_pose, dtype=np.float64)
        x = int(res.best_fixed_index) if res.from_fixed else -1
        if x < 0:
            try:
                r.check_view(res)  # as the mover refuses a pose
            except ViewLimitError:
                refusals += 1
                if res.best_fixed_index is None:
                    break
                x, v = int(res.best_fixed_index), float(res.best_fixed_voa)
                pose = np.asarray(r.model.sensor_poses[x], dtype=np.float64)
        step = len(views)
        views.append((x, None) if x >= 0 else (step, pose))
        configs.append(x)
        params.append(tuple(float(p) for p in (res.params if x < 0 else _fixed_params(r, x))))
        predicted += v
        ep.actor_after_views(views)  # leaves the actor's belief after these observations
        belief = np.asarray(r.actor.belief, dtype=np.float64).copy()
    return ep.outcome(
        policy,
        configs,
        predicted,
        decision_time,
        actor=ep.actor_after_views(views),
        views=tuple(params),
        search_voa=tuple(voas),
        search_fixed_voa=tuple(fixed_voas),
        refusals=refusals,
    )


def _fixed_params(r: EpisodeRunner, x: int) -> NDArray[np.float64]:
    """View parameters of fixed configuration ``x``: laser (x, y) or the arm's joints."""
    m = r.model
    if m.sensor_type == "lidar":
        return np.asarray(m.sensor_poses[x][:2, 3], dtype=np.float64)
    return np.asarray(m.sensor_joints[x], dtype=np.float64)


def _voa_continuous(ep: _Episode) -> PolicyOutcome:
    return _continuous(ep, "voa_continuous", 1)


def _sequential_continuous(ep: _Episode) -> PolicyOutcome:
    return _continuous(ep, "sequential_continuous", ep.runner.settings.budget)


def _full_information(ep: _Episode) -> PolicyOutcome:
    if ep.nearest < 0:  # no nearest set pose: nothing to know; grasp on the prior
        return ep.outcome("full_information", (), 0.0, math.nan)
    onehot = np.zeros(ep.runner.gamma.shape[0])
    onehot[ep.nearest] = 1.0
    g = int(best_grasp(onehot, ep.runner.gamma)[0])
    actor = _ActorResult(g, float(ep.runner.gamma[ep.nearest, g]), 0, 0)
    return ep.outcome("full_information", (), 0.0, math.nan, actor=actor)


_POLICY_FUNCS: dict[str, Callable[[_Episode], PolicyOutcome]] = {
    "no_help": _no_help,
    "voa": _voa,
    "random": _random,
    "oracle": _oracle,
    "sequential": _sequential,
    "helper_model": _helper_model,
    "full_information": _full_information,
    "voa_continuous": _voa_continuous,
    "sequential_continuous": _sequential_continuous,
}


# ------------------------------------------------------------------------------- workers
#: Per-thread runners (a Dask worker runs tasks in several threads; MuJoCo data and a GL
#: context must not be shared between concurrent episodes).
_LOCAL = threading.local()


def _runner_for(settings: TrialSettings) -> EpisodeRunner:
    cache: dict[TrialSettings, EpisodeRunner] | None = getattr(_LOCAL, "runners", None)
    if cache is None:
        cache = _LOCAL.runners = {}
    r = cache.get(settings)
    if r is None:
        if len(cache) >= 4:
            for old in cache.values():
                old.close()
            cache.clear()
        r = cache[settings] = EpisodeRunner(settings)
    return r


def run_episode_chunk(settings: TrialSettings, episodes: Sequence[int]) -> list[EpisodeResult]:
    """Episodes ``episodes`` in this worker (its cached runner); the task of every backend."""
    runner = _runner_for(settings)
    return [runner.run(int(i)) for i in episodes]


def _chunks(episodes: Sequence[int], size: int) -> list[list[int]]:
    return [list(episodes[i : i + size]) for i in range(0, len(episodes), size)]


def run_episodes(
    settings: TrialSettings,
    episodes: int | Iterable[int],
    *,
    workers: int = 1,
    scheduler: Any = None,
    chunk_size: int = 4,
    progress: bool = False,
    on_result: Callable[[EpisodeResult], None] | None = None,
) -> list[EpisodeResult]:
    """Run episodes, sorted by index whatever the completion order.

    Parameters
    ----------
    settings : TrialSettings
    episodes : int or iterable of int
        ``N`` (episodes ``0 .. N-1``) or explicit indices.
    workers : int
        Local processes (1: this process). Ignored with ``scheduler``.
    scheduler : str, distributed.Client or None
        A Dask scheduler address (``tcp://127.0.0.1:8786``) or a connected Client.
    chunk_size : int
        Episodes per task (amortises task overhead; results do not depend on it).
    progress : bool
        tqdm progress bar (per episode).
    on_result : callable, optional
        Called with every EpisodeResult as it arrives.

    Returns
    -------
    list of EpisodeResult, ascending episode index.
    """
    from tqdm.auto import tqdm

    from voa_sim_bridge.artifact_world import collision_parts

    idx = list(range(int(episodes))) if isinstance(episodes, (int, np.integer)) else list(episodes)
    if any(int(i) < 0 for i in idx) or len(set(idx)) != len(idx):
        raise ValueError("episode indices must be distinct and >= 0")
    if workers < 1 or chunk_size < 1:
        raise ValueError("workers and chunk_size must be >= 1")
    model = load_artifact(settings.artifact)
    if not settings.artifact_sha:
        settings = replace(settings, artifact_sha=artifact_hash(model))
    # Decompose (and cache in the artifact folder) once here, before workers race to do it.
    collision_parts(model, settings.collision)
    results: dict[int, EpisodeResult] = {}
    bar = tqdm(total=len(idx), desc="episodes", unit="ep", disable=not progress)

    def record(chunk: list[EpisodeResult]) -> None:
        for r in chunk:
            results[r.episode] = r
            if on_result is not None:
                on_result(r)
            bar.update(1)

    tasks = _chunks(idx, chunk_size)
    try:
        if scheduler is not None:
            _run_dask(scheduler, settings, tasks, record)
        elif workers == 1:
            for t in tasks:
                record(run_episode_chunk(settings, t))
        else:
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
                futs = [ex.submit(run_episode_chunk, settings, t) for t in tasks]
                for f in as_completed(futs):
                    record(f.result())
    finally:
        bar.close()
    return [results[i] for i in sorted(results)]


def _run_dask(
    scheduler: Any,
    settings: TrialSettings,
    tasks: list[list[int]],
    record: Callable[[list[EpisodeResult]], None],
) -> None:
    from distributed import Client
    from distributed import as_completed as dask_as_completed

    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        futs = [client.submit(run_episode_chunk, settings, t, pure=False) for t in tasks]
        for f in dask_as_completed(futs):
            record(f.result())
    finally:
        if own:
            client.close()


# ------------------------------------------------------------------------------- statistics
def wilson_interval(successes: int, n: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion: :func:`voa_core.metrics.wilson_interval`
    for one count, checked, with the exact bounds 0 at ``successes = 0`` and 1 at ``n``.

    Parameters
    ----------
    successes, n : int
        ``0 <= successes <= n``.
    z : float
        Standard-normal quantile (default: two-sided 95 %).

    Returns
    -------
    (low, high) : floats in [0, 1]; (NaN, NaN) for ``n = 0``.
    """
    if n < 0 or not 0 <= successes <= max(n, 0):
        raise ValueError(f"need 0 <= successes <= n, got {successes}, {n}")
    if n == 0:
        return math.nan, math.nan
    lo, hi = wilson_bounds(successes, n, z)
    low = 0.0 if successes == 0 else float(lo)
    high = 1.0 if successes == n else float(hi)
    return low, high


@dataclass(frozen=True)
class PolicySummary:
    """Aggregates of one policy over the episodes.

    Attributes
    ----------
    policy : str
    n, successes : int
    success_rate : float
    wilson_low, wilson_high : float
        95 % Wilson interval of the success rate.
    mean_observations : float
    assisted_fraction : float
        Episodes with at least one observation.
    mean_decision_time_ms : float
        (NaN: the oracle.)
    mean_model_score : float
        Mean ``Gamma[t, g]`` at the true pose (NaN-ignoring).
    mean_expected_score : float
        Mean actor confidence.
    mean_predicted_voa : float
        Mean helper-predicted VOA of what the policy did.
    mean_realised_gain : float
        Mean ``Gamma[t, g] - Gamma[t, g0]``: the gain the grasp-score model credits (NaN-ignoring).
    mean_physical_gain : float
        Mean ``success - success(g0)``: the physical gain over the no-help grasp.
    rejected, degenerate : int
        Observations rejected by the actor / degenerate updates, in total.
    median_true_pose_weight : float
        Median over the episodes of the actor's final belief at the true pose's nearest set pose
        (NaN-ignoring): how much a reading moved the belief to where the object is.
    """

    policy: str
    n: int
    successes: int
    success_rate: float
    wilson_low: float
    wilson_high: float
    mean_observations: float
    assisted_fraction: float
    mean_decision_time_ms: float
    mean_model_score: float
    mean_expected_score: float
    mean_predicted_voa: float
    mean_realised_gain: float
    mean_physical_gain: float
    rejected: int
    degenerate: int
    median_true_pose_weight: float = math.nan


@dataclass(frozen=True)
class PairedDifference:
    """Per-episode difference of two policies' successes (same drops: a paired comparison).

    Attributes
    ----------
    a, b : str
        ``mean(success_a - success_b)``.
    mean, low, high : float
        Mean difference and its 95 % normal-approximation interval.
    a_only, b_only : int
        Episodes where only ``a`` / only ``b`` succeeded (the discordant pairs).
    score_mean, score_low, score_high : float
        The same for the grasp-score model's view, ``Gamma[t, g_a] - Gamma[t, g_b]`` (episodes
        with a nearest pose).
    """

    a: str
    b: str
    mean: float
    low: float
    high: float
    a_only: int
    b_only: int
    score_mean: float = math.nan
    score_low: float = math.nan
    score_high: float = math.nan


def paired_difference(
    results: Sequence[EpisodeResult], a: str, b: str, z: float = WILSON_Z
) -> PairedDifference:
    """Paired success difference of policies ``a`` and ``b`` (see :class:`PairedDifference`)."""
    sa = np.array([r.outcomes[a].success for r in results], dtype=np.float64)
    sb = np.array([r.outcomes[b].success for r in results], dtype=np.float64)
    d = sa - sb
    if d.size == 0:
        return PairedDifference(a, b, math.nan, math.nan, math.nan, 0, 0)
    mean, lo, hi = _mean_interval(d, z)
    g = np.array([r.outcomes[a].model_score - r.outcomes[b].model_score for r in results])
    s_mean, s_lo, s_hi = _mean_interval(g[np.isfinite(g)], z)
    return PairedDifference(
        a, b, mean, lo, hi, int((d > 0).sum()), int((d < 0).sum()), s_mean, s_lo, s_hi
    )


def _mean_interval(d: NDArray[np.float64], z: float) -> tuple[float, float, float]:
    """Mean and its normal-approximation interval ``mean -+ z s / sqrt(n)`` (NaN if n < 2)."""
    n = d.size
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = float(d.mean())
    half = z * float(d.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
    return mean, mean - half, mean + half


def _nanmean(v: Sequence[float]) -> float:
    a = np.asarray(v, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else math.nan


def _nanmedian(v: Sequence[float]) -> float:
    a = np.asarray(v, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(np.median(a)) if a.size else math.nan


def summarise(results: Sequence[EpisodeResult]) -> list[PolicySummary]:
    """One :class:`PolicySummary` per policy present in ``results``, in :data:`POLICIES` order."""
    if not results:
        return []
    present = [p for p in ALL_POLICIES if p in results[0].outcomes]
    out = []
    for p in present:
        o = [r.outcomes[p] for r in results]
        n = len(o)
        k = sum(x.success for x in o)
        lo, hi = wilson_interval(k, n)
        out.append(
            PolicySummary(
                policy=p,
                n=n,
                successes=int(k),
                success_rate=k / n,
                wilson_low=lo,
                wilson_high=hi,
                mean_observations=float(np.mean([x.n_observations for x in o])),
                assisted_fraction=float(np.mean([x.n_observations > 0 for x in o])),
                mean_decision_time_ms=1000.0 * _nanmean([x.decision_time_s for x in o]),
                mean_model_score=_nanmean([x.model_score for x in o]),
                mean_expected_score=_nanmean([x.expected_score for x in o]),
                mean_predicted_voa=float(np.mean([x.predicted_voa for x in o])),
                mean_realised_gain=_nanmean(
                    [x.model_score - r.no_help_score for r, x in zip(results, o, strict=True)]
                ),
                mean_physical_gain=float(
                    np.mean(
                        [
                            float(x.success) - float(r.no_help_success)
                            for r, x in zip(results, o, strict=True)
                        ]
                    )
                ),
                rejected=int(sum(x.rejected for x in o)),
                degenerate=int(sum(x.degenerate for x in o)),
                median_true_pose_weight=_nanmedian([x.true_pose_weight for x in o]),
            )
        )
    return out


def search_summary(results: Sequence[EpisodeResult], policy: str) -> dict[str, Any]:
    """A continuous policy's view searches over the episodes: ``decisions`` (every search, the
    final declining one included), ``at_least_fixed`` (the fraction whose searched VOA is >=
    the best fixed VOA on the same belief, within :data:`voa_core.voa.TIE_ATOL`),
    ``mean_voa`` / ``mean_fixed_voa`` (their means), ``mean_gain`` (the mean difference),
    ``observations`` and ``searched_observations`` (those from a searched pose, not a fixed
    configuration), ``refusals`` (searched poses the limit checks refused)."""
    from voa_core.voa import TIE_ATOL

    o = [r.outcomes[policy] for r in results if policy in r.outcomes]
    v = np.array([x for oc in o for x in oc.search_voa], dtype=np.float64)
    f = np.array([x for oc in o for x in oc.search_fixed_voa], dtype=np.float64)
    n = int(v.size)
    return {
        "policy": policy,
        "decisions": n,
        "at_least_fixed": float(np.mean(v >= f - TIE_ATOL)) if n else math.nan,
        "mean_voa": float(v.mean()) if n else math.nan,
        "mean_fixed_voa": float(f.mean()) if n else math.nan,
        "mean_gain": float((v - f).mean()) if n else math.nan,
        "observations": int(sum(oc.n_observations for oc in o)),
        "searched_observations": int(sum(sum(x < 0 for x in oc.configs) for oc in o)),
        "refusals": int(sum(oc.refusals for oc in o)),
    }


def settings_dict(settings: TrialSettings) -> dict[str, Any]:
    """Plain-type settings for reports."""
    d = asdict(settings)
    d["policies"] = list(settings.policies)
    d["artifact"] = str(Path(settings.artifact))
    return d
