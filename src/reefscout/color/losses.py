"""Self-supervised training losses of DeepSeeColor (thesis Sec. 4.2.1-4.2.2), weighted.

All take per-pixel tensors ``(P, 3)`` (a subsample or a whole frame, flattened) and per-pixel
weights ``(P,)`` that make weighted means estimate the full frame's statistics under the
range-stratified sampling of :mod:`.sampling` (all ones for a plain frame).
"""

from __future__ import annotations

import torch

__all__ = ["backscatter_loss", "intensity_loss", "range_chroma_loss", "saturation_loss",
           "variation_loss"]


def _wmean(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Weighted mean over pixels: (P, C) -> (C,)."""
    return (x * w[:, None]).sum(0) / w.sum()


def backscatter_loss(D: torch.Tensor, w: torch.Tensor, k: float = 1000.0) -> torch.Tensor:
    """Eq. (4.2.4) per pixel: ``sum_c max(D_c, 0) - k min(D_c, 0)``, weighted mean over pixels.

    Minimised, it pushes ``B`` up to the lower envelope of the image intensity at each range
    while (for large ``k``) never predicting a negative direct signal."""
    per = torch.relu(D) + k * torch.relu(-D)
    return (per.sum(1) * w).sum() / w.sum()


def saturation_loss(J: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """``1/(3N) sum_c ||max(J_c - 1, 0)||^2``: penalises over-saturated output (Eq. 4.2.9)."""
    return _wmean(torch.relu(J - 1.0) ** 2, w).mean()


def intensity_loss(J: torch.Tensor, w: torch.Tensor, target: float = 0.5,
                   per_channel: bool = True) -> torch.Tensor:
    """``1/3 sum_c (mean(J_c) - 0.5)^2``: a gray-world white balance (Eq. 4.2.9).

    ``per_channel=False``: ``(mean_c mean(J_c) - 0.5)^2``, the brightness alone, which leaves
    the colour balance to the other terms (a scene need not be grey on average)."""
    m = _wmean(J, w)
    if not per_channel:
        return (m.mean() - target) ** 2
    return ((m - target) ** 2).mean()


def variation_loss(J: torch.Tensor, D: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """``1/3 sum_c (s(J_c) - s(D_c))^2``: penalises changing each channel's spread, which keeps
    the attenuation coefficients from growing without bound (Eq. 4.2.9)."""
    mJ, mD = _wmean(J, w), _wmean(D, w)
    sJ = torch.sqrt(_wmean((J - mJ) ** 2, w) + 1e-12)
    sD = torch.sqrt(_wmean((D - mD) ** 2, w) + 1e-12)
    return ((sJ - sD) ** 2).mean()


def range_chroma_loss(J: torch.Tensor, w: torch.Tensor, bins: torch.Tensor, n_bins: int,
                      eps: float = 1e-3) -> torch.Tensor:
    """Range-invariant colour balance (an addition to Eq. 4.2.9).

    In water the colour cast grows with range; after correction the *chromaticity* of the
    scene, averaged over a range bin, should not depend on the range.  With ``m_bc`` the
    weighted mean of ``J_c`` in range bin ``b``, ``chi_bc = log m_bc - mean_c log m_bc``; the loss
    is the bin-population-weighted variance of ``chi`` across bins, averaged over channels.
    Brightness may still vary with range (it is removed by ``chi``), so scenes whose content
    changes with range are only constrained in colour balance.
    """
    one = torch.nn.functional.one_hot(bins, n_bins).to(J.dtype) * w[:, None]  # (P, R)
    mass = one.sum(0)  # (R,)
    present = mass > 0
    m = (one.T @ J) / (mass[:, None] + 1e-12)  # (R, 3)
    logm = torch.log(torch.clamp(m, min=eps))
    chi = logm - logm.mean(1, keepdim=True)
    pw = mass * present / mass[present].sum()
    centre = (chi * pw[:, None]).sum(0, keepdim=True)
    return (((chi - centre) ** 2) * pw[:, None]).sum(0).mean()
