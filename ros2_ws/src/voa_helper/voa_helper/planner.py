"""The helper's decision: VOA of every sensor configuration and whether to assist.

Plain Python (no ROS): the helper node calls :meth:`VoaPlanner.decide` with the actor's
belief; the ``~/compute_voa`` service calls the same method.

Two helper models (issue #15):

``shared`` (default, the paper's evaluated case)
    One belief (the actor's), the noise-free predicted observation: Eq. voasimple by
    :func:`voa_core.voa.voa_all` on the artifact's similarity stack. Exact (no standard error).
``own``
    The helper's own belief and stochastic sensor model, the actor's own update: the general
    VOA estimated by :class:`voa_core.helper_voa.OwnModelVoa` (seeded Monte Carlo, a standard
    error per configuration).

Cost and stopping: the cost of each configuration is ``sensing_cost`` (every configuration
alike) or, with a :class:`voa_core.sensing_cost.TravelCost`, ``base + per_metre * distance +
per_radian * rotation`` from the sensor's current pose; the choice is
:func:`voa_core.sequential.next_observation` (``argmax VOA - cost`` while positive and fewer
than ``max_observations`` observations were taken). With one observation allowed and a
constant cost this is exactly the former rule (:func:`voa_core.voa.choose_assistance`).

Views beyond the fixed set (issue #23, the node's ``sensor_search: continuous``):
:meth:`ViewSearcher.decide` takes the fixed-set decision and searches the sensor poses the mover
can reach (:func:`voa_core.view_search.search_lidar_view` / ``search_depth_view`` within the
mover's limits, starting from the fixed configurations), then applies the same stop rule to
the searched view's net VOA. Its decision keeps the configuration when the search found nothing
better, else it is ``config_index = -1`` with the view (pose, joints for the camera arm) in
:attr:`VoaDecision.view`.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core.belief import as_belief
from voa_core.helper_voa import OwnModelVoa
from voa_core.sensing_cost import TravelCost
from voa_core.sequential import next_observation
from voa_core.voa import best_grasp, voa_all

__all__ = [
    "HELPER_MODELS",
    "SENSOR_SEARCH_MODES",
    "SearchedView",
    "ViewSearcher",
    "VoaDecision",
    "VoaPlanner",
    "decision_seed",
]

HELPER_MODELS = ("shared", "own")
#: The node's ``sensor_search``: the artifact's configurations, or a search of the reachable
#: poses starting from them (issue #23).
SENSOR_SEARCH_MODES = ("fixed", "continuous")


def decision_seed(seed: int, episode_id: str, step: int) -> int:
    """Seed of one decision: a function of the node's ``seed``, the episode and the step only,
    so an episode's decisions are reproducible whatever ran before it."""
    return int(
        np.random.SeedSequence(
            [int(seed), zlib.crc32(episode_id.encode()), int(step)]
        ).generate_state(1)[0]
    )


@dataclass(frozen=True)
class SearchedView:
    """The view search's outcome for one decision (:class:`ViewSearcher`).

    Attributes
    ----------
    pose : (4, 4) float
        The searched view's sensor pose (laser / camera optical frame -> world).
    joints : (6,) float or None
        The camera arm's joints for it (the ``movej`` target); None for the lidar.
    voa, cost : float
        Its VOA and the cost charged for it.
    from_fixed : bool
        The search kept a fixed configuration (nothing beat it).
    best_fixed_index : int or None
        The best feasible fixed configuration on the same belief.
    best_fixed_voa : float
    n_evaluations : int
    search_time : float
        Seconds the search took.
    """

    pose: NDArray[np.float64]
    joints: NDArray[np.float64] | None
    voa: float
    cost: float
    from_fixed: bool
    best_fixed_index: int | None
    best_fixed_voa: float
    n_evaluations: int
    search_time: float


