"""Adaptive exploration with a human supervisor over a slow acoustic link (thesis ch. 6):
reward models, semantic-map extrapolation, the hotspot planner, risk-based query selection,
the acoustic link, and the target-search and sample-selection missions; :class:`Explorer`
flies the target search on a real vehicle (:mod:`reefscout.explore.onboard`)."""

from .extrapolate import KNNExtrapolator, OracleExtrapolator
from .link import AcousticLink
from .onboard import Explorer
from .planner import GreedyPlanner, HotspotPlanner, Plan, boustrophedon_cells
from .reward import BetaConcentration, LogisticReward

__all__ = ["AcousticLink", "BetaConcentration", "Explorer", "GreedyPlanner", "HotspotPlanner",
           "KNNExtrapolator", "LogisticReward", "OracleExtrapolator", "Plan",
           "boustrophedon_cells"]
