"""How well a semantic map matches ground truth: the thesis' score (Sec. 3.4.2)."""

from __future__ import annotations

import numpy as np
from sklearn.metrics import adjusted_mutual_info_score

__all__ = ["ami"]


def ami(truth: np.ndarray, labels: np.ndarray) -> float:
    """Adjusted mutual information of two labellings of the same cells or pixels (1-D integer
    arrays of equal length), Eq. (3.4.3), with the "max" normalisation: 1 for identical
    partitions, about 0 for independent ones."""
    return float(adjusted_mutual_info_score(truth, labels, average_method="max"))
