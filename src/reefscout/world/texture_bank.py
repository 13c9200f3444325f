"""Class texture banks from real labelled imagery (issue #26): a synthetic layout (booby,
tektite) whose classes look like real reef instead of procedural noise.

A bank tile is quilted from patches of one human-labelled class of a real orthomosaic: the
mosaic is resampled to the renderer's texture pixel (``texture_m``), every ``patch_px`` square
window that the class fills to at least ``purity`` is a candidate, and a periodic
``tile_px x tile_px`` tile (the renderer wraps tiles) is laid out on a torus from random
candidates, neighbouring patches cross-faded over ``overlap_px``.  The world's classes take the
real classes in order of area (the commonest world class the commonest real class, and so
on, cycling when the world has more classes), the targets' tile the least common real class.

>>> tiles = taglab_texture_tiles(shared_data_dir(), world)        # doctest: +SKIP
>>> Renderer(world, "coastal", textures=tiles)                    # doctest: +SKIP
"""

from __future__ import annotations

import cv2
import numpy as np

from .._validate import as_array, class_indices, positive_float, positive_int, probability
from ..errors import ConfigError, InputError, ValueRangeError
from ..pixels import to_float_image

__all__ = ["quilt_tile", "real_texture_tiles", "taglab_data_dir", "taglab_texture_tiles"]


def taglab_data_dir():
    """``../shared/data`` (or ``$REEFSCOUT_DATA``), where the TagLab mosaic the real textures
    are quilted from lives; a clear :class:`~reefscout.errors.InputError` without it."""
    from ..data import shared_data_dir

    d = shared_data_dir()
    if d is None:
        raise InputError("real textures are quilted from the TagLab mosaic: neither "
                         "$REEFSCOUT_DATA nor ../shared/data exists")
    return d


def _candidates(mask: np.ndarray, patch_px: int, purity: float) -> np.ndarray:
    """Top-left corners ``(n, 2)`` (row, col) of the windows ``mask`` fills to ``purity``."""
    frac = cv2.boxFilter(mask.astype(np.float32), -1, (patch_px, patch_px), normalize=True,
                         anchor=(0, 0), borderType=cv2.BORDER_CONSTANT)
    h, w = mask.shape
    frac = frac[: h - patch_px + 1, : w - patch_px + 1]
    return np.argwhere(frac >= purity - 1e-6)


def quilt_tile(image: np.ndarray, corners: np.ndarray, rng: np.random.Generator, *,
               tile_px: int, patch_px: int, overlap_px: int) -> np.ndarray:
    """A periodic ``(tile_px, tile_px, 3)`` float32 tile of ``image`` patches whose top-left
    corners are drawn from ``corners``, on a torus of ``tile_px / (patch_px - overlap_px)``
    patches a side, neighbours cross-faded linearly over ``overlap_px``."""
    step = patch_px - overlap_px
    if tile_px % step:
        raise InputError(f"tile_px={tile_px} is not a multiple of patch_px - overlap_px = {step}")
    n = tile_px // step
    # a 1-D weight that rises over the overlap, is 1 in the middle and falls over the overlap
    ramp = np.ones(patch_px, np.float32)
    if overlap_px:
        r = (np.arange(overlap_px, dtype=np.float32) + 0.5) / overlap_px
        ramp[:overlap_px], ramp[-overlap_px:] = r, r[::-1]
    w2 = np.outer(ramp, ramp)[..., None]
    acc = np.zeros((tile_px, tile_px, 3), np.float32)
    wsum = np.zeros((tile_px, tile_px, 1), np.float32)
    idx = np.arange(patch_px)
    for i in range(n):
        for j in range(n):
            r0, c0 = corners[int(rng.integers(len(corners)))]
            patch = image[r0:r0 + patch_px, c0:c0 + patch_px]
            rows = (i * step + idx) % tile_px
            cols = (j * step + idx) % tile_px
            acc[np.ix_(rows, cols)] += patch * w2
            wsum[np.ix_(rows, cols)] += w2
    return acc / np.maximum(wsum, 1e-6)


#: the largest side (texture pixels) a mosaic is resampled to: 16384 px of 5 mm is 82 m, and
#: 16384^2 float RGB pixels are 3 GB
MAX_RESAMPLED_PX = 16384


