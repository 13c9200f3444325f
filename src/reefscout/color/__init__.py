"""Physics-based underwater colour correction (thesis ch. 4): DeepSeeColor and baselines."""

from .deepseecolor import Correction, DeepSeeColor, DSCConfig
from .model import AttenuationModel, BackscatterModel

__all__ = ["AttenuationModel", "BackscatterModel", "Correction", "DSCConfig", "DeepSeeColor"]
