"""Run a simulated mission by its configuration: target search (:class:`~.mission.Mission`)
or sample selection (:class:`~.sample.SampleMission`)."""

from __future__ import annotations

import numpy as np

from .baseline import survey_baseline
from .config import MissionConfig, MissionResult
from .mission import Mission
from .sample import SampleMission

__all__ = ["MISSIONS", "make_mission", "run_mission", "survey_baseline"]

#: ``cfg.mission`` -> the class that flies it
MISSIONS = {"search": Mission, "sample": SampleMission}


def make_mission(world, cfg: MissionConfig, rng: np.random.Generator, **kw) -> Mission:
    """The mission ``cfg.mission`` names (:class:`Mission` for ``"search"``,
    :class:`~.sample.SampleMission` for ``"sample"``), with :class:`Mission`'s parameters."""
    cls = MISSIONS[cfg.mission]
    return cls(world, cfg, rng, **kw)


def run_mission(world, cfg: MissionConfig, rng: np.random.Generator, **kw) -> MissionResult:
    """Simulate one adaptive mission to its end (:func:`make_mission`; see :class:`Mission`
    for the parameters)."""
    m = make_mission(world, cfg, rng, **kw)
    while m.step():
        pass
    return m.result()
