"""Topic-model settings on booby surveys: AMI against LDA/k-means and topic counts per seed
(session-3 measurement behind #4's note).

    python scripts/semantics_sweep.py --configs default,radius2 --seed-set 1 --seeds 3 --frames 100

``--seed-set 1`` is the development set used to pick a setting; ``--seed-set 0`` gives the
world seeds of ``reefscout map reproduce`` (the held-out evaluation).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from reefscout.experiments.semantics import survey_job

CONFIGS = {"default": {},  # min_topic_words = 30; "noprune" (0) was the default before
           "radius2": {"radius": 2}, "alpha0.3": {"alpha": 0.3},
           "alpha0.1": {"alpha": 0.1}, "beta0.2": {"beta": 0.2}, "beta2": {"beta": 2.0},
           "gamma1": {"gamma": 1.0}, "gamma0.2": {"gamma": 0.2},
           "hdp": {"prior": "hdp", "alpha": 5.0, "gamma": 400.0},
           "prune20": {"min_topic_words": 20}, "prune50": {"min_topic_words": 50},
           "prune100": {"min_topic_words": 100}, "prune200": {"min_topic_words": 200},
           "prune30": {"min_topic_words": 30}, "noprune": {"min_topic_words": 0}}
WORDS = {"sat0": {"min_saturation": 0}, "sat32": {"min_saturation": 32},
         "sat64": {"min_saturation": 64}}  # the default gate is 64


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", default="default")
    ap.add_argument("--seed-set", type=int, default=1)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--every", type=int, default=25)
    ap.add_argument("--model-seeds", type=int, default=1, help="sampler seeds per world")
    ap.add_argument("--corrected", action="store_true", help="DeepSeeColor-corrected frames")
    a = ap.parse_args()
    seeds = [int(s.generate_state(1)[0])
             for s in np.random.SeedSequence(a.seed_set).spawn(a.seeds)]
    for name in a.configs.split(","):
        for ws, ms in ((w, m) for w in seeds for m in range(a.model_seeds)):
            r = survey_job({"preset": "booby", "water": "coastal", "frames": a.frames,
                            "sweeps": 8, "every": a.every, "corrected": a.corrected,
                            "world_seed": ws, "model_seed": ms, "model": CONFIGS.get(name, {}),
                            **({"words": WORDS[name]} if name in WORDS else {})}, None)
            print(json.dumps({"config": name, "world_seed": ws, "model_seed": ms,
                              "ami": r["ami_topic_model"],
                              "ami_lda": r["ami_lda"], "ami_kmeans": r["ami_kmeans"],
                              "topics": r["n_topics"], "topics_1pct": r["n_significant"],
                              "topics_over_time": [c[2] for c in r["curve"]],
                              "topics_1pct_over_time": [c[3] for c in r["curve"]]}),
                  flush=True)


if __name__ == "__main__":
    main()
