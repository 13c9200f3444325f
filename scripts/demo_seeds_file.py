"""Make the demo's shipped seed distribution (``reefscout/experiments/data/demo_seeds.json``)
from the folder of the command it names:

    reefscout mission reproduce pipeline --missions 20 --sources pipeline --seed 0 \
        --reward hier --image-features -o OUT
    python scripts/demo_seeds_file.py OUT/pipeline     # writes the package file, prints it
"""

from __future__ import annotations

import csv
import json
import sys
from datetime import UTC, datetime
from pathlib import Path

DEST = Path(__file__).parents[1] / "src" / "reefscout" / "experiments" / "data" / "demo_seeds.json"


def main(folder: str) -> int:
    folder = Path(folder)
    meta = json.loads((folder / "meta.json").read_text())
    p = meta["parameters"]
    with (folder / "missions.csv").open() as fh:
        rows = [{"seed": int(r["seed"]), "found": int(r["found"]),
                 "survey_found": int(r["survey_found"])}
                for r in csv.DictReader(fh) if r["source"] == "pipeline"]
    commit = meta["git_revision"][:7]  # the code that flew the missions
    out = {"config": {"world": p["world"], "world_seed": p["world_seed"],
                      "bandwidth_kbps": p["bandwidth_kbps"], "selector": p["selector"],
                      "duration_s": p["duration_s"], "source": "pipeline",
                      "reward": p["mission"]["reward"],
                      "image_features": p["mission"]["image_features"]},
           "command": f"reefscout mission reproduce pipeline --missions {len(rows)} "
                      f"--sources pipeline --seed {p['first_seed']} "
                      f"--reward {p['mission']['reward']} --"
                      f"{'image' if p['mission']['image_features'] else 'cell'}-features",
           "commit": commit, "created_utc": datetime.now(UTC).isoformat(
               timespec="seconds"), "rows": rows}
    DEST.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=1))
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
