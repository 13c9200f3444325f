"""numba kernels for the renderer's per-pixel hot loops.

Each kernel has a pure-numpy reference (:meth:`reefscout.world.render.Renderer.form` and
``_sensor_reference``) that the tests compare it against.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S40 = np.uint64(40)
_S16 = np.uint64(16)
_MASK24 = np.uint64(0xFFFFFF)
_INV24 = np.float32(1.0 / 16777216.0)  # 2**-24
_TWO_PI = np.float32(2.0 * math.pi)


@nb.njit(inline="always")
def _splitmix(x):  # pragma: no cover - compiled
    z = x + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@nb.njit(inline="always", fastmath=True)
def _hash_normal3(seed, index):  # pragma: no cover - compiled
    """Three standard normals that depend only on ``(seed, index)`` (splitmix64 hashing and
    Box-Muller in float32), so parallel kernels give the same noise whatever the thread
    schedule."""
    h1 = _splitmix(seed ^ (np.uint64(index) * _GOLDEN))
    h2 = _splitmix(h1)
    # four 24-bit uniforms from two 64-bit hashes
    u1 = (np.float32(h1 >> _S40) + np.float32(1.0)) * _INV24  # (0, 1]
    u2 = np.float32((h1 >> _S16) & _MASK24) * _INV24
    u3 = (np.float32(h2 >> _S40) + np.float32(1.0)) * _INV24
    u4 = np.float32((h2 >> _S16) & _MASK24) * _INV24
    r1 = math.sqrt(np.float32(-2.0) * math.log(u1))
    r2 = math.sqrt(np.float32(-2.0) * math.log(u3))
    a1 = _TWO_PI * u2
    a2 = _TWO_PI * u4
    return r1 * math.cos(a1), r1 * math.sin(a1), r2 * math.cos(a2)


@nb.njit(parallel=True, cache=True)
def hash_normals(seed, H, W):  # pragma: no cover - compiled
    """The standard normals :func:`form_and_sense` adds, as an ``(H, W, 3)`` f32 array."""
    out = np.empty((H, W, 3), np.float32)
    for i in nb.prange(H):
        for j in range(W):
            n0, n1, n2 = _hash_normal3(seed, i * W + j)
            out[i, j, 0] = n0
            out[i, j, 1] = n1
            out[i, j, 2] = n2
    return out


LUT_SIZE = 2048


@nb.njit(cache=True)
def _formation_lut(z0, z1, gamma_inf, beta, eta, alpha, w, v, y, x):  # pragma: no cover
    """A(z) and B(z) (Eqs. 4.1.4, 4.2.1, 4.2.6) tabulated at LUT_SIZE ranges in [z0, z1]."""
    A = np.empty((LUT_SIZE, 3), np.float64)
    B = np.empty((LUT_SIZE, 3), np.float64)
    dz = (z1 - z0) / (LUT_SIZE - 1)
    for k in range(LUT_SIZE):
        zz = z0 + k * dz
        for c in range(3):
            a = w[c] * math.exp(-v[c] * zz) + y[c] * math.exp(-x[c] * zz)  # Eq. (4.2.6)
            A[k, c] = math.exp(-a * zz)  # Eq. (4.1.4)
            B[k, c] = (gamma_inf[c] * (1.0 - math.exp(-beta[c] * zz))
                       + eta[c] * math.exp(-alpha[c] * zz))  # Eq. (4.2.1)
    return A, B


@nb.njit(parallel=True, fastmath=True, cache=True)
def form_and_sense(J, z, valid, z0, z1, gamma_inf, beta, eta, alpha, w, v, y, x,
                   seed, read_var, shot_gain, levels):  # pragma: no cover - compiled
    """``I = J A(z) + B(z)`` (Eq. 4.1.1) plus noise ``sqrt(read_var + shot_gain * I) * n``
    with ``n = hash_normals(seed, ...)``, clipped to [0, 1] and quantised to ``levels``
    (0: none).  J: (H, W, 3) f32, z: (H, W) f32 with valid ranges inside [z0, z1],
    valid: (H, W) bool, params (3,) f32; ``read_var = shot_gain = 0`` turns noise off.

    A and B are interpolated linearly from a table of LUT_SIZE ranges over [z0, z1]; the
    interpolation error is below ``(z1 - z0)^2 / LUT_SIZE^2 / 8 * max|A''|`` (~1e-7 for a few
    metres of range), far under one 16-bit quantisation step.
    """
    H, W = z.shape
    out = np.empty((H, W, 3), np.float32)
    noisy = read_var > 0 or shot_gain > 0
    if z1 <= z0:
        z1 = z0 + 1e-3
    A, B = _formation_lut(z0, z1, gamma_inf, beta, eta, alpha, w, v, y, x)
    scale = (LUT_SIZE - 1) / (z1 - z0)
    for i in nb.prange(H):
        for j in range(W):
            if noisy:
                nn = _hash_normal3(seed, i * W + j)
            else:
                nn = (0.0, 0.0, 0.0)
            f = (z[i, j] - z0) * scale
            f = min(max(f, 0.0), LUT_SIZE - 1.000001)
            k = int(f)
            fr = f - k
            for c in range(3):
                if valid[i, j]:
                    Ac = A[k, c] + fr * (A[k + 1, c] - A[k, c])
                    Bc = B[k, c] + fr * (B[k + 1, c] - B[k, c])
                    val = J[i, j, c] * Ac + Bc
                else:
                    val = gamma_inf[c]
                if noisy:
                    val += math.sqrt(read_var + shot_gain * max(val, 0.0)) * nn[c]
                val = min(max(val, 0.0), 1.0)
                if levels > 0:
                    val = round(val * levels) / levels
                out[i, j, c] = val
    return out


@nb.njit(cache=True, fastmath=True)
def _bilinear(img, fx, fy):  # pragma: no cover - compiled
    """Bilinear sample of ``img`` (R, C) at fractional pixel (fx, fy) with edge replication."""
    R, C = img.shape
    fx = min(max(fx, 0.0), C - 1.0)
    fy = min(max(fy, 0.0), R - 1.0)
    j0 = min(int(fx), C - 2) if C > 1 else 0
    i0 = min(int(fy), R - 2) if R > 1 else 0
    ax = fx - j0
    ay = fy - i0
    j1 = min(j0 + 1, C - 1)
    i1 = min(i0 + 1, R - 1)
    return ((1 - ay) * ((1 - ax) * img[i0, j0] + ax * img[i0, j1])
            + ay * ((1 - ax) * img[i1, j0] + ax * img[i1, j1]))


@nb.njit(parallel=True, fastmath=True, cache=True)
def cast_rays(d, cx, cy, cz, elevation, x0, y0, spacing, z_top, slope_max, max_range, tol):
    # pragma: no cover - compiled
    """First intersection of unit world rays ``d (H, W, 3)`` from ``(cx, cy, cz)`` with the
    height field ``elevation`` (sea-floor z on a raster with corner ``(x0, y0)``, ``spacing`` m).

    Conservative ("sphere tracing") steps for height fields: starting where the ray crosses
    ``z_top`` (>= every elevation), advance by ``f / (|d_z| + L |d_xy|)`` where ``f`` is the
    ray's height above the floor and ``L = slope_max`` bounds ``|grad h|``: a step never passes
    the first hit.  Stops when ``f < tol`` metres.  Returns ``t (H, W)`` (ray length = range in
    m), the hit point ``px, py`` and ``valid``.
    """
    H, W = d.shape[0], d.shape[1]
    t = np.zeros((H, W), np.float32)
    px = np.zeros((H, W), np.float32)
    py = np.zeros((H, W), np.float32)
    valid = np.zeros((H, W), np.bool_)
    for i in nb.prange(H):
        for j in range(W):
            dx = d[i, j, 0]
            dy = d[i, j, 1]
            dz = d[i, j, 2]
            if dz > -1e-4:
                continue
            rate = -dz + slope_max * math.sqrt(dx * dx + dy * dy)
            tt = max(0.0, (cz - z_top) / -dz)
            hit = False
            t_prev = -1.0
            f_prev = 0.0
            for _ in range(200):
                f = cz + tt * dz - _bilinear(elevation, (cx + tt * dx - x0) / spacing - 0.5,
                                             (cy + tt * dy - y0) / spacing - 0.5)
                if f < tol:
                    hit = f > -0.05  # else the camera is buried in the sea floor
                    break
                step = f / rate  # conservative: never passes the first hit
                if t_prev >= 0.0 and f < 0.05 and f_prev > f:
                    # near the floor: try a secant step, keep it only if it stays above
                    ts = tt + f * (tt - t_prev) / (f_prev - f)
                    fs = cz + ts * dz - _bilinear(elevation, (cx + ts * dx - x0) / spacing - 0.5,
                                                  (cy + ts * dy - y0) / spacing - 0.5)
                    if -tol < fs < f and ts > tt:
                        t_prev, f_prev, tt = tt, f, ts
                        if fs < tol:
                            hit = True
                            break
                        continue
                t_prev, f_prev = tt, f
                tt += step
                if tt > max_range:
                    break
            if hit and tt > 0:
                t[i, j] = tt
                px[i, j] = cx + tt * dx
                py[i, j] = cy + tt * dy
                valid[i, j] = True
    return t, px, py, valid


@nb.njit(parallel=True, fastmath=True, cache=True)
def fan_mask(px, py, valid, fans):  # pragma: no cover - compiled
    """Pixels whose sea-floor point lies inside a target (sea fan) outline.

    ``fans``: (N, 4) rows ``(x, y, radius_m, phase)``; the outline is
    ``r(theta) = radius (0.8 + 0.2 sin(3 theta + phase))`` (a lobed fan seen from above).
    """
    H, W = px.shape
    out = np.zeros((H, W), np.bool_)
    n = fans.shape[0]
    for i in nb.prange(H):
        for j in range(W):
            if not valid[i, j]:
                continue
            for k in range(n):
                dx = px[i, j] - fans[k, 0]
                dy = py[i, j] - fans[k, 1]
                r2 = dx * dx + dy * dy
                rmax = fans[k, 2]
                if r2 > rmax * rmax:
                    continue
                th = math.atan2(dy, dx)
                rr = rmax * (0.8 + 0.2 * math.sin(3.0 * th + fans[k, 3]))
                if r2 <= rr * rr:
                    out[i, j] = True
                    break
    return out


@nb.njit(parallel=True, fastmath=True, cache=True)
def wrap_coords(px, py, pixel_m, period):  # pragma: no cover - compiled
    """Tile pixel coordinates ``(px / pixel_m) mod period`` for world points (float32 maps)."""
    H, W = px.shape
    u = np.empty((H, W), np.float32)
    v = np.empty((H, W), np.float32)
    inv = 1.0 / pixel_m
    for i in nb.prange(H):
        for j in range(W):
            a = px[i, j] * inv
            b = py[i, j] * inv
            u[i, j] = a - math.floor(a / period) * period
            v[i, j] = b - math.floor(b / period) * period
    return u, v


@nb.njit(parallel=True, fastmath=True, cache=True)
def textured_albedo(tiles, cls, fan, valid, px, py, pixel_m, tint, shade):
    # pragma: no cover - compiled
    """True colour ``J (H, W, 3)``: bilinear, wrapped lookup in tile ``cls[i, j]`` (or the last
    tile, the target's, where ``fan``), times ``tint`` and ``shade``; 0 where not ``valid``.

    tiles: (K, n, n, 3) f32; cls: (H, W) u8; tint: (H, W, 3); shade: (H, W).
    """
    H, W = cls.shape
    n = tiles.shape[1]
    fan_tile = tiles.shape[0] - 1
    inv = 1.0 / pixel_m
    J = np.zeros((H, W, 3), np.float32)
    for i in nb.prange(H):
        for j in range(W):
            if not valid[i, j]:
                continue
            k = fan_tile if fan[i, j] else cls[i, j]
            a = px[i, j] * inv - 0.5
            b = py[i, j] * inv - 0.5
            fa = math.floor(a)
            fb = math.floor(b)
            ax = a - fa
            ay = b - fb
            j0 = int(fa - math.floor(fa / n) * n)
            i0 = int(fb - math.floor(fb / n) * n)
            j1 = (j0 + 1) % n
            i1 = (i0 + 1) % n
            s = shade[i, j]
            for c in range(3):
                val = ((1 - ay) * ((1 - ax) * tiles[k, i0, j0, c] + ax * tiles[k, i0, j1, c])
                       + ay * ((1 - ax) * tiles[k, i1, j0, c] + ax * tiles[k, i1, j1, c]))
                val *= tint[i, j, c] * s
                J[i, j, c] = min(max(val, 0.0), 1.0)
    return J
