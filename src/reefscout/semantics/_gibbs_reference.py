"""Slow, plain-Python reference of :mod:`._gibbs` (same arithmetic, same random stream), used by
the tests to check the numba sampler."""

from __future__ import annotations

import numpy as np


def _sample_ref(w, nG, nkw, nk, alpha, beta, gamma, V, u, hdp=False):
    p = np.zeros(len(nk))
    new_seen = False
    n_all = float(nk.sum())
    norm = (1.0 / (n_all + gamma) if n_all > 0 else 0.0) if hdp else 1.0
    for k in range(len(nk)):
        if nk[k] > 0:
            prior = alpha * nk[k] * norm if hdp else alpha
            p[k] = (nkw[k, w] + beta) / (nk[k] + V * beta) * (nG[k] + prior)
        elif not new_seen:
            new_seen = True
            p[k] = alpha * gamma * norm / V
    c = np.cumsum(p)
    if c[-1] <= 0:
        empty = np.flatnonzero(nk == 0)
        return int(empty[0]) if empty.size else 0
    k = int(np.searchsorted(c, u * c[-1], side="right"))
    if k < len(c):
        return k
    # u * total rounded up to total (subnormal masses): the last topic with mass, as numba does
    inc = np.diff(np.concatenate([[0.0], c]))
    return int(np.flatnonzero(inc > 0)[-1])


def neigh_counts_ref(c, nbr, nck):
    members = nbr[c][nbr[c] >= 0]
    return nck[members].sum(0).astype(np.int64)


def add_words_ref(first, last, word, cell, z, nxt, head, nkw, nk, nck, nbr, alpha, beta, gamma,
                  V, u, hdp=False):
    for i in range(first, last):
        c = cell[i]
        nG = neigh_counts_ref(c, nbr, nck)
        k = _sample_ref(word[i], nG, nkw, nk, alpha, beta, gamma, V, u[i - first], hdp)
        z[i] = k
        nkw[k, word[i]] += 1
        nk[k] += 1
        nck[c, k] += 1
        nxt[i] = head[c]
        head[c] = i
    return last - first


def resample_cells_ref(cells, word, z, nxt, head, nkw, nk, nck, nbr, alpha, beta, gamma, V, u,
                       hdp=False):
    j = 0
    for c in cells:
        members = []
        i = head[c]
        while i >= 0:
            members.append(i)
            i = nxt[i]
        if j + len(members) > len(u):
            break
        for i in members:
            w, old = word[i], z[i]
            nkw[old, w] -= 1
            nk[old] -= 1
            nck[c, old] -= 1
            nG = neigh_counts_ref(c, nbr, nck)
            k = _sample_ref(w, nG, nkw, nk, alpha, beta, gamma, V, u[j], hdp)
            j += 1
            z[i] = k
            nkw[k, w] += 1
            nk[k] += 1
            nck[c, k] += 1
    return j


def reassign_words_ref(idx, word, cell, z, nkw, nk, nck, nbr, allowed, alpha, beta, gamma, V, u,
                       hdp=False):
    """Reference of :func:`._gibbs.reassign_words`."""
    for j, i in enumerate(idx):
        c, w, old = cell[i], word[i], z[i]
        nkw[old, w] -= 1
        nk[old] -= 1
        nck[c, old] -= 1
        nb = nbr[c][nbr[c] >= 0]
        nG = nck[nb].sum(0)
        use = allowed & (nk > 0)
        prior = alpha * nk / (nk.sum() + gamma) if hdp else np.full(len(nk), alpha)
        p = np.where(use, (nkw[:, w] + beta) / (nk + V * beta) * (nG + prior), 0.0)
        cum = np.cumsum(p)
        hit = np.flatnonzero((u[j] * cum[-1] < cum) & use)
        k = int(hit[0]) if hit.size else int(np.flatnonzero(use)[-1])
        z[i] = k
        nkw[k, w] += 1
        nk[k] += 1
        nck[c, k] += 1
