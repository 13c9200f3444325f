"""The collapsed Gibbs sampler of the spatiotemporal topic model, in numba.

State (all int32 unless noted), for ``N`` words, ``C`` cells, ``K`` = K_max topics, ``V`` words:

    word[N], cell[N], z[N]      word id, cell and topic of each word
    nxt[N], head[C]             per-cell linked lists of words (-1 terminated)
    nkw[K, V], nk[K], nck[C, K] topic-word, topic and cell-topic counts
    nbr[C, M]                   the neighbourhood G(c) of each cell (itself included), -1 padded

For word ``i`` in cell ``c`` (its own assignment removed, superscript -i):

    P(z_i = k) ~ (nkw[k, w] + beta) / (nk[k] + V beta) * (n_G(c),k + alpha)   for used topics
    P(z_i = new) ~ alpha * gamma / V                                       first unused topic

(the new-topic weight is what an empty topic would get, times gamma: a Dirichlet-process-like
birth of topics, capped at K; with gamma = 0 the first word still founds one topic).

With ``hdp=True`` the prior mass follows global topic weights as in a hierarchical DP
(Chinese restaurant franchise, direct assignment): ``alpha`` becomes ``alpha pi_k`` with
``pi_k = n_k / (N + gamma)`` and the new topic gets ``alpha gamma / (N + gamma) / V``, so births
become rarer as words accumulate and the topic count grows like ``gamma log N``.
Uniform random numbers ``u`` are consumed one per word, in the order the words are visited, so
the numpy reference in :mod:`._gibbs_reference` reproduces the same counts from the same
stream.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def _neigh_counts(c, nbr, nck, out):  # pragma: no cover - compiled
    out[:] = 0
    for m in range(nbr.shape[1]):
        cc = nbr[c, m]
        if cc < 0:
            break
        for k in range(nck.shape[1]):
            out[k] += nck[cc, k]


@nb.njit(cache=True, nogil=True)
def _sample(w, nG, nkw, nk, alpha, beta, gamma, V, u, p, hdp):  # pragma: no cover - compiled
    K = nk.shape[0]
    vb = V * beta
    total = 0.0
    new_k = -1
    norm = 1.0
    if hdp:  # global topic weights pi_k = n_k / (N + gamma), pi_new = gamma / (N + gamma)
        N = 0.0
        for k in range(K):
            N += nk[k]
        norm = 1.0 / (N + gamma) if N > 0.0 else 0.0  # no topic yet: founding rule below
    for k in range(K):
        if nk[k] > 0:
            prior = alpha * nk[k] * norm if hdp else alpha
            val = (nkw[k, w] + beta) / (nk[k] + vb) * (nG[k] + prior)
        elif new_k < 0:
            new_k = k
            val = alpha * gamma * norm / V if hdp else alpha * gamma / V
        else:
            val = 0.0
        total += val
        p[k] = total
    if total <= 0.0:  # no topic yet and gamma = 0: the first word founds topic 0
        return new_k if new_k >= 0 else 0
    x = u * total
    for k in range(K):
        if x < p[k]:
            return k
    # numerical edge: last topic with mass
    for k in range(K - 1, -1, -1):
        if p[k] > (p[k - 1] if k > 0 else 0.0):
            return k
    return 0


@nb.njit(cache=True, nogil=True)
def add_words(first, last, word, cell, z, nxt, head, nkw, nk, nck, nbr, alpha, beta, gamma,
              V, u, hdp=False):  # pragma: no cover - compiled
    """Give words ``first..last-1`` (already in ``word``/``cell``) an initial topic drawn from
    the conditional, and link them into their cells.  Consumes ``u[0:last-first]``."""
    K = nk.shape[0]
    nG = np.zeros(K, np.int64)
    p = np.zeros(K, np.float64)
    prev_c = -1
    for i in range(first, last):
        c = cell[i]
        if c != prev_c:
            _neigh_counts(c, nbr, nck, nG)
            prev_c = c
        w = word[i]
        k = _sample(w, nG, nkw, nk, alpha, beta, gamma, V, u[i - first], p, hdp)
        z[i] = k
        nkw[k, w] += 1
        nk[k] += 1
        nck[c, k] += 1
        nG[k] += 1
        nxt[i] = head[c]
        head[c] = i
    return last - first


@nb.njit(cache=True, nogil=True)
def resample_cells(cells, word, z, nxt, head, nkw, nk, nck, nbr, alpha, beta, gamma, V, u,
                   hdp=False):  # pragma: no cover - compiled
    """One Gibbs sweep over every word of each cell in ``cells`` (in list order, words in
    linked-list order).  Consumes one ``u`` per word; returns the number of words resampled
    (stops early, at a cell boundary, if ``u`` runs out)."""
    K = nk.shape[0]
    nG = np.zeros(K, np.int64)
    p = np.zeros(K, np.float64)
    j = 0
    for ci in range(cells.shape[0]):
        c = cells[ci]
        # count the words first so that a cell is never half done
        n = 0
        i = head[c]
        while i >= 0:
            n += 1
            i = nxt[i]
        if j + n > u.shape[0]:
            break
        _neigh_counts(c, nbr, nck, nG)
        i = head[c]
        while i >= 0:
            w = word[i]
            old = z[i]
            nkw[old, w] -= 1
            nk[old] -= 1
            nck[c, old] -= 1
            nG[old] -= 1
            k = _sample(w, nG, nkw, nk, alpha, beta, gamma, V, u[j], p, hdp)
            j += 1
            z[i] = k
            nkw[k, w] += 1
            nk[k] += 1
            nck[c, k] += 1
            nG[k] += 1
            i = nxt[i]
    return j


@nb.njit(cache=True, nogil=True)
def words_in_topics(z, n, mask):  # pragma: no cover - compiled
    """Indices ``i < n`` with ``mask[z[i]]`` (int32), in order."""
    count = 0
    for i in range(n):
        if mask[z[i]]:
            count += 1
    out = np.empty(count, np.int32)
    j = 0
    for i in range(n):
        if mask[z[i]]:
            out[j] = i
            j += 1
    return out


@nb.njit(cache=True, nogil=True)
def reassign_words(idx, word, cell, z, nkw, nk, nck, nbr, allowed, alpha, beta, gamma, V, u,
                   hdp=False):  # pragma: no cover - compiled
    """Move each word ``idx[j]`` to a topic drawn from its conditional restricted to the
    ``allowed`` topics that hold words (no births); used to dissolve topics.  Consumes
    ``u[j]``.  At least one allowed topic must hold a word that is not being moved."""
    K = nk.shape[0]
    nG = np.zeros(K, np.int64)
    p = np.zeros(K, np.float64)
    vb = V * beta
    for j in range(idx.shape[0]):
        i = idx[j]
        c = cell[i]
        w = word[i]
        old = z[i]
        nkw[old, w] -= 1
        nk[old] -= 1
        nck[c, old] -= 1
        _neigh_counts(c, nbr, nck, nG)
        norm = 1.0
        if hdp:
            N = 0.0
            for k in range(K):
                N += nk[k]
            norm = 1.0 / (N + gamma)
        total = 0.0
        for k in range(K):
            if allowed[k] and nk[k] > 0:
                prior = alpha * nk[k] * norm if hdp else alpha
                total += (nkw[k, w] + beta) / (nk[k] + vb) * (nG[k] + prior)
            p[k] = total
        x = u[j] * total
        k = -1
        last = -1
        for kk in range(K):
            if allowed[kk] and nk[kk] > 0:
                last = kk
                if k < 0 and x < p[kk]:
                    k = kk
        if k < 0:  # u * total rounded up to total: the last allowed topic
            k = last
        z[i] = k
        nkw[k, w] += 1
        nk[k] += 1
        nck[c, k] += 1
