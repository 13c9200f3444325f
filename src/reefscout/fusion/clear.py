"""Consistent multiway matching of topics across robots: CLEAR (Fathian, Khosoussi, Tian,
Lusk & How 2020, as described in thesis Sec. 3.3.4), written from the paper's description, and
the baselines of Sec. 3.4.2 (ID-based, sequential Hungarian).

All return ``labels (N,)``: a global label for every topic, in the order of the association
graph (robot 0's topics, then robot 1's, ...), with no two topics of one robot sharing a label.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import connected_components

from ..errors import ShapeError, ValueRangeError
from .similarity import distance

__all__ = ["clear", "hungarian_matching", "id_matching", "n_global_labels"]


def _normalised_laplacian(A: np.ndarray) -> np.ndarray:
    """``(D + I)^(-1/2) (D - A) (D + I)^(-1/2)``."""
    d = A.sum(1)
    s = 1.0 / np.sqrt(d + 1.0)
    return (np.diag(d) - A) * s[:, None] * s[None, :]


def n_global_labels(A: np.ndarray, owner: np.ndarray) -> int:
    """Eigenvalues of the normalised Laplacian below 0.5, at least the largest per-robot
    topic count (CLEAR's estimate of the number of distinct topics)."""
    if not len(A):
        return 0
    ev = np.linalg.eigvalsh(_normalised_laplacian(A.astype(float)))
    return max(int((ev < 0.5).sum()), int(np.bincount(owner).max()))


def _component(A: np.ndarray, owner: np.ndarray, iters: int = 20) -> np.ndarray:
    """CLEAR on one connected component: local labels 0..m-1."""
    n = len(A)
    if n == 1:
        return np.zeros(1, int)
    L = _normalised_laplacian(A)
    ev, U = np.linalg.eigh(L)
    m = max(int((ev < 0.5).sum()), int(np.bincount(owner).max()))
    m = min(m, n)
    X = U[:, :m]
    X = X / np.maximum(np.linalg.norm(X, axis=1, keepdims=True), 1e-12)  # spectral embedding
    # cluster centres: farthest-point pivots (rows as mutually orthogonal as possible)
    centres = [int(np.argmax(np.abs(X).max(1)))]
    for _ in range(m - 1):
        sim = np.abs(X @ X[centres].T).max(1)
        sim[centres] = np.inf
        centres.append(int(np.argmin(sim)))
    C = X[centres].copy()
    labels = np.full(n, -1)
    for _ in range(iters):
        new = np.empty(n, int)
        for r in np.unique(owner):  # one-to-one within each robot (linear assignment)
            idx = np.flatnonzero(owner == r)
            rows, cols = linear_sum_assignment(-(X[idx] @ C.T))
            new[idx[rows]] = cols
        if np.array_equal(new, labels):
            break
        labels = new
        for k in range(m):
            mem = labels == k
            if mem.any():
                c = X[mem].mean(0)
                C[k] = c / max(np.linalg.norm(c), 1e-12)
    # compact the labels actually used
    _, labels = np.unique(labels, return_inverse=True)
    return labels


def clear(A: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """CLEAR multiway matching of the noisy association graph ``A (N, N)`` (bool/0-1; edges
    within a robot are ignored) with topic owners ``owner (N,)``; works per connected
    component.  Returns global labels ``(N,)`` (0..G-1)."""
    A = np.asarray(A, float)
    owner = np.asarray(owner, int)
    if A.shape != (len(owner), len(owner)):
        raise ShapeError(f"adjacency {A.shape} does not match {len(owner)} topic owners")
    if not np.isfinite(A).all():
        raise ValueRangeError("adjacency holds NaN or infinite values; expected 0/1 edges")
    if not len(owner):
        return np.zeros(0, int)
    A = np.where(owner[:, None] == owner[None, :], 0.0, np.maximum(A, A.T))  # no within-robot
    n_comp, comp = connected_components(sparse.csr_matrix(A), directed=False)
    labels = np.empty(len(owner), int)
    offset = 0
    for c in range(n_comp):
        idx = np.flatnonzero(comp == c)
        sub = _component(A[np.ix_(idx, idx)], owner[idx])
        labels[idx] = sub + offset
        offset += sub.max() + 1
    return labels


def id_matching(sizes: list[int]) -> np.ndarray:
    """ID-based baseline: topic k of every robot is global label k."""
    return np.concatenate([np.arange(s) for s in sizes]) if sizes else np.zeros(0, int)


def hungarian_matching(descriptors: list, kind: str = "l1") -> np.ndarray:
    """Sequential Hungarian baseline ([24]): robot 0's topics are the global set; each next
    robot's topics are assigned one-to-one to global topics by least ``kind`` distance
    (``linear_sum_assignment``), its unmatched topics become new global labels, and matched
    global descriptors become running means."""
    descs = [np.asarray(d, np.float64) for d in descriptors]
    if not descs:
        return np.zeros(0, int)
    glob = [row for row in descs[0]]
    counts = [1] * len(glob)
    out = [np.arange(len(descs[0]))]
    for d in descs[1:]:
        lab = np.empty(len(d), int)
        if len(d) and glob:
            cost = distance(d, np.array(glob), kind)
            rows, cols = linear_sum_assignment(cost)
            lab[rows] = cols
            for r, c in zip(rows, cols, strict=True):
                glob[c] = (glob[c] * counts[c] + d[r]) / (counts[c] + 1)
                counts[c] += 1
            unmatched = np.setdiff1d(np.arange(len(d)), rows)
        else:
            unmatched = np.arange(len(d))
        for r in unmatched:
            lab[r] = len(glob)
            glob.append(d[r])
            counts.append(1)
        out.append(lab)
    return np.concatenate(out)
