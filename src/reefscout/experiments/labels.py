"""Do labels pay?  Issue #28's measurement: target search over *families* of worlds, each arm
(query selector x reward model x bandwidth) beside the robot that gets no label and the
pre-planned survey, with intervals over worlds.

A family is a world preset (its size, habitats and target rates) with the world's seed free
(and optionally concentrations that vary across the site, ``concentration_variation``).
Development seeds (:data:`DEV_SEEDS`) are for choosing; every headline is reported on the
held-out seeds (:data:`HELDOUT_SEEDS`, fixed before any measurement on them).  In world ``w``
mission ``i`` of every arm starts from the same cell as the survey and as every other arm
(seed sequence ``(seed, w, i)``), so differences are paired; the interval of a difference
is over the worlds' mean differences (a site like this, not one site's start cells).

Targets are the image rule by default (``MissionConfig.image_targets``: an answer says
whether the image sent shows a sea fan); gains are ``100 (found - survey) / mean(survey)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..explore.config import MissionConfig
from ..explore.simulate import run_mission, survey_baseline
from ..parallel import run_jobs
from ..world.reef import generate_world, preset
from .output import ExperimentOutput, mean_half

__all__ = ["DEV_SEEDS", "HELDOUT_SEEDS", "Arm", "run_labels"]

#: world seeds for development (choosing defaults, finding failures)
DEV_SEEDS = tuple(range(100, 132))
#: world seeds held out: fixed on 2026-12-17 before any mission was flown on them
HELDOUT_SEEDS = tuple(range(7000, 7032))


@dataclass(frozen=True)
class Arm:
    """One robot variant: query selector, reward model, link bandwidth (bit/s)."""

    selector: str
    reward: str
    bandwidth_bps: float

    @property
    def label(self) -> str:
        if self.selector == "none":
            return "no labels"
        return f"{self.selector}/{self.reward}@{self.bandwidth_bps / 1000:g}"


def default_arms(bandwidths=(13_200.0, 1_650.0, 825.0), selectors=("ebrm", "recent",
                 "diversity"), rewards=("beta", "hier")) -> list[Arm]:
    """The no-label robot, and every selector x reward model x bandwidth."""
    return [Arm("none", "beta", bandwidths[0])] + [
        Arm(s, r, b) for r in rewards for s in selectors for b in bandwidths]


def family_config(family: str, variation: float = 0.0,
                  concentrations: dict[str, float] | None = None):
    """The preset ``family``'s :class:`~reefscout.world.WorldConfig` with concentration
    ``variation`` across the site and the named classes' target ``concentrations`` changed
    (the others keep the preset's)."""
    from dataclasses import replace

    cfg = preset(family)
    if variation:
        cfg = cfg.replace(concentration_variation=variation)
    if concentrations:
        names = [c.name for c in cfg.classes]
        unknown = sorted(set(concentrations) - set(names))
        if unknown:
            raise ConfigError(f"concentrations name {unknown}; {family}'s classes are {names}")
        cfg = cfg.replace(classes=tuple(
            replace(c, target_concentration=float(concentrations[c.name]))
            if c.name in concentrations else c for c in cfg.classes))
    return cfg


def _world(family: str, variation: float, ws: int, concentrations=None):
    return generate_world(family_config(family, variation, dict(concentrations or ())), ws)


def _job(params, rng):
    """All arms on one world: ``{arm label: [found per mission]}`` and the survey's."""
    family, variation, ws, arms, n, seed, base_cfg, conc = params
    world = _world(family, variation, ws, conc)
    out: dict = {"survey": [], "seconds": {}}
    for i in range(n):
        def rng(i=i):  # a fresh sequence per arm: a Generator's spawn() advances its sequence
            return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(ws, i)))

        cfg = MissionConfig(**{**base_cfg, "reward": "beta"})
        out["survey"].append(survey_baseline(world, cfg, rng()).found)
        for arm in arms:
            c = MissionConfig(**{**base_cfg, "selector": arm.selector, "reward": arm.reward,
                                 "bandwidth_bps": arm.bandwidth_bps,
                                 # a fixed prior is the beta model's only
                                 "prior": base_cfg.get("prior", (1.0, 1.0))
                                 if arm.reward == "beta" else (1.0, 1.0)})
            t0 = time.perf_counter()
            res = run_mission(world, c, rng())
            out.setdefault(arm.label, []).append(res.found)
            out["seconds"][arm.label] = out["seconds"].get(arm.label, 0.0) + \
                time.perf_counter() - t0
    return out


