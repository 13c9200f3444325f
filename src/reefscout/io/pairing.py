"""Pairing images with their range maps by file name (``3047.png`` with ``3047.tif``,
``3047_range.tif`` or ``depth_3047.png``), never by sorted order."""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import InputError

__all__ = ["pair_by_name", "pair_key", "split_masks"]


_MASK_WORDS = ("label", "labels", "mask", "masks", "gt")
_SIDE_WORDS = ("range", "depth", "dist", "distance", "image", "img", "rgb", "color", "colour",
               *_MASK_WORDS)


def _strip_words(stem: str, words: tuple[str, ...]) -> str:
    """``stem`` lower-cased without any of ``words`` at either end (twice over, so
    ``depth_3047_range`` loses both)."""
    s = stem.lower()
    for _ in range(2):
        for w in words:
            s = re.sub(rf"^{w}[_\-. ]+|[_\-. ]+{w}$", "", s)
    return s


def pair_key(stem: str) -> str:
    """A file stem without a range/depth/image word at either end (``depth_3047`` ->
    ``3047``, ``3047_range`` -> ``3047``)."""
    return _strip_words(stem, _SIDE_WORDS)


def split_masks(images: list, masks: list) -> tuple[list, list]:
    """Photos and label masks listed from the same files (``map segment ph/ --labels ph/``,
    or a photo given again among its masks): a file in both lists is a mask where its stem
    has a label word at either end (``plot_label.png``, ``mask_plot.png``), else a photo.
    Files in one list only stay where they are.  Returns ``(photos, masks)`` in order."""
    both = {Path(p).resolve() for p in images} & {Path(p).resolve() for p in masks}

    def is_mask(p) -> bool:
        return _strip_words(Path(p).stem, _MASK_WORDS) != Path(p).stem.lower()

    photos = [p for p in images if Path(p).resolve() not in both or not is_mask(p)]
    kept = [p for p in masks if Path(p).resolve() not in both or is_mask(p)]
    return photos, kept


def _example(what: str) -> str:
    word = "label" if ("label" in what or "mask" in what) else "range"
    return (f"3047.png with 3047.tif, 3047_{word}.png or {word}_3047.png (the words "
            f"{', '.join(_SIDE_WORDS)} at either end are ignored)")


def pair_by_name(images: list, ranges: list, *, what: str = "range map",
                 every_image: bool = True) -> list[tuple]:
    """Each image file with the range map (or other ``what``) of the same name: the same
    stem, or the same once a range/depth/image/label word at either end is dropped
    (``3047.png`` with ``3047.tif``, ``3047_range.tif`` or ``depth_3047.png``).  Raises
    :class:`InputError` naming images without one (unless ``every_image`` is False: they are
    left out), files without an image, and names that match twice."""
    def index(paths, kind):
        out: dict = {}
        for p in paths:
            k = pair_key(p.stem)
            if k in out:
                raise InputError(f"{kind} {out[k].name} and {p.name} both match the name "
                                 f"{k!r}; expected one per image")
            out[k] = p
        return out

    im, rg = index(images, "images"), index(ranges, what + "s")
    lonely = sorted(set(im) - set(rg)) if every_image else []
    spare = sorted(set(rg) - set(im))
    if lonely or spare:
        def show(keys, d):
            return ", ".join(d[k].name for k in keys[:5]) + (" ..." if len(keys) > 5 else "")
        raise InputError(f"images and {what}s are paired by file name; "
                         + (f"{len(lonely)} images have no {what} ({show(lonely, im)})"
                            if lonely else "")
                         + ("; " if lonely and spare else "")
                         + (f"{len(spare)} {what}s have no image ({show(spare, rg)})"
                            if spare else "")
                         + f". Name each {what} after its image: {_example(what)}")
    return [(p, rg[pair_key(p.stem)]) for p in sorted(images) if pair_key(p.stem) in rg]
