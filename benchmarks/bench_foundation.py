"""Foundation benchmarks: world generation, rendering, real-frame loading; ratios against
baselines run in this process.

Writes bench-results/foundation/{results.csv, table.md, meta.json}.  Numbers are medians of
repeats on whatever machine runs this; the targets are for the 2-core CI machine.
"""

from __future__ import annotations

import csv
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from reefscout.camera import CameraIntrinsics
from reefscout.data import shared_data_dir
from reefscout.io import load_frame, write_json
from reefscout.runinfo import run_metadata
from reefscout.world import Renderer, SensorNoise, generate_world, survey_trajectory
from reefscout.world._kernels import form_and_sense

OUT = Path("bench-results/foundation")
SEED = 1
TARGET_FPS = 20.0


def timeit(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    """Run, print and write the foundation benchmarks."""
    rows: list[dict] = []
    console = Console()
    generate_world("small", 0)  # imports and first-call costs out of the way

    t_gen = timeit(lambda: generate_world("tektite", SEED), 3)
    rows.append(dict(name="generate tektite world (120x90 cells, 1200x900 fine)",
                     value=t_gen, unit="s", baseline="", ratio=""))

    world = generate_world("tektite", SEED)
    intr = CameraIntrinsics.from_fov(640, 480, 60.0)
    renderer = Renderer(world, "coastal", intr)
    traj = survey_trajectory(world, 100)
    rng = np.random.default_rng(SEED)
    renderer.render(traj.pose(0), rng)  # JIT compile (cached on disk after the first run)

    def render_all():
        for i in range(len(traj)):
            renderer.render(traj.pose(i), rng, float(traj.t_s[i]))

    t_render = timeit(render_all, 3)
    fps = len(traj) / t_render
    rows.append(dict(name="render 100 frames 640x480 (coastal water, 8-bit, noise)",
                     value=fps, unit="frames/s", baseline=f"target {TARGET_FPS:g}",
                     ratio=f"{fps / TARGET_FPS:.2f}x target"))

    # the image formation step: numba kernel vs the pure-numpy reference, same inputs
    J, z, valid, _, _ = renderer.true_scene(traj.pose(10))
    p = renderer._params
    nz = SensorNoise()
    seed = np.uint64(7)
    zv = z[valid]

    def kernel():
        form_and_sense(J, z, valid, float(zv.min()), float(zv.max()), p["gamma_inf"],
                       p["beta"], p["eta"], p["alpha"], p["w"], p["v"], p["y"], p["x"], seed,
                       np.float32(nz.read_sigma**2), np.float32(nz.shot_gain), np.float32(255))

    normals = np.random.default_rng(0).standard_normal(J.shape, dtype=np.float32)

    def reference():
        renderer.sense(renderer.form(J, z, valid), normals)

    t_k = timeit(kernel, 20)
    t_ref = timeit(reference, 5)
    rows.append(dict(name="formation + noise per frame, numba kernel", value=t_k * 1e3,
                     unit="ms", baseline=f"numpy {t_ref * 1e3:.1f} ms",
                     ratio=f"{t_ref / t_k:.1f}x faster"))
    t_scene = timeit(lambda: renderer.true_scene(traj.pose(10)), 10)
    rows.append(dict(name="true scene per frame (ray cast, labels, texture)",
                     value=t_scene * 1e3, unit="ms", baseline="", ratio=""))

    data = shared_data_dir()
    if data is None:
        console.print("[yellow]../shared/data absent: skipping the real-frame loading benchmark")
    else:
        pairs = [(data / "seathru/images" / f"{i}.png", data / "seathru/depth" / f"depth_{d}.tif")
                 for i, d in [("3374_bluegreen", "3374"), ("3390", "3390"),
                              ("4856_bluegreen", "4856"), ("3047", "3047")]]
        pairs += [(data / "flsea/rgb" / f"{n}.tiff", data / "flsea/depth" / f"{n}_depth.tif")
                  for n in ("0000", "0002", "0004")]
        t_load = timeit(lambda: [load_frame(a, b, resample="nearest") for a, b in pairs], 3)
        rows.append(dict(name=f"load + validate {len(pairs)} real RGB-D frames (~0.6 MP)",
                         value=t_load / len(pairs) * 1e3, unit="ms/frame", baseline="",
                         ratio=""))

    report(rows, "reefscout foundation benchmarks", OUT,
           {"frames": 100, "size": [640, 480], "water": "coastal"}, console)
    return 0


def report(rows: list[dict], title: str, out: Path, params: dict, console: Console) -> None:
    """Print a rich table and write results.csv, table.md and meta.json into ``out``."""
    table = Table(title=title)
    for c in ("benchmark", "value", "unit", "baseline", "ratio"):
        table.add_column(c)
    for r in rows:
        table.add_row(r["name"], f"{r['value']:.3g}", r["unit"], r["baseline"], r["ratio"])
    console.print(table)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "results.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    md = ["| benchmark | value | unit | baseline | ratio |", "|---|---|---|---|---|"]
    md += [f"| {r['name']} | {r['value']:.3g} | {r['unit']} | {r['baseline']} | {r['ratio']} |"
           for r in rows]
    (out / "table.md").write_text(f"# {title}\n\n" + "\n".join(md) + "\n")
    write_json(out / "meta.json", run_metadata(SEED, params))
    console.print(f"results in {out}/")


if __name__ == "__main__":
    sys.exit(main())
