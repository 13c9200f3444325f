"""Our coarse hand annotation of whole-scene classes (water, seafloor, reef or rock, man-made
or diver) in eight real frames of ``../shared/data`` (``data/scene_labels.json``), so that
``map segment``'s protocol (issue #26) can be scored on real photos beside the TagLab crop.

The annotation holds polygons only (pixel coordinates of the full-size frames), no pixels of
the data; each frame is in a fixed split, ``dev`` (for choosing) or ``heldout`` (for
reporting), fixed before any method was scored on it.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError

__all__ = ["SPLITS", "scene_annotations", "scene_classes", "scene_image", "scene_mask"]

#: The splits a frame can be in.
SPLITS = ("dev", "heldout")


def _load() -> dict:
    with resources.as_file(resources.files("reefscout.experiments") / "data"
                           / "scene_labels.json") as p:
        return json.loads(p.read_text())


def scene_classes() -> list[str]:
    """The annotation's class names; a mask's value ``i`` is ``scene_classes()[i]``."""
    return list(_load()["classes"])


def scene_annotations(split: str | None = None) -> dict[str, dict]:
    """``{frame id: {"file", "range", "size": [W, H], "split", "fill", "polygons"}}`` (the
    image and its range map relative to ``../shared/data``), all frames or one split's
    (``"dev"`` or ``"heldout"``)."""
    images = _load()["images"]
    if split is None:
        return images
    if split not in SPLITS:
        raise InputError(f"split {split!r}; expected one of {SPLITS}")
    return {k: v for k, v in images.items() if v["split"] == split}


def scene_mask(annotation: dict) -> np.ndarray:
    """``(H, W)`` uint8 class mask of one annotated frame: its ``fill`` class, then each
    polygon painted over it in order."""
    names = scene_classes()
    w, h = annotation["size"]
    mask = np.full((h, w), names.index(annotation["fill"]), np.uint8)
    for name, pts in annotation["polygons"]:
        cv2.fillPoly(mask, [np.asarray(pts, np.int32)], names.index(name))
    return mask


def scene_image(data_dir: Path, annotation: dict) -> np.ndarray:
    """The annotated frame from ``../shared/data`` (``data_dir``), ``(H, W, 3)`` float [0, 1];
    refuses a frame whose size is not the annotation's."""
    from ..io import load_image

    img = load_image(Path(data_dir) / annotation["file"])
    if (img.shape[1], img.shape[0]) != tuple(annotation["size"]):
        raise InputError(f"{annotation['file']} is {img.shape[1]} x {img.shape[0]} px; the "
                         f"annotation was drawn on {annotation['size'][0]} x "
                         f"{annotation['size'][1]}")
    return img
