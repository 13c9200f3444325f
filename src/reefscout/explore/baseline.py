"""The pre-planned survey every adaptive mission is compared with (Sec. 6.5.2)."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from .config import MissionConfig, MissionResult, step_time
from .survey import extend_survey, random_start, survey_path, survey_spec
from .truth import mission_targets

__all__ = ["survey_baseline", "survey_from"]


def survey_baseline(world, cfg: MissionConfig, rng: np.random.Generator) -> MissionResult:
    """The pre-planned survey of the same duration from the same random start: the coarse
    survey then the dense one (Sec. 6.5.2's path), truncated at T; if that ends before T (the
    longer missions), further passes over the dense survey's area with legs offset between
    the earlier ones (van der Corput fractions of the leg spacing) keep it seeing new cells.
    For sample selection the baseline samples once every ``baseline_sample_period_s``."""
    return survey_from(world, cfg, random_start(world, rng))


def survey_from(world, cfg: MissionConfig, start: tuple[int, int],
                strip: tuple[int, int] | None = None) -> MissionResult:
    """:func:`survey_baseline` from a given ``start`` cell; ``strip = (i, n)``: robot ``i`` of
    a fleet of ``n`` flies its strip of the surveys (:func:`.survey.rect_cells`)."""
    coarse, dense = survey_spec(world, cfg)
    path, _ = survey_path(world, start, coarse, dense, strip)
    path = extend_survey(world, cfg, path, dense, strip)
    targets = mission_targets(world, cfg)
    t, pos = 0.0, start
    seen = {start}
    cells, times, found_t, samples = [start], [0.0], [], []
    next_sample = cfg.baseline_sample_period_s
    if cfg.mission == "search" and targets[start]:
        found_t.append(0.0)
    for cell in map(tuple, path):
        dt = step_time(pos, cell, cfg, world.grid.cell_m)
        if t + dt > cfg.duration_s:
            break
        t += dt
        pos = cell
        cells.append(cell)
        times.append(t)
        if cfg.mission == "search" and cell not in seen and targets[cell]:
            found_t.append(t)
        seen.add(cell)
        if cfg.mission == "sample" and t >= next_sample and len(samples) < cfg.sample_budget:
            next_sample += cfg.baseline_sample_period_s
            if cell not in samples:
                samples.append(cell)
                if targets[cell]:
                    found_t.append(t)
    return MissionResult(len(found_t), found_t, np.array(cells), np.array(times),
                         samples=samples, config=asdict(cfg))
