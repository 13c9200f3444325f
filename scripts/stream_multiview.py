"""Can a stream's own correspondences pin the water's attenuation?  (issue #26, item 5;
docs/guide/color.md)

Pixels of the first frames of a booby survey (raw 320 x 240 frames at 2.5 m, coastal water,
as ``scripts/stream_colour.py`` renders them) are matched through their world points (known
poses and ranges; a match must see the point at the range its own range map says, so
occluded points drop out).  With the *true* backscatter removed, ``D = J exp(-a(z) z)``, so
``log D_1 - log D_2 = -slope (z_1 - z_2)`` per channel; the fitted slope is printed beside
the true local slope ``d(a(z) z)/dz`` and the gain ``exp(a(z) z)`` the correction needs.

    python scripts/stream_multiview.py                 # world 2023, the development stream
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from reefscout.camera import CameraIntrinsics
from reefscout.water import water_type
from reefscout.world import Renderer, generate_world, survey_trajectory


def pairs(frames, tol_m: float = 0.02):
    """``(I_1, z_1, I_2, z_2)`` of every pixel of each frame seen in another frame."""
    K = frames[0].intrinsics
    out = []
    for i, fi in enumerate(frames):
        P, uv = fi.points_world()
        for j, fj in enumerate(frames):
            if i == j:
                continue
            pc = fj.pose.inverse().apply(P)
            q = K.project(pc)
            u, v = np.round(q[:, 0]).astype(int), np.round(q[:, 1]).astype(int)
            idx = np.flatnonzero((pc[:, 2] > 0) & (u >= 0) & (u < K.width) & (v >= 0)
                                 & (v < K.height))
            uj, vj = u[idx], v[idx]
            ok = fj.valid[vj, uj] & (np.abs(fj.range_m[vj, uj]
                                            - np.linalg.norm(pc[idx], axis=1)) < tol_m)
            idx, uj, vj = idx[ok], uj[ok], vj[ok]
            ui, vi = uv[idx, 0], uv[idx, 1]
            out.append((fi.image[vi, ui], fi.range_m[vi, ui], fj.image[vj, uj],
                        fj.range_m[vj, uj]))
    return tuple(np.concatenate(c) for c in zip(*out, strict=True))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world-seed", type=int, default=2023)
    ap.add_argument("--frames", type=int, default=10, help="the calibration frames")
    a = ap.parse_args()
    world = generate_world("booby", a.world_seed)
    r = Renderer(world, "coastal", CameraIntrinsics.from_fov(320, 240, 60.0))
    traj = survey_trajectory(world, 40, altitude_m=2.5)
    g = np.random.default_rng([a.world_seed, 1])
    frames = [r.render(traj.pose(i), g, float(traj.t_s[i])) for i in range(a.frames)]
    I1, z1, I2, z2 = pairs(frames)
    water = water_type("coastal")
    D1, D2 = I1 - water.backscatter(z1), I2 - water.backscatter(z2)
    ok = (D1 > 0.01).all(1) & (D2 > 0.01).all(1) & (np.abs(z1 - z2) > 0.1)
    x = -(z1[ok] - z2[ok])
    slope = [float((x * (np.log(D1[ok, c]) - np.log(D2[ok, c]))).sum() / (x * x).sum())
             for c in range(3)]
    z = np.array([2.4, 2.7, 3.0])
    az = water.attenuation_coeff(z) * z[:, None]
    true_slope = (az[2] - az[0]) / (z[2] - z[0])
    print(f"{len(z1)} matched pixels ({ok.sum()} used), range differences "
          f"{np.percentile(z1 - z2, 1):+.2f} .. {np.percentile(z1 - z2, 99):+.2f} m")
    print("R, G, B")
    print("  fitted slope (1/m)          ", np.round(slope, 3))
    print("  true d(a(z) z)/dz at 2.7 m  ", np.round(true_slope, 3))
    print("  gain needed exp(a(z) z), 2.7", np.round(np.exp(az[1]), 2))
    print("  the true slope as constant  ", np.round(np.exp(true_slope * 2.7), 2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
