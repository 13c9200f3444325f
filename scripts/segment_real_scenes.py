"""``map segment``'s protocol (issue #26) on eight real frames of ../shared/data (FLSea and
Sea-thru) against our coarse hand annotation of their scene classes
(``reefscout.experiments.scene_labels``): the topic model's AMI beside k-means on each
cell's mean CIELAB colour and LDA on the same cells' words, per frame and as means over a
split (``dev`` for choosing, ``heldout`` for reporting) and sampler seeds.

    python scripts/segment_real_scenes.py --split heldout          # ~1 min
    python scripts/segment_real_scenes.py --split dev --words colour=absolute
    python scripts/segment_real_scenes.py --split all --correct   # DeepSeeColor first, ~3 min
    python scripts/segment_real_scenes.py --split dev --model alpha=0.3   # TopicModelConfig

``--correct``: each frame is first corrected by DeepSeeColor (its defaults, 800 iterations,
seed 0) fitted on the frame and its range map from ../shared/data, as the perception
pipeline would before mapping; the protocol then runs on the corrected image.
"""

from __future__ import annotations

import argparse
import ast
import sys

import numpy as np

from reefscout.data import shared_data_dir
from reefscout.experiments.scene_labels import scene_annotations, scene_image, scene_mask
from reefscout.experiments.segment import segment_image
from reefscout.semantics import TopicModelConfig

METHODS = ("topic model", "k-means (CIELAB)", "LDA")


def _words(items: list[str]) -> dict:
    out = {}
    for it in items:
        k, _, v = it.partition("=")
        try:
            out[k] = ast.literal_eval(v)
        except (ValueError, SyntaxError):
            out[k] = v
    return out


def _corrected(data_dir, annotation) -> np.ndarray:
    from reefscout.color import DeepSeeColor
    from reefscout.io import load_frame

    f = load_frame(data_dir / annotation["file"], data_dir / annotation["range"],
                   resample="nearest")
    dsc = DeepSeeColor(rng=np.random.default_rng(0)).fit(f.image, f.range_m, iters=800,
                                                         valid=f.valid)
    return dsc.correct(f.image, f.range_m, valid=f.valid).J


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=("dev", "heldout", "all"), default="heldout")
    ap.add_argument("--seeds", default="0,1,2", help="sampler seeds, comma separated")
    ap.add_argument("--words", nargs="*", default=[], help="WordExtractor settings K=V")
    ap.add_argument("--model", nargs="*", default=[], help="TopicModelConfig settings K=V")
    ap.add_argument("--correct", action="store_true", help="DeepSeeColor each frame first")
    args = ap.parse_args()
    d = shared_data_dir()
    if d is None:
        print("needs ../shared/data (the FLSea and Sea-thru frames)", file=sys.stderr)
        return 1
    seeds = [int(s) for s in args.seeds.split(",")]
    words = _words(args.words) or None
    model = _words(args.model)
    config = TopicModelConfig(**model) if model else None
    ann = scene_annotations(None if args.split == "all" else args.split)
    print(f"split {args.split}, seeds {seeds}, words {words or 'defaults'}, "
          f"topic model {model or 'defaults'}, "
          f"{'DeepSeeColor-corrected' if args.correct else 'raw'} frames")
    print("| frame | " + " | ".join(METHODS) + " | topics in the map |")
    print("|---" * (len(METHODS) + 2) + "|")
    per = {m: [] for m in METHODS}
    for fid, a in ann.items():
        img, mask = scene_image(d, a), scene_mask(a)
        if args.correct:
            img = _corrected(d, a)
        rows = [segment_image(img, mask, seed=s, words=words, config=config) for s in seeds]
        means = {m: float(np.mean([r.ami[m] for r in rows])) for m in METHODS}
        for m in METHODS:
            per[m].append(means[m])
        # topics in the map: the clusters k-means and LDA are given (the model holds more)
        k = np.mean([len(np.unique(r.topics[r.topics >= 0])) for r in rows])
        print(f"| {fid} | " + " | ".join(f"{means[m]:.3f}" for m in METHODS) + f" | {k:.1f} |",
              flush=True)
    print(f"| **mean of {len(ann)}** | "
          + " | ".join(f"**{np.mean(per[m]):.3f}**" for m in METHODS) + " | |")
    ratio = np.mean(per["topic model"]) / max(np.mean(per["k-means (CIELAB)"]), 1e-9)
    print(f"topic model / k-means: {ratio:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
