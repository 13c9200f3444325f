"""Visual vocabularies: binary ORB descriptors quantised by Hamming k-medians ("k-majority").

A vocabulary is ``K`` 256-bit centres stored as ``(K, 32)`` uint8.  :func:`build_vocabulary`
alternates assigning descriptors to their nearest centre (Hamming distance, OpenCV's brute-force
matcher) and replacing each centre by the bitwise majority of its members, the Hamming-space
analogue of the median.  :func:`default_vocabulary` is built reproducibly from frames rendered
from synthetic worlds (``scripts/build_vocabulary.py`` regenerates the shipped file).
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import cv2
import numpy as np

from .._validate import positive_int
from ..errors import ConfigError, CorruptFileError, ShapeError

__all__ = ["BinaryVocabulary", "build_vocabulary", "default_vocabulary", "hamming",
           "image_descriptors", "load_vocabulary"]


def hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise Hamming distances between packed descriptors ``(n, 32)`` and ``(m, 32)``."""
    bits = np.unpackbits(a[:, None, :] ^ b[None, :, :], axis=-1)
    return bits.sum(-1)


@dataclass(frozen=True, eq=False)
class BinaryVocabulary:
    """``centres``: (K, 32) uint8 packed 256-bit words."""

    centres: np.ndarray

    def __post_init__(self) -> None:
        c = np.asarray(self.centres)
        if c.ndim != 2 or c.shape[1] != 32 or c.dtype != np.uint8 or len(c) == 0:
            raise ShapeError(f"vocabulary centres are {c.shape} {c.dtype}; expected (K, 32) "
                             "uint8 packed ORB descriptors")
        object.__setattr__(self, "centres", np.ascontiguousarray(c))

    @property
    def size(self) -> int:
        return len(self.centres)

    def quantise(self, descriptors: np.ndarray) -> np.ndarray:
        """Nearest word (Hamming) of each descriptor ``(n, 32)``: ``(n,)`` int32."""
        if len(descriptors) == 0:
            return np.zeros(0, np.int32)
        m = cv2.BFMatcher(cv2.NORM_HAMMING).match(np.ascontiguousarray(descriptors),
                                                   self.centres)
        out = np.empty(len(m), np.int32)
        for mm in m:
            out[mm.queryIdx] = mm.trainIdx
        return out

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(p, centres=self.centres)
        return p

    @classmethod
    def load(cls, path: str | Path) -> BinaryVocabulary:
        from ..io.files import check_file

        p = check_file(path, "vocabulary")
        try:
            with np.load(p, allow_pickle=False) as z:
                return cls(z["centres"])
        except (KeyError, ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
            raise CorruptFileError(f"{p} is not a vocabulary file ({type(exc).__name__}: "
                                   f"{exc})") from None


def build_vocabulary(descriptors: np.ndarray, k: int, rng: np.random.Generator, *,
                     iters: int = 15) -> BinaryVocabulary:
    """Hamming k-medians (k-majority) of ``descriptors`` (n, 32) uint8 into ``k`` words."""
    k = positive_int(k, "k")
    d = np.ascontiguousarray(descriptors, dtype=np.uint8)
    if d.ndim != 2 or d.shape[1] != 32:
        raise ShapeError(f"descriptors are {d.shape}; expected (n, 32) uint8 ORB descriptors")
    if len(d) < k:
        raise ConfigError(f"{len(d)} descriptors for {k} words; expected at least one each")
    centres = d[rng.choice(len(d), k, replace=False)].copy()
    bits = np.unpackbits(d, axis=1)  # (n, 256)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    for _ in range(iters):
        assign = np.array([m.trainIdx for m in matcher.match(d, centres)])
        counts = np.bincount(assign, minlength=k)
        sums = np.zeros((k, 256), np.int64)
        np.add.at(sums, assign, bits)
        new = np.packbits((2 * sums > counts[:, None]).astype(np.uint8), axis=1)
        empty = counts == 0  # re-seed empty words with random descriptors
        if empty.any():
            new[empty] = d[rng.choice(len(d), int(empty.sum()), replace=False)]
        if np.array_equal(new, centres):
            break
        centres = new
    return BinaryVocabulary(centres)


_DEFAULT = "orb_vocabulary_256.npz"


def default_vocabulary() -> BinaryVocabulary:
    """The shipped 256-word ORB vocabulary (built by ``scripts/build_vocabulary.py`` from
    rendered synthetic frames, seed 0)."""
    with resources.as_file(resources.files("reefscout.semantics") / "data" / _DEFAULT) as p:
        return BinaryVocabulary.load(p)


def image_descriptors(image: np.ndarray, *, width: int = 640, n_orb: int = 500) -> np.ndarray:
    """ORB descriptors ``(n, 32)`` uint8 of one image (float [0, 1] or uint8, RGB), resized
    to ``width`` pixels wide first (the scale the word extractor sees), with the detector
    settings :class:`~reefscout.semantics.words.WordExtractor` uses."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(np.round(np.asarray(img, np.float64) * 255), 0, 255).astype(np.uint8)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    if img.shape[1] > width:
        h = max(1, round(img.shape[0] * width / img.shape[1]))
        img = cv2.resize(img, (width, h), interpolation=cv2.INTER_AREA)
    _, desc = cv2.ORB_create(nfeatures=n_orb, fastThreshold=10).detectAndCompute(img, None)
    return np.zeros((0, 32), np.uint8) if desc is None else desc


def load_vocabulary(path: str | Path | None) -> BinaryVocabulary:
    """The vocabulary in ``path`` (``reefscout vocab build``), or the default for None."""
    return default_vocabulary() if path is None else BinaryVocabulary.load(path)
