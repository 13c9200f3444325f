"""The configuration's names for a mission's parts, and the objects they stand for.

This is the one place where a name in :class:`~.config.MissionConfig` (``selector``,
``predictor``, ``planner``, ``reward``) becomes an object; everything else takes objects
(:mod:`~.protocols`).  Pass your own to :class:`~.mission.Mission` (``selector=``,
``planner=``, ``extrapolator=``, ``reward_model=``) instead of registering a name.
"""

from __future__ import annotations

from ..errors import ConfigError
from .extrapolate import KNNExtrapolator, OracleExtrapolator
from .hierarchical import HierarchicalBeta
from .planner import GreedyPlanner, HotspotPlanner
from .query import EBRMSelector, EveryObs, MostRecent, NoQueries, SemanticDiversity
from .reward import BetaConcentration, LogisticReward

__all__ = ["EXTRAPOLATORS", "PLANNERS", "REWARD_MODELS", "SELECTORS", "check_names",
           "make_extrapolator", "make_planner", "make_reward_model", "make_selector"]

#: ``cfg.selector`` -> ``factory(cfg)``
SELECTORS = {
    "ebrm": lambda cfg: EBRMSelector(cfg.ebrm_samples, cfg.min_query_value,
                                     cfg.exemplar_ties, cfg.ebrm_score,
                                     cfg.ebrm_candidates),
    "recent": lambda cfg: MostRecent(),
    "diversity": lambda cfg: SemanticDiversity(),
    "every": lambda cfg: EveryObs(),
    "none": lambda cfg: NoQueries(),
}
#: ``cfg.planner`` -> ``factory(cfg)``
PLANNERS = {"hotspot": lambda cfg: HotspotPlanner(), "greedy": lambda cfg: GreedyPlanner()}
#: ``cfg.predictor`` -> ``factory(cfg, source)``; the oracle reads the semantic source's
#: whole map (``source.current()``) at every call
EXTRAPOLATORS = {"knn": lambda cfg, source: KNNExtrapolator(3, reuse_output=True),
                 "oracle": lambda cfg, source: OracleExtrapolator(source)}
#: ``cfg.reward`` -> ``factory(cfg, k)``
REWARD_MODELS = {"beta": lambda cfg, k: BetaConcentration(k, *cfg.prior),
                 "hier": lambda cfg, k: HierarchicalBeta(k),
                 "logistic": lambda cfg, k: LogisticReward(k)}

_TABLES = {"selector": SELECTORS, "planner": PLANNERS, "predictor": EXTRAPOLATORS,
           "reward": REWARD_MODELS}


def check_names(cfg) -> None:
    """Raise :class:`~reefscout.errors.ConfigError` naming any of ``cfg``'s component names
    that is not known."""
    for field, table in _TABLES.items():
        name = getattr(cfg, field)
        if name not in table:
            raise ConfigError(f"{field}={name!r}; expected one of {list(table)}")


def make_selector(cfg):
    """The query selector ``cfg.selector`` names (a :class:`~.protocols.QuerySelector`)."""
    return SELECTORS[cfg.selector](cfg)


def make_planner(cfg):
    """The planner ``cfg.planner`` names (a :class:`~.protocols.Planner`)."""
    return PLANNERS[cfg.planner](cfg)


def make_extrapolator(cfg, source):
    """The extrapolator ``cfg.predictor`` names, for the semantic ``source``."""
    return EXTRAPOLATORS[cfg.predictor](cfg, source)


def make_reward_model(cfg, k: int):
    """The reward model ``cfg.reward`` names over ``k`` classes, at its prior."""
    return REWARD_MODELS[cfg.reward](cfg, k)
