"""Several robots exploring one reef with one supervisor: shared labels, a shared map and
fleet-wide query priorities over one acoustic link (see :mod:`reefscout.fleet.mission`)."""

from .mission import (
                      SHARING,
                      Fleet,
                      FleetConfig,
                      FleetResult,
                      fleet_finds,
                      fleet_survey_baseline,
                      run_fleet,
)

__all__ = ["SHARING", "Fleet", "FleetConfig", "FleetResult", "fleet_finds",
           "fleet_survey_baseline", "run_fleet"]
