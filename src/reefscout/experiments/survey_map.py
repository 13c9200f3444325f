"""``reefscout survey map``: a real survey (bag, or images + navigation) through DeepSeeColor
and the online topic model into a semantic map, with its exports.

The frames stream from the reader (:func:`reefscout.field.open_survey`); the colour model is
fitted once on a uniform sample of the whole survey (a first pass; ``pooled``, the default),
or, as :class:`~reefscout.explore.pipeline.FramePipeline` does online, on the first
``calibration_frames`` frames and refitted on a uniform sample of all frames read each time
their number has grown ``calibration_growth`` times
(:class:`~reefscout.color.stream.StreamCalibration`); every frame is corrected, added to
the topic model and refined by ``sweeps`` Gibbs batches (the same map for the same seed on any
machine).  Every ``checkpoint_every`` frames the state (topic model, colour model, sampler
state, frames done) is saved under ``OUT/.checkpoint``; a run started again with the same
source and parameters resumes there and gives the map an uninterrupted run gives.

Outputs in ``OUT``: ``map.npz``/``.json`` (the semantic map), ``map_model.npz`` (the topic
model, for ``reefscout fuse maps``), ``map.png``, ``previews.png`` (raw and corrected frames),
``map_topics.tif``/``map_probs.tif``/``map_perplexity.tif`` (GeoTIFF), ``track.geojson``,
``survey.mcap`` (Foxglove: images, poses, the map), ``water.json`` (the fitted colour model)
and ``meta.json`` (seed, version, parameters, source, what was read and skipped).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .._threads import torch_threads
from .._validate import positive_float, positive_int
from ..errors import InputError
from ..frame import Frame
from ..grid import GridSpec
from ..io.files import write_json
from ..runinfo import run_metadata

__all__ = ["map_survey", "survey_grid"]


def survey_grid(positions_m: np.ndarray, cell_m: float = 0.5, margin_m: float = 4.0
                ) -> GridSpec:
    """The grid over the navigation's extent plus ``margin_m`` (the camera's footprint)."""
    xy = np.asarray(positions_m, dtype=np.float64)[:, :2]
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if not len(xy):
        raise InputError("the survey has no finite navigation positions")
    lo = np.floor((xy.min(0) - margin_m) / cell_m) * cell_m
    hi = xy.max(0) + margin_m
    return GridSpec.from_extent(max(hi[0] - lo[0], cell_m), max(hi[1] - lo[1], cell_m),
                                cell_m, (float(lo[0]), float(lo[1])))


def _key(source_info: dict[str, Any], params: dict[str, Any]) -> str:
    blob = json.dumps({"source": source_info.get("source"), "params": params}, sort_keys=True,
                      default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def map_survey(source, out: str | Path, *, cell_m: float = 0.5, calibration_frames: int = 10,
               calibration_iters: int = 300, calibration_growth: float | None = 2.0,
               map_colour: str = "first", pooled: bool = True, sweeps: int = 8, k_max: int = 8,
               color_correct: bool = True, seed: int = 0, checkpoint_every: int = 100,
               mcap: bool = True, geo=None, work_width: int | None = 640, vocabulary=None,
               max_words: int = 2_000_000, encoding: str = "linear",
               color_params: str | Path | None = None,
               progress: Callable[[int, int], None] | None = None,
               pooled_progress: Callable[[int, int], None] | None = None,
               stop_after: int | None = None) -> Path:
    """Map ``source`` (an :func:`~reefscout.field.open_survey` reader) into ``out``.

    ``calibration_growth``: see the module's docstring (None: fit once on the first frames
    and freeze); ``map_colour``: the colour model whose corrections the topic model maps,
    ``"first"`` (the first fit all along: the same surface gives the same colour words) or
    ``"current"`` (the model of the moment), as in
    :class:`~reefscout.explore.pipeline.FramePipeline`; the previews, the MCAP and
    ``water.json`` always have the model of the moment; ``geo``: the survey's
    :class:`~reefscout.field.geo.GeoFrame` for the exports (default the reader's);
    ``pooled`` (the default): fit the colour model once, before mapping, on a uniform sample
    of the whole survey (a first pass over its frames; 32 frames) and map every frame with
    that fit: a recorded survey can have the one correction that is both consistent and
    fitted on all of the site, which a robot online cannot (``calibration_frames``,
    ``calibration_growth`` and ``map_colour`` then do not apply; ``pooled=False`` maps as
    the robot's pipeline does, docs/guide/field.md);
    ``work_width``: frames wider than this many pixels are downscaled (image by
    area, range by nearest neighbour, intrinsics with them) before colour correction and
    mapping, ``None`` to keep them (the words and the colour fit need no more than ~640 px,
    and the time per frame falls with the pixels); ``vocabulary``: the topic model's ORB
    vocabulary (default the shipped one); ``max_words``: live words the topic model keeps
    (:class:`~reefscout.semantics.TopicModelConfig`; older cells' words are frozen into
    counts beyond it, so memory does not grow with the survey's length; 0: keep all);
    ``encoding``: what the frames' values are, "linear" light (reefscout's renders) or
    "srgb" (a camera's JPEG/PNG): with "srgb" DeepSeeColor fits and corrects the linearised
    frames (the formation model adds linear light) and the corrected frames are encoded back
    before the topic model, the previews and the MCAP (:func:`correct_frame`);
    ``color_params``: DeepSeeColor parameters (``to_json``, e.g. ``color correct --grey-patch
    --save-intermediates``) the calibration starts from, its grey reference kept for the
    whole survey; ``progress(done, total)`` after each frame mapped, ``pooled_progress(done,
    total)`` after each frame of the pooled fit's pass; ``stop_after``: stop (with a
    checkpoint) after this many frames, as an interruption would (for tests).
    """
    from ..color import DeepSeeColor
    from ..color.encoding import ENCODINGS
    from ..color.stream import StreamCalibration
    from ..field.foxglove_out import FoxgloveLog
    from ..field.geojson import coordinates, write_geojson
    from ..field.geotiff import write_map_geotiffs
    from ..io import save_semantic_map
    from ..semantics import TopicModel, TopicModelConfig

    if encoding not in ENCODINGS:
        raise InputError(f"encoding={encoding!r}; expected one of {', '.join(ENCODINGS)}")
    if map_colour not in ("first", "current"):
        raise InputError(f"map_colour={map_colour!r}; expected 'first' or 'current'")
    start = None
    if color_params is not None:  # read (and refused if corrupt) before any frame
        if not Path(color_params).is_file():
            raise InputError(f"color parameters {color_params} is not a file")
        start = DeepSeeColor.from_json(color_params)
    # the online calibration (its settings checked before any work); a checkpoint's replaces it
    cal = StreamCalibration(first_frames=calibration_frames, iters=calibration_iters,
                            growth=calibration_growth, keep_frames=max(32, calibration_frames),
                            start=start, rng=np.random.default_rng([seed, 1]))
    # the numbers too, before the output folder is made
    positive_float(cell_m, "cell_m")
    positive_int(sweeps, "sweeps", allow_zero=True)
    positive_int(checkpoint_every, "checkpoint_every")
    if work_width is not None and positive_int(work_width, "work_width") < 16:
        raise InputError(f"work_width={work_width}; expected at least 16 pixels (or None)")
    topic_config = TopicModelConfig(k_max=k_max, max_words=max_words)  # checked here
    srgb = encoding == "srgb"
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    geo = geo or source.geo
    grid = survey_grid(source.positions_m(), cell_m)
    params = {"cell_m": cell_m, "calibration_frames": calibration_frames,
              "calibration_iters": calibration_iters,
              "calibration_growth": calibration_growth, "map_colour": map_colour,
              "pooled": bool(pooled),
              "sweeps": sweeps, "k_max": k_max,
              "color_correct": color_correct, "seed": seed, "grid": grid.to_dict(),
              "max_words": max_words,
              "work_width": work_width, "encoding": encoding,
              "color_params": None if color_params is None else
              hashlib.sha256(Path(color_params).read_bytes()).hexdigest()[:16],
              "vocabulary": None if vocabulary is None else
              hashlib.sha256(vocabulary.centres.tobytes()).hexdigest()[:16]}
    info = source.info()
    ck = out / ".checkpoint"
    key = _key(info, params)
    done, model = 0, None
    rng = np.random.default_rng(seed)
    if (ck / "state.json").exists():
        state = json.loads((ck / "state.json").read_text())
        if state.get("key") == key:
            rng.bit_generator.state = state["rng"]
            model = TopicModel.load(ck / "model", rng=rng)
            if state["calibrated"]:
                cal = StreamCalibration.load(ck / "calibration", start=start)
            done = int(state["done"])
        else:
            shutil.rmtree(ck)
    if model is None:
        from ..semantics.model import default_extractor

        model = TopicModel(grid, topic_config, rng=rng,
                           extractor=default_extractor(grid, vocabulary))
    total = len(source)
    if pooled and color_correct and cal.model is None:
        cal = _pooled_calibration(source, total, calibration_iters, work_width, srgb, start,
                                  np.random.default_rng([seed, 1]), pooled_progress)
    calib: list[Frame] = []
    track: list[np.ndarray] = []
    previews: list[tuple[np.ndarray, np.ndarray]] = []
    log = FoxgloveLog(out / "survey.mcap", t0_s=0.0) if mcap and done == 0 else None
    # the log's JPEG encoding runs in its own thread, in frame order, one frame behind
    logger = _Behind(log.log_frame) if log is not None else None
    seconds = {"read": 0.0, "color": 0.0, "topics": 0.0, "log": 0.0}
    n, t_last = 0, 0.0

    def checkpoint() -> None:
        if topics is not None:
            topics.wait()
        tmp = out / ".checkpoint.partial"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        model.save(tmp / "model")
        if cal.model is not None:
            cal.save(tmp / "calibration")
        write_json(tmp / "state.json", {"key": key, "done": n,
                                        "calibrated": cal.model is not None,
                                        "rng": rng.bit_generator.state})
        shutil.rmtree(ck, ignore_errors=True)
        os.replace(tmp, ck)

    def observe(f: Frame, J: np.ndarray) -> None:
        t = time.perf_counter()
        model.observe(Frame(J, f.range_m, f.valid, f.pose, f.intrinsics, f.timestamp_s))
        model.refine(max_sweeps=sweeps)
        seconds["topics"] += time.perf_counter() - t  # (the only writer of "topics")

    # online, the topic model maps each frame in its own thread, one frame behind, while the
    # next is fitted and corrected (pooled: the colour runs one ahead instead, below); the
    # frames reach it in order, so the map is the one mapping in line gives
    topics = _Behind(observe, "reefscout-topics") if color_correct and not pooled else None

    def add(f: Frame, J=None) -> None:
        t1 = time.perf_counter()
        if J is not None:  # corrected ahead, in its own thread (pooled: one model throughout)
            shown = J
        elif color_correct:
            # (pooled: one fit, mapped as shown; online: the first fit all along, or the latest)
            mapped = cal.model if map_colour == "current" or pooled else cal.first_model
            J = correct_frame(mapped, f, srgb=srgb)
            shown = J if mapped is cal.model else correct_frame(cal.model, f, srgb=srgb)
        else:
            J = shown = f.image
        seconds["color"] += time.perf_counter() - t1
        (topics or observe)(f, J)
        if logger is not None:
            t3 = time.perf_counter()
            logger(f, shown if color_correct else None)
            seconds["log"] += time.perf_counter() - t3
        if len(previews) < 4 and n % max(total // 4, 1) == 0:
            previews.append((f.image[::4, ::4].copy(), shown[::4, ::4].copy()))

    def corrected(f: Frame) -> np.ndarray:
        t = time.perf_counter()
        J = correct_frame(cal.model, f, srgb=srgb)
        seconds["color"] += time.perf_counter() - t  # (the only writer of "color" then)
        return J

    frames = _frames(source, done, work_width)
    # pooled: one model throughout, so each frame is corrected one ahead, in a thread
    frames = (_ahead(frames, corrected) if pooled and color_correct
              else ((*item, None) for item in frames))
    t_read = time.perf_counter()
    try:
        for n, pose, ts, f, J in frames:
            seconds["read"] += time.perf_counter() - t_read
            track.append(pose.translation.copy())
            t_last = ts
            if f is None:  # resuming: frames already in the checkpointed model (or undecodable)
                t_read = time.perf_counter()
                continue
            if color_correct and not pooled:
                t_fit = time.perf_counter()
                with torch_threads(1):
                    cal.add(_linear(f, srgb), f.range_m, f.valid)
                seconds["color"] += time.perf_counter() - t_fit
            if J is not None:
                add(f, J)
            elif color_correct:
                calib.append(f)
                if cal.model is not None:  # the frames the first fit waited for, then each
                    for g in calib:
                        add(g)
                    calib = []
            else:
                add(f)
            if progress:
                progress(n, total)
            if cal.model is not None or not color_correct:
                if n % checkpoint_every == 0:
                    checkpoint()
                if stop_after is not None and n >= stop_after:
                    checkpoint()
                    if topics is not None:
                        topics.close()
                    if log is not None:
                        logger.close()
                        log.__exit__(RuntimeError, None, None)
                    return out
            t_read = time.perf_counter()
        if calib:  # fewer frames than the calibration wants: fit on what there is
            with torch_threads(1):
                cal.finish()
            for g in calib:
                add(g)
    except BaseException:
        if topics is not None:
            topics.close(raise_errors=False)
        if log is not None:
            logger.close(raise_errors=False)
            log.__exit__(RuntimeError, None, None)
        raise
    if topics is not None:
        topics.close()
    if n == 0:
        raise InputError(f"no usable frames in {info.get('source')}: "
                         f"{source.report.summary()}")
    smap = model.semantic_map()
    if log is not None:
        logger.close()
        log.log_map(grid, smap.labels(), t_last)
        log.close()
    save_semantic_map(out / "map", smap)
    model.save(out / "map_model")
    if cal.model is not None:
        cal.model.to_json(out / "water.json")
    write_map_geotiffs(smap, out / "map", geo, perplexity=model.cell_perplexity())
    feats = [{"type": "Feature", "properties": {"kind": "survey track", "frames": n},
              "geometry": {"type": "LineString",
                           "coordinates": coordinates(np.array(track)[:, :2], geo)}}]
    write_geojson(out / "track.geojson", feats, geo)
    from .map_figure import map_figure, preview_figure

    map_figure(smap, out / "map.png")
    if previews:
        preview_figure(previews, out / "previews.png")
    meta = run_metadata(seed, params, source=info, read=source.report.to_dict(),
                        geo=geo.to_dict(), frames=n, seconds=seconds,
                        topics=model.n_topics)
    write_json(out / "meta.json", meta)
    shutil.rmtree(ck, ignore_errors=True)
    return out


class _Behind:
    """``fn(*args)`` called in a thread of its own, in call order, at most one call behind the
    caller (each call first waits for the one before, and raises what it raised)."""

    def __init__(self, fn: Callable[..., Any], name: str = "reefscout-log") -> None:
        from concurrent.futures import ThreadPoolExecutor

        self.fn, self.pending = fn, None
        self.pool = ThreadPoolExecutor(1, thread_name_prefix=name)

    def __call__(self, *args: Any) -> None:
        self.wait()
        self.pending = self.pool.submit(self.fn, *args)

    def wait(self) -> None:
        """Wait for the call in flight (raising its error)."""
        if self.pending is not None:
            pending, self.pending = self.pending, None
            pending.result()

    def close(self, raise_errors: bool = True) -> None:
        """Wait for the last call (raising its error if ``raise_errors``) and stop the thread."""
        try:
            if self.pending is not None and raise_errors:
                self.pending.result()
        finally:
            self.pending = None
            self.pool.shutdown(wait=True)


def _pooled_calibration(source, total: int, iters: int, work_width: int | None, srgb: bool,
                        start, rng: np.random.Generator, progress):
    """A first pass over ``source``: every frame offered to a reservoir of 32, one fit on it
    at the end (:class:`~reefscout.color.StreamCalibration` with ``growth=None``).  A reader
    with ``records()`` is placed frame by frame and only the frames the reservoir keeps are
    decoded (:meth:`~reefscout.color.StreamCalibration.offer`: ~140 of 1000); other sources
    are decoded whole.  The reader's report is left as it was (the mapping pass counts what it
    reads)."""
    import copy

    from ..color.stream import StreamCalibration

    before = copy.deepcopy(source.report)
    cal = StreamCalibration(first_frames=max(total, 1) + 1, iters=iters, growth=None,
                            start=start, rng=rng)

    def load(rec):
        f = _decoded(rec, work_width)
        return None if isinstance(f, Exception) else (_linear(f, srgb), f.range_m, f.valid)

    if hasattr(source, "records"):
        for n, rec in enumerate(source.records(), 1):
            cal.offer(lambda rec=rec: load(rec))
            if progress:
                progress(n, total)
    else:
        for n, _, _, f in _frames(source, 0, work_width):
            if f is not None:
                cal.add(_linear(f, srgb), f.range_m, f.valid)
            if progress:
                progress(n, total)
    with torch_threads(1):
        if not cal.finish():
            raise InputError(f"no usable frames in {source.info().get('source')} for the "
                             "colour fit")
    source.report.__dict__.update(before.__dict__)
    return cal


def _frames(source, done: int, work_width: int | None
            ) -> Iterator[tuple[int, Any, float, Frame | None]]:
    """``(n, pose, timestamp_s, frame)`` for the ``n``-th placed frame of ``source`` (from 1).

    The first ``done`` (mapped before a resume) are placed and not decoded (``frame`` is
    ``None``); the others are decoded and downscaled to ``work_width`` one ahead, in a
    thread, while the caller maps the one before (decoding is OpenCV and NumPy, which leave
    the interpreter's lock).  An undecodable one is counted in ``source.report`` and
    yielded as ``None``.  A source without :meth:`records` is iterated as frames."""
    if not hasattr(source, "records"):
        for n, f in enumerate(source, 1):
            yield n, f.pose, f.timestamp_s, (None if n <= done else _at_width(f, work_width))
        return
    items = enumerate(source.records(), 1)
    for (n, rec), f in _one_ahead(items, lambda it: (lambda: _decoded(it[1], work_width))
                                  if it[0] > done else None, "reefscout-decode"):
        yield _result(source, n, rec, f)


def _ahead(frames: Iterator[tuple[int, Any, float, Frame | None]],
           fn: Callable[[Frame], np.ndarray]
           ) -> Iterator[tuple[int, Any, float, Frame | None, np.ndarray | None]]:
    """:func:`_frames`' items with ``fn(frame)`` added (None for no frame), ``fn`` run in a
    thread of its own one frame ahead of the caller (the colour kernels leave the
    interpreter's lock, so it runs beside the topic model); its errors are raised at the
    frame they belong to."""
    for item, J in _one_ahead(frames, lambda it: None if it[3] is None else
                              (lambda: fn(it[3])), "reefscout-colour"):
        yield (*item, J)


def _one_ahead(items: Iterator, job: Callable[[Any], Callable[[], Any] | None], name: str
               ) -> Iterator[tuple[Any, Any]]:
    """``(item, result)`` for each of ``items``: ``job(item)`` gives the work to run for it
    (None: none, result None), run in a thread named ``name`` one item ahead of the caller;
    the work's errors are raised at the item they belong to."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1, thread_name_prefix=name) as pool:
        ahead = None  # (item, future)
        for item in items:
            work = job(item)
            nxt = (item, None if work is None else pool.submit(work))
            if ahead is not None:
                yield ahead[0], None if ahead[1] is None else ahead[1].result()
            ahead = nxt
        if ahead is not None:
            yield ahead[0], None if ahead[1] is None else ahead[1].result()


def _decoded(rec, work_width: int | None):
    """``rec``'s frame at ``work_width``, or the :class:`UndecodableMessage` it raised."""
    from ..field.records import UndecodableMessage

    try:
        return _at_width(rec.frame(), work_width)
    except UndecodableMessage as exc:
        return exc


def _result(source, n: int, rec, f) -> tuple[int, Any, float, Frame | None]:
    if isinstance(f, Exception):
        source.report.unframe("undecodable messages", str(f))
        f = None
    return n, rec.pose, rec.timestamp_s, f


def _at_width(f: Frame, width: int | None) -> Frame:
    """``f`` downscaled to ``width`` pixels wide (if wider)."""
    import cv2

    w = f.shape[1]
    if width is None or w <= width:
        return f
    K = f.intrinsics.scaled(width / w)
    size = (K.width, K.height)
    img = np.clip(cv2.resize(f.image, size, interpolation=cv2.INTER_AREA), 0, 1)
    r = cv2.resize(np.where(f.valid, f.range_m, 0).astype(np.float32), size,
                   interpolation=cv2.INTER_NEAREST)
    return Frame(img.astype(np.float32), r, r > 0, f.pose, K, f.timestamp_s)


def _linear(f: Frame, srgb: bool) -> np.ndarray:
    from ..color.encoding import srgb_to_linear

    return srgb_to_linear(f.image) if srgb else f.image


def correct_frame(dsc, f: Frame, *, srgb: bool = False) -> np.ndarray:
    """``(H, W, 3)`` float32 in [0, 1]: ``f``'s image corrected by the fitted ``dsc``
    (Eq. 4.2.8); with ``srgb`` the image is linearised first and the result encoded back
    (IEC 61966-2-1), so it stays in the frame's own encoding."""
    from ..color.encoding import linear_to_srgb

    with torch_threads(1):
        J = np.clip(dsc.correct(_linear(f, srgb), f.range_m, valid=f.valid).J, 0, 1)
    J = J.astype(np.float32)
    return linear_to_srgb(J) if srgb else J  # float32 in [0, 1] either way

