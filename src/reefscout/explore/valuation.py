"""How a query decision values plans (Sec. 6.4.5): the plan the robot would make with a
belief, valued under another (Eq. 6.4.23), and the value of the best plan per sampled
concentration vector (Eq. 6.4.24).  Both are what :class:`~.query.EBRMSelector` calls.

* :class:`PlanValuation`: adaptive target search, where a plan is a hotspot trajectory;
* :class:`SampleValuation`: adaptive sample selection (Sec. 6.5.2), where "the hotspot-based
  trajectory planner" is replaced "with a greedy sample selection procedure": a plan is the
  set of cells to sample along the fixed path, and its value the reward of those cells (Eq.
  6.5.1).
"""

from __future__ import annotations

import numpy as np

from .planner import area_window, reachable

__all__ = ["PlanValuation", "SampleValuation", "top_samples"]


def top_samples(values: np.ndarray, budget: int) -> np.ndarray:
    """Indices of the ``budget`` largest ``values``: the greedy sample selection of Sec.
    6.5.2 (the same rule for the robot's plan and for the plans a query decision values)."""
    return np.argsort(-values)[:max(int(budget), 0)]


class PlanValuation:
    """Target search: hotspot plans and their values at one query decision (Eqs.
    6.4.23-6.4.24), cached per model.

    ``planner`` makes the plans (a :class:`~.protocols.Planner`); ``Zt (R, C, k)`` is the
    extrapolated semantic map, ``visited (R, C)`` the cells seen (by the time the label
    arrives), ``pos`` the robot's cell then, ``horizon`` the cells it can still fly, ``keep``
    the rest of the hotspot it will be covering (as :meth:`HotspotPlanner.plan`), ``area``
    ``(R, C)`` bool the cells the plans may use (the area of operations then)."""

    def __init__(self, planner, Zt: np.ndarray, visited: np.ndarray, pos, horizon: float,
                 keep: np.ndarray | None = None, *, area: np.ndarray):
        self.planner, self.Zt, self.visited = planner, Zt, visited
        self.pos, self.horizon, self.keep = pos, horizon, keep  # keep: as HotspotPlanner.plan
        self.area = area
        self._plans: dict = {}
        self._flatT = np.ascontiguousarray(Zt[self.area & ~visited].T)  # (k, cells)
        # the map rows the area spans: plans made here use only its cells, so only their
        # rewards are read (a large site's area is a small part of it)
        self._rows = area_window(self.area)[0]
        self._rewards: dict = {}
        self._reached: dict = {}
        self._h = max(int(horizon), 1)

    @staticmethod
    def _key(model) -> bytes:
        """What plans, rewards and reached cells are cached by: the model's beliefs."""
        return model.belief_key()

    def _reward(self, model):
        """``(R, C)``: the expected reward under ``model`` (0 at visited cells, Eq. 6.4.11)
        on the rows the area spans, 0 on the others, where no plan goes.  The rows are
        predicted as whole map rows, so each value is the same float as a prediction of the
        whole map would give (a matrix-vector product's rounding depends on its shape)."""
        key = self._key(model)
        if key not in self._rewards:
            rows = self._rows
            out = np.zeros(self.visited.shape)
            out[rows] = np.where(self.visited[rows], 0.0, model.predict(self.Zt[rows]))
            self._rewards[key] = out
        return self._rewards[key]

    def _plan(self, model):
        key = self._key(model)
        if key not in self._plans:
            self._plans[key] = self.planner.plan(self._reward(model), self.area, self.pos,
                                                     self.horizon, keep=self.keep)
        return self._plans[key]

    def plan_value(self, model, evaluate) -> float:
        """Reward under ``evaluate`` of the cells that the plan made with ``model`` reaches
        before the mission ends (its feasible prefix, :func:`~.planner.reachable`); each
        distinct cell counts once.  Counting the whole plan instead would credit the current
        plan with the part of its last hotspot that lies beyond the horizon, and make every
        counterfactual plan look worse than it is."""
        key = self._key(model)
        if key not in self._reached:  # flat indices of the distinct cells, sorted
            cells = self._plan(model).cells
            cells = cells[:reachable(cells, self.pos, self.horizon)]
            seen = np.zeros(self.visited.size, bool)  # sorted distinct flat indices, O(cells)
            seen[np.ravel_multi_index(cells.T, self.visited.shape)] = True
            self._reached[key] = np.flatnonzero(seen)
        idx = self._reached[key]
        return float(self._reward(evaluate).ravel()[idx].sum()) if len(idx) else 0.0

    def best_values(self, model, u: np.ndarray) -> np.ndarray:
        """Top-``h`` reward sum per draw of ``model`` at quantiles ``u (S, k)``: the value of
        a reward-optimal plan that ignores travel (an upper bound the hotspot planner
        approaches; cheap enough for many draws)."""
        if not self._flatT.shape[1]:
            return np.zeros(len(u))
        v = model.sample_rewards(self._flatT, u)  # (S, cells)
        n = v.shape[1]
        h = min(self._h, n)
        return np.partition(v, n - h, axis=1)[:, n - h:].sum(1)


class SampleValuation:
    """Adaptive sample selection: sample plans and their values at one query decision.

    A label can change only the samples allocated after it arrives.  ``cand (M,)`` are the flat
    indices (row-major, ascending) of the distinct cells the fixed path first reaches after
    that and before the mission ends, less those already sampled or already committed by the
    current belief; ``left`` is the budget still free for them.  A belief's plan takes the
    ``left`` cells of ``cand`` with the highest expected reward under it (:func:`top_samples`,
    as the robot does); its value under another belief is Eq. (6.5.1) summed over that plan.
    """

    def __init__(self, Zt: np.ndarray, cand: np.ndarray, left: int):
        k = Zt.shape[-1]
        self.cand = np.asarray(cand, np.intp)
        self._Z = np.ascontiguousarray(Zt.reshape(-1, k)[self.cand])  # (M, k)
        self.left = int(min(max(left, 0), len(self.cand)))
        self._plans: dict = {}

    def _plan(self, model) -> np.ndarray:
        """Rows of ``cand`` that ``model``'s greedy selection samples."""
        key = model.belief_key()
        if key not in self._plans:
            self._plans[key] = top_samples(model.predict(self._Z), self.left)
        return self._plans[key]

    def plan_value(self, model, evaluate) -> float:
        """Expected reward under ``evaluate`` of the samples ``model`` would take."""
        idx = self._plan(model)
        return float(evaluate.predict(self._Z[idx]).sum()) if len(idx) else 0.0

    def best_values(self, model, u: np.ndarray) -> np.ndarray:
        """``(S,)``: for each of ``model``'s reward draws at quantiles ``u (S, k)``, the reward
        of the ``left`` best cells (the optimal sample plan under that draw, exactly)."""
        u = np.atleast_2d(u)
        n, h = len(self.cand), self.left
        if not h:
            return np.zeros(len(u))
        v = model.sample_rewards(self._Z.T, u)  # (S, M)
        return np.partition(v, n - h, axis=1)[:, n - h:].sum(1)