def run_labels(out: Path, *, family: str = "tektite", seeds=HELDOUT_SEEDS,
               missions_per_world: int = 2, arms: list[Arm] | None = None,
               variation: float = 0.0, seed: int = 0, mission: dict | None = None,
               concentrations: dict[str, float] | None = None,
               cluster: str | None = None, progress=None) -> Path:
    """Fly every arm on every world of the family; write ``results.csv`` (per arm: gain over
    the survey, and paired differences to the no-label robot and to each baseline selector
    at the same bandwidth and reward model, with 95 % intervals over worlds), ``missions.csv``
    and ``meta.json``.  ``mission``: further :class:`MissionConfig` fields (T, prior, ...);
    ``concentrations``: class name -> target concentration, changing the family's
    (:func:`family_config`: a family whose rich class is another one)."""
    arms = arms or default_arms()
    seeds = [int(s) for s in seeds]
    if len(seeds) < 2:
        raise ConfigError("at least 2 worlds are needed for an interval over worlds")
    if missions_per_world < 1:
        raise ConfigError(f"missions_per_world={missions_per_world}; expected >= 1")
    base_cfg = {"duration_s": 1500.0, **(mission or {})}
    MissionConfig(**{**base_cfg, "reward": "beta"})  # refuse a bad one before flying
    conc = tuple(sorted((concentrations or {}).items()))
    family_config(family, variation, dict(conc))  # refuse unknown classes before flying
    jobs = [(family, float(variation), ws, tuple(arms), missions_per_world, seed, base_cfg,
             conc) for ws in seeds]
    exp = ExperimentOutput(out, "explore-labels", seed, {
        "family": family, "concentration_variation": variation, "world_seeds": seeds,
        "concentrations": dict(conc),
        "missions_per_world": missions_per_world, "mission": base_cfg,
        "arms": [a.__dict__ for a in arms]})
    res = run_jobs(_job, jobs, seed=seed, cluster=cluster,
                   backend="process" if len(jobs) > 1 else "serial",
                   checkpoint=Path(out) / "jobs.sqlite", keys=[repr(j) for j in jobs],
                   progress=(lambda d, t: progress(f"{family}: {d}/{t} worlds"))
                   if progress else None)
    survey = np.array([r["survey"] for r in res], float)  # (worlds, missions)
    scale = survey.mean()
    gain = {a.label: 100 * (np.array([r[a.label] for r in res], float) - survey) / scale
            for a in arms}
    per_world = {k: v.mean(1) for k, v in gain.items()}  # (worlds,)
    none = next((a.label for a in arms if a.selector == "none"), None)
    for a in arms:
        g = per_world[a.label]
        m, h = mean_half(g)
        row = dict(family=family, variation=variation, arm=a.label, selector=a.selector,
                   reward=a.reward, kbps=a.bandwidth_bps / 1000, worlds=len(seeds),
                   missions=missions_per_world * len(seeds), gain_pct=m, gain_ci95=h,
                   seconds_per_mission=float(np.mean([r["seconds"][a.label] for r in res]))
                   / missions_per_world)
        if none is not None and a.label != none:
            d, dh = mean_half(g - per_world[none])
            row.update(vs_no_labels=d, vs_no_labels_ci95=dh)
        if a.selector not in ("recent", "diversity", "none"):
            for other in ("recent", "diversity"):
                lab = Arm(other, a.reward, a.bandwidth_bps).label
                if lab in per_world:
                    d, dh = mean_half(g - per_world[lab])
                    row.update({f"vs_{other}": d, f"vs_{other}_ci95": dh})
        exp.add(**row)
    exp.write_rows("missions.csv", [
        dict(world_seed=w, mission=i, survey=int(sv), **{a.label: int(r[a.label][i])
                                                        for a in arms})
        for w, r in zip(seeds, res, strict=True) for i, sv in enumerate(r["survey"])])
    cols = list(dict.fromkeys(k for row in exp.rows for k in row))
    return exp.save(f"Do labels pay? {family} family ({len(seeds)} worlds"
                    + (f", concentration variation {variation:g}" if variation else "") + ")",
                    notes="gain = 100 (found - survey) / mean(survey), %; vs_*: paired "
                          "difference in points, 95 % interval over worlds' means.",
                    columns=cols)
