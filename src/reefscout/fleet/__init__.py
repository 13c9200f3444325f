"""Several robots exploring one reef with one supervisor: shared labels, a shared map and
fleet-wide query priorities over one acoustic link (see :mod:`reefscout.fleet.mission`);
robots that learn their own topics, fused into one numbering (:mod:`reefscout.fleet.fused`)."""

from .fused import FusedSemantics
from .mission import (
                      SHARING,
                      Fleet,
                      FleetConfig,
                      FleetResult,
                      fleet_finds,
                      fleet_survey_baseline,
                      run_fleet,
)

__all__ = ["SHARING", "Fleet", "FleetConfig", "FleetResult", "FusedSemantics", "fleet_finds",
           "fleet_survey_baseline", "run_fleet"]
