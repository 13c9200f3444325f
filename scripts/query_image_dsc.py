"""How many pixels a served query image's DeepSeeColor update needs (``supervisor.live``).

The server corrects each query image (480 x 360, coastal water, 2.5 m above the sea floor) by 20
warm-started updates, one DeepSeeColor per mission.  This script flies that over 16 random
cells of each of the held-out small worlds 101-103 (chosen before measuring; no other choice
looked at them) with 16384 (the library's default) and 4096 pixels per update, and prints the
median per-pixel angular error and the MAE against the renderer's true colour ``J``, and the
CPU seconds of an update.  ``python scripts/query_image_dsc.py``
"""

from __future__ import annotations

import time

import numpy as np

from reefscout.camera import CameraIntrinsics, Pose
from reefscout.color import DeepSeeColor, DSCConfig
from reefscout.world.reef import generate_world, preset
from reefscout.world.render import Renderer

WORLDS = (101, 102, 103)
SAMPLES = (16384, 4096)


def angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between the RGB vectors of ``a`` and ``b`` (N, 3), degrees."""
    c = (a * b).sum(1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) + 1e-9)
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def main() -> None:
    err = {n: [] for n in SAMPLES}
    mae = {n: [] for n in SAMPLES}
    cpu = {n: [] for n in SAMPLES}
    for seed in WORLDS:
        w = generate_world(preset("small"), seed)
        r = Renderer(w, "coastal", CameraIntrinsics.from_fov(480, 360, 60.0))
        rng = np.random.default_rng(seed)
        frames = []
        for i in range(16):
            cell = np.array([[rng.integers(0, s) for s in w.grid.shape]])
            xy = w.grid.cell_to_world(cell)[0]
            z = float(w.seafloor_z(xy[None])[0]) + 2.5
            frames.append(r.render(Pose.look_down(float(xy[0]), float(xy[1]), z),
                                   np.random.default_rng([seed, i])))
        for n in SAMPLES:
            dsc = DeepSeeColor(DSCConfig(n_samples=n))
            for f in frames:
                t0 = time.process_time()
                J = np.clip(dsc.update(f, iters=20).J, 0, 1)
                cpu[n].append(time.process_time() - t0)
                v = f.valid
                err[n].append(float(np.median(angles_deg(J[v], f.truth.J[v]))))
                mae[n].append(float(np.abs(J[v] - f.truth.J[v]).mean()))
    print(f"{len(err[SAMPLES[0]])} query images of small worlds {WORLDS}")
    for n in SAMPLES:
        print(f"{n:6d} pixels: median angular error {np.mean(err[n]):.2f} deg (mean over images), "
              f"MAE {np.mean(mae[n]):.4f}, update {np.median(cpu[n]):.3f} s CPU (median)")


if __name__ == "__main__":
    main()
