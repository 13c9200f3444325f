"""Synthetic reef worlds: habitats, bathymetry, targets of interest (thesis Sec. 2.3.4, 6.5.1).

A :class:`ReefWorld` holds two rasters over the same area:

* the **cell grid** (``grid``, 0.5 m cells by default, Sec. 6.5.1): ground-truth class fractions
  and majority labels, target concentrations, target probabilities and the targets themselves;
* the **fine raster** (``fine_grid``, 5 cm by default) that the renderer samples: habitat labels,
  sea-floor elevation, shading and the footprints of the targets (sea fans).

Targets follow Sec. 2.3.4: cell ``c`` holds a target with probability
``q_c = sum_k pi_ck theta_k(c)``, the mixture of per-class concentrations ``theta_k`` by the cell's
class fractions ``pi_ck``.  With ``concentration_variation > 0`` the concentrations vary across
the site, ``theta_k(c) = min(1, theta_k exp(s g(c) - s^2 / 2))`` for a Gaussian field ``g``
(mean-preserving where no clipping happens): the failure case of Sec. 6.5.3.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from .._validate import class_indices, positive_float, positive_int
from ..errors import ConfigError
from ..grid import GridSpec
from .habitat import HabitatClass, class_fractions, layer_habitats, smooth_field, validate_classes

__all__ = ["PRESETS", "ReefWorld", "WorldConfig", "generate_world", "preset",
           "world_from_labels"]


@dataclass(frozen=True)
class WorldConfig:
    """Everything that defines a synthetic world except its random seed."""

    name: str
    width_m: float
    height_m: float
    classes: tuple[HabitatClass, ...]
    cell_m: float = 0.5  # Sec. 6.5.1: 0.5 m sensing radius -> 0.5 m cells
    fine_m: float = 0.05  # renderer raster
    depth_m: float = 12.0  # mean sea-floor depth below the surface
    bathy_amplitude_m: float = 0.8
    bathy_length_m: float = 12.0
    relief_smoothing_m: float = 0.3
    concentration_variation: float = 0.0  # s in theta_k(c) = theta_k exp(s g - s^2/2)
    concentration_length_m: float = 10.0
    fan_radius_m: float = 0.12
    tint_amplitude: float = 0.08  # within-class brightness/colour variation (std of the gain)
    tint_length_m: float = 6.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "classes", validate_classes(self.classes))
        for name in ("width_m", "height_m", "cell_m", "fine_m", "depth_m", "bathy_length_m",
                     "concentration_length_m", "tint_length_m"):
            object.__setattr__(self, name, positive_float(getattr(self, name), name))
        for name in ("bathy_amplitude_m", "relief_smoothing_m", "concentration_variation",
                     "fan_radius_m", "tint_amplitude"):
            object.__setattr__(self, name, positive_float(getattr(self, name), name,
                                                          allow_zero=True))
        ratio = self.cell_m / self.fine_m
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(f"cell_m={self.cell_m} is not a whole multiple of fine_m="
                              f"{self.fine_m}; expected cell_m / fine_m to be an integer")
        if self.width_m < self.cell_m or self.height_m < self.cell_m:
            raise ConfigError(f"world of {self.width_m} x {self.height_m} m is smaller than one "
                              f"cell ({self.cell_m} m)")

    @property
    def fine_factor(self) -> int:
        return round(self.cell_m / self.fine_m)

    @property
    def class_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.classes)

    def replace(self, **changes: Any) -> WorldConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["classes"] = [dataclasses.asdict(c) for c in self.classes]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> WorldConfig:
        try:
            d = dict(d)
            d["classes"] = tuple(HabitatClass(**c) for c in d["classes"])
            return cls(**d)
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"world configuration is incomplete or has unknown fields ({exc})"
                              ) from None


def _classes(seagrass: float, reef: float, rock: float, anomaly: float
             ) -> tuple[HabitatClass, ...]:
    return (
        HabitatClass("sand", 0.0, 10.0, 0.0, 0.005),
        HabitatClass("seagrass", seagrass, 5.0, 0.05, 0.02),
        HabitatClass("reef", reef, 4.0, 0.8, 0.25),
        HabitatClass("rock", rock, 0.8, 0.4, 0.15),
        HabitatClass("anomaly", anomaly, 1.5, 0.1, 0.05),
    )


#: The thesis' two sites (Sec. 6.5.1, Figs. 6.3-6.7): Booby Rock 32 x 30 m (64 x 60 cells),
#: reef heads and rocks in sand; Tektite 60 x 45 m (120 x 90 cells), sand, seagrass and reef.
PRESETS: dict[str, WorldConfig] = {
    "booby": WorldConfig("booby", 32.0, 30.0, _classes(0.03, 0.35, 0.08, 0.01), depth_m=10.0),
    "tektite": WorldConfig("tektite", 60.0, 45.0, _classes(0.25, 0.30, 0.05, 0.01),
                           depth_m=13.0),
    "small": WorldConfig("small", 12.0, 10.0, _classes(0.15, 0.30, 0.08, 0.02), depth_m=8.0),
}


def preset(name: str) -> WorldConfig:
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown world preset {name!r}; expected one of {sorted(PRESETS)}"
                          ) from None


@dataclass(eq=False)
class ReefWorld:
    """A generated world; see the module docstring.  Arrays (cell grid ``(R, C)``, fine raster
    ``(FR, FC)``, ``K`` classes):

    fine_labels : (FR, FC) uint8 class index
    elevation_m : (FR, FC) float32 sea-floor z in metres (negative: below the surface)
    fractions   : (R, C, K) float32 area fraction of each class per cell (rows sum to 1)
    concentration : (R, C, K) float32 theta_k(c), target probability per class and cell
    target_prob : (R, C) float32 q_c = sum_k fractions * concentration (Sec. 2.3.4)
    targets     : (R, C) bool, the hidden outcomes R(x) (Sec. 6.2)
    fan_xy      : (N, 2) float64 world position of each target's centre
    fan_phase   : (N,) float64 orientation of each fan's lobed outline (radians)
    tint        : (R, C, 3) float32 multiplicative colour variation of the textures
    """

    config: WorldConfig
    seed: int | None
    fine_labels: np.ndarray
    elevation_m: np.ndarray
    fractions: np.ndarray
    concentration: np.ndarray
    target_prob: np.ndarray
    targets: np.ndarray
    fan_xy: np.ndarray
    fan_phase: np.ndarray
    tint: np.ndarray
    origin_xy: tuple[float, float] = (0.0, 0.0)
    meta: dict[str, Any] = field(default_factory=dict)
    #: a photo-textured world's sea-floor true colour: (H, W, 3) uint8 RGB, row 0 at the
    #: south edge, ``albedo_m`` metres per pixel from ``origin_xy`` (a real orthomosaic:
    #: ``reefscout world from-mosaic``); None for procedural textures
    albedo: np.ndarray | None = None
    albedo_m: float | None = None

    @property
    def grid(self) -> GridSpec:
        rows, cols = self.fractions.shape[:2]
        return GridSpec((rows, cols), self.config.cell_m, self.origin_xy)

    @property
    def fine_grid(self) -> GridSpec:
        return GridSpec(self.fine_labels.shape, self.config.fine_m, self.origin_xy)

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.config.class_names

    @property
    def n_classes(self) -> int:
        return len(self.config.classes)

    @property
    def cell_labels(self) -> np.ndarray:
        """(R, C) int64 majority class of each cell: the ground truth f(b) of Sec. 3.2."""
        return np.argmax(self.fractions, axis=-1)

    def seafloor_z(self, xy: Any) -> np.ndarray:
        """Sea-floor elevation (m, bilinear) under world points ``(..., 2)``."""
        xy = np.asarray(xy, dtype=np.float64)
        g = self.fine_grid
        px = ((xy[..., 0] - g.origin_xy[0]) / g.cell_m - 0.5).astype(np.float32)
        py = ((xy[..., 1] - g.origin_xy[1]) / g.cell_m - 0.5).astype(np.float32)
        out = cv2.remap(self.elevation_m, px.reshape(-1, 1), py.reshape(-1, 1),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return out.reshape(xy.shape[:-1]).astype(np.float64)


def generate_world(config: WorldConfig | str, rng: np.random.Generator | int,
                   ) -> ReefWorld:
    """Generate a world from a configuration (or preset name) and a Generator (or int seed)."""
    if isinstance(config, str):
        config = preset(config)
    seed = positive_int(rng, "seed", allow_zero=True) if isinstance(rng, int | np.integer) else None
    rng = np.random.default_rng(rng) if seed is not None else rng
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng={rng!r}; expected a numpy.random.Generator or an int seed")
    g_layout, g_rest = rng.spawn(2)
    grid = GridSpec.from_extent(config.width_m, config.height_m, config.cell_m)
    fine_shape = (grid.rows * config.fine_factor, grid.cols * config.fine_factor)
    labels = layer_habitats(config.classes, fine_shape, config.fine_m, g_layout)
    world = _complete_world(config, labels, g_rest, seed=seed)
    return world


def world_from_labels(labels: Any, pixel_m: float, classes: Sequence[HabitatClass],
                      rng: np.random.Generator | int, *, name: str = "from-labels",
                      **config_fields: Any) -> ReefWorld:
    """A world whose habitat layout is a given label raster (e.g. a TagLab map, rescaled).

    ``labels``: (H, W) integer class index per pixel, row 0 at the *south* (min y) edge;
    ``pixel_m``: the size in metres each label pixel should represent in the world (choose it to
    rescale, e.g. a 3 m coral plot at 1 mm/px with ``pixel_m=0.01`` becomes a 30 m site);
    ``classes``: one :class:`HabitatClass` per label value (their ``proportion`` is ignored).
    The raster is resampled to the fine raster by nearest neighbour at exactly ``pixel_m``; the
    world is rounded up to whole cells, the extra strip repeating the raster's edge.
    """
    lab = class_indices(labels, "labels", negative=True)  # negatives: the error below
    classes = tuple(classes)
    if lab.min() < 0 or lab.max() >= len(classes):
        raise ConfigError(f"labels take values {int(lab.min())}..{int(lab.max())} but "
                          f"{len(classes)} classes were given; expected one class per value")
    pixel_m = positive_float(pixel_m, "pixel_m")
    width, height = lab.shape[1] * pixel_m, lab.shape[0] * pixel_m
    cell_m = float(config_fields.get("cell_m", WorldConfig.cell_m))
    if min(width, height) < cell_m:  # every class would fall in one row or column of cells
        raise ConfigError(f"labels of {lab.shape[1]} x {lab.shape[0]} px at pixel_m={pixel_m:g} "
                          f"cover {width:.3g} x {height:.3g} m, less than one {cell_m:g} m cell "
                          "across; pixel_m is metres per label pixel (a reef plot mapped at "
                          "1 mm/px is 0.001)")
    # whole cells covering the raster; the last partial row/column repeats the raster's edge
    width_c = np.ceil(width / cell_m - 1e-9) * cell_m
    height_c = np.ceil(height / cell_m - 1e-9) * cell_m
    config = WorldConfig(name, width_c, height_c, classes, **config_fields)
    grid = GridSpec.from_extent(width_c, height_c, config.cell_m)
    fine = grid.refined(config.fine_factor)
    xy = fine.centres_xy()
    col = np.clip(np.floor(xy[..., 0] / pixel_m).astype(np.int64), 0, lab.shape[1] - 1)
    row = np.clip(np.floor(xy[..., 1] / pixel_m).astype(np.int64), 0, lab.shape[0] - 1)
    fine_labels = lab[row, col].astype(np.uint8)  # nearest neighbour, exact scale
    seed = positive_int(rng, "seed", allow_zero=True) if isinstance(rng, int | np.integer) else None
    rng = np.random.default_rng(rng) if seed is not None else rng
    return _complete_world(config, fine_labels, rng, seed=seed)


def _complete_world(config: WorldConfig, fine_labels: np.ndarray, rng: np.random.Generator,
                    *, seed: int | None) -> ReefWorld:
    """Bathymetry, concentrations, targets and tint for a given fine label raster."""
    g_bathy, g_conc, g_targets, g_tint = rng.spawn(4)
    f = config.fine_factor
    fine_shape = fine_labels.shape
    rows, cols = fine_shape[0] // f, fine_shape[1] // f
    n_k = len(config.classes)

    # Bathymetry: smooth undulation plus the relief of raised classes, smoothed at the edges.
    z = -config.depth_m + config.bathy_amplitude_m * smooth_field(
        fine_shape, config.fine_m, config.bathy_length_m, g_bathy, config.bathy_length_m / 8)
    relief = np.asarray([c.relief_m for c in config.classes], dtype=np.float32)[fine_labels]
    if config.relief_smoothing_m > 0:
        relief = cv2.GaussianBlur(relief, (0, 0), config.relief_smoothing_m / config.fine_m,
                                  borderType=cv2.BORDER_REFLECT)
    elevation = (z + relief).astype(np.float32)

    fractions = class_fractions(fine_labels, f, n_k)
    theta = np.asarray([c.target_concentration for c in config.classes], dtype=np.float64)
    conc = np.broadcast_to(theta, (rows, cols, n_k)).copy()
    if config.concentration_variation > 0:
        s = config.concentration_variation
        gf = smooth_field((rows, cols), config.cell_m, config.concentration_length_m, g_conc,
                          min(config.cell_m, config.concentration_length_m / 4))
        conc = np.minimum(1.0, conc * np.exp(s * gf - s * s / 2)[..., None])
    target_prob = np.einsum("rck,rck->rc", fractions.astype(np.float64), conc)  # Sec. 2.3.4
    targets = g_targets.random((rows, cols)) < target_prob

    # One sea fan per target cell, centred uniformly at random inside it.
    rc = np.argwhere(targets)
    offsets = g_targets.random((len(rc), 2))
    fan_xy = np.empty((len(rc), 2))
    fan_xy[:, 0] = (rc[:, 1] + offsets[:, 0]) * config.cell_m
    fan_xy[:, 1] = (rc[:, 0] + offsets[:, 1]) * config.cell_m
    fan_phase = g_targets.uniform(0, 2 * np.pi, len(rc))

    # within-class variation: mostly brightness, a little chroma
    g_lum, *g_rgb = (smooth_field((rows, cols), config.cell_m, config.tint_length_m, g,
                                  config.cell_m) for g in g_tint.spawn(4))
    tint = 1.0 + config.tint_amplitude * np.stack([0.8 * g_lum + 0.3 * g for g in g_rgb],
                                                  axis=-1)
    return ReefWorld(config=config, seed=seed, fine_labels=fine_labels.astype(np.uint8),
                     elevation_m=elevation,
                     fractions=fractions, concentration=conc.astype(np.float32),
                     target_prob=target_prob.astype(np.float32), targets=targets,
                     fan_xy=fan_xy, fan_phase=fan_phase,
                     tint=np.clip(tint, 0.5, 1.5).astype(np.float32))
