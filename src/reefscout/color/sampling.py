"""Range-stratified pixel subsampling: the parameter update costs O(samples), not O(pixels)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RangeSample", "stratified_sample"]


@dataclass(frozen=True)
class RangeSample:
    """Flat pixel indices ``(P,)`` with their range bin ``(P,)`` and weights ``(P,)``
    (bin population / samples drawn from the bin, so weighted means are unbiased estimates
    of full-frame means over valid pixels)."""

    index: np.ndarray
    bins: np.ndarray
    weights: np.ndarray
    edges_m: np.ndarray


def stratified_sample(range_m: np.ndarray, valid: np.ndarray, n_samples: int, n_bins: int,
                      rng: np.random.Generator, *, oversample: int = 4) -> RangeSample:
    """Draw about ``n_samples`` valid pixels, equally many from each of ``n_bins`` range bins.

    Touches only ``oversample * n_samples`` random candidate pixels (never the whole frame), so
    its cost does not grow with the image.  Bins are evenly spaced between the candidates'
    smallest and largest range (as Sea-thru's 10 bins).  ``n_samples <= 0`` uses every valid
    pixel with unit weights.
    """
    flat_r = range_m.reshape(-1)
    flat_v = valid.reshape(-1)
    if n_samples <= 0 or oversample * n_samples >= flat_r.size:
        idx = np.flatnonzero(flat_v)
    else:
        cand = rng.integers(0, flat_r.size, oversample * n_samples)
        idx = cand[flat_v[cand]]
    if idx.size == 0:
        return RangeSample(idx, idx, np.zeros(0), np.zeros(n_bins + 1))
    r = flat_r[idx]
    lo, hi = float(r.min()), float(r.max())
    edges = np.linspace(lo, hi + 1e-6, n_bins + 1)
    b = np.clip(np.searchsorted(edges, r, side="right") - 1, 0, n_bins - 1)
    if n_samples <= 0 or idx.size <= n_samples:
        return RangeSample(idx, b, np.ones(idx.size), edges)
    per_bin = max(1, n_samples // n_bins)
    keep, weights = [], []
    order = rng.permutation(idx.size)
    b_perm = b[order]
    for k in range(n_bins):
        members = order[b_perm == k]
        if members.size == 0:
            continue
        take = members[:per_bin]
        keep.append(take)
        weights.append(np.full(take.size, members.size / take.size))
    sel = np.concatenate(keep)
    return RangeSample(idx[sel], b[sel], np.concatenate(weights), edges)
