"""Visual words of one image, each at a pixel (ROST style; thesis Sec. 2.2).

Word types share one vocabulary space of size ``V``, each block at an offset
(:attr:`WordExtractor.offsets`):

* ``orb``: ORB keypoint descriptors quantised to a :class:`BinaryVocabulary`;
* colour words of each pixel of a thumbnail (see *patch size* below), either
  ``colour="lab"`` (the default): ``chroma``, the CIELAB (a*, b*) of the patch on an
  ``n_chroma x n_chroma`` grid over ``[-chroma_max, chroma_max]^2``, and ``lightness``, L* in
  ``n_lightness`` bins; or ``colour="hue"`` (the first version's words): ``hue`` (OpenCV's
  0-179) of patches with a saturation of at least ``min_saturation`` and ``intensity``
  (0-255);
* ``texture`` (``texture=True``): the rotation-invariant uniform local binary pattern (LBP,
  Ojala et al. 2002: 8 neighbours at one thumbnail pixel, 10 codes) of each thumbnail pixel's
  grey level, times ``len(CONTRAST_EDGES) + 1`` bins of its Weber contrast (the standard
  deviation of its 3 x 3 neighbourhood over their mean); one block per scale of
  ``texture_scale`` (the first named ``texture``, the others ``texture@S``), so that the same
  pattern at another size is another word.

Chroma, not hue: a dark or grey patch has a*, b* near 0 and falls in the centre bins, where
hue would be noise; after DeepSeeColor the same surface keeps its chroma bin under another
water colour.  Both chroma and texture are functions of a patch's colours *relative* to each
other, so an overall brightness change moves only the lightness word.

**Patch size.**  Thumbnail words sit at the centre of the image region their thumbnail pixel
covers.  With ``patch_m`` (metres) and the frame's scale (``metres_per_px``, from its range:
:meth:`reefscout.semantics.TopicModel.observe` passes the median valid range over the focal
length) the thumbnail has one pixel per ``patch_m`` of sea floor, so a texture word describes
the same metric patch at any range; otherwise it is ``thumb_width`` pixels wide.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import ClassVar

import cv2
import numpy as np

from .._validate import positive_float, positive_int
from ..errors import ConfigError, ShapeError, ValueRangeError
from ..io.images import to_float_image
from .vocabulary import BinaryVocabulary, default_vocabulary

__all__ = ["CONTRAST_EDGES", "WordExtractor", "Words"]

N_HUE = 180
N_INTENSITY = 256
N_LBP = 10  # rotation-invariant uniform patterns of 8 neighbours: 0-8 ones, and "other"
#: Weber-contrast bin edges of the texture words: the quartiles of std / (mean + 0.02) of the
#: 3 x 3 neighbourhoods of 64- and 128-px-wide grey thumbnails of the real Sea-thru and FLSea
#: frames in ../shared/data (0.042, 0.101, 0.175; not the labelled TagLab imagery the words
#: are scored on)
CONTRAST_EDGES = (0.04, 0.10, 0.17)
_CONTRAST_BINS = {1: (), 2: CONTRAST_EDGES[1:2], 4: CONTRAST_EDGES}  # none, median, quartiles
_MAX_THUMB = 2048


def _scales(texture_scale) -> tuple[float, ...]:
    """``texture_scale`` (a number or a sequence of them) as a tuple of distinct positive
    floats (ints kept as ints, so that a block's name reads ``texture@1``, not ``@1.0``)."""
    seq = (texture_scale if isinstance(texture_scale, (list, tuple, np.ndarray))
           else (texture_scale,))
    out = []
    for s in seq:
        if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, float, np.integer,
                                                                  np.floating)):
            raise ConfigError(f"texture_scale={texture_scale!r}; expected a number > 0 or a "
                              "sequence of them")
        if not np.isfinite(s) or s <= 0:
            raise ValueRangeError(f"texture_scale={texture_scale!r}; every scale must be "
                                  "finite and > 0")
        out.append(int(s) if float(s).is_integer() else float(s))
    if not out or len(set(out)) != len(out):
        raise ValueRangeError(f"texture_scale={texture_scale!r}; expected at least one "
                              "scale, each once")
    return tuple(out)


