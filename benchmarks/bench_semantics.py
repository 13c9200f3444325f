"""Semantic-mapping benchmarks: frames/s of the online map (word extraction included) on
640x480 rendered frames, words refined per second, memory per word; the 10 frames/s target."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console

from bench_foundation import report
from reefscout.semantics import TopicModel, WordExtractor, default_extractor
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
    rows = []
    fps_of = {}
    for words, ex in (("first version (hue, intensity)",
                       WordExtractor(colour="hue", texture=False, patch_m=None)),
                      ("default (chroma, lightness, texture)", default_extractor(world.grid))):
        def extract(f, ex=ex):
            return ex(f.image, metres_per_px=TopicModel._metres_per_px(f))

        extract(frames[0])
        t_words = min(_t(lambda f=f: extract(f)) for f in frames[:20])
        first = fps_of.get(0.03)
        rows.append(dict(name=f"{words}: word extraction per 640x480 frame "
                              f"({len(extract(frames[0]))} words)",
                         value=t_words * 1e3, unit="ms", baseline="", ratio=""))
        for budget in (0.03, 0.06):
            m = TopicModel(world.grid, rng=np.random.default_rng(SEED), extractor=ex)
            m.observe(frames[0])
            m.refine(0.01)
            t0 = time.perf_counter()
            n_words = 0
            for f in frames[1:]:
                n_words += m.observe(f).n_words
                m.refine(budget)
            dt = time.perf_counter() - t0
            fps = (len(frames) - 1) / dt
            base = fps_of.get(budget)
            rows.append(dict(name=f"  online map: observe + refine({budget * 1e3:.0f} ms) per "
                                  f"frame, {n_words / (len(frames) - 1):.0f} words/frame",
                             value=fps, unit="frames/s",
                             baseline=f"target {TARGET_FPS:g}" + (
                                 f"; first words {base:.1f}" if base else ""),
                             ratio=f"{fps / TARGET_FPS:.2f}x target" + (
                                 f"; {fps / base:.2f}x the first words" if base else "")))
            rows.append(dict(name=f"  words refined per second (budget {budget * 1e3:.0f} ms)",
                             value=m.words_refined / m.refine_seconds, unit="words/s",
                             baseline="", ratio=""))
            if first is None:
                fps_of[budget] = fps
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
