"""Table 4.1 on our own chart annotations: the mean angular error (Eq. 4.3.1) of the neutral
patches of the colour charts in the Sea-thru frames 3374 and 3390 (../shared/data), for the
raw frame, the dataset's manual balance (3374 only), gray-world, Sea-thru (our
implementation) and DeepSeeColor (800 iterations, seed 0; its defaults and its earlier
defaults, ``DSCConfig.grey_world``), on the PNG's values and on them linearised from sRGB
(``color correct --encoding srgb``).  The annotation is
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
from reefscout.experiments.charts import chart_annotations, chart_error_deg, chart_frame
from reefscout.io import load_image

#: Table 4.1, D5_3374, per chart (four charts; the full-resolution frame): raw / Sea-thru / DSC
THESIS_3374 = {"raw": (17, 16, 15, 17), "Sea-thru": (4, 3, 5, 3), "DeepSeeColor": (9, 10, 10, 11)}


def main() -> int:
    d = shared_data_dir()
    if d is None:
        print("needs ../shared/data (the Sea-thru frames)")
        return 1
    ann = chart_annotations()
    cols = ["raw", "manual balance", "gray-world", "Sea-thru", "Sea-thru, sRGB linearised",
            "DeepSeeColor, earlier defaults", "the same, sRGB linearised",
            "DeepSeeColor (defaults)", "the same, sRGB linearised "]
    print("| frame | " + " | ".join(c.strip() for c in cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    for fid, a in ann.items():
        st = d / "seathru"
        f = chart_frame(d, fid, a)
        charts = a["charts"]
        row = {"raw": chart_error_deg(f.image, charts)}
        row["manual balance"] = (chart_error_deg(load_image(st / "images" / a["images"][1]), charts)
                                 if len(a["images"]) > 1 else float("nan"))
        row["gray-world"] = chart_error_deg(gray_world(f.image), charts)
        # the PNGs hold sRGB-encoded values: each model also fitted on linear light
        # (``color correct --encoding srgb``) and encoded back
        lin = srgb_to_linear(f.image)
        for label, img, enc in (("Sea-thru", f.image, False),
                                ("Sea-thru, sRGB linearised", lin, True)):
            s = SeaThru(rng=np.random.default_rng(0)).fit(img, f.range_m, valid=f.valid)
            J = s.correct(img, f.range_m, valid=f.valid).J
            row[label] = chart_error_deg(linear_to_srgb(J) if enc else J, charts)
        for (label, label_lin), cfg in (
                (cols[5:7], DSCConfig.grey_world()), (cols[7:9], DSCConfig())):
            for key, img, enc in ((label, f.image, False), (label_lin, lin, True)):
                dsc = DeepSeeColor(cfg, rng=np.random.default_rng(0)).fit(
                    img, f.range_m, valid=f.valid, iters=800)
                J = dsc.correct(img, f.range_m, valid=f.valid).J
                row[key] = chart_error_deg(linear_to_srgb(J) if enc else J, charts)
        print(f"| {fid} | " + " | ".join(f"{row[c]:.1f}" if np.isfinite(row[c]) else "-"
                                         for c in cols) + " |", flush=True)
    t = {k: np.mean(v) for k, v in THESIS_3374.items()}
    print(f"| 3374, thesis Table 4.1 (mean of 4 charts) | {t['raw']:.1f} | - | - | "
          f"{t['Sea-thru']:.1f} | - | {t['DeepSeeColor']:.1f} | - | - | - |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
