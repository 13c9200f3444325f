"""DeepSeeColor: real-time colour correction by gradient descent on the image formation model.

>>> dsc = DeepSeeColor()
>>> dsc.fit(image, range_m, iters=500)           # doctest: +SKIP
>>> out = dsc.correct(image, range_m)            # doctest: +SKIP
>>> for frame in stream:                         # doctest: +SKIP
...     out = dsc.update(frame, iters=1)         # warm start: parameters and Adam state

Training (thesis Sec. 4.2): each iteration takes one Adam step on the backscatter model with the
loss of Eq. (4.2.4) and one on the attenuation model with the composite loss of Eq. (4.2.9) on
the direct signal ``D = I - B`` (held fixed for that step).  Steps use a range-stratified
subsample of valid pixels (:mod:`.sampling`), so an update costs the same at 0.7 and 2.4 MP;
:meth:`correct` then applies ``J = D exp(a(z) z)`` (Eq. 4.2.8) to the whole frame.
"""

from __future__ import annotations

import logging
import math
import os
import time
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from .._threads import torch_threads
from .._validate import fraction, positive_float, positive_int
from ..errors import (
    ConfigError,
    CorruptFileError,
    ImplausibleRangeWarning,
    ShapeError,
    ValueRangeError,
)
from ..frame import Frame, range_validity
from ..io.files import read_json, write_json
from ..io.images import to_float_image
from ..water import WaterType
from .adam import Adam
from .losses import (
    backscatter_loss,
    intensity_loss,
    range_chroma_loss,
    saturation_loss,
    variation_loss,
)
from .model import AttenuationModel, BackscatterModel, varies_with_range
from .sampling import stratified_sample

__all__ = ["PARAMETER_UNITS", "Correction", "DSCConfig", "DeepSeeColor"]

log = logging.getLogger(__name__)

PARAMETER_UNITS = {
    "gamma_inf": "image intensity [0, 1] (veiling light, Eq. 4.2.1)",
    "beta": "1/m (backscatter coefficient, Eq. 4.2.1)",
    "eta": "image intensity (residual backscatter, Eq. 4.2.1)",
    "alpha": "1/m (residual decay, Eq. 4.2.1)",
    "w": "1/m (attenuation coefficient a(z) = w exp(-v z) + y exp(-x z), Eq. 4.2.6)",
    "v": "1/m (Eq. 4.2.6)",
    "y": "1/m (Eq. 4.2.6)",
    "x": "1/m (Eq. 4.2.6)",
}


