"""DeepSeeColor kept calibrated along a stream of frames (issue #26, item 5).

A model fitted once on a dive's first frames and then frozen has seen only what those frames
hold: over sand, no dark pixel, so the backscatter loss (Eq. 4.2.4) takes the envelope
``B(z) + J_min A(z)`` for the backscatter, and every later frame over dark reef is crushed to
black while sand is blown out.  Per-frame streaming updates (Sec. 4.3.2) follow the frame's
content instead (sand against reef) and made maps worse (docs/design-notes.md).

:class:`StreamCalibration` does neither: it keeps a uniform sample of *all* the frames seen so
far (a reservoir of pixel subsamples, Vitter's algorithm R) and refits the model on it at
geometrically spaced frame counts (``first_frames``, then ``growth`` times as many, ...).
The model converges towards the fit on the whole stream pooled; it changes O(log n) times
over ``n`` frames, less and less often; each refit starts afresh (or from ``start``), so
the model is a function of the reservoir alone, not of the path to it.
"""

from __future__ import annotations

import copy
import json
import math
import numbers
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import fraction, positive_int
from ..errors import ConfigError, CorruptFileError
from ..io.files import write_json
from .deepseecolor import DeepSeeColor, DSCConfig, _prepare

__all__ = ["StreamCalibration"]


