"""The robot's full perception pipeline as a semantic source for missions: every cell it enters
is imaged by a downward camera (rendered), colour-corrected by DeepSeeColor updated online
(warm-started, ch. 4), and fed to the online topic model (ch. 2.2), whose map ``Z(x)`` over its
topics the mission reads back (DESIGN.md, "one mission step, as data").

Each frame is also kept as the 50 kB JPEG the acoustic link would carry (the query image, as
received) beside its corrected version, for reports and the supervisor's page.

:class:`FramePipeline` is the part after the camera (DeepSeeColor -> TopicModel): it takes posed
RGB-D frames from anywhere, a real vehicle's camera included (:mod:`reefscout.explore.onboard`);
:class:`PerceptionPipeline` adds the simulated camera, rendering a frame of each cell entered.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from .._threads import torch_threads
from .._validate import generator
from ..camera import CameraIntrinsics, Pose
from ..errors import ConfigError, InputError
from ..frame import Frame
from ..io.jpeg import decode_jpeg, encode_jpeg

if TYPE_CHECKING:
    from ..color import DSCConfig

__all__ = ["FramePipeline", "PerceptionPipeline"]


def _one_torch_thread():
    """Run torch single-threaded: its parallel reductions round differently with the thread
    count, and a mission is chaotic in its inputs, so the same seed would otherwise fly a
    different mission on a machine (or a process pool) with another number of threads."""
    return torch_threads(1)


class FramePipeline:
    """DeepSeeColor -> TopicModel for posed RGB-D frames from any camera: a semantic source for
    missions (``k``, ``visit``, ``current``) whose frames arrive through :meth:`add`.

    Parameters
    ----------
    grid : the cells of the area mapped (:class:`~reefscout.grid.GridSpec`)
    calibration_frames, calibration_iters : DeepSeeColor is fitted on the first frames
        (pooled), then refitted on a uniform sample of all frames seen each time their number
        has grown ``calibration_growth`` times (:class:`~reefscout.color.stream.StreamCalibration`;
        per-frame streaming updates made maps worse: docs/design-notes.md)
    calibration_growth : see above; ``None`` freezes the first fit (before issue #26 item 5)
    map_colour : which colour model corrects the frames the topic model maps: ``"first"``
        (the default: the first fit, kept, so that a surface gives the same colour words all
        mission long; refits changing the correction under the map cost 0.08 of the map's AMI
        on the demo's seeds, docs/design-notes.md) or ``"current"`` (the model of the
        moment).  What a person sees never uses the first fit for its own sake: the
        thumbnails in :attr:`images` have the model of the frame's moment, and
        :meth:`thumbnail` the model of now
    refine_sweeps : topic-model Gibbs refinement per frame as a fixed number of batches (the
        default, 8 as in ``reefscout map reproduce``: a simulation must give the same mission
        for the same seed), or ``None`` to refine for ``refine_s`` seconds of wall clock
        instead (what a robot does in real time; results then depend on the machine's load)
    refine_s : wall-clock refinement budget per frame (s) when ``refine_sweeps`` is ``None``
    k_max : topic cap (the thesis' Sunshine maps use K = 8)
    color_correct : map DeepSeeColor-corrected frames (the thesis' pipeline); ``False`` feeds
        the raw frames to the topic model (an ablation: ``reefscout mission reproduce
        pipeline --sources pipeline-raw``)
    color : the colour model's :class:`~reefscout.color.DSCConfig`, or a dict of its fields
        to change from the defaults (JSON-friendly, for experiment parameters); None: the
        defaults
    hard : give the mission each mapped cell's most frequent topic as a one-hot vector (the
        default) instead of its topic proportions (the beta-concentration update, Eqs.
        6.4.21-6.4.22, is exact for one-hot features; the measurement behind the default is
        in docs/design-notes.md)
    rng : generator for the topic sampler (and, in :class:`PerceptionPipeline`, the sensor
        noise: it is split in two, noise then topics)
    keep_images : keep each frame's JPEG (50 kB, the query image as the link carries it),
        corrected thumbnail and half-size range map (~60 kB a cell in all), by the cell it
        was taken of
    """

    static = False  # the map is learned: it changes as frames arrive

    def __init__(self, grid, *, calibration_frames: int = 10, calibration_iters: int = 300,
                 calibration_growth: float | None = 2.0, map_colour: str = "first",
                 refine_sweeps: int | None = 8,
                 refine_s: float = 0.02, k_max: int = 8,
                 color_correct: bool = True, hard: bool = True,
                 rng: np.random.Generator | None = None, keep_images: bool = True,
                 color: DSCConfig | dict[str, Any] | None = None) -> None:
        from ..color import DeepSeeColor, DSCConfig
        from ..color.stream import StreamCalibration
        from ..semantics import TopicModel, TopicModelConfig

        self.grid = grid
        self.rng = np.random.default_rng(0) if rng is None else generator(rng)
        self._g_noise, g_topics = self.rng.spawn(2)
        if isinstance(color, dict):
            try:
                color = DSCConfig(**color)
            except TypeError:
                raise ConfigError(f"color={color!r}: not all are DSCConfig fields (expected "
                                  f"some of {sorted(DSCConfig.__dataclass_fields__)})") from None
        elif color is not None and not isinstance(color, DSCConfig):
            raise ConfigError(f"color={color!r}; expected a DSCConfig, a dict of its fields or "
                              "None")
        if map_colour not in ("first", "current"):
            raise ConfigError(f"map_colour={map_colour!r}; expected 'first' or 'current'")
        self.map_colour = map_colour
        #: the colour model of the moment (unfitted until the first calibration)
        self.dsc = DeepSeeColor(color)
        self._map_dsc = self.dsc  # the one the topic model's frames are corrected by
        self.topics = TopicModel(grid, TopicModelConfig(k_max=k_max), rng=g_topics)
        self.k = k_max
        self.calibration = StreamCalibration(
            self.dsc.config, first_frames=max(int(calibration_frames), 1),
            iters=calibration_iters, growth=calibration_growth,
            keep_frames=max(32, int(calibration_frames)))  # its own rng, seeded 0 as before
        self._queue: list = []  # (cell, frame) waiting for the colour calibration
        self.color_correct = bool(color_correct)
        self.hard = bool(hard)
        self.refine_s = float(refine_s)
        self.refine_sweeps = None if refine_sweeps is None else int(refine_sweeps)
        self.keep_images = keep_images
        self.images: dict = {}  # cell -> (jpeg bytes, corrected uint8 thumbnail)
        self._thumb_range: dict = {}  # cell -> half-size (float16 range m, valid) for thumbnail()
        self._map = np.zeros((*grid.shape, k_max))
        self._dirty = False
        self.seconds = {"render": 0.0, "color": 0.0, "topics": 0.0}
        self.n_frames = 0

    def visit(self, cell, t: float) -> None:
        """Nothing to do: the frames arrive through :meth:`add`."""

    def add(self, frame: Frame, cell=None) -> None:
        """Take one posed RGB-D frame (:class:`~reefscout.frame.Frame`) of ``cell`` (default:
        the cell under the camera): once calibrated, correct it with the colour model of the
        moment,
        add it to the topic model and refine.  Frames before the calibration wait for it.  A
        frame taken from outside the grid still maps what it sees inside; its image is not
        kept (no cell to query it by)."""
        if cell is None:
            cell = self.grid.world_to_cell(np.asarray(frame.pose.translation[:2]))
        self.n_frames += 1
        self._queue.append((tuple(int(v) for v in cell), frame))
        if self.color_correct:
            t1 = time.perf_counter()
            with _one_torch_thread():
                if self.calibration.add(frame.image, frame.range_m, frame.valid):
                    self.dsc = self.calibration.model
                    self._map_dsc = (self.dsc if self.map_colour == "current"
                                     else self.calibration.first_model)
            self.seconds["color"] += time.perf_counter() - t1
        if not self.calibrated:
            return
        for c, f in self._queue:
            t1 = time.perf_counter()
            if self.color_correct:
                with _one_torch_thread():
                    J = self._map_dsc.correct(f.image, f.range_m, valid=f.valid).J
                J = np.clip(J, 0, 1).astype(np.float32)
            else:
                J = f.image
            t2 = time.perf_counter()
            self.topics.observe(Frame(J, f.range_m, f.valid, f.pose, f.intrinsics,
                                      f.timestamp_s))
            self.seconds["color"] += t2 - t1
            self.seconds["topics"] += time.perf_counter() - t2
            if self.keep_images and self.grid.contains(np.array(c)):
                if self.color_correct and self.dsc is not self._map_dsc:  # the model of now
                    with _one_torch_thread():
                        half = self.dsc.correct(f.image[::2, ::2], f.range_m[::2, ::2],
                                                valid=f.valid[::2, ::2]).J
                else:
                    half = J[::2, ::2]
                thumb = (np.clip(half, 0, 1) * 255).astype(np.uint8)
                self.images[c] = (encode_jpeg(f.image, 50_000).data, thumb)
                self._thumb_range[c] = (f.range_m[::2, ::2].astype(np.float16),
                                        f.valid[::2, ::2].copy())
        self._queue = []
        t3 = time.perf_counter()
        self.topics.refine(self.refine_s, max_sweeps=self.refine_sweeps)  # sweeps win if set
        self.seconds["topics"] += time.perf_counter() - t3
        self._dirty = True

    @property
    def calibrated(self) -> bool:
        """Whether frames are mapped as they come (raw frames need no colour model; corrected
        ones wait for the first fit)."""
        return not self.color_correct or self.calibration.model is not None

    def thumbnail(self, cell) -> np.ndarray:
        """``(h, w, 3)`` uint8 (half the frame's size): the kept image of ``cell`` (its JPEG,
        as the link carries it) corrected by the colour model of *now*.  The thumbnail in
        :attr:`images` was corrected when the frame was taken, by the model of that moment,
        which for an early frame is a fit on the first few frames; the model refitted since
        has seen more of the site (docs/guide/color.md)."""
        c = tuple(int(v) for v in cell)
        if c not in self.images:
            raise InputError(f"no image kept of cell {c} (keep_images={self.keep_images})")
        jpeg, thumb = self.images[c]
        if not self.color_correct or c not in self._thumb_range:
            return thumb
        r, v = self._thumb_range[c]
        raw = decode_jpeg(jpeg)
        h, w = r.shape
        raw = raw[::2, ::2] if raw.shape[:2] == (2 * h, 2 * w) else _resize_area(raw, (w, h))
        with _one_torch_thread():
            J = self.dsc.correct(raw, r.astype(np.float32), valid=v).J
        return (np.clip(J, 0, 1) * 255).astype(np.uint8)

    def topic_descriptors(self) -> tuple[np.ndarray, np.ndarray]:
        """``(k_max, V)`` word distributions of the topics by raw index (zero rows for
        inactive topics), as :meth:`current` numbers them, and ``(k_max,)`` their word counts:
        what a robot shares for its topics to be matched with others'
        (:class:`reefscout.fleet.FusedSemantics`)."""
        act = self.topics.active_topics()
        phi = np.zeros((self.k, self.topics.V))
        phi[act] = self.topics.descriptors()
        words = np.zeros(self.k)
        words[act] = self.topics.nk[act]
        return phi, words

    @property
    def ordinal_blocks(self) -> tuple:
        """The vocabulary's ordinal word blocks (:class:`reefscout.fusion.RobotMap`)."""
        return self.topics.extractor.ordinal_blocks

    def current(self) -> np.ndarray:
        """``(R, C, k_max)`` topic distributions (one-hot if ``hard``; zero where unobserved),
        by raw topic index so that columns keep their meaning as topics come and go."""
        if self._dirty:
            sm = self.topics.semantic_map()
            act = self.topics.active_topics()
            self._map[:] = 0.0
            P = sm.topic_probs
            if self.hard:
                P = np.where(sm.observed[..., None],
                             np.eye(len(act), dtype=P.dtype)[P.argmax(-1)], 0)
            self._map[..., act] = P
            self._dirty = False
        return self._map


class PerceptionPipeline(FramePipeline):
    """Renderer -> DeepSeeColor -> TopicModel, one frame per cell entered: the simulated
    camera in front of a :class:`FramePipeline` (whose parameters it takes too).

    Parameters
    ----------
    world : the world being explored
    water : water type of the rendered frames
    width, height : image size in pixels (60 degree horizontal field of view)
    altitude_m : camera height above the sea floor
    textures : the rendered classes' textures: None (procedural), ``"real"`` (quilted from the
        TagLab mosaic's labelled classes in ``../shared/data``:
        :func:`~reefscout.world.texture_bank.taglab_texture_tiles`) or the tiles themselves
        (:class:`~reefscout.world.render.Renderer`'s ``textures``)
    **kw : :class:`FramePipeline` parameters (``rng`` also draws the sensor noise)
    """

    def __init__(self, world, *, water: str = "coastal", width: int = 320, height: int = 240,
                 altitude_m: float = 2.5, textures=None, **kw) -> None:
        from ..world.render import Renderer

        super().__init__(world.grid, **kw)
        self.world = world
        if isinstance(textures, str):
            textures = _named_textures(textures, world)
        self.renderer = Renderer(world, water, CameraIntrinsics.from_fov(width, height, 60.0),
                                 textures=textures)
        self.altitude_m = float(altitude_m)

    def visit(self, cell, t: float) -> None:
        """Image the cell: render, then :meth:`FramePipeline.add`."""
        xy = self.world.grid.cell_to_world(np.array([cell]))[0]
        z = float(self.world.seafloor_z(xy[None])[0]) + self.altitude_m
        t0 = time.perf_counter()
        frame = self.renderer.render(Pose.look_down(float(xy[0]), float(xy[1]), z),
                                     self._g_noise, timestamp_s=t)
        self.seconds["render"] += time.perf_counter() - t0
        self.add(frame, cell)


def _resize_area(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``image`` resampled by area to ``size = (width, height)`` (a JPEG the link shrank)."""
    import cv2

    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def _named_textures(name: str, world) -> np.ndarray:
    """The texture tiles a name stands for (``"real"``: the TagLab bank)."""
    from ..world.texture_bank import taglab_data_dir, taglab_texture_tiles

    if name != "real":
        raise ConfigError(f"textures={name!r}; expected 'real', tiles, or None (procedural)")
    return taglab_texture_tiles(taglab_data_dir(), world)