@dataclass(frozen=True)
class DSCConfig:
    """Hyper-parameters; the defaults follow the thesis except where said below.

    k : asymmetry of the backscatter loss, Eq. (4.2.4)
    lr : Adam learning rate on the softplus-parametrised physical parameters
    n_samples : pixels per update (range-stratified); 0 uses every valid pixel
    n_range_bins : strata for sampling and for the range-chroma loss
    w_saturation, w_intensity, w_variation : weights of the three terms of Eq. (4.2.9); the
        thesis sums them with weight 1.  Our default down-weights the variation term to 0.3:
        on the hard-water benchmark (red gain 15x at 8 m) weight 1 holds the red gain back
        (MAE 0.065 vs 0.047); the price is a brighter output for scenes darker than gray
        (see ``reefscout color reproduce quality``)
    w_range_chroma : weight of the range-invariant colour-balance term (an addition, see
        :func:`.losses.range_chroma_loss`; 0 = thesis losses only)
    max_gain : cap on the attenuation gain exp(a z) applied by :meth:`DeepSeeColor.correct`
        (and in the fit);
        pixels that hit it are flagged ``lost`` (the signal is gone, amplifying is noise)
    intensity_target : mean corrected intensity per channel (0.5 in Eq. 4.2.9)
    intensity : ``"brightness"`` (the default: only the mean over channels is pulled to the
        target, an exposure, so the colour balance is left to the physics, the range-chroma
        term) or ``"channel"`` (Eq. 4.2.9: every channel's mean pulled to the target, a
        grey-world balance, right only for scenes that are grey on average)
    residual : what the residual term ``eta exp(-alpha z)`` of Eq. (4.2.1) is.
        ``"envelope"`` (the default; as in Sea-thru [153]): the direct signal of the darkest
        pixels (``J_min A(z)``, not black in a scene without shadows), so it is fitted with
        the envelope (Eq. 4.2.4) but not subtracted: ``D = I - gamma_inf CGED(beta z)``.
        ``"subtract"`` (the thesis): part of the backscatter, so Eq. (4.2.8) corrects ``D = I -
        B_hat`` with all of Eq. (4.2.1)
    attenuation : the attenuation coefficient's model.  ``"constant"`` (the default): one
        coefficient per channel (``v = y = 0``), so ``A(0) = 1`` pins the colour balance (see
        :class:`~reefscout.color.model.AttenuationModel`).  ``"range"`` (the thesis): ``a(z)``
        of Eq. (4.2.6), two decaying exponentials, which can also play a white balance
    The three defaults were chosen together on development true images, most of them not
    grey on average, then scored on held-out ones, real charts and streams (the ablation is
    in docs/guide/color.md);
    :meth:`grey_world` gives the earlier defaults (Eq. 4.2.6-4.2.9 with the range-chroma
    term), better on a grey-on-average scene, and :meth:`thesis` the thesis' losses exactly.
    lr_final, anneal_min_iters : a :meth:`DeepSeeColor.fit` of at least ``anneal_min_iters``
        iterations decays the learning rate geometrically to ``lr * lr_final`` (the losses are
        piecewise linear: constant-step Adam hovers around the optimum); streaming
        :meth:`DeepSeeColor.update` calls keep ``lr``
    """

    k: float = 1000.0  # Eq. (4.2.4)
    lr: float = 0.05
    n_samples: int = 16384
    n_range_bins: int = 10  # Sea-thru's 10 range windows
    w_saturation: float = 1.0  # Eq. (4.2.9)
    w_intensity: float = 1.0  # Eq. (4.2.9)
    w_variation: float = 0.3  # thesis: 1 (Eq. 4.2.9)
    w_range_chroma: float = 1.0
    max_gain: float = 100.0
    intensity_target: float = 0.5
    intensity: str = "brightness"
    residual: str = "envelope"
    attenuation: str = "constant"
    lr_final: float = 0.05
    anneal_min_iters: int = 100

    def __post_init__(self) -> None:
        if self.k < 1:
            raise ConfigError(f"k={self.k}; expected k >= 1 (Eq. 4.2.4 needs k > 1)")
        positive_float(self.lr, "lr")
        positive_int(self.n_samples, "n_samples", allow_zero=True)
        positive_int(self.n_range_bins, "n_range_bins")
        if self.intensity not in ("channel", "brightness"):
            raise ConfigError(f"intensity={self.intensity!r}; expected 'channel' or "
                              "'brightness'")
        if self.residual not in ("subtract", "envelope"):
            raise ConfigError(f"residual={self.residual!r}; expected 'subtract' (Eq. 4.2.8) "
                              "or 'envelope'")
        if self.attenuation not in ("range", "constant"):
            raise ConfigError(f"attenuation={self.attenuation!r}; expected 'range' (Eq. "
                              "4.2.6) or 'constant'")
        for n in ("w_saturation", "w_intensity", "w_variation", "w_range_chroma"):
            positive_float(getattr(self, n), n, allow_zero=True)
        if positive_float(self.max_gain, "max_gain") < 1:
            raise ConfigError(f"max_gain={self.max_gain}; expected >= 1")

    @classmethod
    def grey_world(cls, **changes: Any) -> DSCConfig:
        """The defaults before issue #26's held-out checks: the thesis' range-dependent
        attenuation (Eq. 4.2.6), its grey-world intensity term (Eq. 4.2.9) and residual
        (Eq. 4.2.8), with our range-chroma term.  Better where the scene is grey on average;
        far worse on warm scenes (docs/guide/color.md)."""
        return replace(cls(intensity="channel", residual="subtract", attenuation="range"),
                       **changes)

    @classmethod
    def thesis(cls, **changes: Any) -> DSCConfig:
        """The losses exactly as in the thesis (unit weights, no range-chroma term)."""
        return replace(cls(w_variation=1.0, w_range_chroma=0.0, intensity="channel",
                           residual="subtract", attenuation="range"), **changes)


@dataclass(frozen=True, eq=False)
class Correction:
    """Output of :meth:`DeepSeeColor.correct` (all float32 ``(H, W, 3)`` unless noted).

    J : corrected image in [0, 1]; invalid-range pixels are corrected at a smooth blend of the
        valid ranges around them (``fill_invalid=True``, the default: no raw patch with hard
        edges in a corrected frame, :func:`smooth_valid_range`) or passed through unchanged
        (``fill_invalid=False``)
    valid : (H, W) bool, range was usable (False: J there is an estimate or the input pixel;
        ``reefscout color correct`` / ``color stream`` write it as ``NAME_invalid.png``)
    lost : (H, W, 3) bool, channel whose signal is gone (D <= 0 or gain capped)
    direct : ``D = I - B`` (may be negative); only with ``intermediates=True``
    backscatter : ``B(z)``, what was subtracted (see ``DSCConfig.residual``); only with
        ``intermediates=True``
    gain : ``exp(a(z) z)`` (capped at ``max_gain``); only with ``intermediates=True``
    backscatter_scale : the factors (R, G, B) the frame's own dark pixels put on the
        subtracted backscatter (:attr:`DeepSeeColor.dark_quantile`; ones: none)
    exposure_scale : the factor the frame's own highlights put on the gain, after
        :attr:`DeepSeeColor.exposure` (:attr:`DeepSeeColor.bright_quantile`; 1: none)
    """

    J: np.ndarray
    valid: np.ndarray
    lost: np.ndarray
    direct: np.ndarray | None = None
    backscatter: np.ndarray | None = None
    gain: np.ndarray | None = None
    backscatter_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    exposure_scale: float = 1.0


def _prepare(image: Any, range_m: Any, valid: Any | None) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
    img = to_float_image(image, rgb=True)
    r, v = range_validity(range_m)
    if r.shape != img.shape[:2]:
        raise ShapeError(f"range map is {r.shape} but the image is {img.shape[:2]}; expected "
                         "equal sizes (resample explicitly with reefscout.io.resample_range)")
    if valid is not None:
        vv = np.asarray(valid, dtype=bool)
        if vv.shape != v.shape:
            raise ShapeError(f"valid mask is {vv.shape}; expected {v.shape}")
        v &= vv
    if not v.any():
        raise ValueRangeError("the range map has no valid pixel (all zero, negative, NaN or "
                              "masked); expected some positive finite ranges in metres")
    return img, r, v


