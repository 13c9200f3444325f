"""Adaptive exploration with a human supervisor over a slow acoustic link (thesis ch. 6):
reward models, semantic-map extrapolation, the hotspot planner, risk-based query selection,
the acoustic link, and the target-search and sample-selection missions; :class:`Explorer`
flies the target search on a real vehicle (:mod:`reefscout.explore.onboard`)."""

from .config import MissionConfig, MissionResult
from .extrapolate import KNNExtrapolator, OracleExtrapolator
from .link import AcousticLink
from .mission import Mission
from .onboard import Explorer
from .planner import GreedyPlanner, HotspotPlanner, Plan, boustrophedon_cells
from .protocols import (
    Extrapolator,
    Planner,
    QuerySelector,
    RewardModel,
    SemanticSource,
    Supervisor,
    TeamQuerySelector,
)
from .query import (
    EBRMSelector,
    EveryObs,
    MostRecent,
    QueryContext,
    QueryDecision,
    SemanticDiversity,
)
from .reward import BetaConcentration, LogisticReward
from .sample import SampleMission
from .simulate import make_mission, run_mission, survey_baseline

__all__ = ["AcousticLink", "BetaConcentration", "EBRMSelector", "EveryObs", "Explorer",
           "Extrapolator", "GreedyPlanner", "HotspotPlanner", "KNNExtrapolator",
           "LogisticReward", "Mission", "MissionConfig", "MissionResult", "MostRecent",
           "OracleExtrapolator", "Plan", "Planner", "QueryContext", "QueryDecision",
           "QuerySelector", "RewardModel", "SampleMission", "SemanticDiversity",
           "SemanticSource", "Supervisor", "TeamQuerySelector", "boustrophedon_cells",
           "make_mission", "run_mission", "survey_baseline"]