@dataclass(frozen=True)
class VoaDecision:
    """Outcome of one VOA computation.

    Attributes
    ----------
    voa : ndarray, shape (X,), float64
        VOA of every configuration (grasp-success probability units; may be negative).
    config_index : int or None
        Configuration to sense from, or None when no net VOA is positive (or the budget is
        spent).
    expected_without_help : float
        Expected success of the grasp the actor would choose now, under the (helper's) belief.
    expected_with_help : float
        ``expected_without_help + voa[config_index]`` (equal to it without assistance).
    no_help_grasp : int
        That grasp's index.
    decision_time : float
        Seconds spent (wall clock).
    stderr : ndarray, shape (X,), float64
        Standard error of ``voa`` (zeros for the exact ``shared`` model).
    costs : ndarray, shape (X,), float64
        Cost charged for each configuration.
    helper_model : str
        ``'shared'`` or ``'own'``.
    reason : str
        ``'assist'``, ``'no_gain'`` or ``'budget_spent'`` (:mod:`voa_core.sequential`).
    observations_taken : int
        Observations delivered in the episode before this decision.
    view : SearchedView or None
        With ``sensor_search: continuous``: the view search of this decision. A searched view
        outside the fixed set is taken as ``config_index = -1``.
    """

    voa: NDArray[np.float64]
    config_index: int | None
    expected_without_help: float
    expected_with_help: float
    no_help_grasp: int
    decision_time: float
    stderr: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    costs: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    helper_model: str = "shared"
    reason: str = ""
    observations_taken: int = 0
    view: SearchedView | None = None

    @property
    def assist(self) -> bool:
        return self.config_index is not None

    @property
    def searched(self) -> bool:
        """The chosen view is a searched pose, not a configuration (``config_index`` -1)."""
        return self.config_index == -1 and self.view is not None

    @property
    def chosen_voa(self) -> float:
        """VOA of the chosen view (NaN without assistance)."""
        if self.config_index is None:
            return float("nan")
        if self.searched:
            assert self.view is not None
            return float(self.view.voa)
        return float(self.voa[self.config_index])


