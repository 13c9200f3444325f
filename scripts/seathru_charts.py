"""Table 4.1 on our own chart annotations: the mean angular error (Eq. 4.3.1) of the neutral
patches of the colour charts in the Sea-thru frames 3374 and 3390 (../shared/data), for the
raw frame, the dataset's manual balance (3374 only), gray-world, Sea-thru (our
implementation) and DeepSeeColor (800 iterations, seed 0), on the PNG's values and on them
linearised from sRGB (``color correct --encoding srgb``).  The annotation is
``reefscout/experiments/data/seathru_charts.json``; each patch is the mean RGB of a small
window, its error the angle to (1, 1, 1), a chart's error the mean over its six patches,
a frame's the mean over its charts.

    python scripts/seathru_charts.py            # ~1 min
"""

from __future__ import annotations

import sys

import numpy as np

from reefscout.color import DeepSeeColor, DSCConfig, linear_to_srgb, srgb_to_linear
from reefscout.color.baselines import SeaThru, gray_world
from reefscout.data import shared_data_dir
from reefscout.experiments.charts import chart_annotations, chart_error_deg
from reefscout.io import load_frame, load_image

#: Table 4.1, D5_3374, per chart (four charts; the full-resolution frame): raw / Sea-thru / DSC
THESIS_3374 = {"raw": (17, 16, 15, 17), "Sea-thru": (4, 3, 5, 3), "DeepSeeColor": (9, 10, 10, 11)}


def main() -> int:
    d = shared_data_dir()
    if d is None:
        print("needs ../shared/data (the Sea-thru frames)")
        return 1
    ann = chart_annotations()
    print("| frame | raw | manual balance | gray-world | Sea-thru | DeepSeeColor | Sea-thru, sRGB "
          "linearised | DeepSeeColor, sRGB linearised | the same, residual 'envelope' |")
    print("|---|---|---|---|---|---|---|---|---|")
    for fid, a in ann.items():
        st = d / "seathru"
        f = load_frame(st / "images" / a["images"][0], st / "depth" / f"depth_{fid}.tif",
                       resample="nearest")
        charts = a["charts"]
        row = {"raw": chart_error_deg(f.image, charts)}
        row["manual balance"] = (chart_error_deg(load_image(st / "images" / a["images"][1]), charts)
                                 if len(a["images"]) > 1 else float("nan"))
        row["gray-world"] = chart_error_deg(gray_world(f.image), charts)
        s = SeaThru(rng=np.random.default_rng(0)).fit(f.image, f.range_m, valid=f.valid)
        row["Sea-thru"] = chart_error_deg(s.correct(f.image, f.range_m, valid=f.valid).J, charts)
        dsc = DeepSeeColor(rng=np.random.default_rng(0)).fit(f.image, f.range_m, valid=f.valid,
                                                             iters=800)
        row["DeepSeeColor"] = chart_error_deg(dsc.correct(f.image, f.range_m, valid=f.valid).J,
                                          charts)
        # the PNGs hold sRGB-encoded values: the model fitted on linear light (--encoding srgb)
        lin = srgb_to_linear(f.image)
        s = SeaThru(rng=np.random.default_rng(0)).fit(lin, f.range_m, valid=f.valid)
        row["Sea-thru, sRGB linearised"] = chart_error_deg(
            linear_to_srgb(s.correct(lin, f.range_m, valid=f.valid).J), charts)
        for label, cfg in (("DeepSeeColor, sRGB linearised", DSCConfig()),
                           ("the same, residual 'envelope'", DSCConfig(residual="envelope"))):
            dsc = DeepSeeColor(cfg, rng=np.random.default_rng(0)).fit(lin, f.range_m,
                                                                      valid=f.valid, iters=800)
            row[label] = chart_error_deg(
                linear_to_srgb(dsc.correct(lin, f.range_m, valid=f.valid).J), charts)
        print(f"| {fid} | " + " | ".join(f"{v:.1f}" if np.isfinite(v) else "-"
                                         for v in row.values()) + " |", flush=True)
    t = {k: np.mean(v) for k, v in THESIS_3374.items()}
    print(f"| 3374, thesis Table 4.1 (mean of 4 charts) | {t['raw']:.1f} | - | - | "
          f"{t['Sea-thru']:.1f} | {t['DeepSeeColor']:.1f} | - | - | - |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
