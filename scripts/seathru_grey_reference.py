"""A grey reference seen once, used for the whole dive (``DeepSeeColor.set_grey_reference``,
``color correct --grey-patch``), scored without looking at what it was taken from: the
neutral row of one chart in one Sea-thru frame balances the correction, and Eq. 4.3.1 is
measured on every *other* chart, in that frame and in the other frame of the same dive
(its own fit, the reference's gains carried over).  The annotation is
``reefscout/experiments/data/seathru_charts.json``; 800 iterations, seed 0.

    python scripts/seathru_grey_reference.py      # ~1 min
"""

from __future__ import annotations

import sys

import numpy as np

from reefscout.color import DeepSeeColor
from reefscout.data import shared_data_dir
from reefscout.experiments.charts import (
    chart_annotations,
    chart_error_deg,
    chart_frame,
    neutral_mask,
)


def main() -> int:
    d = shared_data_dir()
    if d is None:
        print("needs ../shared/data (the Sea-thru frames)")
        return 1
    ann = chart_annotations()
    frames, fits = {}, {}
    for fid, a in ann.items():
        f = frames[fid] = chart_frame(d, fid, a)
        fits[fid] = DeepSeeColor(rng=np.random.default_rng(0)).fit(f.image, f.range_m,
                                                                   valid=f.valid, iters=800)
    print("| reference chart | gains (R, G, B) | scored on | without the reference | with it |")
    print("|---|---|---|---|---|")
    for ref_fid, a in ann.items():
        for k, chart in enumerate(a["charts"]):
            f = frames[ref_fid]
            g = fits[ref_fid].set_grey_reference(f.image, f.range_m,
                                                 neutral_mask(f.valid.shape, chart),
                                                 valid=f.valid)
            for fid, b in ann.items():
                others = [c for j, c in enumerate(b["charts"]) if fid != ref_fid or j != k]
                if not others:
                    continue
                dsc, fr = fits[fid], frames[fid]
                saved = dsc.white_balance
                dsc.white_balance = np.ones(3)
                before = chart_error_deg(dsc.correct(fr.image, fr.range_m, valid=fr.valid).J,
                                         others)
                dsc.white_balance = g
                after = chart_error_deg(dsc.correct(fr.image, fr.range_m, valid=fr.valid).J,
                                        others)
                dsc.white_balance = saved
                gains = ", ".join(f"{x:.2f}" for x in g)
                print(f"| {ref_fid} #{k} ({chart.get('name', k)}) | {gains} | "
                      f"{fid}, {len(others)} other chart(s) | {before:.1f} | {after:.1f} |",
                      flush=True)
            fits[ref_fid].white_balance = np.ones(3)
    return 0


if __name__ == "__main__":
    sys.exit(main())