class VoaPlanner:
    """VOA over a fixed set of configurations for one object model and update function.

    Parameters
    ----------
    grasp_scores : array_like, shape (P, G)
        Grasp score matrix of the artifact.
    similarity_stack : ndarray or memmap, shape (X, P, P)
        ``S_x[k, j] = omega(O_hat(p_j, x), O_hat(p_k, x))`` for the actor's update function.
    sensing_cost : float
        Cost of an observation from any configuration (success-probability units) when no
        ``travel`` cost is given.
    own_model : voa_core.helper_voa.OwnModelVoa, optional
        The helper's own model (``helper_model = 'own'``); None: ``'shared'``.
    n_samples : int
        Monte Carlo samples per configuration of the own model.
    travel : voa_core.sensing_cost.TravelCost, optional
        Cost from the sensor's current pose; needs ``config_poses``.
    config_poses : array_like, shape (X, 4, 4), optional
        Sensor pose of every configuration (world, metres).
    max_observations : int
        Observations per episode (1: the paper's one-shot decision).
    """

    def __init__(
        self,
        grasp_scores: ArrayLike,
        similarity_stack: Any,
        sensing_cost: float = 0.0,
        *,
        own_model: OwnModelVoa | None = None,
        n_samples: int = 32,
        travel: TravelCost | None = None,
        config_poses: ArrayLike | None = None,
        max_observations: int = 1,
    ) -> None:
        self.grasp_scores = np.asarray(grasp_scores, dtype=np.float64)
        if self.grasp_scores.ndim != 2:
            raise ValueError(f"grasp_scores must be (P, G), got {self.grasp_scores.shape}")
        n = self.grasp_scores.shape[0]
        shape = getattr(similarity_stack, "shape", None)
        if shape is None or len(shape) != 3 or shape[1:] != (n, n):
            raise ValueError(f"similarity_stack must be (X, {n}, {n}), got {shape}")
        if not np.isfinite(sensing_cost):
            raise ValueError("sensing_cost must be finite")
        self.similarity_stack = similarity_stack
        self.sensing_cost = float(sensing_cost)
        if own_model is not None and (
            own_model.num_configs != shape[0] or own_model.num_poses != n
        ):
            raise ValueError(
                f"own_model has {own_model.num_configs} configurations and {own_model.num_poses}"
                f" poses, the similarity stack {shape[0]} and {n}"
            )
        self.own_model = own_model
        if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 1:
            raise ValueError(f"n_samples must be an integer >= 1, got {n_samples!r}")
        self.n_samples = int(n_samples)
        if travel is not None and not travel.is_constant and config_poses is None:
            raise ValueError("a travel cost needs config_poses")
        self.travel = travel
        self.config_poses = None if config_poses is None else np.asarray(config_poses, float)
        if self.config_poses is not None and self.config_poses.shape != (shape[0], 4, 4):
            raise ValueError(
                f"config_poses must be ({shape[0]}, 4, 4), got {self.config_poses.shape}"
            )
        if isinstance(max_observations, bool) or int(max_observations) != max_observations:
            raise ValueError(f"max_observations must be an integer, got {max_observations!r}")
        if max_observations < 1:
            raise ValueError(f"max_observations must be >= 1, got {max_observations}")
        self.max_observations = int(max_observations)

    @property
    def helper_model(self) -> str:
        return "shared" if self.own_model is None else "own"

    @property
    def sequential(self) -> bool:
        """True when the helper may take more than one observation per episode."""
        return self.max_observations > 1

    @property
    def num_configs(self) -> int:
        return int(self.similarity_stack.shape[0])

    @property
    def num_poses(self) -> int:
        return int(self.grasp_scores.shape[0])

    def costs(self, current_pose: ArrayLike | None, sensing_cost: float | None = None) -> NDArray:
        """Cost of every configuration (X,) from ``current_pose`` ((4, 4) or None); a given
        ``sensing_cost`` overrides the model (the same cost for every configuration)."""
        if sensing_cost is not None or self.travel is None:
            cost = self.sensing_cost if sensing_cost is None else float(sensing_cost)
            return np.full(self.num_configs, cost)
        poses = (
            self.config_poses
            if self.config_poses is not None
            else np.tile(np.eye(4), (self.num_configs, 1, 1))
        )
        return self.travel.costs(poses, current_pose)

    def decide(
        self,
        belief: ArrayLike,
        sensing_cost: float | None = None,
        *,
        helper_belief: ArrayLike | None = None,
        current_pose: ArrayLike | None = None,
        observations_taken: int = 0,
        seed: int | None = 0,
    ) -> VoaDecision:
        """VOA of every configuration for the actor's ``belief`` (P,) and the one to take.

        Parameters
        ----------
        belief : array_like, shape (P,)
            The actor's current belief.
        sensing_cost : float, optional
            Overrides the cost model: this cost for every configuration.
        helper_belief : array_like, shape (P,), optional
            The helper's own belief (``own`` model); default ``belief``.
        current_pose : array_like, shape (4, 4), optional
            The sensor's pose now, for the travel cost.
        observations_taken : int
            Observations already delivered in this episode.
        seed : int, optional
            Seed of the own model's samples.

        Raises
        ------
        ValueError
            On a belief of the wrong length, negative or non-finite weights.
        """
        start = time.perf_counter()
        b = as_belief(belief)
        if b.shape != (self.num_poses,):
            raise ValueError(f"belief has {b.shape[0]} weights, the pose set {self.num_poses}")
        if self.own_model is None:
            voa = voa_all(b, self.grasp_scores, self.similarity_stack)
            stderr = np.zeros_like(voa)
            g0, without = best_grasp(b, self.grasp_scores)
        else:
            b_h = b if helper_belief is None else as_belief(helper_belief, self.num_poses)
            est = self.own_model.estimate(b_h, b, n_samples=self.n_samples, seed=seed)
            voa, stderr = est.voa, est.stderr
            g0, without = est.no_help_grasp, est.expected_without_help
        costs = self.costs(current_pose, sensing_cost)
        step = next_observation(voa, costs, observations_taken, self.max_observations)
        choice = step.config_index
        with_help = without + (float(voa[choice]) if choice is not None else 0.0)
        return VoaDecision(
            voa=voa,
            config_index=choice,
            expected_without_help=float(without),
            expected_with_help=with_help,
            no_help_grasp=int(g0),
            decision_time=time.perf_counter() - start,
            stderr=stderr,
            costs=costs,
            helper_model=self.helper_model,
            reason=step.reason,
            observations_taken=int(observations_taken),
        )


