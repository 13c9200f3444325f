"""How much does the choice of one query matter?  (session-4 measurement behind #7's note)

    python scripts/query_oracle.py --missions 60 --bandwidth-kbps 0.825 --prior 1,9
    python scripts/query_oracle.py --missions 60 --image-targets 2.9,2.2

At 0.825 kbit/s a 1500 s mission gets the forced first image's label at 485 s and one *chosen*
label at 970 s (the next arrives at 1455 s, too late to matter).  For each mission this stops
at that choice, forks the mission once per EBRM candidate (the kappa class exemplars, the most
recent image, kappa - 1 random ones; Sec. 6.5.1), forces that candidate and runs the fork to
the end.  It prints, over missions, the targets found when the choice is EBRM's, Most
Recent's, Semantic Diversity's, a random candidate's (the mean) and the best candidate's in
hindsight (an upper bound for any selector choosing among these candidates), and how often
EBRM's pick is within one target of the best.
"""

from __future__ import annotations

import argparse
import copy

import numpy as np

from reefscout.experiments.explore import WORLD_SEED, _mission_rng
from reefscout.explore.mission import Mission, MissionConfig, survey_baseline
from reefscout.explore.query import (
    EBRMSelector,
    MostRecent,
    QueryContext,
    QueryDecision,
    SemanticDiversity,
)
from reefscout.parallel import run_jobs
from reefscout.world.reef import generate_world


class _Forced:
    """Send ``index`` at the next decision, then behave as Most Recent."""

    def __init__(self, index: int):
        self.index = index

    def select(self, ctx, rng):
        if self.index is not None:
            i, self.index = self.index, None
            return QueryDecision(i)
        return MostRecent().select(ctx, rng)


def _run_to_end(m: Mission) -> int:
    while m.step():
        pass
    return m.result().found


def _one(params, rng):
    world_name, world_seed, cfg, seed, i = params
    world = generate_world(world_name, world_seed)
    m = Mission(world, cfg, _mission_rng(seed, i))
    while not (len(m.queries) == 1 and m.link.idle(m.t)):  # up to the first chosen query
        if not m.step():
            return None
    m.pending = m._take_labels(m.t) or m.pending  # as step() would
    m._refresh()
    ctx = QueryContext(m.t, m._obs_z(), np.array(m.available), m.model, m._valuation(m.t),
                       m.n_sent)
    g = np.random.default_rng(i)
    ebrm = EBRMSelector(cfg.ebrm_samples)
    cands = ebrm.candidates(ctx, g)
    u = g.random((ebrm.n_samples, ctx.model.k)).clip(1e-6, 1 - 1e-6)
    base = float(ctx.valuation.best_values(ctx.model.sample(0, quantiles=u)).mean())
    score = [max(ebrm.evoi(ctx, ctx.z[c]), ebrm.avoi(ctx, ctx.z[c], u, base)) for c in cands]
    picks = {"EBRM": cands[int(np.argmax(score))],
             "Most Recent": MostRecent().select(ctx, g).index,
             "Sem. Diversity": SemanticDiversity().select(ctx, g).index}
    found = {}
    for c in set(cands) | set(picks.values()):
        fork = copy.deepcopy(m, {id(world): world})
        fork.selector = _Forced(c)
        found[c] = _run_to_end(fork)
    survey = survey_baseline(world, cfg, _mission_rng(seed, i)).found
    info = []  # per candidate: found, its label, its majority class (world order), EBRM rank
    rank = np.argsort(np.argsort(-np.asarray(score)))
    for j, c in enumerate(cands):
        cell = m.obs_cells[c]
        info.append((found[c], int(m.truth_targets[cell]),
                     int(np.argmax(world.fractions[cell])), int(rank[j])))
    return dict(survey=survey, cands=[found[c] for c in cands],
                picks={k: found[v] for k, v in picks.items()}, info=info,
                first=(int(m.queries[0]["label"] or 0),
                       int(np.argmax(world.fractions[m.queries[0]["cell"]]))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", type=int, default=60)
    ap.add_argument("--bandwidth-kbps", type=float, default=0.825)
    ap.add_argument("--prior", default="1,1")
    ap.add_argument("--world", default="tektite")
    ap.add_argument("--world-seed", type=int, default=WORLD_SEED)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--image-targets", default=None,
                    help="W,H in m: image-scale targets (MissionConfig.image_targets)")
    a = ap.parse_args()
    prior = tuple(float(v) for v in a.prior.split(","))
    img = None if a.image_targets is None else tuple(float(v) for v in
                                                     a.image_targets.split(","))
    cfg = MissionConfig(selector="ebrm", bandwidth_bps=a.bandwidth_kbps * 1000, prior=prior,
                        image_targets=img)
    jobs = [(a.world, a.world_seed, cfg, a.seed, i) for i in range(a.missions)]
    rows = [r for r in run_jobs(_one, jobs, seed=a.seed, backend="process") if r]
    surv = np.mean([r["survey"] for r in rows])

    def report(name, vals):
        v = 100 * (np.asarray(vals, float) - [r["survey"] for r in rows]) / surv
        half = 1.96 * v.std(ddof=1) / np.sqrt(len(v))
        print(f"{name:>16}: {v.mean():6.1f} % [{v.mean() - half:.1f}, {v.mean() + half:.1f}]")

    print(f"{len(rows)} missions, {a.world} seed {a.world_seed}, {a.bandwidth_kbps} kbit/s, "
          f"prior Beta{prior}; % more targets than the survey when the first chosen query is")
    for k in ("EBRM", "Most Recent", "Sem. Diversity"):
        report(k, [r["picks"][k] for r in rows])
    report("random candidate", [np.mean(r["cands"]) for r in rows])
    report("best in hindsight", [max(r["cands"]) for r in rows])
    report("worst candidate", [min(r["cands"]) for r in rows])
    names = generate_world(a.world, a.world_seed).class_names
    print("by the candidate's majority class and label: mean % over the survey (count)")
    for k, name in enumerate(names):
        for y in (0, 1):
            v = [100 * (f - r["survey"]) / surv for r in rows for f, yy, kk, _ in r["info"]
                 if kk == k and yy == y]
            if v:
                print(f"  {name:>9} label {y}: {np.mean(v):6.1f} ({len(v)})")
    top = [r["info"][[i[3] for i in r["info"]].index(0)] for r in rows]
    print("EBRM's picks by class:", {names[k]: sum(t[2] == k for t in top)
                                     for k in range(len(names))},
          "positive:", sum(t[1] for t in top))
    print("first label (forced):", {f"{names[k]} {y}": sum(r["first"] == (y, k) for r in rows)
                                    for k in range(len(names)) for y in (0, 1)
                                    if any(r["first"] == (y, k) for r in rows)})
    near = np.mean([r["picks"]["EBRM"] >= max(r["cands"]) - 1 for r in rows])
    print(f"EBRM's pick within one target of the best candidate in {100 * near:.0f} % of missions")


if __name__ == "__main__":
    main()
