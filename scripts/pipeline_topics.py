"""What a learned map's topics hold after one full-pipeline mission: per topic its mapped
cells, the share of them that are target cells (a sea fan in the cell, and by the image
rule) and the habitat classes under it; then each class's target share.  For reading why a
learned map does better or worse than ground-truth semantics (docs/guide/world.md).

    python scripts/pipeline_topics.py --seed 20 --textures real     # ~1.5 min
"""

from __future__ import annotations

import argparse

import numpy as np

from reefscout.explore import MissionConfig
from reefscout.explore.mission import mission_targets
from reefscout.explore.pipeline import PerceptionPipeline
from reefscout.explore.simulate import run_mission
from reefscout.world import generate_world


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=20, help="mission seed (as in the tables)")
    ap.add_argument("--world", default="booby")
    ap.add_argument("--textures", default="real", choices=("real", "procedural"))
    ap.add_argument("--kbps", type=float, default=3.3)
    a = ap.parse_args()
    world = generate_world(a.world, 2023)
    cfg = MissionConfig(duration_s=1500.0, bandwidth_bps=a.kbps * 1000, selector="ebrm")
    extra = {"textures": "real"} if a.textures == "real" else {}
    pipe = PerceptionPipeline(world, rng=np.random.default_rng([a.seed, 1]), keep_images=False,
                              hard=True, **extra)
    res = run_mission(world, cfg, np.random.default_rng(a.seed), semantic_map=pipe)
    Z = pipe.current()
    seen = Z.sum(-1) > 0
    top, image_rule, names = Z.argmax(-1), mission_targets(world, cfg), world.class_names
    print(f"found {res.found}; {int(seen.sum())} cells mapped")
    for t in np.unique(top[seen]):
        m = seen & (top == t)
        cls = np.bincount(world.cell_labels[m], minlength=len(names)) / m.sum()
        print(f"topic {t}: {int(m.sum()):5d} cells, target cells {world.targets[m].mean():.3f}, "
              f"by the image rule {image_rule[m].mean():.3f}; classes "
              + ", ".join(f"{n} {c:.2f}" for n, c in zip(names, cls, strict=True) if c > 0.05))
    for i, n in enumerate(names):
        m = seen & (world.cell_labels == i)
        if m.any():
            print(f"class {n}: {int(m.sum())} cells, target cells {world.targets[m].mean():.3f}")


if __name__ == "__main__":
    main()
