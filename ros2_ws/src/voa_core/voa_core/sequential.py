"""Sequential sensing and several actors: when to take another observation, and for whom.

One-step lookahead (the paper's VOA, issue #15): after every observation the helper computes
the VOA again on the posterior beliefs and takes another observation only while the best *net*
VOA, ``VOA_x - cost_x``, is positive and the budget allows it. With K actors it chooses, per
decision, the pair (actor, configuration) of largest net VOA; the others wait for a later
decision; an actor whose best net VOA is not positive gets the helper's final word
(``assist = false``) and is not considered again.

API
---
* ``next_observation(voa, cost, observations_taken, max_observations=None) -> StepDecision``:
  the stop rule for one actor.
* ``choose_pair(voas, costs, active=None) -> PairChoice``: one decision over K actors
  (``voas[k]`` shape ``(X_k,)``; actors may have different configuration sets).
* ``SequentialScheduler(n_actors, max_observations=None, max_per_actor=None)``: the state of
  one helper episode over K actors: ``.decide(voas, costs) -> PairChoice`` (declined actors
  become finished), ``.observed(actor)`` after an observation was delivered, ``.finished``,
  ``.done``, ``.taken``.

Reasons (``StepDecision.reason`` / ``PairChoice.reason``): ``"assist"``, ``"no_gain"`` (the
best net VOA is not positive), ``"budget_spent"`` (``max_observations`` observations taken, or
``max_per_actor`` for that actor), ``"no_actor"`` (every actor already finished).

Ties: :func:`voa_core.voa.max_voa_configuration` on the net VOA (the lowest configuration
index within :data:`voa_core.voa.TIE_ATOL` of the maximum, as
:func:`voa_core.voa.choose_assistance`), then the same rule over the actors' best net VOA (the
lowest actor index within the tolerance). Costs are in the VOA's units (success probability),
e.g. from :class:`voa_core.sensing_cost.TravelCost`.

Decision (where the issue is silent): an actor declined once stays declined even if the
helper's later moves would make it cheaper to serve; the actor is waiting for the helper's
final word, and a myopic rule should give it as soon as it knows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core.voa import max_voa_configuration

__all__ = [
    "REASONS",
    "PairChoice",
    "SequentialScheduler",
    "StepDecision",
    "choose_pair",
    "next_observation",
]

REASONS = ("assist", "no_gain", "budget_spent", "no_actor")


def _net(voa: ArrayLike, cost: ArrayLike, name: str) -> NDArray[np.float64]:
    v = np.asarray(voa, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"{name}: VOA must be 1-D (X,), got shape {v.shape}")
    c = np.asarray(cost, dtype=np.float64)
    if c.ndim != 0 and c.shape != v.shape:
        raise ValueError(f"{name}: cost must be a scalar or shape {v.shape}, got {c.shape}")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(c))):
        raise ValueError(f"{name}: VOA and cost must be finite")
    out: NDArray[np.float64] = v - c
    return out


def _check_budget(value: int | None, name: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or int(value) != value or value < 0:
        raise ValueError(f"{name} must be None or an integer >= 0, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class StepDecision:
    """One decision of the single-actor stop rule.

    Attributes
    ----------
    config_index : int or None
        Configuration to sense from next; None when the helper stops.
    net_voa : float
        ``VOA - cost`` of the best configuration (NaN when there is none or the budget is
        spent before comparing).
    reason : str
        One of :data:`REASONS`.
    observations_taken : int
        Observations delivered before this decision.
    """

    config_index: int | None
    net_voa: float
    reason: str
    observations_taken: int

    @property
    def assist(self) -> bool:
        """True when the helper takes another observation."""
        return self.config_index is not None


def next_observation(
    voa: ArrayLike,
    cost: ArrayLike,
    observations_taken: int,
    max_observations: int | None = None,
) -> StepDecision:
    """The stop rule: sense again from ``argmax(voa - cost)`` while it is positive.

    Parameters
    ----------
    voa : array_like, shape (X,)
        VOA of every configuration on the current beliefs.
    cost : float or array_like, shape (X,)
        Cost of the next observation from each configuration.
    observations_taken : int
        Observations already delivered in this episode, >= 0.
    max_observations : int, optional
        Budget; None = unlimited.

    Returns
    -------
    StepDecision
    """
    taken = _check_budget(observations_taken, "observations_taken")
    assert taken is not None
    budget = _check_budget(max_observations, "max_observations")
    net = _net(voa, cost, "voa")
    if budget is not None and taken >= budget:
        return StepDecision(None, float("nan"), "budget_spent", taken)
    if net.size == 0:
        return StepDecision(None, float("nan"), "no_gain", taken)
    best = max_voa_configuration(net)
    if not net[best] > 0.0:
        return StepDecision(None, float(net[best]), "no_gain", taken)
    return StepDecision(best, float(net[best]), "assist", taken)


@dataclass(frozen=True)
class PairChoice:
    """One decision over K actors.

    Attributes
    ----------
    actor : int or None
        Actor to serve now; None when the helper serves nobody at this decision.
    config_index : int or None
        That actor's configuration.
    net_voa : float
        Net VOA of the chosen pair (NaN when none).
    best_net : tuple of float
        Best net VOA per actor (NaN for an actor not considered).
    declined : tuple of int
        Actors that get the final ``assist = false`` at this decision.
    reason : str
        One of :data:`REASONS` (for the helper as a whole).
    """

    actor: int | None
    config_index: int | None
    net_voa: float
    best_net: tuple[float, ...]
    declined: tuple[int, ...]
    reason: str

    @property
    def assist(self) -> bool:
        """True when an observation is taken for :attr:`actor`."""
        return self.actor is not None


def choose_pair(
    voas: Sequence[ArrayLike],
    costs: Sequence[ArrayLike],
    active: Sequence[bool] | None = None,
) -> PairChoice:
    """The pair (actor, configuration) of largest net VOA, and the actors to decline.

    Parameters
    ----------
    voas : sequence of K array_like, shape (X_k,)
        VOA of each actor's configurations on its current belief.
    costs : sequence of K float or array_like, shape (X_k,)
        Cost of each of those observations.
    active : sequence of K bool, optional
        Actors still waiting (default all).

    Returns
    -------
    PairChoice
        Actors (active) whose best net VOA is not positive are ``declined``.
    """
    k = len(voas)
    if len(costs) != k:
        raise ValueError(f"{k} VOA arrays but {len(costs)} cost arrays")
    act = [True] * k if active is None else [bool(a) for a in active]
    if len(act) != k:
        raise ValueError(f"active has {len(act)} entries for {k} actors")
    best_net = [float("nan")] * k
    best_cfg: list[int | None] = [None] * k
    for i in range(k):
        net = _net(voas[i], costs[i], f"actor {i}")
        if act[i] and net.size:
            j = max_voa_configuration(net)
            best_net[i], best_cfg[i] = float(net[j]), j
    declined = tuple(i for i in range(k) if act[i] and not best_net[i] > 0.0)
    candidates = [i for i in range(k) if act[i] and best_net[i] > 0.0]
    if not candidates:
        reason = "no_gain" if any(act) else "no_actor"
        return PairChoice(None, None, float("nan"), tuple(best_net), declined, reason)
    # The same tie rule over the candidates' best net VOA: the lowest actor index on ties.
    chosen = candidates[max_voa_configuration([best_net[i] for i in candidates])]
    return PairChoice(
        chosen, best_cfg[chosen], best_net[chosen], tuple(best_net), declined, "assist"
    )


class SequentialScheduler:
    """The state of one helper episode serving ``n_actors`` actors (module docstring).

    Parameters
    ----------
    n_actors : int
        K >= 1.
    max_observations : int, optional
        Observations the helper takes in the episode, over all actors (None: unlimited).
    max_per_actor : int, optional
        Observations per actor (None: unlimited).
    """

    def __init__(
        self,
        n_actors: int = 1,
        max_observations: int | None = None,
        max_per_actor: int | None = None,
    ) -> None:
        if isinstance(n_actors, bool) or int(n_actors) != n_actors or n_actors < 1:
            raise ValueError(f"n_actors must be an integer >= 1, got {n_actors!r}")
        self.n_actors = int(n_actors)
        self.max_observations = _check_budget(max_observations, "max_observations")
        self.max_per_actor = _check_budget(max_per_actor, "max_per_actor")
        self.taken = [0] * self.n_actors
        self.finished: set[int] = set()

    @property
    def total_taken(self) -> int:
        """Observations delivered so far, over all actors."""
        return sum(self.taken)

    @property
    def done(self) -> bool:
        """True when every actor has had the helper's final word."""
        return len(self.finished) == self.n_actors

    def decide(self, voas: Sequence[ArrayLike], costs: Sequence[ArrayLike]) -> PairChoice:
        """Next decision; declined actors (and, with the budget spent, every waiting actor)
        become finished.

        Parameters
        ----------
        voas, costs : sequences of K arrays
            As :func:`choose_pair`; entries of finished actors are ignored (any finite array).
        """
        if len(voas) != self.n_actors:
            raise ValueError(f"expected {self.n_actors} VOA arrays, got {len(voas)}")
        waiting = [i not in self.finished for i in range(self.n_actors)]
        nan_net = tuple(float("nan") for _ in range(self.n_actors))
        if not any(waiting):
            return PairChoice(None, None, float("nan"), nan_net, (), "no_actor")
        if self.max_observations is not None and self.total_taken >= self.max_observations:
            declined = tuple(i for i in range(self.n_actors) if waiting[i])
            self.finished.update(declined)
            return PairChoice(None, None, float("nan"), nan_net, declined, "budget_spent")
        spent = tuple(
            i
            for i in range(self.n_actors)
            if waiting[i] and self.max_per_actor is not None and self.taken[i] >= self.max_per_actor
        )
        active = [waiting[i] and i not in spent for i in range(self.n_actors)]
        choice = choose_pair(voas, costs, active)
        declined = tuple(sorted(set(choice.declined) | set(spent)))
        self.finished.update(declined)
        reason = choice.reason
        if choice.actor is None and spent and not choice.declined:
            reason = "budget_spent"
        return PairChoice(
            choice.actor, choice.config_index, choice.net_voa, choice.best_net, declined, reason
        )

    def observed(self, actor: int = 0) -> None:
        """Count one observation delivered to ``actor``."""
        if not 0 <= int(actor) < self.n_actors:
            raise ValueError(f"actor {actor} not in [0, {self.n_actors})")
        if int(actor) in self.finished:
            raise ValueError(f"actor {actor} already had the helper's final word")
        self.taken[int(actor)] += 1
