"""A MissionConfig variant on one world (e.g. the thesis' tektite 2023), paired with the
defaults: the same missions (start cells and generators as ``mission reproduce tables``:
``SeedSequence(seed, spawn_key=(i,))`` for mission ``i``), each flown by the defaults and by
the variant, at each bandwidth; Most Recent beside them for reference.  Writes
``missions.csv`` (one row per mission and arm), ``table.md`` and ``meta.json`` (seed,
version, parameters) to OUT.

    python scripts/one_world_variant.py OUT tektite 2023 exemplar_ties=random --missions 300
        [--kbps 1.65,0.825] [--seed 0]                     # ~8 min on 2 cores
"""

from __future__ import annotations

import argparse
import ast
import csv
import json
import sys
from pathlib import Path

import numpy as np

from reefscout.explore.mission import MissionConfig
from reefscout.explore.simulate import run_mission, survey_baseline
from reefscout.parallel import run_jobs
from reefscout.runinfo import run_metadata
from reefscout.world import generate_world

CHUNK = 25


def _chunk(params, rng):
    """Missions ``i0 .. i0 + n - 1``, each flown by every arm from the same generator:
    ``[(survey's targets found, {arm: targets found}), ...]``."""
    preset, world_seed, seed, arms, i0, n = params
    world = generate_world(preset, world_seed)
    cfgs = {name: MissionConfig(**arm) for name, arm in arms.items()}
    out = []
    for i in range(i0, i0 + n):
        def g(i=i):
            return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
        survey = survey_baseline(world, next(iter(cfgs.values())), g()).found
        out.append((survey, {name: run_mission(world, c, g()).found
                             for name, c in cfgs.items()}))
    return out


def _interval(d: np.ndarray) -> str:
    half = 1.96 * d.std(ddof=1) / np.sqrt(len(d))
    return f"{d.mean():+.1f} [{d.mean() - half:+.1f}, {d.mean() + half:+.1f}]"


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("preset")
    ap.add_argument("world_seed", type=int)
    ap.add_argument("variant", nargs="+", help="MissionConfig fields K=V")
    ap.add_argument("--missions", type=int, default=300)
    ap.add_argument("--kbps", default="1.65,0.825")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    variant = {}
    for kv in a.variant:
        k, _, v = kv.partition("=")
        try:
            variant[k] = ast.literal_eval(v)
        except (ValueError, SyntaxError):
            variant[k] = v
    MissionConfig(**variant)  # refuse a bad field before flying anything
    kbps = [float(v) for v in a.kbps.split(",")]
    arms = {}
    for b in kbps:
        arms[f"ebrm@{b:g}"] = {"selector": "ebrm", "bandwidth_bps": b * 1000}
        arms[f"ebrm+variant@{b:g}"] = {"selector": "ebrm", "bandwidth_bps": b * 1000, **variant}
        arms[f"recent@{b:g}"] = {"selector": "recent", "bandwidth_bps": b * 1000}
    jobs = [(a.preset, a.world_seed, a.seed, arms, i0, min(CHUNK, a.missions - i0))
            for i0 in range(0, a.missions, CHUNK)]
    res = run_jobs(_chunk, jobs, seed=a.seed,
                   progress=lambda d, t: print(f"{d}/{t} chunks", file=sys.stderr, flush=True))
    missions = [m for chunk in res for m in chunk]
    found = {name: [(m[1][name], m[0]) for m in missions] for name in arms}
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "missions.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["arm", "mission", "found", "survey_found"])
        for name, rows in found.items():
            w.writerows([name, i, f, s] for i, (f, s) in enumerate(rows))
    lines = [f"{a.preset} {a.world_seed}, {a.missions} missions per arm, variant {variant}",
             "", "| kbit/s | EBRM | EBRM + variant | Most Recent | variant minus EBRM (points) |",
             "|---|---|---|---|---|"]
    for b in kbps:
        e, v, m = (np.asarray(found[f"{k}@{b:g}"], float) for k in ("ebrm", "ebrm+variant",
                                                                      "recent"))
        base = e[:, 1].mean()
        gain = [100 * (x[:, 0].mean() - base) / base for x in (e, v, m)]
        lines.append(f"| {b:g} | {gain[0]:.1f} | {gain[1]:.1f} | {gain[2]:.1f} | "
                     f"{_interval(100 * (v[:, 0] - e[:, 0]) / base)} |")
    (a.out / "table.md").write_text("\n".join(lines) + "\n")
    (a.out / "meta.json").write_text(json.dumps(run_metadata(a.seed, {
        "preset": a.preset, "world_seed": a.world_seed, "variant": variant,
        "missions": a.missions, "kbps": kbps, "command": " ".join(sys.argv)}), indent=1))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
