"""Baselines for colour correction: Sea-thru (Akkaynak & Treibitz, CVPR 2019), gray-world and
contrast stretch.

Sea-thru, as described in the paper and Sec. 4.2.1:

1. *Backscatter*: pixels are binned into 10 evenly spaced range windows; the darkest 1 % of
   each (by RGB norm) are assumed to have ``J = 0`` and Eq. (4.2.1) is fitted to them per
   channel with ``scipy.optimize.curve_fit`` (Eq. 4.2.5), keeping the best of several starts.
2. *Illuminant*: the local space average colour (LSAC) of the direct signal, a diffusion that
   averages only over neighbours at similar range, times ``f = 2`` gives ``E_c(z)``.
3. *Attenuation*: ``beta_D(z) = w exp(-v z) + y exp(-x z)`` (Eq. 4.2.6) is fitted so that
   ``-log E_c / beta_D(z)`` reproduces the range map, and ``J = D exp(beta_D(z) z)``.
4. A global gray-world white balance.

Its cost grows with the pixel count (the sort for the dark pixels, the LSAC diffusion); we run
the diffusion on a copy downscaled to ``lsac_size`` pixels on its long side, which is faster
than the paper's full-resolution version and does not change its character.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit

from ..water import WaterType
from .deepseecolor import Correction, _prepare

__all__ = ["SeaThru", "SeaThruConfig", "contrast_stretch", "gray_world"]

log = logging.getLogger(__name__)


def gray_world(image: Any) -> np.ndarray:
    """Scale each channel so its mean equals the mean over all channels; clip to [0, 1]."""
    from ..io.images import to_float_image

    img = to_float_image(image)
    m = img.reshape(-1, 3).mean(0)
    return np.clip(img * (m.mean() / np.maximum(m, 1e-6)), 0, 1).astype(np.float32)


def contrast_stretch(image: Any, low_pct: float = 1.0, high_pct: float = 99.0) -> np.ndarray:
    """Per-channel linear stretch of the [low, high] percentiles to [0, 1]."""
    from ..io.images import to_float_image

    img = to_float_image(image)
    lo = np.percentile(img.reshape(-1, 3), low_pct, axis=0)
    hi = np.percentile(img.reshape(-1, 3), high_pct, axis=0)
    return np.clip((img - lo) / np.maximum(hi - lo, 1e-6), 0, 1).astype(np.float32)


@dataclass(frozen=True)
class SeaThruConfig:
    n_bins: int = 10  # range windows (Sea-thru)
    dark_fraction: float = 0.01  # darkest 1 % per window
    restarts: int = 10
    lsac_p: float = 0.01  # weight of the pixel itself in each diffusion step
    lsac_iters: int = 300
    lsac_size: int = 256
    range_eps: float = 0.1  # neighbours within this fraction of the range span
    f: float = 2.0  # illuminant = f * local average (gray world locally)
    fit_samples: int = 4000
    white_balance: bool = True


def _bs_model(z, binf, beta_b, jp, beta_dp):
    return binf * (1 - np.exp(-beta_b * z)) + jp * np.exp(-beta_dp * z)


def _bd_model(z, w, v, y, x):
    return w * np.exp(-v * z) + y * np.exp(-x * z)


class SeaThru:
    """Sea-thru colour reconstruction with the same interface as
    :class:`~reefscout.color.DeepSeeColor` (``fit``, ``correct``, ``water``)."""

    def __init__(self, config: SeaThruConfig | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.config = config or SeaThruConfig()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.bs_params = np.zeros((3, 4))
        self.bd_params = np.zeros((3, 4))
        self._wb = np.ones(3)
        self.timings: dict[str, float] = {}

    # -- stage 1: backscatter ----------------------------------------------------------------
    def _fit_backscatter(self, img: np.ndarray, z: np.ndarray, v: np.ndarray) -> None:
        cfg = self.config
        zz, II = z[v], img[v]
        edges = np.linspace(zz.min(), zz.max() + 1e-6, cfg.n_bins + 1)
        b = np.clip(np.searchsorted(edges, zz, side="right") - 1, 0, cfg.n_bins - 1)
        norm = np.linalg.norm(II, axis=1)
        pts_z, pts_I = [], []
        for k in range(cfg.n_bins):
            idx = np.flatnonzero(b == k)
            if idx.size == 0:
                continue
            n = max(1, int(cfg.dark_fraction * idx.size))
            dark = idx[np.argpartition(norm[idx], n - 1)[:n]]
            pts_z.append(zz[dark])
            pts_I.append(II[dark])
        pz, pI = np.concatenate(pts_z), np.concatenate(pts_I)
        for c in range(3):
            self.bs_params[c] = self._best_fit(_bs_model, pz, pI[:, c],
                                               lo=[0, 0, 0, 0], hi=[1, 5, 1, 5])

    def _best_fit(self, fn, x, y, lo, hi) -> np.ndarray:
        best, best_err = np.array(lo, float), np.inf
        for _ in range(self.config.restarts):
            p0 = self.rng.uniform(lo, hi)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", OptimizeWarning)
                    p, _ = curve_fit(fn, x, y, p0=p0, bounds=(lo, hi), maxfev=2000)
            except (RuntimeError, ValueError):
                continue
            err = float(np.mean((fn(x, *p) - y) ** 2))
            if err < best_err:
                best, best_err = p, err
        return best

    # -- stage 2: illuminant and attenuation -------------------------------------------------
    def _lsac(self, D: np.ndarray, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        cfg = self.config
        h, w = z.shape
        s = min(1.0, cfg.lsac_size / max(h, w))
        size = (max(1, round(w * s)), max(1, round(h * s)))
        Ds = cv2.resize(D, size, interpolation=cv2.INTER_AREA)
        zs = cv2.resize(z, size, interpolation=cv2.INTER_NEAREST)
        vs = cv2.resize(v.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
        eps = cfg.range_eps * max(1e-6, float(z[v].max() - z[v].min()))
        a = Ds.copy()
        shifts = [(0, 1), (0, -1), (1, 0), (-1, 0)]
        nb_w = []
        for dy, dx in shifts:
            zn = np.roll(zs, (dy, dx), axis=(0, 1))
            vn = np.roll(vs, (dy, dx), axis=(0, 1))
            nb_w.append((np.abs(zn - zs) <= eps) & vn & vs)
        cnt = np.maximum(sum(m.astype(np.float32) for m in nb_w), 1)[..., None]
        for _ in range(cfg.lsac_iters):
            acc = np.zeros_like(a)
            for (dy, dx), m in zip(shifts, nb_w, strict=True):
                acc += np.roll(a, (dy, dx), axis=(0, 1)) * m[..., None]
            a = cfg.lsac_p * Ds + (1 - cfg.lsac_p) * acc / cnt
        return cv2.resize(a, (w, h), interpolation=cv2.INTER_LINEAR)

    def _fit_attenuation(self, D: np.ndarray, z: np.ndarray, v: np.ndarray) -> None:
        cfg = self.config
        E = np.clip(cfg.f * self._lsac(D, z, v), 1e-4, 1.0)
        idx = np.flatnonzero(v.reshape(-1))
        if idx.size > cfg.fit_samples:
            idx = self.rng.choice(idx, cfg.fit_samples, replace=False)
        zz = z.reshape(-1)[idx].astype(np.float64)
        for c in range(3):
            logE = np.log(E.reshape(-1, 3)[idx, c].astype(np.float64))

            def zhat(zv, w, vv, y, x, logE=logE):  # -log E / beta_D(z) should equal z
                return -logE / np.maximum(_bd_model(zv, w, vv, y, x), 1e-6)

            self.bd_params[c] = self._best_fit(zhat, zz, zz, lo=[0, 0, 0, 0],
                                               hi=[5, 5, 5, 5])

    # -- public API ---------------------------------------------------------------------------
    def fit(self, image: Any, range_m: Any, *, valid: Any | None = None) -> SeaThru:
        import time

        img, z, v = _prepare(image, range_m, valid)
        t0 = time.perf_counter()
        self._fit_backscatter(img, z, v)
        t1 = time.perf_counter()
        D = np.clip(img - self._B(z), 0, 1).astype(np.float32)
        self._fit_attenuation(D, z, v)
        t2 = time.perf_counter()
        self._wb = np.ones(3)
        if self.config.white_balance:
            J = self._raw_J(img, z)[v]
            m = J.mean(0)
            self._wb = 0.5 / np.maximum(m, 1e-6)
        self.timings = {"backscatter_s": t1 - t0, "attenuation_s": t2 - t1}
        return self

    def _B(self, z: np.ndarray) -> np.ndarray:
        return np.stack([_bs_model(z, *self.bs_params[c]) for c in range(3)], -1)

    def _log_gain(self, z: np.ndarray) -> np.ndarray:
        return np.stack([_bd_model(z, *self.bd_params[c]) * z for c in range(3)], -1)

    def _raw_J(self, img: np.ndarray, z: np.ndarray) -> np.ndarray:
        return (img - self._B(z)) * np.exp(np.minimum(self._log_gain(z), np.log(100.0)))

    def correct(self, image: Any, range_m: Any, *, valid: Any | None = None) -> Correction:
        img, z, v = _prepare(image, range_m, valid)
        B = self._B(z).astype(np.float32)
        D = img - B
        lg = self._log_gain(z)
        gain = np.exp(np.minimum(lg, np.log(100.0))).astype(np.float32)
        J = np.clip(D * gain * self._wb, 0, 1).astype(np.float32)
        J[~v] = img[~v]
        lost = ((D <= 0) | (lg >= np.log(100.0))) & v[..., None]
        return Correction(J=J, valid=v, lost=lost, direct=D, backscatter=B, gain=gain)

    def water(self) -> WaterType:
        """Parameters in the DeepSeeColor layout (Sea-thru's J' and beta_D' are eta, alpha)."""
        bp, dp = self.bs_params, self.bd_params
        return WaterType("seathru", gamma_inf=tuple(np.clip(bp[:, 0], 0, 1)),
                         beta=tuple(bp[:, 1]), eta=tuple(bp[:, 2]), alpha=tuple(bp[:, 3]),
                         w=tuple(dp[:, 0]), v=tuple(dp[:, 1]), y=tuple(dp[:, 2]),
                         x=tuple(dp[:, 3]))
