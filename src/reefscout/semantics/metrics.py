"""How well a semantic map matches ground truth: the thesis' score (Sec. 3.4.2)."""

from __future__ import annotations

import numpy as np
from sklearn.metrics import adjusted_mutual_info_score

from ..errors import ShapeError

__all__ = ["ami"]


def ami(truth: np.ndarray, labels: np.ndarray) -> float:
    """Adjusted mutual information of two labellings of the same cells or pixels (integer
    arrays of one shape: 1-D of equal length, or two (H, W) maps), Eq. (3.4.3), with the
    "max" normalisation: 1 for identical partitions, about 0 for independent ones."""
    if np.shape(truth) != np.shape(labels):
        raise ShapeError(f"truth has shape {np.shape(truth)} and labels {np.shape(labels)}; "
                         "expected two labellings of the same cells")
    t, lab = np.asarray(truth).reshape(-1), np.asarray(labels).reshape(-1)  # maps (H, W) too
    return float(adjusted_mutual_info_score(t, lab, average_method="max"))
