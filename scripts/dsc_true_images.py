"""DeepSeeColor against known true colour on three fixed sets of in-air images (issue #26,
item 4), for comparing :class:`~reefscout.color.DSCConfig` variants:

* ``dev``   (choices were made here): the TagLab 2014 crop's top half, a smooth grey scene,
  the same scene with a warm cast x (1.25, 0.95, 0.65), scikit-image's ``chelsea``;
* ``held``  (scored after the dev runs): the TagLab crop's bottom half and scikit-image's
  ``coffee``, ``rocket``, ``astronaut``, ``motorcycle_left``, ``ihc``, ``retina``;
* ``fresh`` (fixed before any run on it): the Sea-thru dataset's balanced frames
  ``3374_red`` and ``4856_neutral`` as true colour with their real range maps, and
  matplotlib's ``grace_hopper``.

Each true image is seen through a water type (``make_scene``: an oblique floor 0.8-8 m with
grey patches near and far, read noise, 8 bits; the Sea-thru frames at their own ranges) and
fitted for 800 iterations (seed 0).  Scores: the grey patches' angle (Eq. 4.3.1) and the MAE
for the oblique scenes, the median per-pixel angle to the truth and the MAE for the frames.

    pip install scikit-image          # its sample images (not a reefscout dependency)
    python scripts/dsc_true_images.py --set dev --residual envelope --intensity brightness
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from reefscout.color import DeepSeeColor, DSCConfig
from reefscout.color.metrics import mae, patch_angular_errors, rgb_angle_deg
from reefscout.color.scenes import make_scene
from reefscout.data import shared_data_dir
from reefscout.io import load_frame, load_image
from reefscout.world.fields import smooth_colour_image


def _read(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def true_images(which: str) -> dict[str, np.ndarray]:
    """The oblique-scene true images of a set (``fresh`` adds the Sea-thru frames itself)."""
    try:
        import skimage
    except ImportError:
        sys.exit("needs scikit-image's sample images: pip install scikit-image")
    sk = Path(skimage.__file__).parent / "data"
    tag = load_image(shared_data_dir() / "taglab" / "2014_RGB_cropped_2.png")
    h = tag.shape[0] // 2
    if which == "dev":
        sm = smooth_colour_image((360, 480), np.random.default_rng(5))
        return {"taglab_top": tag[:h], "grey_smooth": sm,
                "warm_smooth": np.clip(sm * np.array([1.25, 0.95, 0.65], np.float32), 0, 1),
                "chelsea": _read(sk / "chelsea.png")}
    if which == "held":
        return {"taglab_bottom": tag[h:],
                **{n: _read(next(sk.glob(f"{n}.*"))) for n in
                   ("coffee", "rocket", "astronaut", "motorcycle_left", "ihc", "retina")}}
    import matplotlib

    return {"grace_hopper": _read(Path(matplotlib.get_data_path()) / "sample_data"
                                  / "grace_hopper.jpg")}


def run(which: str, config: DSCConfig, waters: list[str]) -> list[dict]:
    rows = []

    def row(water: str, image: str, J, truth, valid=None, patches=None) -> None:
        v = np.ones(truth.shape[:2], bool) if valid is None else valid
        rows.append({"water": water, "image": image, "mae": mae(J, truth, valid),
                     "patch_angle_deg": (float(patch_angular_errors(J, patches).mean())
                                         if patches else float("nan")),
                     "median_angle_deg": float(np.median(rgb_angle_deg(J[v], truth[v])))})
        r = rows[-1]
        print(f"  {water:8s} {image:16s} patches {r['patch_angle_deg']:5.1f} deg"
              f"  median {r['median_angle_deg']:5.1f} deg  MAE {r['mae']:.3f}", flush=True)

    images = true_images(which)
    for wname in waters:
        for name, im in images.items():
            sc = make_scene(im, wname, np.random.default_rng(1), shape=(432, 648), near_m=0.8,
                            far_m=8.0)
            d = DeepSeeColor(config, rng=np.random.default_rng(0)).fit(sc.image, sc.range_m,
                                                                       iters=800)
            row(wname, name, d.correct(sc.image, sc.range_m).J, sc.J, patches=sc.patches)
        if which == "fresh":
            from reefscout.water import water_type

            st = shared_data_dir() / "seathru"
            for fid, img in (("3374", "3374_red.png"), ("4856", "4856_neutral.png")):
                f = load_frame(st / "images" / img, st / "depth" / f"depth_{fid}.tif",
                               resample="nearest")
                z = np.where(f.valid, f.range_m, 1.0).astype(np.float64)
                I = water_type(wname).form_image(f.image.astype(np.float64), z)
                I = I + 0.003 * np.random.default_rng(1).standard_normal(I.shape)
                I = (np.round(np.clip(I, 0, 1) * 255) / 255).astype(np.float32)
                d = DeepSeeColor(config, rng=np.random.default_rng(0)).fit(
                    I, f.range_m, valid=f.valid, iters=800)
                row(wname, f"seathru_{fid}", d.correct(I, f.range_m, valid=f.valid).J,
                    f.image, valid=f.valid)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", choices=("dev", "held", "fresh"), default="dev")
    for name, choices in (("residual", ("subtract", "envelope")),
                          ("intensity", ("channel", "brightness")),
                          ("attenuation", ("range", "constant"))):
        ap.add_argument(f"--{name}", choices=choices, help=f"DSCConfig.{name} (default: the "
                        "library's)")
    ap.add_argument("--waters", default=None, help="comma-separated (default: hard; fresh: "
                    "hard,coastal)")
    a = ap.parse_args()
    if shared_data_dir() is None:
        print("needs ../shared/data (the TagLab crop and the Sea-thru frames)")
        return 1
    waters = (a.waters or ("hard,coastal" if a.set == "fresh" else "hard")).split(",")
    changes = {k: getattr(a, k) for k in ("residual", "intensity", "attenuation")
               if getattr(a, k) is not None}
    rows = run(a.set, DSCConfig(**changes), waters)
    p = np.array([r["patch_angle_deg"] for r in rows])
    m = np.array([r["median_angle_deg"] for r in rows])
    print(f"mean over {len(rows)}: patch angle {np.nanmean(p):.2f} deg, median angle "
          f"{m.mean():.2f} deg, MAE {np.mean([r['mae'] for r in rows]):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
