"""Stationary Gaussian random fields on regular grids.

A field ``g`` on a grid with spacing ``h`` has zero mean, unit variance and the squared-exponential
covariance ``Cov(g(p), g(p + r)) = exp(-|r|^2 / (2 l^2))`` with correlation length ``l`` in
metres.  Samples are drawn exactly (up to the clipping of tiny negative eigenvalues) by circulant
embedding on a torus padded by ``pad_factor * l`` on every side, so the periodic wrap-around
leaves no visible correlation (exp(-pad^2/2) < 1e-7 for the default ``pad_factor = 6``).
"""

from __future__ import annotations

import numpy as np

from .._stats import norm_ppf
from .._validate import positive_float, positive_int

__all__ = ["empirical_correlation", "gaussian_random_field", "indicator_correlation",
           "smooth_colour_image", "squared_exponential"]


def squared_exponential(r_m: np.ndarray, length_m: float) -> np.ndarray:
    """Correlation ``exp(-r^2 / (2 l^2))`` at distance ``r_m``."""
    return np.exp(-0.5 * (np.asarray(r_m, dtype=np.float64) / length_m) ** 2)


def gaussian_random_field(shape: tuple[int, int], spacing_m: float, length_m: float,
                          rng: np.random.Generator, *, pad_factor: float = 6.0) -> np.ndarray:
    """Draw one unit-variance field of ``shape`` (rows, cols) with correlation length ``length_m``.

    Returns float64 ``(rows, cols)``.
    """
    rows = positive_int(shape[0], "shape[0]")
    cols = positive_int(shape[1], "shape[1]")
    h = positive_float(spacing_m, "spacing_m")
    ell = positive_float(length_m, "length_m")
    pad = int(np.ceil(pad_factor * ell / h))
    R, C = _fft_size(rows + pad), _fft_size(cols + pad)
    # Periodic distances on the R x C torus.
    dr = np.minimum(np.arange(R), R - np.arange(R)) * h
    dc = np.minimum(np.arange(C), C - np.arange(C)) * h
    cov = np.exp(-0.5 * (dr[:, None] ** 2 + dc[None, :] ** 2) / ell**2)
    spectrum = np.fft.rfft2(cov).real
    np.maximum(spectrum, 0.0, out=spectrum)
    noise = rng.standard_normal((R, C))
    field = np.fft.irfft2(np.sqrt(spectrum) * np.fft.rfft2(noise), s=(R, C))
    return field[:rows, :cols]


def _fft_size(n: int) -> int:
    """Smallest 5-smooth integer >= n (fast FFT length)."""
    from scipy.fft import next_fast_len

    return next_fast_len(n, real=True)


def empirical_correlation(field: np.ndarray, max_lag: int) -> np.ndarray:
    """Sample autocorrelation along rows and columns averaged, at integer lags ``0..max_lag``.

    Used to check a field against :func:`squared_exponential`; returns ``(max_lag + 1,)``.
    """
    f = np.asarray(field, dtype=np.float64)
    f = (f - f.mean()) / f.std()
    out = np.empty(max_lag + 1)
    for k in range(max_lag + 1):
        a = np.mean(f[:, : f.shape[1] - k] * f[:, k:]) if k < f.shape[1] else np.nan
        b = np.mean(f[: f.shape[0] - k, :] * f[k:, :]) if k < f.shape[0] else np.nan
        out[k] = np.nanmean([a, b])
    return out


def indicator_correlation(rho: np.ndarray, p: float) -> np.ndarray:
    """Correlation of the indicator ``1[g > t]`` with ``P(g > t) = p`` for a Gaussian field whose
    correlation at some lag is ``rho``: ``(Phi2(t, t; rho) - p^2) / (p (1 - p))`` where ``Phi2``
    is the bivariate normal orthant probability."""
    from scipy.stats import multivariate_normal  # ~1 s to import: only here

    t = norm_ppf(1 - p)
    rho = np.atleast_1d(np.asarray(rho, dtype=np.float64))
    out = np.empty_like(rho)
    for i, r in enumerate(rho):
        if r >= 1 - 1e-9:
            out[i] = 1.0  # identical indicators
            continue
        # P(g1 > t, g2 > t) = P(-g1 < -t, -g2 < -t) = Phi2(-t, -t; r)
        joint = multivariate_normal(mean=[0, 0], cov=[[1, r], [r, 1]]).cdf([-t, -t])
        out[i] = (joint - p * p) / (p * (1 - p))
    return out


def smooth_colour_image(shape: tuple[int, int], rng: np.random.Generator, mean: float = 0.5,
                        amp: float = 0.18) -> np.ndarray:
    """A natural-looking true colour ``J (rows, cols, 3)`` float32 in [0.02, 0.98]: three
    correlated smooth random fields (correlation length 12 pixels) around a grey ``mean``,
    for colour-correction scenes with known truth."""
    g = [gaussian_random_field(shape, 1.0, 12.0, r) for r in rng.spawn(4)]
    J = np.stack([mean + amp * (0.7 * g[0] + 0.5 * g[c + 1]) for c in range(3)], -1)
    return np.clip(J, 0.02, 0.98).astype(np.float32)
