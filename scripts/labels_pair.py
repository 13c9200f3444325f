"""Two runs of the labels experiment on the same worlds and start cells, compared mission by
mission (issue #28): each arm of run B against the same arm of run A, and run B's EBRM
against run B's baselines, as paired differences with 95 % intervals over the worlds.

    python scripts/labels_pair.py docs/results/answer-rule/booby-bernoulli \
        docs/results/answer-rule/booby-image

Gains are ``100 (found - survey) / mean(survey)`` in %, as ``mission reproduce labels``
writes them; both runs must have flown the same world seeds, start cells and survey.  Arms
flown by one run only are left out, except that run B's EBRM is set against run A's
baselines where B flew none (right where B's change touches only EBRM, e.g. an EBRM-only
option: the baselines' missions do not depend on it).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

from reefscout.experiments.output import mean_half


def _read(folder: Path) -> tuple[list[dict], list[str]]:
    rows = list(csv.DictReader((folder / "missions.csv").open()))
    arms = [k for k in rows[0] if k not in ("world_seed", "mission", "survey")]
    return rows, arms


def _per_world(rows: list[dict], arm: str, scale: float) -> dict[int, float]:
    out: dict[int, list[float]] = {}
    for r in rows:
        g = 100 * (float(r[arm]) - float(r["survey"])) / scale
        out.setdefault(int(r["world_seed"]), []).append(g)
    return {w: float(np.mean(v)) for w, v in out.items()}


def _fmt(d: np.ndarray) -> str:
    m, h = mean_half(d)
    return f"{m:+.1f} [{m - h:+.1f}, {m + h:+.1f}]"


def main(a: str, b: str) -> int:
    ra, arms = _read(Path(a))
    rb, arms_b = _read(Path(b))
    key = [(r["world_seed"], r["mission"], r["survey"]) for r in ra]
    if key != [(r["world_seed"], r["mission"], r["survey"]) for r in rb]:
        raise SystemExit("the two runs did not fly the same worlds and start cells")
    common = [arm for arm in arms_b if arm in arms]
    if not common:
        raise SystemExit("the two runs flew no arm in common")
    scale = float(np.mean([float(r["survey"]) for r in ra]))
    worlds = sorted({int(r["world_seed"]) for r in ra})
    ga = {arm: _per_world(ra, arm, scale) for arm in arms}
    gb = {arm: _per_world(rb, arm, scale) for arm in arms_b}

    def vec(g, arm):
        return np.array([g[arm][w] for w in worlds])

    print(f"A = {a}\nB = {b}\n{len(worlds)} worlds, {len(ra)} missions per arm; gain over the "
          "survey (%); paired differences in points, 95 % over worlds\n")
    print("| arm | A | B | B - A | B: vs Most Recent | B: vs Sem. Div. |")
    print("|---|---|---|---|---|---|")
    for arm in common:
        line = f"| {arm} | {_fmt(vec(ga, arm))} | {_fmt(vec(gb, arm))} | " \
               f"{_fmt(vec(gb, arm) - vec(ga, arm))} |"
        if arm.startswith("ebrm/"):
            rest = arm.split("/", 1)[1]
            for other in ("recent", "diversity"):
                o = f"{other}/{rest}"
                base = gb if o in gb else ga if o in ga else None  # B's, else A's
                line += f" {_fmt(vec(gb, arm) - vec(base, o))} |" if base else " |"
        else:
            line += " | |"
        print(line)
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