class DeepSeeColor:
    """Online estimator of the underwater image formation parameters (per channel gamma_inf,
    beta, the residual eta, alpha, and the attenuation's w, v, y, x: 24 scalars, or 15 under
    the default constant attenuation, whose v, y, x are 0).

    Parameters
    ----------
    config : :class:`DSCConfig`
    device : torch device for the parameter updates (``"cpu"``, ``"cuda"``)
    rng : Generator for the pixel subsamples (default: seeded 0, so runs are reproducible)
    init : optional :class:`~reefscout.water.WaterType` to start from (with ``config=None``, a
        water whose attenuation coefficient varies with range gets
        ``DSCConfig(attenuation="range")``, so that it can be held)
    threads : torch intra-op threads for the updates and the correction (default 1: an
        update works on a 16k-pixel subsample, and more threads only spin against each other
        and the robot's other work; see :mod:`reefscout._threads`); ``None`` leaves torch's
        setting as it is
    """

    def __init__(self, config: DSCConfig | None = None, *, device: str | torch.device = "cpu",
                 rng: np.random.Generator | None = None, init: WaterType | None = None,
                 threads: int | None = 1) -> None:
        if threads is not None and (not isinstance(threads, int | np.integer) or threads < 1):
            raise ConfigError(f"threads must be a positive integer or None, got {threads!r}")
        cores = os.cpu_count() or 1
        if threads is not None and threads > 4 * cores:  # torch crashes creating millions
            raise ConfigError(f"threads={threads}; this machine has {cores} cores (more "
                              "threads than cores only spin against each other)")
        self.threads = None if threads is None else int(threads)
        if config is None and init is not None and varies_with_range(init.v, init.y):
            config = DSCConfig(attenuation="range")
        self.config = config or DSCConfig()
        self.device = _torch_device(device)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.bs = BackscatterModel().to(self.device)
        self.ac = AttenuationModel(constant=self.config.attenuation == "constant"
                                   ).to(self.device)
        self._auto_init = init is None
        if init is not None:
            self.set_water(init)
        self._reset_optimisers()
        #: per-channel gain from a known grey reference (:meth:`set_grey_reference`), applied
        #: by :meth:`correct` after Eq. (4.2.8); ones until one is given
        self.white_balance = np.ones(3)
        #: one gain on all channels, applied by :meth:`correct` after the white balance: where
        #: the highlights land (:meth:`protect_highlights`), a display choice, not the water
        self.exposure = 1.0
        #: None, or a fraction q: :meth:`correct` scales a frame's subtracted backscatter down
        #: (a factor per channel) until at most ``1 - q`` of its valid pixels would be
        #: corrected to 0 (:meth:`_dark_scale`); a frame's dark pixels bound the backscatter
        self.dark_quantile: float | None = None
        #: None, or a fraction q: :meth:`correct` lowers a frame's exposure (never raises
        #: it) until at most ``1 - q`` of its valid pixels correct to 1 or above: the budget
        #: :meth:`protect_highlights` sets on the frames it is given, kept on every frame
        self.bright_quantile: float | None = None
        self.n_updates = 0
        self.history: list[dict[str, float]] = []
        self.last_step_s = (0.0, 0.0)  # seconds of the last (backscatter, attenuation) step

    def _set_lr(self, lr: float) -> None:
        for opt in (self.opt_bs, self.opt_ac):
            for g in opt.param_groups:
                g["lr"] = lr

    def _reset_optimisers(self) -> None:
        # torch.optim.Adam's update without its import of torch._dynamo (color/adam.py)
        self.opt_bs = Adam(self.bs.parameters(), lr=self.config.lr)
        self.opt_ac = Adam([p for p in self.ac.parameters() if p.requires_grad],
                           lr=self.config.lr)

    # -- parameters ---------------------------------------------------------------------------
    def water(self) -> WaterType:
        """The current parameters as a :class:`~reefscout.water.WaterType`."""
        with torch.no_grad():
            vals = {**self.bs.values(), **self.ac.values()}
            return WaterType(name="deepseecolor",
                             **{k: tuple(float(x) for x in v.cpu()) for k, v in vals.items()})

    def set_water(self, water: WaterType) -> None:
        """Set all parameters (e.g. the truth, or another robot's estimate)."""
        self.bs.set_values(**{n: getattr(water, n) for n in self.bs.names})
        self.ac.set_values(**{n: getattr(water, n) for n in self.ac.names})

    def to_json(self, path: str | Path) -> Path:
        """Write the parameters with physical names and units."""
        w = self.water()
        data = {"kind": "deepseecolor_parameters", "channels": ["R", "G", "B"],
                "parameters": {n: {"value": list(getattr(w, n)), "unit": u}
                               for n, u in PARAMETER_UNITS.items()},
                "config": asdict(self.config), "n_updates": self.n_updates,
                "white_balance": [float(g) for g in self.white_balance],
                "exposure": float(self.exposure), "dark_quantile": self.dark_quantile,
                "bright_quantile": self.bright_quantile}
        return write_json(path, data)

    @classmethod
    def from_json(cls, path: str | Path, **kwargs: Any) -> DeepSeeColor:
        data = read_json(path, "DeepSeeColor parameters")
        if data.get("kind") != "deepseecolor_parameters":
            raise CorruptFileError(f"{path} is not a DeepSeeColor parameter file")
        try:
            params = {n: tuple(data["parameters"][n]["value"]) for n in PARAMETER_UNITS}
            stored = dict(data.get("config", {}))
            if "attenuation" not in stored:  # written before the defaults changed
                stored = {k: getattr(DSCConfig.grey_world(), k)
                          for k in ("intensity", "residual", "attenuation")} | stored
            cfg = DSCConfig(**stored)
        except (KeyError, TypeError) as exc:
            raise CorruptFileError(f"{path}: missing or bad parameter ({exc})") from None
        obj = cls(kwargs.pop("config", cfg), **kwargs)
        obj.set_water(WaterType(name="deepseecolor", **params))
        obj.n_updates = int(data.get("n_updates", 0))
        wb = data.get("white_balance", [1.0, 1.0, 1.0])
        if (not isinstance(wb, list) or len(wb) != 3
                or not all(isinstance(g, int | float) and 0 < g < np.inf for g in wb)):
            raise CorruptFileError(f"{path}: white_balance {wb!r}; expected three positive "
                                   "gains")
        obj.white_balance = np.asarray(wb, dtype=np.float64)
        ex = data.get("exposure", 1.0)
        if not isinstance(ex, int | float) or not 0 < ex < np.inf:
            raise CorruptFileError(f"{path}: exposure {ex!r}; expected a positive gain")
        obj.exposure = float(ex)
        for name in ("dark_quantile", "bright_quantile"):
            try:
                setattr(obj, name, fraction(data.get(name), name,
                                            none="(null in the file) to turn it off"))
            except ConfigError as exc:
                raise CorruptFileError(f"{path}: {exc}") from None
        return obj

    # -- training -----------------------------------------------------------------------------
    def _samples(self, frames: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]
                 ) -> tuple[torch.Tensor, ...]:
        cfg = self.config
        I_list, z_list, w_list, b_list = [], [], [], []
        per_frame = cfg.n_samples // len(frames) if cfg.n_samples else 0
        for img, r, v in frames:
            s = stratified_sample(r, v, per_frame, cfg.n_range_bins, self.rng)
            I_list.append(img.reshape(-1, 3)[s.index])
            z_list.append(r.reshape(-1)[s.index])
            w_list.append(s.weights)
            b_list.append(s.bins)
        dev = self.device
        I = torch.as_tensor(np.concatenate(I_list), dtype=torch.float32, device=dev)
        z = torch.as_tensor(np.concatenate(z_list), dtype=torch.float32, device=dev)[:, None]
        w = torch.as_tensor(np.concatenate(w_list), dtype=torch.float32, device=dev)
        b = torch.as_tensor(np.concatenate(b_list), dtype=torch.int64, device=dev)
        return I, z, w, b

    @torch.no_grad()
    def _init_backscatter(self, I: torch.Tensor, z: torch.Tensor, b: torch.Tensor) -> None:
        """Start the backscatter near the dark-pixel envelope (O(samples)): per range bin the
        1st percentile of each channel, fitted by ``gamma (1 - exp(-beta z))`` over a grid of
        beta with gamma in closed form.  Gradient descent then refines it (Eq. 4.2.4)."""
        zb, lows = [], []
        for k in range(self.config.n_range_bins):
            m = b == k
            if int(m.sum()) < 5:
                continue
            zb.append(float(z[m].median()))
            lows.append(torch.quantile(I[m], 0.01, dim=0).cpu().numpy())
        if len(zb) < 2:
            return
        zb_a, low = np.array(zb), np.array(lows)  # (R,), (R, 3)
        betas = np.logspace(-2, 1, 60)
        basis = 1 - np.exp(-betas[:, None] * zb_a[None, :])  # (nb, R)
        gam = np.clip((basis @ low) / (basis**2).sum(1, keepdims=True), 0, 1)  # (nb, 3)
        err = ((gam[:, None, :] * basis[:, :, None] - low[None]) ** 2).sum(1)  # (nb, 3)
        best = err.argmin(0)
        self.bs.set_values(gamma_inf=gam[best, range(3)], beta=betas[best],
                           eta=(1e-3,) * 3, alpha=(1.0,) * 3)

    def _subtracted(self, z: torch.Tensor) -> torch.Tensor:
        """What Eq. (4.2.8) subtracts from the image at ranges ``z (..., 1)``: all of Eq.
        (4.2.1), or without its residual term (``DSCConfig.residual``)."""
        return self.bs(z) if self.config.residual == "subtract" else self.bs.veiling(z)

    def _step(self, I: torch.Tensor, z: torch.Tensor, w: torch.Tensor, b: torch.Tensor
              ) -> dict[str, float]:
        cfg = self.config
        t0 = time.perf_counter()
        # stage 1: backscatter, Eq. (4.2.4)
        self.opt_bs.zero_grad(set_to_none=True)
        D = I - self.bs(z)
        l_bs = backscatter_loss(D, w, cfg.k)
        l_bs.backward()
        self.opt_bs.step()
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        t1 = time.perf_counter()
        # stage 2: attenuation, Eq. (4.2.9), on the direct signal of the updated backscatter
        with torch.no_grad():
            D = I - self._subtracted(z)
        self.opt_ac.zero_grad(set_to_none=True)
        # Eq. (4.2.8), with the gain capped as correct() caps it (a constant coefficient at a
        # range of kilometres would otherwise overflow)
        J = D * torch.exp(torch.clamp(self.ac.log_gain(z), max=math.log(cfg.max_gain)))
        terms = {
            "saturation": saturation_loss(J, w),
            "intensity": intensity_loss(J, w, cfg.intensity_target,
                                        cfg.intensity == "channel"),
            "variation": variation_loss(J, D, w),
        }
        l_ac = (cfg.w_saturation * terms["saturation"] + cfg.w_intensity * terms["intensity"]
                + cfg.w_variation * terms["variation"])
        if cfg.w_range_chroma > 0:
            terms["range_chroma"] = range_chroma_loss(J, w, b, cfg.n_range_bins)
            l_ac = l_ac + cfg.w_range_chroma * terms["range_chroma"]
        l_ac.backward()
        self.opt_ac.step()
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        self.last_step_s = (t1 - t0, time.perf_counter() - t1)
        self.n_updates += 1
        return {"backscatter": float(l_bs.detach()), "attenuation": float(l_ac.detach()),
                **{k: float(v.detach()) for k, v in terms.items()}}

    def fit(self, image: Any, range_m: Any, iters: int = 500, *, valid: Any | None = None,
            resample_every: int = 50, progress: Any | None = None) -> DeepSeeColor:
        """Run ``iters`` updates on one frame, or on several: ``image`` and ``range_m`` may be
        sequences, whose pixels are pooled (a batch of frames in the same water).

        A range map that is valid but implausible as metres (beyond
        :data:`~reefscout.pixels.MAX_PLAUSIBLE_RANGE_M`: millimetres given as metres?; below 5
        cm everywhere; under 10 % valid) gets an :class:`~reefscout.errors.
        ImplausibleRangeWarning` naming it; the fit goes on."""
        from ..pixels import range_warnings

        iters = positive_int(iters, "iters")
        frames = self._frames(image, range_m, valid)
        found = [(i, w) for i, (_, r, v) in enumerate(frames) for w in range_warnings(r, v)]
        if found:  # one warning per fit, however many frames of a batch are odd
            i, w = found[0]
            n = len({j for j, _ in found})
            warnings.warn(w if len(frames) == 1 else
                          f"{n} of the batch's {len(frames)} range maps look implausible; "
                          f"the first (index {i}): {w}", ImplausibleRangeWarning, stacklevel=2)
        return self._fit(frames, iters, resample_every, progress)

    def _fit(self, frames: list[tuple[np.ndarray, ...]], iters: int, resample_every: int,
             progress: Any | None) -> DeepSeeColor:
        """:meth:`fit` on frames already validated by :func:`_prepare`."""
        with torch_threads(self.threads):
            return self._fit_pinned(frames, iters, resample_every, progress)

    def _fit_pinned(self, frames: list[tuple[np.ndarray, ...]], iters: int,
                    resample_every: int, progress: Any | None) -> DeepSeeColor:
        I, z, w, b = self._samples(frames)
        if self.n_updates == 0 and self._auto_init:
            self._init_backscatter(I, z, b)
        cfg = self.config
        anneal = iters >= cfg.anneal_min_iters and cfg.lr_final < 1
        for it in range(iters):
            if resample_every and it and it % resample_every == 0:
                I, z, w, b = self._samples(frames)
            if anneal:  # geometric decay lr -> lr * lr_final over this fit
                self._set_lr(cfg.lr * cfg.lr_final ** (it / (iters - 1)))
            losses = self._step(I, z, w, b)
            if progress is not None:
                progress(it + 1, iters)
        if anneal:
            self._set_lr(cfg.lr)
        self.history.append({"iters": iters, **losses})
        log.debug("DeepSeeColor fit: %d iterations, losses %s", iters, losses)
        return self

    def update(self, frame: Frame | tuple[Any, Any], iters: int = 1) -> Correction:
        """Streaming use (Sec. 4.3.2): ``iters`` warm-started updates on a new frame (the
        parameters and Adam moments carry over), then the corrected frame."""
        if isinstance(frame, Frame):
            img, r, valid = frame.image, frame.range_m, frame.valid
        else:
            img, r = frame
            valid = None
        prepared = _prepare(img, r, valid)  # validate once for both the update and the apply
        self._fit([prepared], positive_int(iters, "iters"), 0, None)
        return self._correct(*prepared, intermediates=False)

    @staticmethod
    def _frames(image: Any, range_m: Any, valid: Any | None) -> list[tuple[np.ndarray, ...]]:
        single = not isinstance(image, list | tuple)
        if single:
            return [_prepare(image, range_m, valid)]
        if not isinstance(range_m, list | tuple) or len(range_m) != len(image):
            raise ShapeError("a batch of images needs a list of range maps of the same length")
        if len(image) == 0:
            raise ShapeError("empty batch of frames")
        vs = valid if isinstance(valid, list | tuple) else [None] * len(image)
        return [_prepare(i, r, v) for i, r, v in zip(image, range_m, vs, strict=True)]

    def set_grey_reference(self, image: Any, range_m: Any, region: Any, *,
                           valid: Any | None = None) -> np.ndarray:
        """Balance the correction on a surface known to be grey (a diver's slate, a colour
        chart's neutral row) in one frame: the per-channel gain that makes the region's mean
        corrected colour neutral, brightness kept, is stored in :attr:`white_balance` and
        applied by every later :meth:`correct` (and saved by :meth:`to_json`).

        It removes what no single-frame evidence can: a cast the same at every range, such
        as the colour of the light reaching the site (docs/guide/color.md).  ``region``:
        ``(H, W)`` bool mask of the grey surface.  Returns the gains ``(3,)``."""
        img, r, v = _prepare(image, range_m, valid)
        m = np.asarray(region, dtype=bool)
        if m.shape != v.shape:
            raise ShapeError(f"grey region mask is {m.shape}; expected {v.shape}")
        m &= v
        if m.sum() < 4:
            raise ValueRangeError("the grey region has fewer than 4 pixels with a valid range")
        self.white_balance = np.ones(3)
        res = self._correct(img, r, v, intermediates=True)
        mean = (res.direct * res.gain)[m].mean(0)  # unclipped
        if not np.all(mean > 0):
            raise ValueRangeError(f"the grey region's corrected mean is {mean.round(4)}; "
                                  "expected positive intensities (is it in the image?)")
        self.white_balance = mean.mean() / mean
        return self.white_balance.copy()

    def set_ambient_depth(self, depth_m: float) -> np.ndarray:
        """Balance the correction for the light reaching a sea floor ``depth_m`` metres below
        the surface (an addition to the thesis): the daylight has crossed that much water on
        its way down, so the scene Eq. (4.2.8) recovers is lit by ``exp(-a(d) d)`` times the
        daylight, a cast the same at every range that no single frame can tell from the
        scene's own colour.  Taking the vertical path's coefficient to be the fitted
        attenuation ``a`` (an approximation: the diffuse coefficient K_d is not the beam's),
        the gains ``exp(a(d) d)``, scaled to a geometric mean of 1 (brightness kept), are
        stored in :attr:`white_balance` (replacing a grey reference) and applied by every
        later :meth:`correct`.  A robot knows ``d`` from its depth sensor and altitude.
        (Under a range-dependent coefficient, ``attenuation="range"``, ``a(d)`` is Eq. 4.2.6
        extrapolated to ``d``, which may lie far beyond the ranges it was fitted on.)  A
        depth through which the gains would span more than ``max_gain`` is refused.
        ``depth_m = 0``: no cast (ones).  Returns the gains ``(3,)``."""
        d = float(depth_m)
        if not (math.isfinite(d) and d >= 0):
            raise ValueRangeError(f"depth_m={depth_m!r}; expected a depth below the surface "
                                  "in metres (>= 0)")
        with torch.no_grad():
            z = torch.tensor([[d]], dtype=torch.float32, device=self.device)
            log_g = self.ac.log_gain(z).cpu().numpy()[0]
        log_g = log_g.astype(np.float64) - log_g.mean()
        spread = float(log_g.max() - log_g.min())
        if not math.isfinite(spread) or spread > math.log(self.config.max_gain):
            raise ValueRangeError(
                f"depth_m={d:g}: through that much of the fitted water one channel's daylight "
                f"is below 1/{self.config.max_gain:g} of another's (the gains would span "
                f"{spread / math.log(10):.1f} decades), and balancing it would amplify noise; "
                "expected the sea floor's depth below the surface in metres")
        self.white_balance = np.exp(log_g)
        return self.white_balance.copy()

    def protect_highlights(self, image: Any, range_m: Any, *, valid: Any | None = None,
                           quantile: float = 0.995) -> float:
        """Lower :attr:`exposure` (never raise it above 1) so that in every frame given at
        most ``1 - quantile`` of the valid pixels have a channel corrected above 1 (of the
        pixels not ``lost``: a gain at its cap amplifies noise, not a colour to keep).

        The losses set the gain's common level by the exposure target (a mean brightness of
        0.5, Eq. 4.2.9): a scene brighter than that on average, or an over-estimated
        backscatter (a scene without shadows, docs/guide/color.md), then corrects its
        highlights past 1, and clipped they lose their colour.  One gain on all channels
        changes no colour's chromaticity.  ``image``/``range_m``/``valid``: a frame or
        sequences of frames (as :meth:`fit`; e.g. a
        :class:`~reefscout.color.stream.StreamCalibration`'s reservoir).  Returns the
        exposure."""
        quantile = fraction(quantile, "quantile")
        self.exposure = 1.0
        top = 0.0
        bright, self.bright_quantile = self.bright_quantile, None  # the frames as fitted
        try:
            for img, r, v in self._frames(image, range_m, valid):
                res = self._correct(img, r, v, intermediates=True, fill_invalid=False)
                kept = v & ~res.lost.any(-1)  # a capped gain: no colour to keep
                if kept.any():
                    peak = (res.direct * res.gain)[kept].max(1)  # unclipped, per pixel
                    # (the order statistic at or above the quantile: linear interpolation
                    # between two would leave a pixel more than the budget above 1)
                    top = max(top, float(np.quantile(peak, quantile, method="higher")))
        finally:
            self.bright_quantile = bright
        self.exposure = 1.0 / top if top > 1.0 else 1.0
        return self.exposure

    # -- correction ---------------------------------------------------------------------------
    LUT_SIZE = 4096

    @torch.no_grad()
    def correct(self, image: Any, range_m: Any, *, valid: Any | None = None,
                intermediates: bool = False, fill_invalid: bool = True,
                lut: bool = True) -> Correction:
        """Apply the current parameters to a whole frame: ``J = (I - B(z)) exp(a(z) z)``
        (Eq. 4.2.8), clipped to [0, 1]; see :class:`Correction`.

        On the CPU (``lut=True``, the default), ``B`` and ``a(z) z`` are tabulated at
        :attr:`LUT_SIZE` ranges over the frame's range span and interpolated by a numba kernel
        (error < 1e-6, far below 8-bit quantisation): the fast path for a stream (0.035 s on
        1.1 MP here, against 0.09 s for the torch model).  ``lut=False``, ``intermediates=True``
        or a GPU device evaluate the torch model at every pixel instead, which needs no numba:
        its first call in a process loads numba and the kernels (~0.5 s), more than the torch
        model's whole frame, so a single frame in a fresh process (``color correct``) is
        faster without it.  ``intermediates=True`` also returns ``D``, ``B`` and the gain.
        ``fill_invalid``: see :class:`Correction`.
        """
        return self._correct(*_prepare(image, range_m, valid), intermediates=intermediates,
                             fill_invalid=fill_invalid, lut=lut)

    def _correct(self, img: np.ndarray, r: np.ndarray, v: np.ndarray, *,
                 intermediates: bool, fill_invalid: bool = True, lut: bool = True
                 ) -> Correction:
        """:meth:`correct` on arrays already validated by :func:`_prepare`."""
        lut = lut and not intermediates
        with torch_threads(self.threads):
            if not fill_invalid or v.all():
                return self._correct_pinned(img, r, v, lut=lut)
            res = self._correct_pinned(img, smooth_valid_range(r, v), np.ones_like(v),
                                       lut=lut, evidence=v)
            return replace(res, valid=v)

    #: a pixel whose every channel is at or below this (8-bit black) says nothing of the
    #: backscatter: a dead, vignetted or masked pixel (:meth:`_dark_scale`)
    BLACK = 2.0 / 255.0

    def _dark_scale(self, ratios: np.ndarray) -> np.ndarray:
        """The factors ``(3,)`` on the subtracted backscatter, one per channel, that leave at
        most ``1 - dark_quantile`` of the evidence pixels with a channel at or below 0, from
        each pixel's ``I_c / B_c(z)`` ``(..., 3)`` (``inf``: no evidence); each at most 1.

        Physically ``I >= B(z)`` at every pixel (backscatter adds to the direct signal), so a
        frame with more dark pixels than noise explains below the model's ``B(z)`` shows that
        the model over-estimates it there: a fit on other frames (over sand, or on a shadow-
        free reef, docs/guide/color.md) took the darkest pixels it saw for backscatter.  Each
        channel gets a third of the budget (so that the pixels with any channel at 0 stay
        within it) and its factor is the order statistic just below that share: a channel
        whose backscatter the frame does not contradict keeps it whole (one factor on all
        channels, chosen by the worst, was 0.25-0.73 degrees worse along the development
        streams, docs/guide/color.md)."""
        out = np.ones(3)
        if self.dark_quantile is None:
            return out
        ratios = ratios.reshape(-1, 3)
        n = int(np.isfinite(ratios).any(-1).sum())
        share = (1.0 - self.dark_quantile) / 3.0
        for c in range(3):
            r = ratios[:, c][np.isfinite(ratios[:, c])]
            if r.size == 0:
                continue
            k = min(int(share * n), r.size - 1)
            out[c] = min(1.0, max(float(np.partition(r, k)[k]) * (1.0 - 1e-6), 0.0))
        return out

    def _bright_scale(self, peaks: np.ndarray) -> float:
        """The factor on the gain that leaves at most ``1 - bright_quantile`` of the pixels
        with a channel at or above 1, from each pixel's largest corrected channel
        (``-inf``: a pixel with a lost channel, no colour to keep); at most 1."""
        if self.bright_quantile is None:
            return 1.0
        p = peaks[np.isfinite(peaks)]
        if p.size == 0:
            return 1.0
        top = float(np.quantile(p, self.bright_quantile, method="higher"))
        # (just under: the pixel at the order statistic stays below 1)
        return min(1.0, (1.0 - 1e-6) / top) if top > 0 else 1.0

    def _log_gain(self, z: torch.Tensor) -> torch.Tensor:
        """The log of the gain :meth:`correct` applies at ranges ``z (..., 1)``: Eq. (4.2.8)'s
        ``a(z) z`` plus the grey reference's ``log(white_balance)`` and ``log(exposure)``;
        ``(..., 3)``."""
        wb = torch.as_tensor(np.log(self.white_balance) + math.log(self.exposure),
                             dtype=z.dtype, device=z.device)
        return self.ac.log_gain(z) + wb

    @torch.no_grad()
    def _correct_pinned(self, img: np.ndarray, r: np.ndarray, v: np.ndarray, *,
                        lut: bool, evidence: np.ndarray | None = None) -> Correction:
        """``lut``: the numba kernels on tables (CPU only), else the torch model at every pixel,
        with the intermediates; ``evidence``: the pixels whose darkness bounds the backscatter
        (``v`` if None; :attr:`dark_quantile`)."""
        # the cap bounds the gain before the exposure (log-additive, the same on every channel)
        cap = float(np.log(self.config.max_gain)) + math.log(self.exposure)
        ev = v if evidence is None else evidence
        if self.device.type == "cpu" and lut:
            from ._kernels import apply_lut, bright_scale, dark_scale  # numba: loaded on use

            zv = r[v]
            z0, z1 = float(zv.min()), float(zv.max())
            zt = torch.linspace(z0, max(z1, z0 + 1e-3), self.LUT_SIZE)[:, None]
            B_lut = self._subtracted(zt).numpy().astype(np.float64)
            G_lut = self._log_gain(zt).numpy().astype(np.float64)
            s = np.ones(3)
            if self.dark_quantile is not None:
                s = dark_scale(img, r, ev, z0, max(z1, z0 + 1e-3), B_lut, self.BLACK,
                               (1.0 - self.dark_quantile) / 3.0)
                B_lut = B_lut * s
            e = 1.0
            if self.bright_quantile is not None:
                e = bright_scale(img, r, ev, z0, max(z1, z0 + 1e-3), B_lut, G_lut, cap,
                                 self.bright_quantile)
                G_lut, cap = G_lut + math.log(e), cap + math.log(e)
            J, lost = apply_lut(img, r, v, z0, max(z1, z0 + 1e-3), B_lut, G_lut, cap)
            return Correction(J=J, valid=v, lost=lost, backscatter_scale=tuple(s.tolist()),
                              exposure_scale=e)
        I = torch.from_numpy(img).to(self.device)
        z = torch.from_numpy(r).to(self.device)[..., None]
        B = self._subtracted(z)
        s = np.ones(3)
        if self.dark_quantile is not None:
            I64, B64 = img.astype(np.float64), B.cpu().numpy().astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(B64 > 0, I64 / B64, np.inf)
            ratio[~(ev & (I64 > self.BLACK).any(-1))] = np.inf
            s = self._dark_scale(ratio)
            B = B * torch.as_tensor(s, dtype=B.dtype, device=B.device)
        D = I - B
        log_gain = self._log_gain(z)
        e = 1.0
        if self.bright_quantile is not None:
            kept = ~((D <= 0) | (log_gain >= cap)).any(-1)
            peak = (D * torch.exp(log_gain)).max(-1).values
            evt = torch.from_numpy(ev).to(self.device)
            peak = torch.where(kept & evt, peak, torch.full_like(peak, -math.inf))
            e = self._bright_scale(peak.cpu().numpy().astype(np.float64))
            log_gain, cap = log_gain + math.log(e), cap + math.log(e)
        capped = log_gain >= cap
        gain = torch.exp(torch.clamp(log_gain, max=cap))
        J = torch.clamp(D * gain, 0.0, 1.0)
        vt = torch.from_numpy(v).to(self.device)
        J = torch.where(vt[..., None], J, I)
        lost = ((D <= 0) | capped) & vt[..., None]
        return Correction(J=J.cpu().numpy(), valid=v, lost=lost.cpu().numpy(),
                          direct=D.cpu().numpy(), backscatter=B.cpu().numpy(),
                          gain=gain.cpu().numpy(), backscatter_scale=tuple(s.tolist()),
                          exposure_scale=e)