class StreamCalibration:
    """A DeepSeeColor fitted, and refitted, on a reservoir of the frames seen.

    Parameters
    ----------
    config : the model's :class:`DSCConfig` (None: the defaults); ignored with ``start``
    first_frames : frames pooled for the first fit; frames before it have no model
    iters : parameter updates per (re)fit
    growth : the next refit comes when ``growth`` times as many frames have been seen
        (> 1; ``None``: fit once on the first frames and freeze, as before issue #26 item 5)
    keep_frames : frames kept in the reservoir (a uniform sample of all frames seen).  With
        ``keep_frames >= first_frames`` the first fit sees every first frame whole; with
        fewer (e.g. ``first_frames`` = a whole recorded sequence, ``growth=None``: one fit on
        a sample of all of it) it sees the reservoir's subsamples
    pixels_per_frame : valid pixels kept per frame (a uniform random subsample)
    start : a :class:`DeepSeeColor` every fit starts from (copied, left unchanged; its grey
        reference is kept), e.g. saved parameters; None: the defaults of ``config``
    highlights : after each fit, lower the model's exposure
        (:meth:`DeepSeeColor.protect_highlights`) so that in every kept frame at most ``1 -
        highlights`` of the pixels correct above 1 (default 0.995; None: the exposure the
        losses set), and keep that budget on every frame corrected
        (:attr:`DeepSeeColor.bright_quantile`: a frame brighter than the kept ones is
        corrected darker).  ``first_model`` is left without it: the map built on one colour all
        along (``map_colour="first"``) keeps the first fit's words, and missions are what
        they were before it (docs/guide/color.md)
    shadows : the model's :attr:`~reefscout.color.DeepSeeColor.dark_quantile` after each fit
        (default 0.995: a frame whose dark pixels show the backscatter over-estimated gets
        it scaled down until at most 0.5 % of its pixels correct to 0; None: the fitted
        backscatter on every frame).  Set before the highlight exposure, which is then taken
        on the frames so corrected; ``first_model`` is left without it, as without the
        exposure
    rng : generator for the reservoir, the subsamples and the fits' pixel samples
    threads : torch threads of the fits (:class:`DeepSeeColor`)
    """

    def __init__(self, config: DSCConfig | None = None, *, first_frames: int = 10,
                 iters: int = 300, growth: float | None = 2.0, keep_frames: int = 32,
                 pixels_per_frame: int = 4096, start: DeepSeeColor | None = None,
                 highlights: float | None = 0.995, shadows: float | None = 0.995,
                 rng: np.random.Generator | None = None, threads: int | None = 1) -> None:
        self.first_frames = positive_int(first_frames, "first_frames")
        self.iters = positive_int(iters, "iters")
        if growth is not None and not (isinstance(growth, numbers.Real) and growth > 1
                                       and math.isfinite(growth)):
            raise ConfigError(f"growth={growth!r}; expected a finite number > 1, or None to "
                              "freeze the model after the first fit")
        self.growth = None if growth is None else float(growth)
        self.keep_frames = positive_int(keep_frames, "keep_frames")
        self.pixels_per_frame = positive_int(pixels_per_frame, "pixels_per_frame")
        self.highlights = fraction(highlights, "highlights",
                                   none="to keep the exposure the losses set")
        self.shadows = fraction(shadows, "shadows",
                                none="to subtract the fitted backscatter from every frame")
        # the reservoir can hold every first frame: the first fit sees them whole
        self._whole_first = self.first_frames <= self.keep_frames
        self.config = start.config if start is not None else (config or DSCConfig())
        self.start = start
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.threads = threads
        self.model: DeepSeeColor | None = None  #: the current model (None before the first fit)
        #: the first fit, kept (a map built on one correction all along uses it), without
        #: the highlight exposure
        self.first_model: DeepSeeColor | None = None
        self.n_frames = 0  #: frames seen
        self.n_fits = 0  #: fits made
        self.next_fit_at = self.first_frames  #: the frame count of the next (re)fit
        self._kept: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # image, range, valid

    def add(self, image: Any, range_m: Any, valid: Any | None = None) -> bool:
        """Take one frame (``(H, W, 3)`` linear RGB in [0, 1], ``(H, W)`` range in m, optional
        ``(H, W)`` bool mask); (re)fit when it is due.  Returns whether the model changed."""
        img, r, v = _prepare(image, range_m, valid)
        slot = self._slot()
        if slot < self.keep_frames:
            self._store(slot, img, r, v)
        return self._counted()

    def offer(self, load: Callable[[], tuple[Any, Any, Any] | None]) -> bool:
        """:meth:`add` for a frame that is read only if the reservoir keeps it: ``load()``
        returns its ``(image, range_m, valid)`` (as :meth:`add` takes them) or None when it
        cannot be read, and is called only when the reservoir draws a place for it.  A
        recorded survey's first pass then decodes about ``k (1 + ln(n / k))`` of its ``n``
        frames (``k = keep_frames``) instead of all of them, with the reservoir, the fits and
        the generator's draws those of :meth:`add` on the same frames; the one difference: a
        frame that cannot be read and is passed over is counted, where :meth:`add` never sees
        it.  Returns whether the model changed."""
        state = self.rng.bit_generator.state
        slot = self._slot()
        if slot < self.keep_frames:
            got = load()
            if got is None:  # as if never offered: the draw is taken back
                self.rng.bit_generator.state = state
                return False
            self._store(slot, *_prepare(*got))
        return self._counted()

    def _counted(self) -> bool:
        """Count the frame just taken; (re)fit when it is due.  Whether the model changed."""
        self.n_frames += 1
        if self.n_frames < self.next_fit_at or (self.growth is None and self.n_fits):
            return False
        self._fit()
        if self.growth is not None:
            self.next_fit_at = max(self.n_frames + 1, math.ceil(self.n_frames * self.growth))
        return True

    @property
    def _shown_is_first(self) -> bool:
        """Whether the first fit is shown as it is (no exposure, no per-frame guards), so
        that ``model`` and ``first_model`` are one object until the first refit."""
        return self.highlights is None and self.shadows is None

    @property
    def kept_frames(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The reservoir: per kept frame, its colours ``(h, w, 3)``, ranges (m) ``(h, w)`` and
        validity ``(h, w)``: the whole frame before the first fit, then ``(1, P)``
        subsamples of its valid pixels (a copy of the list, the arrays shared)."""
        return list(self._kept)

    def finish(self) -> bool:
        """Fit now if no model has been fitted yet (a stream shorter than ``first_frames``).
        Returns whether it fitted."""
        if self.model is not None or not self._kept:
            return False
        self._fit()
        return True

    def _slot(self) -> int:
        """Algorithm R: the place of the n-th frame (0-based) in the reservoir, ``keep_frames``
        or more for none: it replaces a random kept one with probability ``keep_frames / (n +
        1)``, so the reservoir is a uniform sample of the stream."""
        n = self.n_frames
        return n if n < self.keep_frames else int(self.rng.integers(0, n + 1))

    def _store(self, slot: int, img: np.ndarray, r: np.ndarray, v: np.ndarray) -> None:
        """Keep a frame at ``slot``: until the first fit whole (that fit is the one a model
        fitted once on the first frames makes), from then on as a subsample of its valid
        pixels."""
        # (copies: the caller may reuse its buffers)
        whole = self.model is None and self._whole_first
        sample = (img.copy(), r.copy(), v.copy()) if whole else self._subsample(img, r, v)
        if slot < len(self._kept):
            self._kept[slot] = sample
        else:
            self._kept.append(sample)

    def _subsample(self, img: np.ndarray, r: np.ndarray, v: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``pixels_per_frame`` valid pixels drawn without replacement, as a ``(1, P)``
        frame."""
        idx = np.flatnonzero(v.reshape(-1))
        if idx.size > self.pixels_per_frame:
            idx = np.sort(self.rng.choice(idx, self.pixels_per_frame, replace=False))
        return (img.reshape(-1, 3)[idx][None].copy(), r.reshape(-1)[idx][None].copy(),
                np.ones((1, idx.size), bool))

    def _fit(self) -> None:
        if self.start is not None:
            dsc = copy.deepcopy(self.start)
            dsc.rng = self.rng
        else:
            dsc = DeepSeeColor(self.config, rng=self.rng, threads=self.threads)
        dsc.fit([c for c, _, _ in self._kept], [z for _, z, _ in self._kept], iters=self.iters,
                valid=[m for _, _, m in self._kept])
        if self.model is None:  # whole first frames (if kept so) are no longer needed
            if self._whole_first:
                self._kept = [self._subsample(*k) for k in self._kept]
            self.first_model = dsc
            if not self._shown_is_first:  # (the same generator: it draws the next fits)
                dsc = copy.deepcopy(dsc, memo={id(self.rng): self.rng})
        dsc.dark_quantile, dsc.bright_quantile = self.shadows, self.highlights
        if self.highlights is not None:
            images, ranges, valid = zip(*self._kept, strict=True)
            dsc.protect_highlights(images, ranges, valid=valid, quantile=self.highlights)
        self.model = dsc
        self.n_fits += 1

    # -- persistence (checkpoints of a long survey) --------------------------------------------
    def save(self, folder: str | Path) -> Path:
        """Write the state to ``folder`` (created): ``calibration.json`` (settings, counters,
        the generator's state), ``reservoir.npz`` and, once fitted, ``model.json``.  ``start``
        is not saved: :meth:`load` takes it again."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        np.savez(folder / "reservoir.npz",
                 **{f"{k}{i}": a for i, (c, z, m) in enumerate(self._kept)
                    for k, a in (("c", c), ("z", z), ("v", m))})
        if self.model is not None:
            self.model.to_json(folder / "model.json")
            self.first_model.to_json(folder / "first_model.json")
        write_json(folder / "calibration.json", {
            "kind": "stream_calibration", "config": asdict(self.config),
            "first_frames": self.first_frames, "iters": self.iters, "growth": self.growth,
            "keep_frames": self.keep_frames, "pixels_per_frame": self.pixels_per_frame,
            "highlights": self.highlights, "shadows": self.shadows, "threads": self.threads,
            "n_frames": self.n_frames, "n_fits": self.n_fits,
            "next_fit_at": self.next_fit_at, "kept": len(self._kept),
            "fitted": self.model is not None, "rng": self.rng.bit_generator.state})
        return folder

    @classmethod
    def load(cls, folder: str | Path, *, start: DeepSeeColor | None = None
             ) -> StreamCalibration:
        """The calibration :meth:`save` wrote, to go on with the same stream (its later fits
        as an uninterrupted run makes them, given the same ``start``)."""
        folder = Path(folder)
        try:
            st = json.loads((folder / "calibration.json").read_text())
            if st.get("kind") != "stream_calibration":
                raise CorruptFileError(f"{folder}: not a stream calibration")
            rng = np.random.default_rng()
            rng.bit_generator.state = st["rng"]
            obj = cls(DSCConfig(**st["config"]), first_frames=st["first_frames"],
                      iters=st["iters"], growth=st["growth"], keep_frames=st["keep_frames"],
                      pixels_per_frame=st["pixels_per_frame"], start=start,
                      highlights=st.get("highlights"), shadows=st.get("shadows"), rng=rng,
                      threads=st["threads"])
            with np.load(folder / "reservoir.npz") as z:
                obj._kept = [(z[f"c{i}"], z[f"z{i}"], z[f"v{i}"])
                             for i in range(int(st["kept"]))]
            obj.n_frames, obj.n_fits = int(st["n_frames"]), int(st["n_fits"])
            obj.next_fit_at = int(st["next_fit_at"])
        except (OSError, KeyError, TypeError, ValueError) as exc:
            raise CorruptFileError(f"{folder}: unreadable stream calibration ({exc})") from None
        if st["fitted"]:
            obj.model = DeepSeeColor.from_json(folder / "model.json", rng=rng,
                                               threads=obj.threads)
            obj.first_model = (obj.model if obj.n_fits == 1 and obj._shown_is_first
                               else DeepSeeColor.from_json(folder / "first_model.json",
                                                           threads=obj.threads))
        return obj
