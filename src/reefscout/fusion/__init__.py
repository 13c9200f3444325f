"""Matching the egocentric topics of many robots into one consistent global map (thesis ch. 3):
topic similarity, the noisy association graph, CLEAR multiway matching, baselines, fusion."""

from .clear import clear, hungarian_matching, id_matching, n_global_labels
from .fuse import FusionResult, RobotMap, fuse, shared_bytes
from .similarity import (
    association_graph,
    auto_threshold,
    cosine_similarity,
    distance,
    smooth_ordinal,
    topic_overlap,
)

__all__ = ["FusionResult", "RobotMap", "association_graph", "auto_threshold", "clear",
           "cosine_similarity", "distance", "fuse", "hungarian_matching", "id_matching",
           "n_global_labels", "shared_bytes", "smooth_ordinal", "topic_overlap"]
