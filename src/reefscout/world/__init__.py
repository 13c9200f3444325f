"""Synthetic reef worlds: habitats, bathymetry, targets, water and a camera renderer."""

from ..water import WATER_TYPES, WaterType, water_type
from .fields import gaussian_random_field
from .files import load_world, open_world, save_world
from .habitat import HabitatClass
from .paths import lawnmower_xy, survey_trajectory
from .reef import PRESETS, ReefWorld, WorldConfig, generate_world, preset, world_from_labels
from .render import Renderer, SensorNoise

__all__ = [
    "PRESETS", "WATER_TYPES", "HabitatClass", "ReefWorld", "Renderer", "SensorNoise",
    "WaterType", "WorldConfig", "gaussian_random_field", "generate_world", "lawnmower_xy",
    "load_world", "open_world", "preset", "save_world", "survey_trajectory", "water_type",
    "world_from_labels",
]