class ViewSearcher:
    """The helper's view search for one artifact and likelihood (issue #23).

    Parameters
    ----------
    model : voa_core.artifact.ObjectModel
    update_function : str
        The actor's likelihood by name (an artifact matrix: the fixed set's VOA comes from its
        stored stack, as :class:`VoaPlanner`'s).
    limits : LidarArea or ArmViewLimits
        The mover's limits (:func:`voa_core.view_search.view_limits_from_model`); every
        candidate passes them before it is scored.
    max_evaluations : int
        Evaluation budget of one search.
    time_budget : float or None
        Seconds per search (checked between batches; the result then depends on the machine).
    coarse : int
        Depth: rank on one ray per ``(downsample * coarse)^2`` pixels, re-score the best two
        exactly.
    """

    def __init__(
        self,
        model: Any,
        update_function: str,
        limits: Any,
        *,
        max_evaluations: int = 32,
        time_budget: float | None = None,
        coarse: int = 2,
    ) -> None:
        if int(max_evaluations) < 1:
            raise ValueError(f"max_evaluations must be >= 1, got {max_evaluations!r}")
        if time_budget is not None and not time_budget > 0:
            raise ValueError(f"time_budget must be > 0 or None, got {time_budget!r}")
        self.model = model
        self.update_function = update_function
        self.limits = limits
        self.max_evaluations = int(max_evaluations)
        self.time_budget = time_budget
        self.coarse = int(coarse)

    def search(
        self,
        belief: ArrayLike,
        *,
        cost: Any = None,
        current_pose: ArrayLike | None = None,
        seed: int = 0,
    ) -> Any:
        """:func:`voa_core.view_search.search_lidar_view` / ``search_depth_view`` on
        ``belief``: a ViewSearchResult."""
        from voa_core.view_search import search_depth_view, search_lidar_view

        kw: dict[str, Any] = {
            "max_evaluations": self.max_evaluations,
            "time_budget": self.time_budget,
            "seed": int(seed) % (2**32),
            "cost": cost,
            "current_pose": current_pose,
        }
        b = as_belief(belief)
        if self.model.sensor_type == "lidar":
            return search_lidar_view(self.model, self.update_function, b, self.limits, **kw)
        return search_depth_view(
            self.model, self.update_function, b, self.limits, coarse=self.coarse, **kw
        )

    def decide(
        self,
        decision: VoaDecision,
        planner: VoaPlanner,
        belief: ArrayLike,
        *,
        current_pose: ArrayLike | None = None,
        sensing_cost: float | None = None,
        seed: int = 0,
    ) -> VoaDecision:
        """The fixed-set ``decision`` (of ``planner`` on ``belief``) with the view search: the
        stop rule of :func:`voa_core.sequential.next_observation` on the searched view's VOA
        and cost (the planner's travel cost from ``current_pose``, or its constant cost);
        ``config_index`` the kept configuration, -1 for a searched pose, None to stop."""
        if decision.observations_taken >= planner.max_observations:
            return decision  # the budget is spent: no view can change the stop
        t0 = time.perf_counter()
        if sensing_cost is not None or planner.travel is None:
            cost: Any = planner.sensing_cost if sensing_cost is None else float(sensing_cost)
        else:
            cost = planner.travel
        res = self.search(belief, cost=cost, current_pose=current_pose, seed=seed)
        dt = time.perf_counter() - t0
        c = float(res.voa - res.objective)  # objective = VOA - cost (no centring prior)
        view = SearchedView(
            pose=np.asarray(res.sensor_pose, dtype=np.float64),
            joints=None
            if self.model.sensor_type == "lidar"
            else np.asarray(res.params, dtype=np.float64),
            voa=float(res.voa),
            cost=c,
            from_fixed=bool(res.from_fixed),
            best_fixed_index=None if res.best_fixed_index is None else int(res.best_fixed_index),
            best_fixed_voa=float(res.best_fixed_voa),
            n_evaluations=int(res.n_evaluations),
            search_time=dt,
        )
        step = next_observation(
            np.array([view.voa]),
            np.array([c]),
            decision.observations_taken,
            planner.max_observations,
        )
        if not step.assist:
            choice: int | None = None
        elif view.from_fixed and view.best_fixed_index is not None:
            choice = view.best_fixed_index
        else:
            choice = -1
        with_help = decision.expected_without_help + (0.0 if choice is None else view.voa)
        return replace(
            decision,
            config_index=choice,
            expected_with_help=with_help,
            decision_time=decision.decision_time + dt,
            reason=step.reason,
            view=view,
        )
