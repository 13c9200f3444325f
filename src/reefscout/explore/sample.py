"""Adaptive sample selection (Sec. 6.5.2): the robot flies the coarse survey, then the dense
one, and takes at most ``cfg.sample_budget`` physical samples along it, at the cells of
highest expected reward it can still reach (Eq. 6.5.1, greedy); queries change which."""

from __future__ import annotations

import numpy as np

from .mission import Mission
from .survey import survey_path
from .valuation import SampleValuation, top_samples

__all__ = ["SampleMission"]


class SampleMission(Mission):
    """One adaptive sample selection, with :class:`~.mission.Mission`'s parameters
    (``cfg.mission == "sample"``).  ``found_t``: times of the samples that hold a target."""

    kind = "sample"

    def _stage1(self, world, coarse, dense, strip):
        """The fixed path: the coarse survey, then the dense one (samples from its start)."""
        self.planned_samples: set = set()
        return survey_path(world, self.start, coarse, dense, strip)

    def _score_seen(self, cell, t_now) -> None:
        """Seeing a target does not count: only sampling it does (:meth:`_after_move`)."""

    def _valuation(self, t_now) -> SampleValuation:
        """Where sample plans are valued for a query sent at ``t_now``.  The robot samples
        only on the fixed path after the coarse survey, and until the label arrives its
        current belief allocates the samples: the label can change only the samples at
        cells the path first reaches after that (and before the mission ends), with the
        budget the current belief leaves for them."""
        cfg = self.cfg
        Zt = self._extrapolated()
        t_ready = t_now + self.link.transfer_s if cfg.value_at_arrival else t_now
        pos, t = self.pos, t_now
        if self.idx < self.t1_idx:  # no samples during the coarse survey
            pos, t, _ = self._walk(pos, self.stage1[self.idx:self.t1_idx],
                                   self.visited.copy(), t_now)
        ahead = np.asarray(self.stage1[max(self.idx, self.t1_idx):]).reshape(-1, 2)
        steps = np.hypot(*np.diff(np.vstack([np.asarray(pos)[None], ahead]), axis=0).T)
        when = t + np.cumsum(steps) * self.cell_m / cfg.speed_mps
        ahead, when = ahead[when <= cfg.duration_s], when[when <= cfg.duration_s]
        flat, first = np.unique(np.ravel_multi_index(ahead.T, self.visited.shape),
                                return_index=True)  # distinct cells, ascending
        when = when[first]
        if self.samples:
            free = ~np.isin(flat, np.ravel_multi_index(np.array(self.samples).T,
                                                       self.visited.shape))
            flat, when = flat[free], when[free]
        left = cfg.sample_budget - len(self.samples)
        R = self.model.predict(Zt.reshape(-1, Zt.shape[-1])[flat])
        before = when <= t_ready
        committed = np.zeros(len(flat), bool)
        committed[top_samples(R, left)] = True  # the current belief's plan
        return SampleValuation(Zt, flat[~before], left - int((committed & before).sum()))

    def _replan(self, t) -> None:
        cfg = self.cfg
        if self.idx >= self.t1_idx and ((self.pending and t - self.last_plan_t
                                         >= cfg.min_replan_s)
                                        or t - self.last_plan_t >= cfg.resample_s):
            self.pending = False
            self.last_plan_t = t
            self._refresh()
            self._plan_samples(t)

    def _plan_samples(self, t) -> None:
        """delta_n: the samples taken plus the best remaining cells ahead on the fixed path
        that can still be reached by T, by expected reward (Eq. 6.5.1, greedy)."""
        cfg, path, idx = self.cfg, self.stage1, self.idx
        Zt = self.extrapolate(self.Z_obs, self.visited)
        R = self.model.predict(Zt)
        ahead = path[idx:]
        steps = np.linalg.norm(np.diff(np.vstack([path[max(idx - 1, 0)][None], ahead]),
                                       axis=0), axis=1) * self.cell_m / cfg.speed_mps
        reach = ahead[t + np.cumsum(steps) <= cfg.duration_s]
        uniq = np.unique(reach, axis=0) if len(reach) else reach
        taken = set(self.samples)
        cand = [tuple(c) for c in uniq if tuple(c) not in taken]
        left = cfg.sample_budget - len(self.samples)
        if left <= 0 or not cand:
            self.planned_samples = set()
            return
        vals = np.array([R[c] for c in cand])
        top = top_samples(vals, left)
        self.planned_samples = {cand[i] for i in top}

    def _after_move(self, cell) -> None:
        """Sample ``cell`` if the plan says so (the simulator scores a sampled target)."""
        if self.idx < self.t1_idx:
            return
        if cell in self.planned_samples and cell not in self.samples \
                and len(self.samples) < self.cfg.sample_budget:
            self.samples.append(cell)
            self.planned_samples.discard(cell)
            if self.truth_targets[cell]:
                self.found_t.append(self.t)