def _torch_device(device: str | torch.device) -> torch.device:
    """``device`` as a :class:`torch.device` this torch build can use, or a
    :class:`ConfigError` naming it (a device string torch does not know, or CUDA without a
    CUDA build or GPU)."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(f"device={device!r} is not a torch device; expected 'cpu' or "
                          "'cuda' (or 'cuda:N')") from exc
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device={device!r}: this torch has no CUDA device (the CPU wheel, or "
                          "no GPU visible); use 'cpu'")
    if dev.type not in ("cpu", "cuda"):
        raise ConfigError(f"device={device!r}; expected 'cpu' or 'cuda' (or 'cuda:N')")
    return dev


def smooth_valid_range(range_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``range_m (H, W)`` with every invalid pixel given a smooth blend of the valid ranges
    around it (push-pull: the valid ranges averaged over an image pyramid, each invalid pixel
    taking the finest level that has valid pixels near it, bilinearly up-sampled).  Valid
    pixels keep their range; every filled value lies between the valid ranges' min and max.
    Unlike the nearest valid pixel's range (the fill before 2026-12-24) it has no seams
    where two valid regions' Voronoi cells meet, so the gain a correction applies over open
    water or a hole in a stereo map varies smoothly."""
    if valid.all():
        return range_m
    w = valid.astype(np.float32)
    x = np.where(valid, range_m, 0).astype(np.float32)
    levels = [(x, w)]
    while min(levels[-1][1].shape) > 1 and (levels[-1][1] == 0).any():
        lx, lw = levels[-1]
        size = (max(1, lw.shape[1] // 2), max(1, lw.shape[0] // 2))
        levels.append((cv2.resize(lx, size, interpolation=cv2.INTER_AREA),
                       cv2.resize(lw, size, interpolation=cv2.INTER_AREA)))
    lx, lw = levels[-1]
    fill = np.where(lw > 0, lx / np.maximum(lw, 1e-12), float(range_m[valid].mean()))
    for lx, lw in reversed(levels[:-1]):
        up = cv2.resize(fill.astype(np.float32), (lw.shape[1], lw.shape[0]),
                        interpolation=cv2.INTER_LINEAR)
        # where a level's pixels are partly valid, blend their mean with the coarser fill
        fill = np.where(lw > 0, (lx + (1 - lw) * up) / np.maximum(lw + (1 - lw), 1e-12), up)
    lo, hi = float(range_m[valid].min()), float(range_m[valid].max())
    return np.where(valid, range_m, np.clip(fill, lo, hi)).astype(range_m.dtype)
