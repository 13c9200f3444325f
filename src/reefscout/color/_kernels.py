"""numba kernel applying fitted parameters to a whole frame (the CPU fast path of
:meth:`reefscout.color.DeepSeeColor.correct`; its reference is the torch model).

The kernels leave the interpreter's lock (``nogil``): a survey corrects the next frame in a
thread while the topic model maps the one before (``experiments.survey_map``)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(inline="always", cache=True)
def _lut_pos(zij, z0, scale, L):  # pragma: no cover
    """The table entry ``k`` at or below range ``zij`` and the fraction ``fr`` towards the
    next (ranges outside the table clamp to its ends), for a linear interpolation
    ``T[k] + fr (T[k + 1] - T[k])`` of a table over ``[z0, z1]`` with ``scale = (L - 1) /
    (z1 - z0)``."""
    f = min(max((zij - z0) * scale, 0.0), L - 1.000001)
    k = int(f)
    return k, f - k


@nb.njit(parallel=True, fastmath=True, cache=True, nogil=True)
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
            k, fr = _lut_pos(z[i, j], z0, scale, L)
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


@nb.njit(fastmath=True, cache=True, nogil=True)
def dark_scale(image, z, mask, z0, z1, B_lut, black, share):  # pragma: no cover
    """Per channel, the factor on the subtracted backscatter (tabulated as in
    :func:`apply_lut`) at which at most ``floor(share n)`` of the ``n`` evidence pixels (of
    ``mask``, with a channel above ``black``) have that channel at or below 0: the order
    statistic of ``I_c / B_c(z)`` just under, at most 1.  Only ratios below 1 can lower it:
    a first pass counts them, and only where they exceed the budget does a second keep them
    (memory: the candidates, not the frame) for a partial sort (the reference is
    ``DeepSeeColor._dark_scale`` on every ratio).  ``(3,)`` float64."""
    H, W = z.shape
    L = B_lut.shape[0]
    scale = (L - 1) / (z1 - z0) if z1 > z0 else 0.0
    out = np.ones(3)
    low = np.empty((3, 0))
    cnt = np.zeros(3, np.int64)
    n = 0
    for rep in range(2):  # 0: count, 1: keep
        cnt[:] = 0
        n = 0
        for i in range(H):
            for j in range(W):
                if not mask[i, j] or (image[i, j, 0] <= black and image[i, j, 1] <= black
                                      and image[i, j, 2] <= black):
                    continue
                n += 1
                k, fr = _lut_pos(z[i, j], z0, scale, L)
                for c in range(3):
                    B = B_lut[k, c] + fr * (B_lut[k + 1, c] - B_lut[k, c])
                    I = np.float64(image[i, j, c])
                    if B > 0.0 and I < B:
                        if rep == 1:
                            low[c, cnt[c]] = I / B
                        cnt[c] += 1
        if rep == 0:
            if cnt.max() <= int(share * n):  # within the budget: nothing to sort
                return out
            low = np.empty((3, cnt.max()))
    k = int(share * n)
    for c in range(3):
        if cnt[c] > k:
            v = np.partition(low[c, :cnt[c]], k)[k] * (1.0 - 1e-6)
            out[c] = min(1.0, max(v, 0.0))
    return out


@nb.njit(fastmath=True, cache=True, nogil=True)
def bright_scale(image, z, mask, z0, z1, B_lut, G_lut, max_log_gain, q):  # pragma: no cover
    """The factor on the gain at which at most ``1 - q`` of the pixels of ``mask`` none of
    whose channels is lost (direct signal <= 0, or gain at its cap, as :func:`apply_lut`
    flags them) correct to 1 or above: ``1 / P`` just under, ``P`` the order statistic of
    their largest corrected channel at or above the q-quantile (numpy's
    ``method="higher"``), at most 1.  Only peaks above 1 can lower it: a first pass counts
    them, and only where the order statistic is among them does a second keep them (the
    reference is ``DeepSeeColor._bright_scale`` on every peak)."""
    H, W = z.shape
    L = B_lut.shape[0]
    scale = (L - 1) / (z1 - z0) if z1 > z0 else 0.0
    # exp(g) at the table's entries: exp of the interpolated g lies between its two ends, so
    # a pixel whose every channel is at most 1 at the larger end needs no exp of its own
    E_lut = np.exp(G_lut)
    high = np.empty(0)
    m = 0
    n = 0
    idx = 0
    for rep in range(2):  # 0: count, 1: keep
        m = 0
        n = 0
        for i in range(H):
            for j in range(W):
                if not mask[i, j]:
                    continue
                k, fr = _lut_pos(z[i, j], z0, scale, L)
                peak = 0.0
                kept = True
                maybe = False  # some channel's bound above 1 (a superset of the peaks > 1)
                for c in range(3):
                    B = B_lut[k, c] + fr * (B_lut[k + 1, c] - B_lut[k, c])
                    g = G_lut[k, c] + fr * (G_lut[k + 1, c] - G_lut[k, c])
                    D = image[i, j, c] - B
                    if D <= 0.0 or g >= max_log_gain:
                        kept = False
                        break
                    if D * max(E_lut[k, c], E_lut[k + 1, c]) > 1.0:
                        maybe = True
                        if rep == 1:
                            peak = max(peak, D * math.exp(g))
                if kept:
                    n += 1
                    if maybe:
                        if rep == 1:
                            high[m] = peak
                        m += 1
        if rep == 0:
            if n == 0:
                return 1.0
            idx = int(math.ceil(q * (n - 1)))  # noqa: RUF046 (numba: an integer index)
            if idx < n - m:  # the order statistic is among the peaks at or below 1
                return 1.0
            high = np.empty(m)
    above = high[high > 1.0]  # the exact peaks over 1 (the bound let a few through)
    m = above.size
    if idx < n - m:
        return 1.0
    top = np.partition(above, idx - (n - m))[idx - (n - m)]
    return min(1.0, (1.0 - 1e-6) / top)
