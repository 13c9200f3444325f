"""The shipped (rendered-frame) ORB vocabulary against one built from the real Sea-thru and
FLSea frames in ../shared/data, by ``map segment``'s protocol on (a) the TagLab 2014
orthomosaic crop with its labels (a real labelled photo, not used to build the vocabulary)
and (b) eight rendered booby frames with their true labels (the synthetic check).

    python scripts/vocab_compare.py          # prints one line per vocabulary and image set
"""

from __future__ import annotations

import sys

import numpy as np

from reefscout.camera import CameraIntrinsics
from reefscout.data import shared_data_dir
from reefscout.experiments.segment import segment_image
from reefscout.io import load_image, load_label_raster
from reefscout.semantics.vocabulary import build_vocabulary, image_descriptors
from reefscout.world import Renderer, generate_world, survey_trajectory
from reefscout.world.mosaic import TAGLAB_2014_CROP


def main() -> int:
    d = shared_data_dir()
    if d is None:
        print("needs ../shared/data")
        return 1
    train = sorted((d / "seathru" / "images").glob("*.png")) + sorted(
        (d / "flsea" / "rgb").glob("*.tiff"))
    desc = np.concatenate([image_descriptors(load_image(p)) for p in train])
    real = build_vocabulary(desc, 256, np.random.default_rng(0))
    rgb = load_image(d / "taglab" / "2014_RGB_cropped_2.png")
    lab = load_label_raster(d / "taglab" / "2014_label.png").labels
    lab = lab[TAGLAB_2014_CROP][::2, ::2]
    w = generate_world("booby", 2023)
    r = Renderer(w, "coastal", CameraIntrinsics.from_fov(480, 360, 60))
    tr = survey_trajectory(w, 40)
    g = np.random.default_rng(0)
    frames = [r.render(tr.pose(i), g) for i in range(0, 40, 5)]
    for name, v in (("shipped (rendered frames)", None), ("Sea-thru + FLSea", real)):
        t = [segment_image(rgb, lab, seed=s, vocabulary=v).ami for s in (0, 1, 2)]
        b = [segment_image(f.image, f.truth.labels + 1, seed=0, vocabulary=v).ami
             for f in frames]
        for what, rows in (("TagLab 2014 crop, 3 seeds", t), ("8 booby frames", b)):
            print(f"{name:28s} {what:26s} " + "  ".join(
                f"{k} {np.mean([x[k] for x in rows]):.3f}" for k in rows[0]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