def _riu2_table() -> np.ndarray:
    """LBP code (8 bits) -> rotation-invariant uniform label: the number of ones if the
    circular bit string has at most two 0/1 transitions, else 9."""
    codes = np.arange(256)
    bits = (codes[:, None] >> np.arange(8)) & 1
    transitions = (bits != np.roll(bits, -1, axis=1)).sum(1)
    return np.where(transitions <= 2, bits.sum(1), 9).astype(np.int32)


_RIU2 = _riu2_table()


def lbp_words(grey: np.ndarray, n_contrast: int) -> np.ndarray:
    """Texture word ``riu2 * n_contrast + contrast bin`` of every pixel of ``grey (h, w)`` float
    (edge pixels compare against their replicated border)."""
    p = np.pad(grey, 1, mode="edge")
    c = p[1:-1, 1:-1]
    nbrs = [p[0:-2, 0:-2], p[0:-2, 1:-1], p[0:-2, 2:], p[1:-1, 2:], p[2:, 2:], p[2:, 1:-1],
            p[2:, 0:-2], p[1:-1, 0:-2]]  # clockwise from the top left
    code = np.zeros(c.shape, np.int32)
    for i, n in enumerate(nbrs):
        code |= (n >= c).astype(np.int32) << i
    stack = np.stack([c, *nbrs])  # the 3 x 3 neighbourhood
    weber = stack.std(0) / (stack.mean(0) + 0.02)
    edges = np.asarray(_CONTRAST_BINS[n_contrast])
    return _RIU2[code] * n_contrast + np.searchsorted(edges, weber).astype(np.int32)


@dataclass(frozen=True, eq=False)
class Words:
    """``ids``: (n,) int32 in [0, V); ``uv``: (n, 2) float32 pixel coordinates (u = column)."""

    ids: np.ndarray
    uv: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


