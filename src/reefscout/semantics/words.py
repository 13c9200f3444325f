"""Visual words of one image, each at a pixel (ROST style; thesis Sec. 2.2).

Three word types share one vocabulary space of size ``V`` with offsets:

* ``[0, K_orb)``: ORB keypoint descriptors quantised to a :class:`BinaryVocabulary`;
* ``[K_orb, K_orb + 180)``: hue (OpenCV's 0-179) of each pixel of a ~32-px-wide thumbnail;
* ``[K_orb + 180, K_orb + 436)``: intensity (0-255) of each thumbnail pixel.

Thumbnail words sit at the centre of the image region their thumbnail pixel covers.  Hue is
undefined for grey pixels: thumbnail pixels with a saturation below ``min_saturation`` give no
hue word (their intensity word remains).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .._validate import positive_int
from ..errors import ShapeError, ValueRangeError
from ..io.images import to_float_image
from .vocabulary import BinaryVocabulary, default_vocabulary

__all__ = ["WordExtractor", "Words"]

N_HUE = 180
N_INTENSITY = 256


@dataclass(frozen=True, eq=False)
class Words:
    """``ids``: (n,) int32 in [0, V); ``uv``: (n, 2) float32 pixel coordinates (u = column)."""

    ids: np.ndarray
    uv: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


class WordExtractor:
    """Turn an RGB image into :class:`Words`.

    Parameters
    ----------
    vocabulary : ORB vocabulary (default: :func:`default_vocabulary`)
    n_orb : ORB keypoints per image (``cv2.ORB_create(nfeatures=...)``)
    thumb_width : thumbnail width for hue and intensity words (height keeps the aspect)
    min_saturation : OpenCV saturation (0-255) below which a thumbnail pixel gets no hue word
        (0: every pixel).  Colour-corrected frames have grey sand whose hue is noise (5.8 bits
        of hue entropy against 2.5 raw on booby); on development worlds (booby, 3 x 2 sampler
        seeds, DeepSeeColor-corrected) the map AMI was 0.400 with no gate, 0.475 at 32 and
        0.484 at 64, and raw frames (saturation mostly > 87) were unchanged.
    """

    def __init__(self, vocabulary: BinaryVocabulary | None = None, *, n_orb: int = 500,
                 thumb_width: int = 32, use_orb: bool = True, use_hue: bool = True,
                 use_intensity: bool = True, min_saturation: int = 64) -> None:
        self.vocabulary = vocabulary or default_vocabulary()
        self.n_orb = positive_int(n_orb, "n_orb")
        self.thumb_width = positive_int(thumb_width, "thumb_width")
        self.use = (use_orb, use_hue, use_intensity)
        self.min_saturation = positive_int(min_saturation, "min_saturation", allow_zero=True)
        if self.min_saturation > 255:
            raise ValueRangeError(f"min_saturation={min_saturation}; expected 0-255")
        self._orb = cv2.ORB_create(nfeatures=self.n_orb, fastThreshold=10)
        k = self.vocabulary.size
        self.offsets = {"orb": 0, "hue": k, "intensity": k + N_HUE}
        self.V = k + N_HUE + N_INTENSITY

    def settings(self) -> dict:
        """Constructor arguments besides the vocabulary (saved with a model)."""
        return {"n_orb": self.n_orb, "thumb_width": self.thumb_width, "use_orb": self.use[0],
                "use_hue": self.use[1], "use_intensity": self.use[2],
                "min_saturation": self.min_saturation}

    @property
    def ordinal_blocks(self) -> tuple[tuple[int, int, bool], ...]:
        """``(start, stop, circular)`` word ranges that are bins of a scale: hue (circular)
        and intensity (used by topic matching to compare descriptors across bins)."""
        h, i = self.offsets["hue"], self.offsets["intensity"]
        return ((h, h + N_HUE, True), (i, i + N_INTENSITY, False))

    def __call__(self, image: np.ndarray) -> Words:
        img = to_float_image(image, rgb=True)
        h, w = img.shape[:2]
        if h < 8 or w < 8:
            raise ShapeError(f"image is {w}x{h}; expected at least 8x8 pixels for visual words")
        u8 = np.round(img * 255).astype(np.uint8)
        ids, uvs = [], []
        if self.use[0]:
            grey = cv2.cvtColor(u8, cv2.COLOR_RGB2GRAY)
            kps, desc = self._orb.detectAndCompute(grey, None)
            if desc is not None and len(kps):
                ids.append(self.vocabulary.quantise(desc) + self.offsets["orb"])
                uvs.append(np.array([kp.pt for kp in kps], np.float32))
        if self.use[1] or self.use[2]:
            tw = min(self.thumb_width, w)
            th = max(1, round(h * tw / w))
            thumb = cv2.resize(u8, (tw, th), interpolation=cv2.INTER_AREA)
            ys, xs = np.mgrid[0:th, 0:tw]
            uv = np.stack([(xs.ravel() + 0.5) * w / tw - 0.5, (ys.ravel() + 0.5) * h / th - 0.5],
                          axis=-1).astype(np.float32)
            if self.use[1]:
                hsv = cv2.cvtColor(thumb, cv2.COLOR_RGB2HSV).reshape(-1, 3)
                chroma = hsv[:, 1] >= self.min_saturation
                ids.append(hsv[chroma, 0].astype(np.int32) + self.offsets["hue"])
                uvs.append(uv[chroma])
            if self.use[2]:
                grey_t = cv2.cvtColor(thumb, cv2.COLOR_RGB2GRAY)
                ids.append(grey_t.ravel().astype(np.int32) + self.offsets["intensity"])
                uvs.append(uv)
        if not ids:
            return Words(np.zeros(0, np.int32), np.zeros((0, 2), np.float32))
        return Words(np.concatenate(ids).astype(np.int32), np.concatenate(uvs))