def real_texture_tiles(rgb: np.ndarray, labels: np.ndarray, mosaic_px_m: float,
                       class_area: np.ndarray, rng: np.random.Generator, *,
                       texture_m: float = 0.005, tile_px: int = 512, patch_px: int = 24,
                       overlap_px: int = 8, purity: float = 0.9) -> np.ndarray:
    """The renderer's tiles ``(K + 1, tile_px, tile_px, 3)`` float32 for a world of ``K``
    classes with areas ``class_area (K,)``: tiles ``0..K-1`` for its classes, the last for its
    targets, quilted from the real mosaic ``rgb (H, W, 3)`` float [0, 1] at ``mosaic_px_m``
    metres per pixel with human classes ``labels (H, W)`` int (see the module docstring).
    Real classes with no window of ``purity`` are skipped (an error if none has one)."""
    rgb = to_float_image(rgb, rgb=True, name="mosaic", copy=False)
    labels = class_indices(labels, "labels")
    if labels.shape != rgb.shape[:2]:
        raise InputError(f"mosaic {rgb.shape} and labels {labels.shape}: expected (H, W, 3) "
                         "and (H, W)")
    area = as_array(class_area, "class_area").astype(float)
    if area.ndim != 1 or not len(area) or not np.all(np.isfinite(area)) or area.min() < 0:
        raise ValueRangeError(f"class_area {area.tolist()}; expected one finite area >= 0 per "
                              "world class")
    mosaic_px_m = positive_float(mosaic_px_m, "mosaic_px_m")
    texture_m = positive_float(texture_m, "texture_m")
    patch_px = positive_int(patch_px, "patch_px")
    positive_int(tile_px, "tile_px")
    positive_int(overlap_px, "overlap_px", allow_zero=True)
    purity = probability(purity, "purity")
    s = mosaic_px_m / texture_m  # mosaic pixels -> texture pixels
    h, w = round(rgb.shape[0] * s), round(rgb.shape[1] * s)
    if min(h, w) < patch_px:
        raise InputError(f"the mosaic is {rgb.shape[1] * mosaic_px_m:.2f} m wide: smaller than "
                         f"one {patch_px * texture_m:.2f} m patch")
    if max(h, w) > MAX_RESAMPLED_PX:
        raise ConfigError(f"the mosaic ({rgb.shape[1]} x {rgb.shape[0]} px at mosaic_px_m="
                          f"{mosaic_px_m:g}, {rgb.shape[1] * mosaic_px_m:.4g} m wide) resampled "
                          f"to the {texture_m:g} m texture pixel would be {w} x {h} px; expected "
                          f"at most {MAX_RESAMPLED_PX} a side (is mosaic_px_m metres per "
                          "pixel? crop the mosaic for a larger one)")
    img = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    lab = cv2.resize(labels.astype(np.int32), (w, h), interpolation=cv2.INTER_NEAREST)
    real = np.argsort(-np.bincount(lab.ravel()), kind="stable")
    usable = []
    for c in real:
        corners = _candidates(lab == c, patch_px, purity)
        if len(corners):
            usable.append((int(c), corners))
    if not usable:
        raise InputError(f"no {patch_px * texture_m:.2f} m window of the mosaic is "
                         f"{purity:.0%} one class")
    order = np.argsort(-area, kind="stable")
    pick = [None] * len(order)
    for rank, k in enumerate(order):
        pick[k] = usable[rank % len(usable)]
    pick.append(usable[-1])  # the targets: the least common usable real class
    return np.stack([quilt_tile(img, corners, g, tile_px=tile_px, patch_px=patch_px,
                                overlap_px=overlap_px)
                     for (_, corners), g in zip(pick, rng.spawn(len(pick)), strict=True)])


def taglab_texture_tiles(data_dir, world, *, texture_m: float = 0.005, tile_px: int = 512,
                         seed: int = 0) -> np.ndarray:
    """:func:`real_texture_tiles` for ``world`` from the TagLab 2014 orthomosaic crop and its
    labels in ``data_dir`` (``../shared/data``: 2.55 mm per pixel; non-commercial data, read
    at run time, never shipped)."""
    from .mosaic import TAGLAB_2014_CROP_PX_M, load_taglab_2014_crop

    rgb, lab = load_taglab_2014_crop(data_dir)
    area = np.bincount(np.asarray(world.cell_labels).ravel(), minlength=world.n_classes)
    return real_texture_tiles(rgb, lab, TAGLAB_2014_CROP_PX_M, area[: world.n_classes],
                              np.random.default_rng([seed, 26]), texture_m=texture_m,
                              tile_px=tile_px)
