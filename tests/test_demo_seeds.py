"""The demo places its mission among the same mission's over many seeds (issue #28, item 5)."""

from __future__ import annotations

import json

from reefscout.experiments.demo import seed_distribution
from reefscout.explore.config import MissionConfig


def test_the_demo_reads_its_draw_against_the_seed_distribution(tmp_path):
    ref = {"config": {"world": "booby", "bandwidth_kbps": 3.3, "selector": "ebrm",
                      "duration_s": 1500.0, "reward": "hier", "image_features": True},
           "command": "reefscout mission reproduce pipeline ...", "commit": "abc1234",
           "rows": [{"seed": 0, "found": 110, "survey_found": 100},
                    {"seed": 1, "found": 90, "survey_found": 100},
                    {"seed": 2, "found": 120, "survey_found": 100}]}
    (tmp_path / "ref.json").write_text(json.dumps(ref))
    cfg = MissionConfig(duration_s=1500.0, bandwidth_bps=3300.0, selector="ebrm")
    md = seed_distribution(tmp_path, cfg, "booby", 7, 115, 100, tmp_path / "ref.json")
    # gains +10, -10, +20: median +10, quartiles 0 and +15; +15 is above two of them
    assert "median +10.0 %" in md and "quartiles +0.0 to +15.0 %" in md
    assert "ahead of the survey in 2 of 3" in md and "+15.0 % is above 2 of them" in md
    assert "abc1234" in md and (tmp_path / "seeds.png").stat().st_size > 1000
    other = MissionConfig(duration_s=1500.0, bandwidth_bps=825.0, selector="ebrm")
    md = seed_distribution(tmp_path, other, "booby", 7, 115, 100, tmp_path / "ref.json")
    assert "No distribution" in md and "--bandwidths-kbps 0.825" in md
    # a distribution of another reward model is not this mission's
    thesis = MissionConfig.thesis(duration_s=1500.0, bandwidth_bps=3300.0, selector="ebrm")
    md = seed_distribution(tmp_path, thesis, "booby", 7, 115, 100, tmp_path / "ref.json")
    assert "No distribution" in md and "--reward beta" in md
    # nor is one flown on cell features (a learned map's features differ since 2026-12-25)
    cells = MissionConfig(duration_s=1500.0, bandwidth_bps=3300.0, image_features=False)
    md = seed_distribution(tmp_path, cells, "booby", 7, 115, 100, tmp_path / "ref.json")
    assert "No distribution" in md and "--cell-features" in md
