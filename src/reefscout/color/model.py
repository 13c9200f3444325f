"""The DeepSeeColor image-formation model as small torch modules (thesis Sec. 4.2).

Functional core (batch-first tensors, any device):

* :func:`ged` / :func:`cged`: Gated Exponential Decay, Eq. (4.2.2), and its complement;
* :func:`backscatter`: ``B_c(z) = gamma_c CGED(beta_c z) + eta_c GED(alpha_c z)``, Eq. (4.2.3);
* :func:`attenuation_coeff`: ``a_c(z) = w_c GED(v_c z) + y_c GED(x_c z)``, Eq. (4.2.6);
* :func:`attenuation`: ``A_c(z) = GED(z a_c(z))``, Eq. (4.2.7).

``z`` has shape ``(..., 1)`` or broadcasts against the per-channel parameters of shape ``(3,)``;
results are ``(..., 3)``.  The modules hold the eight physical per-channel parameters, kept
non-negative by construction (``value = softplus(raw)``), with no output sigmoid: the learned
``gamma_inf`` *is* the veiling light.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

from ..errors import ConfigError

__all__ = ["AttenuationModel", "BackscatterModel", "attenuation", "attenuation_coeff",
           "backscatter", "cged", "ged", "varies_with_range"]


def ged(x: torch.Tensor) -> torch.Tensor:
    """Gated Exponential Decay, Eq. (4.2.2): 1 for x <= 0, exp(-x) for x > 0."""
    return torch.exp(-torch.clamp(x, min=0.0))


def cged(x: torch.Tensor) -> torch.Tensor:
    """Complement ``1 - GED(x)``."""
    return -torch.expm1(-torch.clamp(x, min=0.0))


def backscatter(z: torch.Tensor, gamma_inf: torch.Tensor, beta: torch.Tensor,
                eta: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """Backscatter ``B(z)`` of Eq. (4.2.3) (= Eq. 4.2.1 for z >= 0)."""
    return gamma_inf * cged(beta * z) + eta * ged(alpha * z)


def attenuation_coeff(z: torch.Tensor, w: torch.Tensor, v: torch.Tensor, y: torch.Tensor,
                      x: torch.Tensor) -> torch.Tensor:
    """Range-dependent attenuation coefficient ``a(z)`` in 1/m, Eq. (4.2.6)."""
    return w * ged(v * z) + y * ged(x * z)


def varies_with_range(v: Sequence[float], y: Sequence[float]) -> bool:
    """Whether Eq. (4.2.6)'s coefficient with these ``v`` and ``y`` varies with range (any
    non-zero; with ``v = y = 0`` it is the constant ``w``)."""
    return any(float(c) != 0 for c in (*v, *y))


def attenuation(z: torch.Tensor, w: torch.Tensor, v: torch.Tensor, y: torch.Tensor,
                x: torch.Tensor) -> torch.Tensor:
    """Attenuation ``A(z) = GED(z a(z))`` in (0, 1], Eq. (4.2.7)."""
    return ged(z * attenuation_coeff(z, w, v, y, x))


def _inv_softplus(v: float) -> float:
    v = max(float(v), 1e-8)
    return v + math.log(-math.expm1(-v)) if v < 20 else v


class _Physical(nn.Module):
    """Per-channel non-negative parameters ``softplus(raw)``, named physically."""

    names: tuple[str, ...] = ()

    def __init__(self, **init: Sequence[float]) -> None:
        super().__init__()
        for n in self.names:
            vals = [_inv_softplus(v) for v in init[n]]
            self.register_parameter(f"raw_{n}", nn.Parameter(torch.tensor(vals,
                                                                          dtype=torch.float32)))

    def value(self, name: str) -> torch.Tensor:
        return F.softplus(getattr(self, f"raw_{name}"))

    def values(self) -> dict[str, torch.Tensor]:
        return {n: self.value(n) for n in self.names}

    @torch.no_grad()
    def set_values(self, **vals: Sequence[float]) -> None:
        for n, v in vals.items():
            raw = getattr(self, f"raw_{n}")
            raw.copy_(torch.tensor([_inv_softplus(x) for x in v], dtype=raw.dtype))


class BackscatterModel(_Physical):
    """``B(z)`` with parameters gamma_inf (veiling light, intensity), beta (1/m), eta
    (intensity), alpha (1/m); Eq. (4.2.1)/(4.2.3).  ``forward(z (..., 1)) -> (..., 3)``."""

    names = ("gamma_inf", "beta", "eta", "alpha")

    def __init__(self, gamma_inf=(0.3, 0.3, 0.3), beta=(1.0, 1.0, 1.0), eta=(0.01,) * 3,
                 alpha=(1.0, 1.0, 1.0)) -> None:
        super().__init__(gamma_inf=gamma_inf, beta=beta, eta=eta, alpha=alpha)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        p = self.values()
        return backscatter(z, p["gamma_inf"], p["beta"], p["eta"], p["alpha"])

    def veiling(self, z: torch.Tensor) -> torch.Tensor:
        """``gamma_inf CGED(beta z)``: Eq. (4.2.3) without its residual term (the backscatter
        of Eq. 4.1.5 alone).  ``(..., 1) -> (..., 3)``."""
        p = self.values()
        return p["gamma_inf"] * cged(p["beta"] * z)


class AttenuationModel(_Physical):
    """``A(z)`` with the coefficient ``a(z) = w exp(-v z) + y exp(-x z)`` (w, y in 1/m; v, x in
    1/m); Eq. (4.2.6)/(4.2.7).  ``forward(z) -> A``; :meth:`log_gain` gives ``a(z) z``.

    ``constant=True``: ``a(z) = w``, a range-independent coefficient per channel (the
    Beer-Lambert attenuation of Eq. 4.1.1); ``v``, ``y`` and ``x`` are 0 and not learned.
    Why it can be the better model although the water's ``a(z)`` does vary with range: a
    coefficient free to fall like ``1/z`` over the frame's range span gives ``a(z) z`` a
    per-channel constant, i.e. a white balance that no range-dependent evidence can pin; a
    constant ``a`` keeps ``A(0) = 1``, so the colour balance at zero range follows from how the
    colour changes with range (docs/guide/color.md)."""

    names = ("w", "v", "y", "x")
    _fixed = ("v", "y", "x")  # zero under ``constant``

    def __init__(self, w=(0.1, 0.05, 0.05), v=(0.1, 0.1, 0.1), y=(0.05, 0.02, 0.02),
                 x=(0.01, 0.01, 0.01), *, constant: bool = False) -> None:
        super().__init__(w=w, v=v, y=y, x=x)
        self.constant = bool(constant)
        if self.constant:
            for n in self._fixed:
                getattr(self, f"raw_{n}").requires_grad_(False)

    def value(self, name: str) -> torch.Tensor:
        if self.constant and name in self._fixed:
            return torch.zeros_like(getattr(self, f"raw_{name}"))
        return super().value(name)

    @torch.no_grad()
    def set_values(self, **vals: Sequence[float]) -> None:
        if self.constant:
            if varies_with_range(vals.get("v", ()), vals.get("y", ())):
                raise ConfigError(f"a constant attenuation coefficient has v = y = 0; got "
                                  f"v={tuple(vals.get('v', ()))}, y={tuple(vals.get('y', ()))}"
                                  ": this water's a(z) varies with range "
                                  "(DSCConfig(attenuation='range') holds it)")
            vals = {n: v for n, v in vals.items() if n not in self._fixed}
        super().set_values(**vals)

    def coeff(self, z: torch.Tensor) -> torch.Tensor:
        p = self.values()
        if self.constant:
            return p["w"] + 0.0 * z
        return attenuation_coeff(z, p["w"], p["v"], p["y"], p["x"])

    def log_gain(self, z: torch.Tensor) -> torch.Tensor:
        """``a(z) z``: the log of the gain ``1 / A(z)`` that Eq. (4.2.8) applies (>= 0)."""
        return torch.clamp(z, min=0.0) * self.coeff(z)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return torch.exp(-self.log_gain(z))
