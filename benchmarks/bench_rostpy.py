"""Peer benchmark: our online topic model against rostpy (Python bindings of ROST, the C++
spatiotemporal topic model the thesis builds on), fed the same words in the same cells.

A booby-preset survey (150 frames, 640 x 480, coastal water); per frame both models get the
frame's words (our extractor, projected with range, intrinsics and pose into 0.5 m cells); ours
refines for 30 ms, ROST runs one `parallel_refine` pass on 2 threads.  Reported: AMI of the ML
label map against the ground-truth habitats (Eq. 3.4.3), words refined per second, time per
frame.  Same hyper-parameters (K = 32, alpha = 1, beta = 0.5, gamma = 5)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console

from bench_foundation import report

OUT = Path("bench-results/rostpy")
SEED = 1


def main() -> int:
    console = Console()
    try:
        import rostpy
    except ImportError:
        console.print("rostpy is not installed (pip install rostpy): peer benchmark skipped")
        return 0
    from reefscout.semantics import TopicModel, TopicModelConfig
    from reefscout.semantics.metrics import ami
    from reefscout.world import Renderer, generate_world, survey_trajectory

    world = generate_world("booby", SEED)
    ren = Renderer(world, "coastal")
    traj = survey_trajectory(world, 150, altitude_m=2.5, spacing_m=2.0)
    cfg = TopicModelConfig()
    ours = TopicModel(world.grid, cfg, rng=np.random.default_rng(SEED))
    rost = rostpy.ROST_xy(ours.V, cfg.k_max, cfg.alpha, cfg.beta, cfg.gamma)
    g = np.random.default_rng(SEED)
    t_ours = t_rost = 0.0
    n_words = rost_refined = 0
    cells_seen: dict = {}
    for i in range(len(traj)):
        f = ren.render(traj.pose(i), g, float(traj.t_s[i]))
        words = ours.extractor(f.image)
        ids, xyz = ours._project(f, words)
        xy = xyz[:, :2]
        rc = world.grid.world_to_cell(xy)
        ok = world.grid.contains(rc)
        ids, rc = ids[ok], rc[ok]
        t0 = time.perf_counter()
        ours.observe(f)
        ours.refine(0.03)
        t_ours += time.perf_counter() - t0
        t0 = time.perf_counter()
        keys = rc[:, 0] * world.grid.shape[1] + rc[:, 1]
        for k in np.unique(keys):
            w = ids[keys == k]
            rost.add_observation([0, int(k % world.grid.shape[1]), int(k // world.grid.shape[1])],
                                 [int(v) for v in w])
            cells_seen[int(k)] = cells_seen.get(int(k), 0) + len(w)
        rostpy.parallel_refine(rost, 2)
        t_rost += time.perf_counter() - t0
        n_words += len(ids)
        rost_refined += sum(cells_seen.values())  # one pass over every stored word
    truth = world.cell_labels
    sm = ours.semantic_map()
    obs = sm.observed
    a_ours = ami(truth[obs], sm.labels()[obs])
    C = world.grid.shape[1]
    keys = np.array(sorted(cells_seen))
    lab = np.array([np.bincount(rost.get_ml_topics_for_pose([0, int(k % C), int(k // C)],
                                                           True)).argmax() for k in keys])
    a_rost = ami(truth.reshape(-1)[keys], lab)
    n = len(traj)
    rate = ours.words_refined / max(ours.refine_seconds, 1e-9)
    rows = [
        dict(name="AMI vs ground truth, booby, 150 frames: reefscout TopicModel", value=a_ours,
             unit="AMI", baseline=f"rostpy {a_rost:.3f}", ratio=f"{a_ours / a_rost:.2f}x rostpy"),
        dict(name="time per frame (observe + refine)", value=1e3 * t_ours / n, unit="ms",
             baseline=f"rostpy {1e3 * t_rost / n:.1f} ms",
             ratio=f"{t_ours / t_rost:.2f}x rostpy"),
        dict(name="words refined per second", value=rate, unit="words/s",
             baseline=f"rostpy {rost_refined / t_rost:.3g}",
             ratio=f"{rate / (rost_refined / t_rost):.2f}x rostpy"),
        dict(name="words per frame (both models)", value=n_words / n, unit="words",
             baseline="", ratio=""),
    ]
    report(rows, "reefscout vs rostpy (ROST) on the same words", OUT, {"frames": n}, console)
    return 0


if __name__ == "__main__":
    sys.exit(main())
