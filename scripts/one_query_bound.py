"""How much can one chosen query be worth at 0.825 kbit/s?  An upper bound for any selector
(issue #28), over a family of worlds.

At 0.825 kbit/s a 50 kB image takes 485 s, so a 1500 s mission gets three labels: the first
image's (sent at t = 0, when it is the only image: every selector sends it), one *chosen*
image's at ~970 s, and a third at ~1455 s, too late to change anything.  So the selectors
differ in one decision.  Per mission:

- the real selectors (EBRM, Most Recent, Semantic Diversity) fly their own missions from the
  same start cell (exactly the arms of ``mission reproduce labels``);
- EBRM's mission is flown up to that decision and forked once per EBRM candidate (Sec.
  6.5.1: the class exemplars, the most recent image and kappa - 1 random ones), each fork
  sending its candidate at once and then choosing as Most Recent does.

The best candidate in hindsight bounds what any selector choosing among them can gain.
Gains are ``100 (found - survey) / mean(survey)`` against the survey from the same start
cell; intervals are 95 % over the worlds' means of paired differences.

    python scripts/one_query_bound.py --family booby --out results/one-query-booby
    python scripts/one_query_bound.py --family tektite --seeds 9000-9031

World seeds 9000-9031 were fixed as held-out on 2026-12-24, before this was first run; no
default was chosen on them.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

import reefscout
from reefscout.experiments.output import mean_half
from reefscout.explore.components import make_selector
from reefscout.explore.config import MissionConfig
from reefscout.explore.query import EBRMSelector, MostRecent, QueryDecision
from reefscout.explore.simulate import make_mission, run_mission, survey_baseline
from reefscout.explore.truth import footprint_cells, footprint_mean
from reefscout.parallel import run_jobs
from reefscout.runinfo import run_metadata
from reefscout.world.reef import generate_world, preset


class _Forced:
    """Send EBRM's candidate ``j`` at the next decision, then choose as Most Recent does."""

    needs_valuation = False

    def __init__(self, j: int, ebrm: EBRMSelector):
        self.j, self.ebrm = j, ebrm

    def select(self, ctx, rng):
        if self.j is None:
            return MostRecent().select(ctx, rng)
        cands = self.ebrm.candidates(ctx, rng)  # the same draw as the probe's
        i, self.j = cands[self.j], None
        return QueryDecision(i)  # no value computed: the log shows NaN


class _Decided(Exception):
    pass


class _Probe:
    """At the next decision, take EBRM's decision (from a copy of the generator, as each
    fork will draw its candidates), note which candidate is the most recent image, and
    stop the mission."""

    needs_valuation = True

    def __init__(self, ebrm):
        self.ebrm, self.cands, self.score, self.recent = ebrm, [], [], None

    def select(self, ctx, rng):
        dec = self.ebrm.select(ctx, copy.deepcopy(rng))
        self.cands = dec.candidates
        self.score = np.maximum(dec.evoi, dec.avoi).tolist()
        self.recent = MostRecent().select(ctx, rng).index
        raise _Decided


def _fly(m) -> int:
    while m.step():
        pass
    return m.result().found


