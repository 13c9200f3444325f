"""How much DeepSeeColor a served query image needs (``supervisor.live``).

The server corrects each query image (480 x 360, coastal water, 2.5 m above the sea floor) by
warm-started updates of one DeepSeeColor per mission.  This script corrects 16 random cells of
each of three small worlds as the server would and prints the median per-pixel angular error
and the MAE against the renderer's true colour ``J``, and the CPU seconds per image:

1. pixels per update, 16384 (the library's default) against 4096, 20 iterations an image, on
   worlds 101-103 (chosen before measuring);
2. iterations, 20 on every image against 20 on the first and 5 on each later one, with 4096
   pixels, on worlds 104-106 (chosen after step 1, before measuring step 2; the plan was
   picked on 101-103).

``python scripts/query_image_dsc.py``
"""

from __future__ import annotations

import time

import numpy as np

from reefscout.camera import CameraIntrinsics, Pose
from reefscout.color import DeepSeeColor, DSCConfig
from reefscout.world.reef import generate_world, preset
from reefscout.world.render import Renderer

STEPS = (
    ("pixels", (101, 102, 103), {"16384 px, 20 iters": (16384, 20, 20),
                                 "4096 px, 20 iters": (4096, 20, 20)}),
    ("iterations", (104, 105, 106), {"4096 px, 20 iters": (4096, 20, 20),
                                     "4096 px, 20 then 5 iters": (4096, 20, 5)}),
)


def angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between the RGB vectors of ``a`` and ``b`` (N, 3), degrees."""
    c = (a * b).sum(1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) + 1e-9)
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def query_frames(seed: int, n: int = 16) -> list:
    """``n`` query images of random cells of small world ``seed``, as the server renders."""
    w = generate_world(preset("small"), seed)
    r = Renderer(w, "coastal", CameraIntrinsics.from_fov(480, 360, 60.0))
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        cell = np.array([[rng.integers(0, s) for s in w.grid.shape]])
        xy = w.grid.cell_to_world(cell)[0]
        z = float(w.seafloor_z(xy[None])[0]) + 2.5
        frames.append(r.render(Pose.look_down(float(xy[0]), float(xy[1]), z),
                               np.random.default_rng([seed, i])))
    return frames


def main() -> None:
    for step, worlds, plans in STEPS:
        frames = [f for seed in worlds for f in query_frames(seed)]
        print(f"{step}: {len(frames)} query images of small worlds {worlds}")
        for name, (pixels, first, later) in plans.items():
            err, mae, cpu = [], [], []
            for k, f in enumerate(frames):
                if k % 16 == 0:  # a mission per world
                    dsc = DeepSeeColor(DSCConfig(n_samples=pixels))
                t0 = time.process_time()
                J = np.clip(dsc.update(f, iters=first if k % 16 == 0 else later).J, 0, 1)
                cpu.append(time.process_time() - t0)
                v = f.valid
                err.append(float(np.median(angles_deg(J[v], f.truth.J[v]))))
                mae.append(float(np.abs(J[v] - f.truth.J[v]).mean()))
            print(f"  {name:26s} median angular error {np.mean(err):.2f} deg (mean over "
                  f"images), MAE {np.mean(mae):.4f}, {np.mean(cpu):.3f} s CPU an image")


if __name__ == "__main__":
    main()
