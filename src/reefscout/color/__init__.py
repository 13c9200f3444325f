"""Physics-based underwater colour correction (thesis ch. 4): DeepSeeColor and baselines."""

from .deepseecolor import Correction, DeepSeeColor, DSCConfig
from .encoding import linear_to_srgb, srgb_to_linear
from .model import AttenuationModel, BackscatterModel
from .stream import StreamCalibration

__all__ = ["AttenuationModel", "BackscatterModel", "Correction", "DSCConfig", "DeepSeeColor",
           "StreamCalibration", "linear_to_srgb", "srgb_to_linear"]
