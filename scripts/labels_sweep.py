"""Development sweeps for issue #28 (labels that pay): the labels experiment with extra
MissionConfig fields, on the development seeds unless told otherwise.

    python scripts/labels_sweep.py OUT FAMILY [dev|heldout|FIRST,COUNT] [KEY=VALUE ...]
        [--arms none,ebrm/beta,ebrm/hier] [--kbps 13.2,1.65,0.825] [--missions 2]
"""

import ast
import sys
from pathlib import Path

from reefscout.experiments.labels import DEV_SEEDS, HELDOUT_SEEDS, Arm, run_labels


def main(argv):
    out, family, which, *rest = argv
    opts = {"--arms": "none,ebrm/beta,ebrm/hier,recent/beta,diversity/beta",
            "--kbps": "13.2,1.65,0.825", "--missions": "2", "--variation": "0"}
    mission = {}
    it = iter(rest)
    for a in it:
        if a in opts:
            opts[a] = next(it)
        else:
            k, v = a.split("=", 1)
            try:
                mission[k] = ast.literal_eval(v)
            except (ValueError, SyntaxError):
                mission[k] = v
    seeds = {"dev": DEV_SEEDS, "heldout": HELDOUT_SEEDS}.get(which)
    if seeds is None:
        first, count = (int(v) for v in which.split(","))
        seeds = tuple(range(first, first + count))
    kbps = [float(v) * 1000 for v in opts["--kbps"].split(",")]
    arms = []
    for spec in opts["--arms"].split(","):
        if spec == "none":
            arms.append(Arm("none", "beta", kbps[0]))
        else:
            sel, rew = spec.split("/")
            arms += [Arm(sel, rew, b) for b in kbps]
    folder = run_labels(Path(out), family=family, seeds=seeds, arms=arms,
                        missions_per_world=int(opts["--missions"]),
                        variation=float(opts["--variation"]), mission=mission,
                        progress=lambda m: print(m, flush=True))
    print((folder / "table.md").read_text())


if __name__ == "__main__":
    main(sys.argv[1:])
