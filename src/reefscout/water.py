"""Water types and the underwater image formation model (thesis Sec. 4.1.1 and 4.2).

``I_c = J_c * A_c(z) + B_c(z)`` (Eq. 4.1.1) with

* attenuation ``A_c(z) = exp(-a_c(z) * z)`` (Eq. 4.1.4), where the range-dependent coefficient is
  the double exponential ``a_c(z) = w_c exp(-v_c z) + y_c exp(-x_c z)`` (Eq. 4.2.6);
* backscatter ``B_c(z) = gamma_inf_c (1 - exp(-beta_c z)) + eta_c exp(-alpha_c z)``
  (Eq. 4.2.1: Eq. 4.1.5 plus the residual term of Sea-thru).

All functions broadcast: ``z`` is range in metres with any shape ``S``; per-channel parameters
have shape ``(3,)`` (R, G, B); results have shape ``S + (3,)``.  Images are float in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ._validate import as_array
from .errors import ConfigError, ShapeError

__all__ = ["WATER_TYPES", "WaterType", "water_type"]

_PARAMS = ("gamma_inf", "beta", "eta", "alpha", "w", "v", "y", "x")


@dataclass(frozen=True)
class WaterType:
    """Per-channel (R, G, B) parameters of Eqs. (4.2.1) and (4.2.6), all >= 0.

    gamma_inf : veiling light, the backscatter at infinite range (image intensity units)
    beta      : backscatter coefficient, 1/m
    eta, alpha: residual backscatter amplitude (intensity) and decay (1/m), Eq. (4.2.1)
    w, v, y, x: attenuation coefficient ``a(z) = w exp(-v z) + y exp(-x z)``; w, y in 1/m,
                v, x in 1/m (Eq. 4.2.6)
    """

    name: str
    gamma_inf: tuple[float, float, float]
    beta: tuple[float, float, float]
    w: tuple[float, float, float]
    v: tuple[float, float, float]
    y: tuple[float, float, float]
    x: tuple[float, float, float]
    eta: tuple[float, float, float] = (0.0, 0.0, 0.0)
    alpha: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for p in _PARAMS:
            val = np.asarray(getattr(self, p), dtype=np.float64)
            if val.shape != (3,) or not np.all(np.isfinite(val)) or np.any(val < 0):
                raise ConfigError(f"WaterType.{p}={getattr(self, p)!r}; expected three finite "
                                  "non-negative numbers (R, G, B)")
            object.__setattr__(self, p, tuple(float(v) for v in val))
        if max(self.gamma_inf) > 1:
            raise ConfigError(f"WaterType.gamma_inf={self.gamma_inf}; expected veiling light "
                              "in [0, 1] image intensity units")

    # -- the model ---------------------------------------------------------------------------
    def _p(self, name: str, dtype: Any) -> np.ndarray:
        return np.asarray(getattr(self, name), dtype=dtype)

    def attenuation_coeff(self, z: Any) -> np.ndarray:
        """``a_c(z)`` in 1/m, Eq. (4.2.6).  ``z``: range in metres, shape S -> S + (3,)."""
        z = _range(z)[..., None]
        dt = z.dtype
        return (self._p("w", dt) * np.exp(-self._p("v", dt) * z)
                + self._p("y", dt) * np.exp(-self._p("x", dt) * z))

    def attenuation(self, z: Any) -> np.ndarray:
        """``A_c(z) = exp(-a_c(z) z)`` in (0, 1], Eq. (4.1.4)."""
        zz = _range(z)
        return np.exp(-self.attenuation_coeff(zz) * zz[..., None])

    def backscatter(self, z: Any) -> np.ndarray:
        """``B_c(z)`` in image intensity units, Eq. (4.2.1)."""
        z = _range(z)[..., None]
        dt = z.dtype
        return (self._p("gamma_inf", dt) * (1 - np.exp(-self._p("beta", dt) * z))
                + self._p("eta", dt) * np.exp(-self._p("alpha", dt) * z))

    def form_image(self, J: Any, z: Any) -> np.ndarray:
        """Observed image ``I = J A(z) + B(z)`` (Eq. 4.1.1), noise-free and unclipped.

        ``J``: (..., 3) true colour in [0, 1]; ``z``: (...) range in metres.
        """
        J, z = _pair(J, z)
        return J * self.attenuation(z) + self.backscatter(z)

    def invert(self, I: Any, z: Any) -> np.ndarray:
        """True colour ``J = (I - B(z)) / A(z)`` (Eqs. 4.1.6 and 4.2.8) with these parameters."""
        I, z = _pair(I, z)
        return (I - self.backscatter(z)) * np.exp(self.attenuation_coeff(z) * z[..., None])

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (list(getattr(self, f.name)) if f.name != "name" else self.name)
                for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> WaterType:
        try:
            return cls(**{f.name: (d[f.name] if f.name == "name" else tuple(d[f.name]))
                          for f in fields(cls) if f.name in d})
        except TypeError as exc:
            raise ConfigError(f"water type {d!r} is incomplete ({exc})") from None


def _range(z: Any) -> np.ndarray:
    z = as_array(z, "range_m")
    if z.dtype.kind != "f":
        z = z.astype(np.float64)
    return z


def _pair(img: Any, z: Any) -> tuple[np.ndarray, np.ndarray]:
    img = as_array(img, "image")
    z = _range(z)
    if img.shape[-1:] != (3,) or img.shape[:-1] != z.shape:
        raise ShapeError(f"image has shape {img.shape} and range {z.shape}; expected image "
                         "(..., 3) with range of the same leading shape")
    if img.dtype.kind != "f":
        raise ShapeError(f"image has dtype {img.dtype}; expected float in [0, 1]")
    return img, z.astype(img.dtype, copy=False)


# Presets spanning the conditions of Sec. 4.3: clear oceanic water, Sea-thru-like coastal water
# with blue-green veiling light, "hard" water where the red channel needs a ~15x gain at 8 m
# (a_red(8 m) = 0.343 /m), and turbid water with strong backscatter.  Red attenuates most.
WATER_TYPES: dict[str, WaterType] = {
    "clear": WaterType(
        "clear", gamma_inf=(0.02, 0.18, 0.30), beta=(0.30, 0.12, 0.10),
        w=(0.28, 0.05, 0.03), v=(0.25, 0.20, 0.20), y=(0.10, 0.03, 0.02), x=(0.02, 0.02, 0.02)),
    "coastal": WaterType(
        "coastal", gamma_inf=(0.05, 0.30, 0.32), beta=(0.80, 0.45, 0.40),
        w=(0.40, 0.12, 0.16), v=(0.30, 0.25, 0.25), y=(0.15, 0.05, 0.08), x=(0.03, 0.02, 0.02),
        eta=(0.01, 0.02, 0.02), alpha=(1.0, 1.0, 1.0)),
    # The colour issue's hard-water scene: red beta_D(z) = 0.40 e^-0.02z + 0.15 e^-0.5z (gain
    # ~15x at 8 m), green 0.12/0.06, blue 0.08/0.05, B_inf = [0.08, 0.32, 0.42],
    # beta_B = [0.9, 0.5, 0.3].
    "hard": WaterType(
        "hard", gamma_inf=(0.08, 0.32, 0.42), beta=(0.90, 0.50, 0.30),
        w=(0.40, 0.12, 0.08), v=(0.02, 0.02, 0.02), y=(0.15, 0.06, 0.05), x=(0.5, 0.5, 0.5)),
    "turbid": WaterType(
        "turbid", gamma_inf=(0.10, 0.40, 0.35), beta=(1.40, 1.10, 1.00),
        w=(0.60, 0.30, 0.35), v=(0.20, 0.20, 0.20), y=(0.20, 0.10, 0.12), x=(0.02, 0.02, 0.02),
        eta=(0.02, 0.03, 0.03), alpha=(1.5, 1.5, 1.5)),
}


def water_type(name_or_obj: str | WaterType) -> WaterType:
    """Look up a preset by name (``clear``, ``coastal``, ``hard``, ``turbid``)."""
    if isinstance(name_or_obj, WaterType):
        return name_or_obj
    try:
        return WATER_TYPES[str(name_or_obj)]
    except KeyError:
        raise ConfigError(f"unknown water type {name_or_obj!r}; expected one of "
                          f"{sorted(WATER_TYPES)} or a WaterType") from None
