"""The parts of a mission that can be swapped, as :class:`typing.Protocol` s.

A :class:`~reefscout.explore.mission.Mission` (and a fleet, the onboard
:class:`~reefscout.explore.Explorer` and the supervisor's live missions) takes any object
with these methods; the defaults come from the :class:`~reefscout.explore.config.MissionConfig`
(:func:`~reefscout.explore.components.default_components`).  Every implementation shipped
passes the conformance checks of :mod:`reefscout.explore.checks`; run them on yours
(``docs/extending.md`` works two examples end to end).

Shapes: ``R, C`` the grid's rows and columns, ``k`` the number of classes (topics), ``N``
the robot's observations so far, ``S`` samples, ``M`` cells.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Extrapolator", "Planner", "QuerySelector", "RewardModel", "SemanticSource",
           "Supervisor", "TeamQuerySelector", "Valuation"]


@runtime_checkable
class RewardModel(Protocol):
    """What the supervisor finds interesting, as a belief over a reward ``r(z)`` of a class
    distribution ``z (k,)`` (Sec. 6.4.2).  :class:`~.reward.BetaConcentration` (the thesis'
    model) and :class:`~.reward.LogisticReward` implement it."""

    k: int

    def predict(self, Z: np.ndarray) -> np.ndarray:
        """Expected reward of ``Z (..., k)`` -> ``(...)`` in [0, 1] (Eq. 6.4.9)."""

    def update(self, z: np.ndarray, y: float) -> RewardModel:
        """Take label ``y`` in [0, 1] on ``z (k,)`` in place (a fractional ``y`` is the
        moment-matched asymptotic label of Eq. 6.4.24); returns self."""

    def updated(self, z: np.ndarray, y: float) -> RewardModel:
        """The counterfactual model after label ``y`` on ``z``; self unchanged."""

    def copy(self) -> RewardModel:
        """An independent copy."""

    def prior(self) -> RewardModel:
        """A model with the same prior and ``k`` and no labels."""

    def grow(self, k: int) -> None:
        """Add classes (new topics) at the prior, keeping what was learned."""

    def belief_key(self) -> bytes:
        """Bytes equal for two models exactly when their beliefs are (plans are cached by it)."""

    def sample_rewards(self, ZT: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(S, M)`` rewards of the cells ``ZT (k, M)`` (class distributions as columns) under
        ``S`` draws from the belief, the draws taken at the quantiles ``u (S, k)`` in (0, 1)
        (common random numbers: the same ``u`` for two beliefs compares them, Eq. 6.4.24)."""

    @property
    def mean(self) -> np.ndarray:
        """``(k,)`` expected reward of an observation wholly of each class (for display)."""

    def interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """``(lo (k,), hi (k,))`` credible interval of each class's reward (for display)."""

    def to_dict(self) -> dict:
        """The belief's parameters as JSON-able values (mission logs, the supervisor's page)."""


@runtime_checkable
class Planner(Protocol):
    """Where to fly next (Sec. 6.4.4): :class:`~.planner.HotspotPlanner` (the thesis'),
    :class:`~.planner.GreedyPlanner` (Sec. 6.5.3's naive baseline)."""

    def plan(self, R: np.ndarray, area: np.ndarray, pos, horizon: float, keep=None):
        """A :class:`~.planner.Plan` from cell ``pos`` over the reward map ``R (R, C)`` (0 at
        visited cells), inside ``area (R, C)`` bool, at most about ``horizon`` cells long.
        ``keep (n, 2)``: the rest of the hotspot being covered, which the plan should finish
        first when it is still worth it (or None).  Only ``R`` inside ``area`` may matter:
        the plans a query decision values are given rewards there and 0 elsewhere
        (:class:`~.valuation.PlanValuation`; a large site's area is a small part of it)."""


