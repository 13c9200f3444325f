"""The colour experiments run end to end (quick mode) and write their results folders."""

import csv
import json

import pytest

from reefscout.experiments.color import run_quality, run_real, run_timing


def _rows(folder):
    with (folder / "results.csv").open() as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow  # over 10 s: make test-all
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
    """The timing table's shape and consistency.  How the times scale is measured by `make
    bench` (bench_color), not asserted here: a unit test's wall time depends on the load."""
    out = run_timing(tmp_path / "t", quick=True)
    rows = _rows(out)
    dsc = [r for r in rows if r["method"] == "DeepSeeColor" and r["device"] == "cpu"]
    st = [r for r in rows if r["method"].startswith("Sea-thru")]
    assert len(dsc) == 2 and len(st) == 2
    assert [float(r["pixels_mp"]) for r in dsc] == [0.08, 0.31]  # 320 x 240 and 640 x 480
    for r in dsc:
        parts = float(r["backscatter_ms"]) + float(r["attenuation_ms"])
        assert float(r["iteration_ms"]) == pytest.approx(parts)
        assert float(r["max_hz"]) == pytest.approx(
            1 / (float(r["update_s"]) + float(r["apply_ms"]) / 1e3))
    assert all(float(r["update_s"]) > 0 for r in dsc + st)
    assert (out / "figures").is_dir() and any((out / "figures").iterdir())


@pytest.mark.slow  # over 10 s: make test-all
def test_real_experiment(tmp_path, shared_data):
    out = run_real(tmp_path / "r", quick=True)
    rows = _rows(out)
    assert len(rows) == 2 and (out / "figures" / "side_by_side.png").exists()
    assert all(float(r["dsc_red_gain_at_max_range"]) > 1 for r in rows)