class WordExtractor:
    """Turn an RGB image into :class:`Words`.  See the module docstring for the word types.

    Parameters
    ----------
    vocabulary : ORB vocabulary (default: :func:`default_vocabulary`)
    n_orb : ORB keypoints per image (``cv2.ORB_create(nfeatures=...)``)
    thumb_width : thumbnail width in pixels for colour and texture words when the frame's
        scale or ``patch_m`` is unknown (height keeps the aspect)
    patch_m : sea-floor size of one thumbnail pixel in metres (None: ``thumb_width``)
    colour : ``"lab"`` (chroma + lightness) or ``"hue"`` (hue + intensity), see above
    n_chroma, chroma_max : the (a*, b*) grid: bins per axis over ``[-chroma_max, chroma_max]``
        (CIELAB units; values beyond go to the edge bins)
    n_lightness : L* bins over [0, 100]
    relative_chroma : bin ``(a*, b*) * 50 / (L* + 16)`` instead of (a*, b*): where CIELAB's
        cube root applies, scaling a colour's XYZ by s scales a*, b* and L* + 16 alike by
        s^(1/3), so the ratio does not change with the light (measured on real reef patches
        dimmed to 0.6: 82-87 % of chroma words unchanged, against 36-54 % for a*, b*)
    texture : add LBP texture words; ``n_contrast`` Weber-contrast bins each (1, 2 or 4), on a
        thumbnail ``texture_scale`` times finer than the colour words' (patches of
        ``patch_m / texture_scale``; ``texture_scale ** 2`` texture words per colour word)
    texture_scale : one scale (> 0; 2: twice as fine as the colour thumbnail) or a sequence
        of distinct scales, each its own block of texture words (e.g. ``(2, 1, 0.5)``: LBP
        patches of ``patch_m / 2``, ``patch_m`` and ``2 * patch_m``)
    min_saturation : ``colour="hue"`` only: OpenCV saturation (0-255) below which a thumbnail
        pixel gets no hue word (0: every pixel).  Colour-corrected frames have grey sand
        whose hue is noise; on development worlds (booby, 3 x 2 sampler seeds,
        DeepSeeColor-corrected) the map AMI was 0.400 with no gate, 0.475 at 32 and 0.484 at
        64.

    The defaults were chosen on the top half of the TagLab 2014 orthomosaic crop (docs/guide/
    semantics.md, "Words for real imagery"); the first version's words are
    ``WordExtractor(colour="hue", texture=False, patch_m=None)``.
    """

    def __init__(self, vocabulary: BinaryVocabulary | None = None, *, n_orb: int = 500,
                 thumb_width: int = 32, patch_m: float | None = None, colour: str = "lab",
                 n_chroma: int = 12, chroma_max: float = 48.0, n_lightness: int = 16,
                 relative_chroma: bool = True, texture: bool = True, n_contrast: int = 4,
                 texture_scale: float | tuple[float, ...] = 2,
                 use_orb: bool = True,
                 use_hue: bool = True, use_intensity: bool = True,
                 min_saturation: int = 64) -> None:
        self.vocabulary = vocabulary or default_vocabulary()
        self.n_orb = positive_int(n_orb, "n_orb")
        self.thumb_width = positive_int(thumb_width, "thumb_width")
        self.patch_m = None if patch_m is None else positive_float(patch_m, "patch_m")
        if colour not in ("lab", "hue"):
            raise ConfigError(f"colour={colour!r}; expected 'lab' or 'hue'")
        self.colour = colour
        self.n_chroma = positive_int(n_chroma, "n_chroma")
        self.chroma_max = positive_float(chroma_max, "chroma_max")
        self.n_lightness = positive_int(n_lightness, "n_lightness")
        self.relative_chroma = bool(relative_chroma)
        self.texture = bool(texture)
        if n_contrast not in _CONTRAST_BINS:
            raise ValueRangeError(f"n_contrast={n_contrast}; expected 1 (no contrast bins), 2 "
                                  "(the median) or 4 (the quartiles)")
        self.n_contrast = int(n_contrast)
        self.texture_scale = _scales(texture_scale)
        # use_hue / use_intensity switch the two colour blocks of either colour space
        self.use = (use_orb, use_hue, use_intensity)
        self.min_saturation = positive_int(min_saturation, "min_saturation", allow_zero=True)
        if self.min_saturation > 255:
            raise ValueRangeError(f"min_saturation={min_saturation}; expected 0-255")
        self._orb = cv2.ORB_create(nfeatures=self.n_orb, fastThreshold=10)
        sizes = {"orb": self.vocabulary.size}
        if colour == "hue":
            sizes.update(hue=N_HUE, intensity=N_INTENSITY)
        else:
            sizes.update(chroma=self.n_chroma ** 2, lightness=self.n_lightness)
        if self.texture:
            for name in self._texture_blocks():
                sizes[name] = N_LBP * self.n_contrast
        self.offsets, v = {}, 0
        for name, size in sizes.items():
            self.offsets[name] = v
            v += size
        self.sizes = sizes
        self.V = v

    # pickling (a mission's checkpoint): OpenCV's detector is not picklable and holds no
    # state between images, so it is made again from its settings
    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_orb"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._orb = cv2.ORB_create(nfeatures=self.n_orb, fastThreshold=10)

    def settings(self) -> dict:
        """Constructor arguments besides the vocabulary (saved with a model)."""
        return {"n_orb": self.n_orb, "thumb_width": self.thumb_width, "patch_m": self.patch_m,
                "colour": self.colour, "n_chroma": self.n_chroma,
                "chroma_max": self.chroma_max, "n_lightness": self.n_lightness,
                "relative_chroma": self.relative_chroma,
                "texture": self.texture, "n_contrast": self.n_contrast,
                "texture_scale": (self.texture_scale[0] if len(self.texture_scale) == 1
                                  else list(self.texture_scale)),
                "use_orb": self.use[0], "use_hue": self.use[1], "use_intensity": self.use[2],
                "min_saturation": self.min_saturation}

    def _texture_blocks(self) -> list[str]:
        return ["texture" if i == 0 else f"texture@{s:g}"
                for i, s in enumerate(self.texture_scale)]

    #: the settings of the words before colour="lab" and texture words (files that lack them)
    LEGACY: ClassVar[Mapping[str, object]] = MappingProxyType(
        {"colour": "hue", "texture": False, "patch_m": None})

    @property
    def ordinal_blocks(self) -> tuple[tuple[int, int, bool], ...]:
        """``(start, stop, circular)`` word ranges that are bins of one scale: hue (circular)
        and intensity, or lightness (used by topic matching to compare descriptors across
        bins; the 2-D chroma grid is not one scale and is compared bin by bin)."""
        o = self.offsets
        if self.colour == "hue":
            return ((o["hue"], o["hue"] + N_HUE, True),
                    (o["intensity"], o["intensity"] + N_INTENSITY, False))
        return ((o["lightness"], o["lightness"] + self.n_lightness, False),)

    def thumbnail_width(self, width: int, metres_per_px: float | None = None) -> int:
        """Thumbnail width for an image ``width`` pixels wide whose pixels cover
        ``metres_per_px`` of sea floor (see the module docstring)."""
        if self.patch_m is None or metres_per_px is None or not np.isfinite(metres_per_px) \
                or metres_per_px <= 0:
            return min(self.thumb_width, width)
        return int(np.clip(round(width * metres_per_px / self.patch_m), 8, min(width,
                                                                              _MAX_THUMB)))

    def __call__(self, image: np.ndarray, *, metres_per_px: float | None = None) -> Words:
        img = to_float_image(image, rgb=True, copy=False)  # only read below
        h, w = img.shape[:2]
        if h < 8 or w < 8:
            raise ShapeError(f"image is {w}x{h}; expected at least 8x8 pixels for visual words")
        ids, uvs = [], []
        o = self.offsets
        u8 = None
        if self.use[0]:
            u8 = np.round(img * 255).astype(np.uint8)
            grey = cv2.cvtColor(u8, cv2.COLOR_RGB2GRAY)
            kps, desc = self._orb.detectAndCompute(grey, None)
            if desc is not None and len(kps):
                ids.append(self.vocabulary.quantise(desc) + o["orb"])
                uvs.append(np.array([kp.pt for kp in kps], np.float32))
        colour = self.use[1] or self.use[2]
        if colour or self.texture:
            tw = self.thumbnail_width(w, metres_per_px)
            th = max(1, round(h * tw / w))
            ys, xs = np.mgrid[0:th, 0:tw]
            uv = np.stack([(xs.ravel() + 0.5) * w / tw - 0.5, (ys.ravel() + 0.5) * h / th - 0.5],
                          axis=-1).astype(np.float32)
        if colour and self.colour == "hue":
            if u8 is None:
                u8 = np.round(img * 255).astype(np.uint8)
            thumb = cv2.resize(u8, (tw, th), interpolation=cv2.INTER_AREA)
            if self.use[1]:
                hsv = cv2.cvtColor(thumb, cv2.COLOR_RGB2HSV).reshape(-1, 3)
                chroma = hsv[:, 1] >= self.min_saturation
                ids.append(hsv[chroma, 0].astype(np.int32) + o["hue"])
                uvs.append(uv[chroma])
            if self.use[2]:
                grey_t = cv2.cvtColor(thumb, cv2.COLOR_RGB2GRAY)
                ids.append(grey_t.ravel().astype(np.int32) + o["intensity"])
                uvs.append(uv)
        if colour and self.colour == "lab":
            thumb_f = cv2.resize(img, (tw, th), interpolation=cv2.INTER_AREA)
            lab = cv2.cvtColor(thumb_f, cv2.COLOR_RGB2Lab).reshape(-1, 3)
            if self.use[1]:
                n, cmax = self.n_chroma, self.chroma_max
                ab = lab[:, 1:]
                if self.relative_chroma:
                    ab = ab * (50.0 / (lab[:, :1] + 16.0))
                ab = np.clip(((ab + cmax) / (2 * cmax) * n).astype(np.int32), 0, n - 1)
                ids.append(ab[:, 0] * n + ab[:, 1] + o["chroma"])
                uvs.append(uv)
            if self.use[2]:
                L = np.clip((lab[:, 0] / 100 * self.n_lightness).astype(np.int32), 0,
                            self.n_lightness - 1)
                ids.append(L + o["lightness"])
                uvs.append(uv)
        if self.texture:
            grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
            for name, s in zip(self._texture_blocks(), self.texture_scale, strict=True):
                tw2 = min(w, max(1, round(tw * s)))
                th2 = min(h, max(1, round(th * s)))
                grey_f = cv2.resize(grey, (tw2, th2), interpolation=cv2.INTER_AREA)
                ys, xs = np.mgrid[0:th2, 0:tw2]
                ids.append(lbp_words(grey_f, self.n_contrast).ravel() + o[name])
                uvs.append(np.stack([(xs.ravel() + 0.5) * w / tw2 - 0.5,
                                     (ys.ravel() + 0.5) * h / th2 - 0.5], -1).astype(np.float32))
        if not ids:
            return Words(np.zeros(0, np.int32), np.zeros((0, 2), np.float32))
        return Words(np.concatenate(ids).astype(np.int32), np.concatenate(uvs))