@runtime_checkable
class Extrapolator(Protocol):
    """The class distribution of unvisited cells (Sec. 6.4.3): :class:`~.extrapolate.
    KNNExtrapolator` (Eq. 6.4.10), :class:`~.extrapolate.OracleExtrapolator`."""

    def __call__(self, Z_obs: np.ndarray, observed: np.ndarray) -> np.ndarray:
        """``Z_obs (R, C, k)`` (ignored where not observed), ``observed (R, C)`` bool ->
        ``Z~ (R, C, k)`` (observed cells keep their distribution).  Missions only read the
        result, and only until their next call, so it may be a read-only buffer the next call
        updates in place (``KNNExtrapolator(reuse_output=True)``, what large maps need)."""


@runtime_checkable
class Valuation(Protocol):
    """How a query decision values plans (:mod:`~.valuation`), given to selectors that ask
    for it (``needs_valuation``)."""

    def plan_value(self, model: RewardModel, evaluate: RewardModel) -> float:
        """Plan with ``model``'s reward map; the plan's reward under ``evaluate``'s."""

    def best_values(self, model: RewardModel, u: np.ndarray) -> np.ndarray:
        """``(S,)``: the value of the optimal plan under each of ``model``'s reward draws at
        the quantiles ``u (S, k)`` (:meth:`RewardModel.sample_rewards`)."""


@runtime_checkable
class QuerySelector(Protocol):
    """Which image to send the supervisor next (Sec. 6.4.5): :class:`~.query.EBRMSelector`,
    :class:`~.query.MostRecent`, :class:`~.query.SemanticDiversity`,
    :class:`~.query.EveryObs`."""

    #: shown in tables and logs
    name: str
    #: True if :meth:`select` reads ``ctx.valuation`` (the mission then builds one, which
    #: costs a planner run or two per decision)
    needs_valuation: bool

    def select(self, ctx, rng: np.random.Generator):
        """A :class:`~.query.QueryDecision` (``index`` into the observations, or None to send
        nothing now) from a :class:`~.query.QueryContext`; random choices from ``rng``."""


@runtime_checkable
class TeamQuerySelector(QuerySelector, Protocol):
    """A selector that can choose among the images of a whole fleet at once (sharing one
    link); a fleet otherwise lets its robots take turns with :meth:`QuerySelector.select`."""

    def select_team(self, ctxs: list, rngs: list, holders: list[int]):
        """``(robot, index, value, n_candidates)`` or None: robot ``ctxs[robot]``'s
        observation ``index``; ``rngs[i]`` is robot ``i``'s generator and ``holders`` the
        robots whose plans the label changes (their contexts carry a valuation)."""


@runtime_checkable
class SemanticSource(Protocol):
    """What the robot sees: the class distribution of each cell it has imaged (a fixed map,
    :class:`~.sources.StaticSemantics`, or a learned one such as
    :class:`~.pipeline.FramePipeline`)."""

    #: number of classes ``current()`` has
    k: int
    #: optional (default False): True if ``current()`` never changes (the mission may then
    #: cache what it derives from it)

    def visit(self, cell: tuple[int, int], t: float) -> None:
        """The robot has entered ``cell`` at mission time ``t`` (s)."""

    def current(self) -> np.ndarray:
        """``(R, C, k)`` the map as it now stands (rows summing to 1 where mapped, 0 where
        not); callers must not write to it."""


@runtime_checkable
class Supervisor(Protocol):
    """Who answers the robot's queries: the simulated one
    (:class:`~.truth.GroundTruthSupervisor`), a person on the web page
    (:mod:`reefscout.supervisor`) or the vehicle's modem (:class:`~.onboard.LabelInbox`)."""

    def deliver(self, query: dict) -> None:
        """The query's image has arrived (``query["id"]``, ``query["cell"]`` ...)."""

    def answers(self, t: float) -> list:
        """``[(query id, label 1/0 or None for unsure)]`` answered since the last call, by
        mission time ``t`` (s)."""
