"""The standard normal's pdf, cdf and quantile, and the beta quantile, from
:mod:`scipy.special`.

``scipy.stats`` costs ~1 s of CPU to import, in every process that touches the exploration
or online-learning code (each server, each CLI command, each process-pool worker); these are
the formulas ``scipy.stats.norm`` evaluates for ``loc=0, scale=1`` (and ``scipy.stats.beta``
for its quantile), so the values are the same floats (``tests/test_olp.py`` checks them
against ``scipy.stats``).
"""

from __future__ import annotations

import numpy as np
from scipy.special import betaincinv, ndtr, ndtri

__all__ = ["beta_ppf", "norm_cdf", "norm_pdf", "norm_ppf"]

_SQRT_2PI = np.sqrt(2 * np.pi)


def norm_pdf(z):
    """``phi(z) = exp(-z^2 / 2) / sqrt(2 pi)``, elementwise."""
    z = np.asarray(z, np.float64)
    return np.exp(-z**2 / 2.0) / _SQRT_2PI


def norm_cdf(z):
    """``Phi(z)``, elementwise (``scipy.special.ndtr``)."""
    return ndtr(np.asarray(z, np.float64))


def norm_ppf(p):
    """``Phi^{-1}(p)``, elementwise (``scipy.special.ndtri``)."""
    return ndtri(np.asarray(p, np.float64))


def beta_ppf(q, a, b):
    """Quantile ``q`` of Beta(``a``, ``b``), elementwise (``scipy.special.betaincinv``)."""
    return betaincinv(np.asarray(a, np.float64), np.asarray(b, np.float64),
                      np.asarray(q, np.float64))
