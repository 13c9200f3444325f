"""What the one chosen query does at 0.825 kbit/s (issue #28): EBRM's second query against
Most Recent's, mission by mission, on a family of development worlds.

At 0.825 kbit/s the first label is about the first image (sent at t = 0 by every selector),
the second is the one chosen (at ~485 s, arriving at ~970 s) and the third arrives too late
to matter.  For each selector this prints, over its missions: how often the second image is
answered "yes", the targets found after a "yes" and after a "no", the share of target
locations among the cells visited once the second label is in, and the true rate (target
locations per unit of class, over the cells seen) of the class the robot believes best once
it has both labels, beside the best class's and the site's.  Then, per true class of
EBRM's candidates at that decision (pure: >= 90 % one class): EBRM's p(yes), its score
relative to the best candidate's, and how often it was chosen.

    python scripts/labels_second_query.py --family booby --seeds 1000-1063   # ~2 min

Seeds 1000-1127 are development worlds (docs/labels.md); nothing reported as a result is
measured on them.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from reefscout.explore.config import MissionConfig
from reefscout.explore.query import EBRMSelector, _p_yes
from reefscout.explore.simulate import make_mission
from reefscout.world.reef import generate_world, preset


class _Logged(EBRMSelector):
    """EBRM, keeping each decision's candidates, scores and p(yes)."""

    def __init__(self):
        super().__init__()
        self.log = []

    def select(self, ctx, rng):
        d = super().select(ctx, rng)
        self.log.append((d, [float(ctx.z[c].max()) for c in d.candidates],
                         [_p_yes(ctx.model, ctx.z[c]) for c in d.candidates]))
        return d


def _fly(world, selector: str, kbps: float, ws: int, i: int, seed: int) -> dict | None:
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(ws, i)))
    logged = _Logged() if selector == "ebrm" else None
    m = make_mission(world, MissionConfig(selector=selector, bandwidth_bps=kbps * 1000), rng,
                     selector=logged)
    belief = None
    while m.step():
        if belief is None and m.n_labels() >= 2:
            belief = np.array(m.model.mean, float)
    q = m.queries
    if belief is None or len(q) < 2 or q[1]["label"] is None:
        return None
    seen = m.visited
    Z, t = m.Z_obs[seen], m.truth_targets[seen]
    rate = (Z * t[:, None]).sum(0) / np.maximum(Z.sum(0), 1e-12)  # per class, seen cells
    times, cells = np.asarray(m.path_times), np.asarray(m.path_cells)
    after = cells[times >= q[1]["label_s"]]
    r, c = q[1]["cell"]
    names = [k.name for k in world.config.classes]
    cands = []
    sent = [e for e in logged.log if e[0].index is not None] if logged is not None else []
    if len(sent) > 1:  # the candidates of the decision that sent the second query
        d, purity, p_yes = sent[1]
        score = np.maximum(d.evoi, d.avoi)
        for j, o in enumerate(d.candidates):
            rr, cc = m.obs_cells[o]
            cands.append((names[int(np.argmax(world.fractions[rr, cc]))], purity[j] >= 0.9,
                          p_yes[j], score[j] / max(score.max(), 1e-12), o == d.index))
    return dict(found=m.result().found, y=q[1]["label"], cands=cands, cell=(int(r), int(c)),
                cls=names[int(np.argmax(world.fractions[r, c]))],
                after=float(m.truth_targets[after[:, 0], after[:, 1]].mean())
                if len(after) else np.nan,
                believed=float(rate[int(np.argmax(belief))]), best=float(rate.max()),
                site=float((Z.mean(0) * rate).sum()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--family", default="booby")
    ap.add_argument("--seeds", default="1000-1063", help="world seeds, FIRST-LAST")
    ap.add_argument("--missions", type=int, default=2, help="start cells per world")
    ap.add_argument("--kbps", type=float, default=0.825)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    lo, hi = (int(v) for v in a.seeds.split("-"))
    rows: dict[str, list[dict]] = {"ebrm": [], "recent": []}
    for ws in range(lo, hi + 1):
        world = generate_world(preset(a.family), ws)
        for i in range(a.missions):
            for sel in rows:
                r = _fly(world, sel, a.kbps, ws, i, a.seed)
                if r is not None:
                    rows[sel].append(r)
    print(f"{a.family}, world seeds {lo}-{hi}, {a.missions} start cells each, {a.kbps} kbit/s; "
          "the second (chosen) query")
    print("| selector | answer | missions | targets found | target share after it | true rate "
          "of the class believed best (best class / site) |")
    print("|---|---|---|---|---|---|")
    for sel, rr in rows.items():
        for y in (1.0, 0.0):
            s = [r for r in rr if r["y"] == y]
            if not s:
                continue
            print(f"| {sel} | {'yes' if y else 'no'} | {len(s)} | "
                  f"{np.mean([r['found'] for r in s]):.1f} | "
                  f"{np.nanmean([r['after'] for r in s]):.3f} | "
                  f"{np.mean([r['believed'] for r in s]):.3f} "
                  f"({np.mean([r['best'] for r in s]):.3f} / "
                  f"{np.mean([r['site'] for r in s]):.3f}) |")
        cls = {}
        for r in rr:
            cls[r["cls"]] = cls.get(r["cls"], 0) + 1
        mix = ", ".join(f"{k} {v / len(rr):.0%}" for k, v in sorted(cls.items(),
                                                                  key=lambda kv: -kv[1]))
        print(f"| {sel} | all | {len(rr)} | {np.mean([r['found'] for r in rr]):.1f} | "
              f"answered yes {np.mean([r['y'] for r in rr]):.0%} | the image's class: {mix} |")
    print("\nthe second images' cells (one world: how much its result hangs on a few images)\n")
    for sel, rr in rows.items():
        asked: dict[tuple, list] = {}
        for r in rr:
            asked.setdefault(r["cell"], []).append(r["y"])
        top = sorted(asked.items(), key=lambda kv: -len(kv[1]))[:3]
        print(f"- {sel}: {len(asked)} distinct cells in {len(rr)} missions; most asked: "
              + ", ".join(f"{c} x{len(v)} ({int(sum(v))} yes)" for c, v in top))
    groups: dict[tuple, list] = {}
    for r in rows["ebrm"]:
        for name, pure, p, rel, chosen in r["cands"]:
            groups.setdefault((name, "pure" if pure else "mixed"), []).append((p, rel, chosen))
    print("\nEBRM's candidates at the second decision, by true class\n")
    print("| class | image | candidates | p(yes) | score / best score | chosen |")
    print("|---|---|---|---|---|---|")
    for (name, kind), v in sorted(groups.items()):
        v = np.array(v, float)
        print(f"| {name} | {kind} | {len(v)} | {v[:, 0].mean():.2f} | {v[:, 1].mean():.2f} | "
              f"{v[:, 2].mean():.0%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