def _one_world(params, _rng):
    family, ws, n, seed, kbps = params
    world = generate_world(preset(family), ws)
    base = MissionConfig(selector="ebrm", bandwidth_bps=kbps * 1000, duration_s=1500.0)
    # each cell's image, valued by the world's true target probabilities (Sec. 2.3.4) over
    # its footprint: what a robot that knew every class's target rate would expect to see
    img_rate = footprint_mean(np.asarray(world.target_prob, float),
                              footprint_cells(base.image_targets, world.grid.cell_m))
    out = []
    for i in range(n):
        def rng(i=i):
            return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(ws, i)))

        survey = survey_baseline(world, base, rng()).found
        m = make_mission(world, base, rng())
        while not (len(m.queries) == 1 and m.link.idle(m.t) and m.available.any()):
            if not m.step():
                break
        t_decision = m.t
        probe = copy.deepcopy(m, {id(world): world})
        probe.selector = _Probe(make_selector(base))
        try:
            _fly(probe)
        except _Decided:
            pass
        n_cands = len(probe.selector.cands)
        # each real selector flies its own mission: before the decision they differ only in
        # what their generators drew, after it this is exactly that arm's mission
        found = {name: run_mission(world, dataclasses.replace(base, selector=name), rng()).found
                 for name in ("ebrm", "recent", "diversity")}
        cands, labels = [], []
        for j in range(n_cands):
            fork = copy.deepcopy(m, {id(world): world})
            fork.selector = _Forced(j, make_selector(base))
            cands.append(_fly(fork))
            labels.append(fork.queries[1]["label"])  # what the supervisor answered about it
        pr = probe.selector
        out.append(dict(world_seed=ws, mission=i, survey=survey, t_decision=t_decision,
                        candidates=cands, labels=labels, ebrm_score=pr.score,
                        is_recent=[c == pr.recent for c in pr.cands],
                        true_rate=[float(img_rate[m.obs_cells[c]]) for c in pr.cands],
                        **found))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--family", default="booby")
    ap.add_argument("--seeds", default="9000-9031", help="world seeds, FIRST-LAST")
    ap.add_argument("--missions", type=int, default=2, help="start cells per world")
    ap.add_argument("--kbps", type=float, default=0.825)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="folder for results.json")
    a = ap.parse_args()
    lo, hi = (int(v) for v in a.seeds.split("-"))
    seeds = list(range(lo, hi + 1))
    t0 = time.perf_counter()
    jobs = [(a.family, ws, a.missions, a.seed, a.kbps) for ws in seeds]
    rows = [r for res in run_jobs(_one_world, jobs, seed=a.seed, backend="process")
            for r in res]
    surv = np.array([r["survey"] for r in rows], float)
    scale = surv.mean()

    def gain(v):
        return 100 * (np.asarray(v, float) - surv) / scale

    arms = {"EBRM": gain([r["ebrm"] for r in rows]),
            "Most Recent": gain([r["recent"] for r in rows]),
            "Semantic Diversity": gain([r["diversity"] for r in rows]),
            "a random candidate (mean)": gain([np.mean(r["candidates"]) for r in rows]),
            "a robot knowing the true rates": gain([r["candidates"][int(np.argmax(
                r["true_rate"]))] for r in rows]),
            "best candidate in hindsight": gain([max(r["candidates"]) for r in rows]),
            "worst candidate": gain([min(r["candidates"]) for r in rows])}
    worlds = np.array([r["world_seed"] for r in rows])

    def per_world(v):
        return np.array([v[worlds == w].mean() for w in seeds])

    print(f"{a.family}, world seeds {lo}-{hi} ({len(seeds)} worlds, {len(rows)} missions), "
          f"{a.kbps} kbit/s; % more targets than the survey (95 % over worlds); the paired "
          "difference to Most Recent in points")
    table = {}
    mr = per_world(arms["Most Recent"])
    for name, g in arms.items():
        m, h = mean_half(per_world(g))
        d, dh = mean_half(per_world(g) - mr)
        table[name] = dict(gain=m, ci95=h, vs_recent=d, vs_recent_ci95=dh)
        print(f"  {name:>28}: {m:+6.1f} [{m - h:+.1f}, {m + h:+.1f}]   vs MR {d:+6.1f} "
              f"[{d - dh:+.1f}, {d + dh:+.1f}]")
    yes = [(f, y) for r in rows for f, y in zip(r["candidates"], r["labels"], strict=True)]
    for y in (1.0, 0.0):
        v = [f for f, yy in yes if yy == y]
        print(f"  candidates answered {'yes' if y else 'no '}: {len(v)}, found {np.mean(v):.1f} "
              f"(survey {scale:.1f})")
    top = [r["labels"][int(np.argmax(r["ebrm_score"]))] for r in rows]
    know = [r["labels"][int(np.argmax(r["true_rate"]))] for r in rows]
    rec = [r["labels"][r["is_recent"].index(True)] for r in rows if any(r["is_recent"])]
    print(f"  answered yes: EBRM's top candidate {np.mean([y == 1 for y in top]):.0%}, the most "
          f"recent {np.mean([y == 1 for y in rec]):.0%}, the true rates' top "
          f"{np.mean([y == 1 for y in know]):.0%}, any candidate "
          f"{np.mean([y == 1 for _, y in yes]):.0%}")
    from scipy.stats import spearmanr

    rho = [spearmanr(r["ebrm_score"], r["candidates"])[0] for r in rows
           if np.ptp(r["ebrm_score"]) > 0 and np.ptp(r["candidates"]) > 0]
    print(f"  Spearman rank correlation of EBRM's value with the targets found, within a "
          f"decision: mean {np.mean(rho):+.2f} over {len(rho)} decisions")
    print(f"  candidates per decision: {np.mean([len(r['candidates']) for r in rows]):.1f}; "
          f"decision at t = {np.mean([r['t_decision'] for r in rows]):.0f} s; "
          f"{time.perf_counter() - t0:.0f} s")
    if a.out:
        a.out.mkdir(parents=True, exist_ok=True)
        params = dict(family=a.family, world_seeds=seeds, missions_per_world=a.missions,
                      kbps=a.kbps)
        (a.out / "meta.json").write_text(json.dumps(run_metadata(a.seed, params), indent=1))
        (a.out / "results.json").write_text(json.dumps(dict(
            command=" ".join(sys.argv), version=reefscout.__version__, seed=a.seed, **params,
            table=table, missions=rows), indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
