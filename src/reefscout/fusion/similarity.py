"""Topic similarity and the noisy association graph (thesis Secs. 3.3.2-3.3.3).

Descriptors are rows of ``(n, V)`` arrays, each a distribution over the vocabulary.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..errors import ConfigError, ShapeError, ValueRangeError

__all__ = ["SIMILARITIES", "association_graph", "auto_threshold", "check_threshold",
           "cosine_similarity", "distance", "similarity", "smooth_ordinal", "topic_overlap"]


def _desc(phi) -> np.ndarray:
    phi = np.asarray(phi, np.float64)
    if phi.ndim != 2:
        raise ShapeError(f"descriptors have shape {phi.shape}; expected (n_topics, V)")
    if np.any(~np.isfinite(phi)) or np.any(phi < 0):
        raise ValueRangeError("descriptors must be finite and non-negative")
    s = phi.sum(1, keepdims=True)
    return np.divide(phi, s, out=np.zeros_like(phi), where=s > 0)


def topic_overlap(a, b) -> np.ndarray:
    """Eq. (3.3.1): ``TO = 1 - TVD = 1 - |a - b|_1 / 2`` for every pair, ``(n_a, n_b)``."""
    a, b = _desc(a), _desc(b)
    return 1.0 - 0.5 * np.abs(a[:, None, :] - b[None, :, :]).sum(-1)


def cosine_similarity(a, b) -> np.ndarray:
    """Eq. (3.3.2) for every pair, ``(n_a, n_b)``; 0 for an all-zero descriptor."""
    a, b = _desc(a), _desc(b)
    na = np.linalg.norm(a, axis=1, keepdims=True)
    nb = np.linalg.norm(b, axis=1, keepdims=True)
    num = a @ b.T
    den = na @ nb.T
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


def smooth_ordinal(phi, blocks, sigma: float) -> np.ndarray:
    """Descriptors with their *ordinal* word blocks blurred by a Gaussian of ``sigma`` bins.

    Hue and intensity words are bins of a scale: a topic seen by two robots under slightly
    different light puts its mass in neighbouring bins, which bin-by-bin similarities (Eqs.
    3.3.1-3.3.2) score as disjoint.  Blurring those blocks first makes the comparison tolerant
    of small shifts (a cross-bin similarity); other words (ORB) are left alone.  ``blocks``:
    ``(start, stop, circular)`` column ranges (hue wraps around, intensity does not).  Rows are
    renormalised; ``sigma = 0`` returns the normalised input.  Shape ``(n, V)`` in and out.
    """
    phi = _desc(phi).copy()
    sigma = float(sigma)
    if sigma < 0 or not np.isfinite(sigma):
        raise ValueRangeError(f"sigma {sigma}; expected a finite value >= 0 (bins)")
    if sigma == 0 or not len(phi):
        return phi
    for start, stop, circular in blocks:
        start, stop = int(start), int(stop)
        if not 0 <= start < stop <= phi.shape[1]:
            raise ShapeError(f"ordinal block [{start}, {stop}) lies outside the {phi.shape[1]} "
                             "words of the descriptors")
        phi[:, start:stop] = gaussian_filter1d(phi[:, start:stop], sigma, axis=1,
                                               mode="wrap" if circular else "nearest")
    return _desc(phi)


SIMILARITIES = {"overlap": topic_overlap, "cosine": cosine_similarity}


def similarity(a, b, kind: str = "cosine") -> np.ndarray:
    try:
        return SIMILARITIES[kind](a, b)
    except KeyError:
        raise ConfigError(f"similarity {kind!r}; expected one of {list(SIMILARITIES)}") from None


def distance(a, b, kind: str = "l1") -> np.ndarray:
    """L1, L2 or cosine distance between every pair (the Hungarian baseline's costs)."""
    a, b = _desc(a), _desc(b)
    if kind == "l1":
        return np.abs(a[:, None] - b[None]).sum(-1)
    if kind == "l2":
        return np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1))
    if kind == "cosine":
        return 1.0 - cosine_similarity(a, b)
    raise ConfigError(f"distance {kind!r}; expected 'l1', 'l2' or 'cosine'")


