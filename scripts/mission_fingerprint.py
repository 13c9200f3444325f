"""Fingerprint of mission results: run before and after a refactoring that must not change
what missions do (same seeds -> byte-identical paths, queries, plans and beliefs).

    python scripts/mission_fingerprint.py          # prints one sha256 per case, then all
"""

from __future__ import annotations

import hashlib
import json
import sys

import numpy as np

from reefscout.explore.mission import MissionConfig
from reefscout.explore.simulate import run_mission, survey_baseline
from reefscout.fleet import FleetConfig, run_fleet
from reefscout.world import generate_world


def _digest(obj) -> str:
    def enc(o):
        if isinstance(o, np.ndarray):
            return {"a": o.tolist(), "d": str(o.dtype)}
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        if hasattr(o, "alpha"):
            return {"alpha": o.alpha.tolist(), "beta": o.beta.tolist()}
        return repr(o)
    return hashlib.sha256(json.dumps(obj, default=enc, sort_keys=True).encode()).hexdigest()


def _mission(res) -> dict:
    return dict(found=res.found, found_t=res.found_t, path=res.path, times=res.times,
                queries=res.queries, plans=res.plans, samples=res.samples, model=res.model)


def cases():
    world = generate_world("small", 11)
    big = generate_world("tektite", 2023)
    for sel in ("ebrm", "recent", "diversity"):
        for mission in ("search", "sample"):
            cfg = MissionConfig(mission=mission, selector=sel, duration_s=600.0,
                                bandwidth_bps=1_650.0)
            yield f"{mission}-{sel}", _mission(run_mission(world, cfg, np.random.default_rng(4)))
    cfg = MissionConfig(duration_s=900.0, bandwidth_bps=825.0, image_targets=(2.0, 1.5),
                        value_at_arrival=True, predictor="oracle")
    yield "tektite-ebrm-image", _mission(run_mission(big, cfg, np.random.default_rng(7)))
    yield "survey", _mission(survey_baseline(big, cfg, np.random.default_rng(7)))
    cfg = MissionConfig(duration_s=600.0, bandwidth_bps=1_650.0)
    for sharing in ("all", "labels"):
        f = run_fleet(world, cfg, FleetConfig(3, sharing), np.random.default_rng(5))
        yield f"fleet-{sharing}", dict(found=f.found, found_t=f.found_t, queries=f.queries,
                                       robots=[_mission(r) for r in f.robots])
    from reefscout.explore.pipeline import PerceptionPipeline

    pipe = PerceptionPipeline(world, width=64, height=48, calibration_frames=4,
                              calibration_iters=30, rng=np.random.default_rng(10),
                              keep_images=False)
    cfg = MissionConfig(duration_s=240.0, bandwidth_bps=13_200.0, relabel=True)
    yield "pipeline-relabel", _mission(run_mission(world, cfg, np.random.default_rng(3),
                                                   semantic_map=pipe))


if __name__ == "__main__":
    allh = hashlib.sha256()
    for name, res in cases():
        h = _digest(res)
        allh.update(h.encode())
        print(f"{name:22s} {h[:16]}", flush=True)
    print(f"{'all':22s} {allh.hexdigest()[:16]}")
    sys.exit(0)
