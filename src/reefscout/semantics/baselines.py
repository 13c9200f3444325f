"""Non-spatial baselines for semantic mapping: LDA on per-cell word counts and k-means on
per-cell word histograms (scikit-learn), both ignoring where cells are."""

from __future__ import annotations

import numpy as np
from sklearn.cluster import KMeans
from sklearn.decomposition import LatentDirichletAllocation

from .model import TopicModel

__all__ = ["cell_word_counts", "kmeans_labels", "lda_labels"]


def cell_word_counts(model: TopicModel) -> tuple[np.ndarray, np.ndarray]:
    """``(counts (n_observed, V), flat grid index (n_observed,))`` of the words in each cell."""
    n = model.n_words
    flat = model.grid.ravel(model.cell_rc[model.cell[:n]])
    counts = np.zeros((model.grid.n_cells, model.V), np.float64)
    np.add.at(counts, (flat, model.word[:n]), 1)
    obs = np.flatnonzero(counts.sum(1) > 0)
    return counts[obs], obs


def lda_labels(counts: np.ndarray, k: int, seed: int) -> np.ndarray:
    """Most likely LDA topic of each cell (online variational Bayes, sklearn)."""
    lda = LatentDirichletAllocation(n_components=k, random_state=seed, learning_method="batch")
    return lda.fit_transform(counts).argmax(1)


def kmeans_labels(counts: np.ndarray, k: int, seed: int) -> np.ndarray:
    """k-means cluster of each cell's normalised word histogram."""
    hist = counts / np.maximum(counts.sum(1, keepdims=True), 1)
    return KMeans(n_clusters=k, n_init=4, random_state=seed).fit_predict(hist)
