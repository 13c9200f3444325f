"""numba kernel applying fitted parameters to a whole frame (the CPU fast path of
:meth:`reefscout.color.DeepSeeColor.correct`; its reference is the torch model)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(parallel=True, fastmath=True, cache=True)
def apply_lut(image, z, valid, z0, z1, B_lut, G_lut, max_log_gain):  # pragma: no cover
    """``J = clip((I - B(z)) exp(g(z)), 0, 1)`` with ``B`` and the log-gain ``g = a(z) z``
    (Eq. 4.2.8) interpolated linearly from tables ``(L, 3)`` over ``[z0, z1]``; ``g`` is capped
    at ``max_log_gain``.  Invalid pixels are copied.  Returns ``J`` and a ``lost`` mask (direct
    signal <= 0 or gain capped)."""
    H, W = z.shape
    L = B_lut.shape[0]
    J = np.empty((H, W, 3), np.float32)
    lost = np.zeros((H, W, 3), np.bool_)
    scale = (L - 1) / (z1 - z0) if z1 > z0 else 0.0
    for i in nb.prange(H):
        for j in range(W):
            if not valid[i, j]:
                for c in range(3):
                    J[i, j, c] = image[i, j, c]
                continue
            f = (z[i, j] - z0) * scale
            f = min(max(f, 0.0), L - 1.000001)
            k = int(f)
            fr = f - k
            for c in range(3):
                B = B_lut[k, c] + fr * (B_lut[k + 1, c] - B_lut[k, c])
                g = G_lut[k, c] + fr * (G_lut[k + 1, c] - G_lut[k, c])
                D = image[i, j, c] - B
                capped = g >= max_log_gain
                if capped:
                    g = max_log_gain
                v = D * math.exp(g)
                J[i, j, c] = min(max(v, 0.0), 1.0)
                lost[i, j, c] = capped or D <= 0.0
    return J, lost