def auto_threshold(scores, *, lo: float = 0.05, hi: float = 0.99) -> float:
    """The similarity threshold sigma from a bimodal sample of pairwise similarities (Fig. 3.3):
    fit a two-component beta mixture by EM (moment-matched M-steps) and return the score in
    ``(lo, hi)`` between the two modes where both components are equally likely."""
    from scipy import optimize, stats  # ~1 s to import: only where it is used

    x = np.clip(np.asarray(scores, np.float64).ravel(), 1e-4, 1 - 1e-4)
    if x.size < 4:
        raise ValueRangeError("need at least 4 similarity scores to choose a threshold")
    w = (x > np.median(x)).astype(float)  # responsibilities of the "matching" component
    params = [(1.0, 1.0), (1.0, 1.0), 0.5]
    for _ in range(200):
        comps = []
        for r in (1 - w, w):
            r = np.maximum(r, 1e-9)
            m = np.average(x, weights=r)
            v = max(np.average((x - m) ** 2, weights=r), 1e-6)
            k = max(m * (1 - m) / v - 1, 1e-3)
            comps.append((m * k, (1 - m) * k))
        pi = float(np.clip(w.mean(), 1e-3, 1 - 1e-3))
        p0 = (1 - pi) * stats.beta.pdf(x, *comps[0])
        p1 = pi * stats.beta.pdf(x, *comps[1])
        w_new = p1 / np.maximum(p0 + p1, 1e-300)
        params = [comps[0], comps[1], pi]
        if np.max(np.abs(w_new - w)) < 1e-8:
            break
        w = w_new
    (a0, b0), (a1, b1), pi = params
    m0, m1 = a0 / (a0 + b0), a1 / (a1 + b1)
    if m0 > m1:
        (a0, b0), (a1, b1), m0, m1, pi = (a1, b1), (a0, b0), m1, m0, 1 - pi

    def diff(s):
        return (1 - pi) * stats.beta.pdf(s, a0, b0) - pi * stats.beta.pdf(s, a1, b1)

    grid = np.linspace(max(m0, lo), min(m1, hi), 400)
    d = diff(grid)
    sign = np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))
    if len(sign):
        i = sign[0]
        return float(optimize.brentq(diff, grid[i], grid[i + 1]))
    return float(grid[np.argmin(np.abs(d))])


def check_threshold(threshold: float | str) -> float | str:
    """The association threshold sigma as a float in (0, 1), or ``"auto"``; anything else
    raises :class:`ValueRangeError` naming it."""
    if threshold == "auto":
        return threshold
    try:
        sig = float(threshold)
    except (TypeError, ValueError):
        sig = float("nan")
    if not 0 < sig < 1:  # NaN fails too
        raise ValueRangeError(f"threshold {threshold!r}; expected a similarity in (0, 1) or "
                              "'auto'")
    return sig


def association_graph(descriptors: list, kind: str = "cosine", threshold: float | str = 0.75
                      ) -> tuple[np.ndarray, np.ndarray, float]:
    """The noisy association graph (Eq. 3.3.3) over all robots' topics.

    ``descriptors``: one ``(K_n, V)`` array per robot.  Returns the adjacency ``A (N, N)``
    (bool; no edges within a robot: its topics are distinct by construction), the owner robot
    of each topic ``(N,)`` and the threshold used (``"auto"``: :func:`auto_threshold` on the
    between-robot similarities).
    """
    descs = [np.asarray(d, np.float64).reshape(-1, np.shape(d)[-1] if np.size(d) else 0)
             for d in descriptors]
    words = {d.shape[1] for d in descs if len(d)}
    if len(words) > 1:
        raise ShapeError(f"descriptors have {sorted(words)} words; expected one vocabulary "
                         "for every robot")
    if any(not np.isfinite(d).all() for d in descs):
        raise ValueRangeError("descriptors hold NaN or infinite values")
    threshold = check_threshold(threshold)
    owner = np.concatenate([np.full(len(d), i) for i, d in enumerate(descs)]) if descs else \
        np.zeros(0, int)
    if not len(owner):
        return np.zeros((0, 0), bool), owner, float("nan")
    allv = np.vstack([d for d in descs if len(d)])
    S = similarity(allv, allv, kind)
    between = owner[:, None] != owner[None, :]
    if threshold == "auto":
        iu = np.triu_indices(len(owner), 1)
        sig = auto_threshold(S[iu][between[iu]]) if between[iu].sum() >= 4 else 0.75
    else:
        sig = threshold
    return (S >= sig) & between, owner, sig
