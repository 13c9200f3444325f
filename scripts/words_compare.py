"""Which visual words: the first version's (hue + intensity on a 32-px thumbnail) against the
default (CIELAB chroma + lightness, LBP texture, metric patches of a quarter cell) and its
ablations, by ``map segment``'s protocol on real labelled imagery and by the mapping survey on
synthetic worlds.

The held-out sets were fixed before any measurement:

* real: the TagLab 2014 orthomosaic crop (../shared/data/taglab) cut into four 500 x 500 px
  quadrants; the words were chosen on the top two (``--split dev``), and are reported on the
  bottom two (``--split held-out``), sampler seeds 0-2;
* synthetic: booby worlds with seeds from ``SeedSequence(7)`` (4 worlds; the README's mapping
  figures used ``SeedSequence(0)``), raw frames, 150 frames, one sampler seed.

    python scripts/words_compare.py --split held-out          # ~15 min on 2 cores
    python scripts/words_compare.py --split dev --no-synthetic
    python scripts/words_compare.py --split dev --synthetic-seed 11 --words "texture_scale=(2,1)"

``--words K=V ...`` scores that one setting of ``WordExtractor`` instead of the table's
variants; ``--synthetic-seed 11`` draws the synthetic worlds from ``SeedSequence(11)``, the
development worlds of later choices (7 holds the held-out ones).
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
import time

import numpy as np

from reefscout.data import shared_data_dir
from reefscout.experiments.segment import segment_image
from reefscout.world.mosaic import load_taglab_2014_crop

VARIANTS = {
    "first version (hue, intensity)": {"colour": "hue", "texture": False, "patch_m": None},
    "default (relative chroma, lightness, texture)": {},
    "default with absolute chroma": {"relative_chroma": False},
    "default without texture": {"texture": False},
    "default without ORB": {"use_orb": False},
}
QUADRANTS = {"dev": (0, 1), "held-out": (2, 3)}


def taglab_quadrants(which) -> list[tuple[np.ndarray, np.ndarray]]:
    rgb, lab = load_taglab_2014_crop(shared_data_dir())
    out = []
    for q in which:
        r, c = divmod(q, 2)
        sl = (slice(500 * r, 500 * r + 500), slice(500 * c, 500 * c + 500))
        out.append((rgb[sl], lab[sl]))
    return out


def real_scores(words: dict, images, seeds=(0, 1, 2)) -> dict[str, tuple[float, float]]:
    """Mean AMI per method and the topic model's paired margin over k-means (mean over
    images of the per-image means over seeds)."""
    per = [[segment_image(im, m, seed=s, words=words).ami for s in seeds] for im, m in images]
    res = {k: float(np.mean([np.mean([r[k] for r in rows]) for rows in per]))
           for k in per[0][0]}
    return res


def synthetic_scores(words: dict, n_worlds: int = 4, seed: int = 7) -> float:
    from reefscout.experiments.semantics import survey_job

    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n_worlds)]
    params = {"preset": "booby", "water": "coastal", "frames": 150, "sweeps": 8, "every": 150,
              "corrected": False, "words": words}
    return float(np.mean([survey_job({**params, "world_seed": ws}, None)["ami_topic_model"]
                          for ws in seeds]))


def _literal(v: str):
    try:
        return ast.literal_eval(v)
    except (ValueError, SyntaxError):
        return v


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", choices=sorted(QUADRANTS), default="held-out")
    ap.add_argument("--no-synthetic", action="store_true")
    ap.add_argument("--json", help="also write the rows here")
    ap.add_argument("--words", nargs="+", metavar="K=V",
                    help="score this WordExtractor setting only (values as Python literals)")
    ap.add_argument("--synthetic-seed", type=int, default=7,
                    help="SeedSequence of the synthetic worlds (7: held out; 11: development)")
    a = ap.parse_args()
    if shared_data_dir() is None:
        print("needs ../shared/data (the TagLab crop and its labels)")
        return 1
    images = taglab_quadrants(QUADRANTS[a.split])
    rows = []
    variants = VARIANTS
    if a.words:
        kv = [w.partition("=") for w in a.words]
        variants = {" ".join(a.words): {k: _literal(v) for k, _, v in kv}}
    for name, words in variants.items():
        t0 = time.perf_counter()
        r = real_scores(words, images)
        if not a.no_synthetic:
            r["synthetic booby (topic model)"] = synthetic_scores(words,
                                                                  seed=a.synthetic_seed)
        rows.append({"words": name, **r, "seconds": time.perf_counter() - t0})
        print(f"{name:38s} " + "  ".join(f"{k} {v:.3f}" for k, v in r.items()), flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"split": a.split, "synthetic_seed": a.synthetic_seed, "rows": rows},
                      fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
