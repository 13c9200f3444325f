"""Fusion variants on cached robot maps (session-3 measurement behind #5's note).

    python scripts/fusion_variants.py --frames 60 --repeats 2 --cache /tmp/fusion_maps.pkl

Maps every robot of both environments once (the expensive part, cached), then fuses all 12
robots with every method, with all topics and with only the topics each map uses
(`RobotMap.used_topics`), and CLEAR-cosine at several association thresholds.
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np

from reefscout.experiments.fusion import GRID, METHODS, _robot_job, make_environment
from reefscout.fusion import RobotMap, fuse
from reefscout.parallel import run_jobs
from reefscout.semantics.metrics import ami


def robot_maps(frames: int, repeats: int, cache: Path):
    if cache.exists():
        return pickle.loads(cache.read_bytes())
    areas = [(r, c) for r in range(GRID[0]) for c in range(GRID[1])]
    jobs = []
    for env in (1, 2):
        for rep in range(repeats):
            ws = 1000 * env + rep
            jobs += [dict(env=env, world_seed=ws, rep=rep, robot=i, areas=[a], frames=frames,
                          width=320) for i, a in enumerate(areas)]
            jobs.append(dict(env=env, world_seed=ws, rep=rep, robot=-1, areas=areas,
                             frames=frames, width=320))
    out = (jobs, run_jobs(_robot_job, jobs, seed=0, backend="process"))
    cache.write_bytes(pickle.dumps(out))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--cache", type=Path, default=Path("fusion_maps.pkl"))
    a = ap.parse_args()
    jobs, res = robot_maps(a.frames, a.repeats, a.cache)
    scores: dict = {}
    for env in (1, 2):
        for rep in sorted({j["rep"] for j in jobs if j["env"] == env}):
            truth = make_environment(env, 1000 * env + rep).cell_labels
            mine = [(j, r) for j, r in zip(jobs, res, strict=True)
                    if j["env"] == env and j["rep"] == rep]
            robots = [RobotMap(**r) for j, r in mine if j["robot"] >= 0]
            single = next(RobotMap(**r) for j, r in mine if j["robot"] < 0)
            o = single.labels >= 0
            scores.setdefault((env, "single robot"), []).append(ami(truth[o], single.labels[o]))
            for variant in ("all topics", "used topics"):
                maps = robots if variant == "all topics" else [m.used_topics() for m in robots]
                for name, (method, sim) in METHODS.items():
                    fr = fuse(maps, method=method, similarity=sim or "cosine", threshold=0.75)
                    o = fr.labels >= 0
                    scores.setdefault((env, f"{name}, {variant}"), []).append(
                        ami(truth[o], fr.labels[o]))
            for th in ("auto", 0.6, 0.75, 0.9):
                fr = fuse(robots, method="clear", similarity="cosine", threshold=th)
                o = fr.labels >= 0
                scores.setdefault((env, f"CLEAR-cosine, threshold {th}"), []).append(
                    ami(truth[o], fr.labels[o]))
    for (env, name), v in sorted(scores.items()):
        print(f"env {env}  {name:40s} AMI {np.mean(v):.3f}  per repeat {np.round(v, 3)}")


if __name__ == "__main__":
    main()
