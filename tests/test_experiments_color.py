"""The colour experiments run end to end (quick mode) and write their results folders."""

import csv
import json

from reefscout.experiments.color import run_quality, run_real, run_timing


def _rows(folder):
    with (folder / "results.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_quality_experiment(tmp_path):
    out = run_quality(tmp_path / "q", quick=True, seed=3)
    rows = _rows(out)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["seed"] == 3 and meta["status"] == "complete"
    assert (out / "figures" / "hard_water.png").exists()
    by = {(r["water"], r["method"]): r for r in rows}
    for water in ("coastal", "hard"):
        raw = float(by[(water, "raw")]["angle_mean_deg"])
        dsc = float(by[(water, "DeepSeeColor")]["angle_mean_deg"])
        assert dsc < raw / 2  # corrected patches are much closer to gray than the raw ones
        assert float(by[(water, "DeepSeeColor")]["mae"]) < float(by[(water, "raw")]["mae"])


def test_timing_experiment(tmp_path):
    rows = _rows(run_timing(tmp_path / "t", quick=True))
    dsc = [r for r in rows if r["method"] == "DeepSeeColor" and r["device"] == "cpu"]
    st = [r for r in rows if r["method"].startswith("Sea-thru")]
    assert len(dsc) == 2 and len(st) == 2
    # the parameter update does not grow with the pixel count the way Sea-thru's does
    assert float(dsc[-1]["iteration_ms"]) < 3 * float(dsc[0]["iteration_ms"])
    assert all(float(d["update_s"]) < float(s["update_s"]) for d, s in zip(dsc, st,
                                                                         strict=True))


def test_real_experiment(tmp_path, shared_data):
    out = run_real(tmp_path / "r", quick=True)
    rows = _rows(out)
    assert len(rows) == 2 and (out / "figures" / "side_by_side.png").exists()
    assert all(float(r["dsc_red_gain_at_max_range"]) > 1 for r in rows)
