"""Semantic-mapping benchmarks: frames/s of the online map (word extraction included) on
640x480 rendered frames, words refined per second, memory per word; the 10 frames/s target."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console

from bench_foundation import report
from reefscout.semantics import TopicModel, WordExtractor
from reefscout.world import Renderer, generate_world, survey_trajectory

OUT = Path("bench-results/semantics")
SEED = 1
TARGET_FPS = 10.0


def main() -> int:
    console = Console()
    world = generate_world("booby", SEED)
    r = Renderer(world, "coastal")
    traj = survey_trajectory(world, 150)
    rng = np.random.default_rng(SEED)
    frames = [r.render(traj.pose(i), rng, float(traj.t_s[i])) for i in range(len(traj))]
    ex = WordExtractor()
    ex(frames[0].image)
    t_words = min(_t(lambda f=f: ex(f.image)) for f in frames[:20])
    rows = [dict(name="word extraction per 640x480 frame (ORB 500 + 2 x 32x24 thumbnail)",
                 value=t_words * 1e3, unit="ms", baseline="", ratio="")]
    for budget in (0.03, 0.06):
        m = TopicModel(world.grid, rng=np.random.default_rng(SEED))
        m.observe(frames[0])
        m.refine(0.01)
        t0 = time.perf_counter()
        n_words = 0
        for f in frames[1:]:
            n_words += m.observe(f).n_words
            m.refine(budget)
        dt = time.perf_counter() - t0
        fps = (len(frames) - 1) / dt
        rows.append(dict(name=f"online map: observe + refine({budget * 1e3:.0f} ms) per frame, "
                         f"{n_words / (len(frames) - 1):.0f} words/frame", value=fps,
                         unit="frames/s", baseline=f"target {TARGET_FPS:g}",
                         ratio=f"{fps / TARGET_FPS:.2f}x target"))
        rows.append(dict(name=f"  words refined per second (budget {budget * 1e3:.0f} ms)",
                         value=m.words_refined / m.refine_seconds, unit="words/s",
                         baseline="", ratio=""))
    rows.append(dict(name=f"memory per stored word ({m.n_words} words)",
                     value=m.bytes_per_word, unit="bytes", baseline="", ratio=""))
    report(rows, "reefscout semantic-mapping benchmarks", OUT, {"world": "booby",
                                                              "frames": len(frames)}, console)
    return 0


def _t(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    sys.exit(main())
