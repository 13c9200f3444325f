"""Photo-textured worlds: a real orthomosaic as the sea floor's colour, its human labels as the
habitats, one labelled class as the targets (issue #26)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import cv2
import numpy as np

from .._validate import class_indices, positive_float, probability
from ..errors import InputError
from ..pixels import to_float_image
from .habitat import HabitatClass
from .reef import ReefWorld, world_from_labels

__all__ = ["TAGLAB_2014_CROP", "TAGLAB_2014_CROP_PX_M", "load_taglab_2014_crop",
           "taglab_2014_photo_world", "world_from_mosaic"]

_TEXTURES = ("sand", "reef", "rock", "seagrass", "anomaly")


def world_from_mosaic(rgb: np.ndarray, labels: np.ndarray, pixel_m: float, target_class: int,
                      *, names: Sequence[str] | None = None, seed: int = 1,
                      cell_fraction: float = 0.05, name: str = "mosaic") -> ReefWorld:
    """A world whose sea floor is ``rgb (H, W, 3)`` float [0, 1] or uint8 / uint16 (row 0 at the
    top, north, as an image file) at ``pixel_m`` metres per pixel, habitats ``labels (H, W)``
    integer class indices of the same extent (resized by nearest neighbour to the mosaic if
    its size differs), and targets the cells where class ``target_class`` covers at least
    ``cell_fraction``.  ``names``: one per class (default ``class0, class1, ...``).  ``seed``
    draws the relief under the mosaic."""
    rgb = to_float_image(rgb, rgb=True, name="mosaic", copy=False)
    lab = class_indices(labels, "labels")
    if lab.shape != rgb.shape[:2]:
        ra, rb = lab.shape[1] / lab.shape[0], rgb.shape[1] / rgb.shape[0]
        if abs(ra / rb - 1) > 0.01:
            raise InputError(f"labels {lab.shape[1]}x{lab.shape[0]} and mosaic "
                             f"{rgb.shape[1]}x{rgb.shape[0]} do not cover the same extent")
        lab = cv2.resize(lab.astype(np.int32), (rgb.shape[1], rgb.shape[0]),
                         interpolation=cv2.INTER_NEAREST)
    pixel_m = positive_float(pixel_m, "pixel_m")
    cell_fraction = probability(cell_fraction, "cell_fraction")
    k = int(lab.max()) + 1
    names = list(names or [f"class{i}" for i in range(k)])
    if len(names) < k:
        raise InputError(f"{len(names)} class names {names} for labels holding classes "
                         f"0..{k - 1}; expected a name for each")
    if not 0 <= int(target_class) < k:
        raise InputError(f"target class {target_class}; the labels hold classes 0..{k - 1}")
    tc = int(target_class)
    classes = [HabitatClass(names[i], 0.0, 1.0, 0.3 * (i > 0), 0.0, _TEXTURES[i % 5])
               for i in range(k)]
    world = world_from_labels(lab[::-1].astype(np.int32), pixel_m, classes, seed, name=name)
    frac = world.fractions[..., tc]
    albedo = np.clip(np.round(rgb[::-1] * 255), 0, 255).astype(np.uint8)  # row 0 south
    return dataclasses.replace(world, albedo=albedo, albedo_m=pixel_m,
                               targets=frac >= cell_fraction,
                               target_prob=frac.astype(np.float32),
                               meta={**world.meta, "target_class": tc})


#: the region of the TagLab 2014 label map that ``2014_RGB_cropped_2.png`` shows (PROVENANCE:
#: x 64-2064, y 32-2032 of the 3000 x 3000 map, the crop 2x downsampled)
TAGLAB_2014_CROP = (slice(32, 2032), slice(64, 2064))


def taglab_2014_photo_world(data_dir, pixel_m: float = 0.03, target_class: int = 1,
                            seed: int = 1) -> ReefWorld:
    """The photo world of the TagLab 2014 plot in ``../shared/data`` (its orthomosaic crop and
    labels), rescaled to ``pixel_m`` (0.03: a 30 m x 30 m site); ``target_class`` 1, the
    plot's second most common class, is the target."""
    rgb, lab = load_taglab_2014_crop(data_dir)
    return world_from_mosaic(rgb, lab, pixel_m, target_class, seed=seed, name="photo-2014")


#: metres per pixel of the TagLab 2014 crop (the 1.275 mm label map, 2x downsampled)
TAGLAB_2014_CROP_PX_M = 0.00255


def load_taglab_2014_crop(data_dir) -> tuple[np.ndarray, np.ndarray]:
    """The TagLab 2014 orthomosaic crop in ``data_dir`` (``../shared/data``) and its labels
    on the same pixels: ``(rgb (1000, 1000, 3) float [0, 1], labels (1000, 1000) int)``,
    :data:`TAGLAB_2014_CROP_PX_M` metres per pixel."""
    from ..io import load_image, load_label_raster

    d = data_dir / "taglab"
    rgb = load_image(d / "2014_RGB_cropped_2.png")
    lab = load_label_raster(d / "2014_label.png").labels[TAGLAB_2014_CROP][::2, ::2]
    return rgb, lab
