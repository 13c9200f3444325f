"""Which image to send the supervisor next (Sec. 6.4.5, 6.5.1).

A selector sees the robot's observations (cells, class distributions ``z``), which of them are
labelled or in flight, the reward model and a *valuation* callback, and returns the index of
the observation to query, or ``None`` to skip.

* :class:`EBRMSelector`: AsympGreedy-EBRM (Alg. 2) over ``2 kappa`` candidates (the ``kappa``
  class exemplars, the most recent image and ``kappa - 1`` random ones, Sec. 6.5.1); each is
  scored by ``max(EVoI, AVoI)`` (Eqs. 6.4.23-6.4.24), built on :mod:`reefscout.olp`'s belief
  algebra: counterfactual posteriors for both labels and the moment-matched asymptotic
  posterior ``b^{mu, z}``.  Queries worth less than ``min_value`` targets are skipped (the
  supervisor's time has a cost; immediate risk of a query is otherwise zero).
* Baselines: :class:`MostRecent`, :class:`SemanticDiversity` (cycle through classes, best
  unlabelled exemplar), :class:`EveryObs` (the most recent, on a link fast enough for all).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .protocols import RewardModel, Valuation

__all__ = ["EBRMSelector", "EveryObs", "MostRecent", "NoQueries", "QueryContext",
           "QueryDecision", "SemanticDiversity"]


@dataclass
class QueryContext:
    """What a selector sees at time ``t``: ``z (N, k)`` class distributions of the observations
    in order, ``available (N,)`` True where not yet labelled or sent."""

    t: float
    z: np.ndarray
    available: np.ndarray
    model: RewardModel
    valuation: Valuation | None = None
    n_sent: int = 0


@dataclass
class QueryDecision:
    """The chosen observation (or ``None``), and per evaluated candidate its index, EVoI and
    AVoI in targets (for the mission log and the supervisor's page: why the robot asked), and
    the score it was chosen by where that is not their max (``EBRMSelector(score=...)``)."""

    index: int | None
    candidates: list = field(default_factory=list)
    evoi: list = field(default_factory=list)
    avoi: list = field(default_factory=list)
    scores: list | None = None

    @property
    def value(self) -> float:
        if self.index is None or self.index not in self.candidates:
            return float("nan")
        i = self.candidates.index(self.index)
        return float(self.scores[i]) if self.scores is not None else max(self.evoi[i],
                                                                         self.avoi[i])


def _p_yes(model, z) -> float:
    """The probability of a "yes" about ``z``: the model's ``answer_prob`` where it has one
    (:class:`~.reward.BetaBelief`: its answer rule), else its expected reward (Eq. 6.4.9)."""
    answer = getattr(model, "answer_prob", None)
    return float(answer(z)) if answer is not None else float(model.predict(z))


def _exemplars(ctx: QueryContext, ties: str = "first",
               rng: np.random.Generator | None = None) -> list[int]:
    """Per class, the available observation with the largest share of that class; among
    equal shares (common: one-hot maps) the first seen (``ties="first"``), the most recent
    (``"recent"``) or one drawn uniformly from ``rng`` (``"random"``)."""
    idx = np.flatnonzero(ctx.available)
    out: list[int] = []
    if not len(idx):
        return out
    for k in np.flatnonzero(ctx.z.max(0) > 0.05):  # classes in use
        col = ctx.z[idx, k]
        if ties == "random":
            j = int(rng.choice(idx[col == col.max()]))
        else:
            j = int(idx[np.argmax(col)] if ties == "first"
                    else idx[len(col) - 1 - np.argmax(col[::-1])])
        if ctx.z[j, k] > 0 and j not in out:
            out.append(j)
    return out


def _most_recent(ctx: QueryContext) -> int | None:
    idx = np.flatnonzero(ctx.available)
    return int(idx[-1]) if len(idx) else None


class MostRecent:
    """The most recent unlabelled image (uniformly spaced queries along the trajectory)."""

    name = "Most Recent Obs."
    needs_valuation = False

    def select(self, ctx: QueryContext, rng: np.random.Generator) -> QueryDecision:
        return QueryDecision(_most_recent(ctx))


class EveryObs(MostRecent):
    """Every observation is sent (the 396 kbit/s column)."""

    name = "Every Obs."


class NoQueries:
    """Never asks: the robot that gets no label (the baseline a selector must beat: by the
    value-of-information argument a calibrated Bayesian robot should not, in expectation,
    find fewer targets for being told something)."""

    name = "No labels"
    needs_valuation = False

    def select(self, ctx: QueryContext, rng: np.random.Generator) -> QueryDecision:
        return QueryDecision(None)


class SemanticDiversity:
    """Cycle through the classes, sending the best unlabelled exemplar of each in turn."""

    name = "Semantic Diversity"
    needs_valuation = False

    def select(self, ctx: QueryContext, rng: np.random.Generator) -> QueryDecision:
        idx = np.flatnonzero(ctx.available)
        if not len(idx):
            return QueryDecision(None)
        in_use = np.flatnonzero(ctx.z.max(0) > 0.05)  # classes seen so far
        if not len(in_use):
            in_use = np.arange(ctx.z.shape[1])
        k = in_use[ctx.n_sent % len(in_use)]
        return QueryDecision(int(idx[np.argmax(ctx.z[idx, k])]))


class EBRMSelector:
    """AsympGreedy-EBRM query selection (Sec. 6.4.5)."""

    name = "EBRM"
    needs_valuation = True

    #: how a candidate is scored: ``"max"`` of EVoI and AVoI (AsympGreedy-EBRM, Alg. 2: the
    #: thesis'), ``"evoi"`` (Greedy-EBRM: the one-step value of Eq. 6.4.23 alone) or
    #: ``"avoi"`` (the asymptotic value of Eq. 6.4.24 alone)
    SCORES = ("max", "evoi", "avoi")

    #: which images are valued: ``"thesis"`` (Sec. 6.5.1: the class exemplars, the most
    #: recent, ``kappa - 1`` random) or ``"random"`` (the most recent and ``2 kappa - 1``
    #: random ones: as many, without the exemplars)
    CANDIDATES = ("thesis", "random")
    #: how an exemplar is chosen among equally pure observations (:func:`_exemplars`)
    TIES = ("first", "recent", "random")

    def __init__(self, n_samples: int = 16, min_value: float = 0.0, ties: str = "first",
                 score: str = "max", candidates: str = "thesis"):
        from ..errors import ConfigError

        self.n_samples = int(n_samples)
        self.min_value = float(min_value)
        if ties not in self.TIES:
            raise ConfigError(f"ties={ties!r}; expected one of {self.TIES}")
        if score not in self.SCORES:
            raise ConfigError(f"score={score!r}; expected one of {self.SCORES}")
        if candidates not in self.CANDIDATES:
            raise ConfigError(f"candidates={candidates!r}; expected one of {self.CANDIDATES}")
        self.ties, self.score, self.pool = ties, score, candidates

    def candidates(self, ctx: QueryContext, rng: np.random.Generator) -> list[int]:
        """kappa exemplars, the most recent, kappa - 1 random (Sec. 6.5.1); with
        ``candidates="random"`` the most recent and 2 kappa - 1 random."""
        kappa = max(int((ctx.z.max(0) > 0.05).sum()), 1)  # classes in use
        cands = _exemplars(ctx, self.ties, rng) if self.pool == "thesis" else []
        recent = _most_recent(ctx)
        if recent is not None and recent not in cands:
            cands.append(recent)
        rest = np.setdiff1d(np.flatnonzero(ctx.available), cands)
        n_random = kappa - 1 if self.pool == "thesis" else 2 * kappa - 1
        if len(rest):
            cands += [int(i) for i in rng.choice(rest, min(n_random, len(rest)),
                                                 replace=False)]
        return cands

    def evoi(self, ctx: QueryContext, z: np.ndarray) -> float:
        """Eq. (6.4.23): for each label, re-plan with the counterfactual model and compare the
        new plan with the current one, both valued under the counterfactual reward map."""
        mu = _p_yes(ctx.model, z)
        total = 0.0
        for y, p in ((1.0, mu), (0.0, 1.0 - mu)):
            if p <= 0:
                continue
            cf = ctx.model.updated(z, y)
            gain = ctx.valuation.plan_value(cf, cf) - ctx.valuation.plan_value(ctx.model, cf)
            total += p * max(gain, 0.0)
        return total

    def avoi(self, ctx: QueryContext, z: np.ndarray, u: np.ndarray, base: float) -> float:
        """Eq. (6.4.24): expected value of the rho-optimal plan under the current belief minus
        under the asymptotic belief ``b^{mu, z}`` (common quantiles ``u``)."""
        mu = _p_yes(ctx.model, z)
        tilde = ctx.model.updated(z, mu)
        return max(base - float(ctx.valuation.best_values(tilde, u).mean()), 0.0)

    def _scores(self, ev, av) -> np.ndarray:
        """Each candidate's score (:attr:`SCORES`) from its EVoI ``ev`` and AVoI ``av``."""
        if self.score == "evoi":
            return np.asarray(ev, float)
        if self.score == "avoi":
            return np.asarray(av, float)
        return np.maximum(ev, av)

    def values(self, zs: list[np.ndarray], holders: list[QueryContext],
               rng: np.random.Generator) -> tuple[list[float], list[float]]:
        """EVoI and AVoI of labelling each image of class distribution ``zs[j]``, summed
        over ``holders``: the contexts (each with its valuation) of every robot whose plans
        the label changes through a shared reward model (one robot alone: ``[ctx]``).  The
        AVoI's common quantiles are drawn from ``rng``."""
        for ctx in holders:
            if ctx.valuation is None:
                raise ValueError("EBRMSelector needs a valuation (plans) in the context")
        u = rng.random((self.n_samples, holders[0].model.k)).clip(1e-6, 1 - 1e-6)
        bases = [float(c.valuation.best_values(c.model, u).mean()) for c in holders]
        memo: dict = {}  # candidates with the same class distribution have the same values
        for z in zs:
            key = z.tobytes()
            if key not in memo:
                memo[key] = (sum(self.evoi(c, z) for c in holders),
                             sum(self.avoi(c, z, u, b) for c, b in zip(holders, bases,
                                                                       strict=True)))
        vals = [memo[z.tobytes()] for z in zs]
        return [v[0] for v in vals], [v[1] for v in vals]

    def select(self, ctx: QueryContext, rng: np.random.Generator) -> QueryDecision:
        cands = self.candidates(ctx, rng)
        if not cands:
            return QueryDecision(None)
        ev, av = self.values([ctx.z[i] for i in cands], [ctx], rng)
        score = self._scores(ev, av)
        best = int(np.argmax(score))
        chosen = cands[best] if score[best] > self.min_value else None
        return QueryDecision(chosen, cands, ev, av,
                             None if self.score == "max" else score.tolist())

    def select_team(self, ctxs: list[QueryContext], rngs: list[np.random.Generator],
                    holders: list[int]):
        """Fleet EBRM (:class:`~.protocols.TeamQuerySelector`): candidates from every robot
        with something to send (each its own Sec. 6.5.1 set, drawn from its generator),
        valued by the sum over the robots ``holders`` (those holding the model; their
        contexts carry valuations) of EVoI and of AVoI (:meth:`values`, quantiles from
        ``rngs[0]``); Alg. 2's max of the two.  Returns ``(robot, index, value,
        n_candidates)`` or None."""
        cands = [(r, i) for r, ctx in enumerate(ctxs) if ctx.available.any()
                 for i in self.candidates(ctx, rngs[r])]
        if not cands:
            return None
        ev, av = self.values([ctxs[r].z[i] for r, i in cands], [ctxs[r] for r in holders],
                             rngs[0])
        score = self._scores(ev, av)
        best = int(np.argmax(score))
        if score[best] <= self.min_value:
            return None
        r, i = cands[best]
        return r, i, float(score[best]), len(cands)
