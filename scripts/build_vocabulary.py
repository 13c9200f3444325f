"""Build an ORB vocabulary from image folders or, by default, from rendered synthetic frames.

    python scripts/build_vocabulary.py                       # the shipped default (seed 0)
    python scripts/build_vocabulary.py --images DIR [DIR...] --k 512 --out vocab.npz

The default is reproducible: the same seed gives the same file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from reefscout.io import load_image
from reefscout.semantics.vocabulary import build_vocabulary

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "src/reefscout/semantics/data/" \
    "orb_vocabulary_256.npz"


def rendered_descriptors(seed: int, n_frames: int = 60) -> np.ndarray:
    from reefscout.world import Renderer, generate_world, survey_trajectory

    orb = cv2.ORB_create(nfeatures=500, fastThreshold=10)
    out = []
    for k, (preset, water) in enumerate([("booby", "coastal"), ("tektite", "clear"),
                                         ("small", "hard")]):
        world = generate_world(preset, seed + k)
        r = Renderer(world, water)
        traj = survey_trajectory(world, n_frames // 3)
        rng = np.random.default_rng(seed + k)
        for i in range(len(traj)):
            f = r.render(traj.pose(i), rng)
            grey = cv2.cvtColor((f.image * 255).round().astype(np.uint8), cv2.COLOR_RGB2GRAY)
            _, d = orb.detectAndCompute(grey, None)
            if d is not None:
                out.append(d)
    return np.concatenate(out)


def folder_descriptors(folders: list[Path]) -> np.ndarray:
    orb = cv2.ORB_create(nfeatures=500, fastThreshold=10)
    out = []
    for folder in folders:
        for p in sorted(folder.iterdir()):
            if p.suffix.lower() not in (".png", ".jpg", ".jpeg", ".tif", ".tiff"):
                continue
            img = load_image(p)
            grey = cv2.cvtColor((img * 255).round().astype(np.uint8), cv2.COLOR_RGB2GRAY)
            _, d = orb.detectAndCompute(grey, None)
            if d is not None:
                out.append(d)
    if not out:
        raise SystemExit(f"no ORB features found in {folders}")
    return np.concatenate(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", nargs="*", type=Path, help="image folders (default: render)")
    ap.add_argument("--k", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a = ap.parse_args()
    d = folder_descriptors(a.images) if a.images else rendered_descriptors(a.seed)
    vocab = build_vocabulary(d, a.k, np.random.default_rng(a.seed))
    vocab.save(a.out)
    print(f"{len(d)} descriptors -> {vocab.size} words -> {a.out}")


if __name__ == "__main__":
    main()
