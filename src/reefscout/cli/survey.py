"""``reefscout survey``: a real survey (a ROS bag, or images + a navigation CSV) in, a semantic
map and the field's formats out."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from ..errors import InputError
from ._common import ENCODING_HELP, console, parse_one, parse_origin, progress_bar

survey_app = typer.Typer(help="Your own survey: ROS 1/2 bags, or an image folder with a "
                         "navigation CSV.", no_args_is_help=True)

SOURCE_HELP = ("A ROS 1 .bag (or the folder of a recording split into several .bag files), a "
               "ROS 2 bag folder (.db3 or .mcap storage), or an image folder (with --nav).")


def _columns(items: list[str] | None) -> dict[str, str] | None:
    if not items:
        return None
    out = {}
    for it in items:
        role, sep, name = it.partition("=")
        if not sep or not role or not name:
            raise InputError(f"--column {it!r}; expected ROLE=NAME, e.g. --column "
                             "heading=Yaw_deg")
        out[role.strip()] = name.strip()
    return out


def _open(source: Path, r: dict):
    """The reader for ``source`` with the shared reader options ``r`` (:func:`reader_options`)."""
    from .._validate import field_of_view
    from ..field.sources import is_bag, open_survey

    if r["hfov"] is not None:
        field_of_view(r["hfov"], "--hfov")
    bag = is_bag(source)
    return open_survey(
        source, nav=r["nav"], ranges=r["ranges"], camera=r["camera"], hfov_deg=r["hfov"],
        image_topic=r["image_topic"], depth_topic=r["depth_topic"],
        info_topic=r["info_topic"], pose_topic=r["pose_topic"],
        altitude_topic=r["altitude_topic"], fix_topic=r["fix_topic"],
        camera_frame=r["camera_frame"],
        depth_kind=r["depth_kind"] or ("z" if bag else "range"),
        mount=r["mount"] if bag else None, world_frame=r["world_frame"],
        tolerance_s=r["tolerance"], stride=r["stride"],
        max_frames=r["max_frames"], columns=_columns(r["column"]))


# the reader options shared by `survey info` and `survey map`
def _opts():
    return dict(
        nav=typer.Option(None, help="Navigation CSV of an image folder (time; x/y or lat/lon; "
                         "depth; altitude; heading/roll/pitch)."),
        ranges=typer.Option(None, help="Image folder only: range maps, paired by name."),
        camera=typer.Option(None, help="Image folder only: camera calibration (ROS "
                            "camera_info YAML or OpenCV YAML/XML)."),
        hfov=typer.Option(None, help="Horizontal field of view (deg) when there is no "
                          "calibration / CameraInfo."),
        image_topic=typer.Option(None, help="Bag: image topic (auto when only one)."),
        depth_topic=typer.Option(None, help="Bag: depth image topic."),
        info_topic=typer.Option(None, help="Bag: CameraInfo topic."),
        pose_topic=typer.Option(None, help="Bag: Odometry/PoseStamped topic, or /tf."),
        altitude_topic=typer.Option(None, help="Bag: sensor_msgs/Range altitude (flat "
                                    "floor) when there is no depth."),
        fix_topic=typer.Option(None, help="Bag: sensor_msgs/NavSatFix fixes that place the "
                               "survey on the globe (auto when only one)."),
        camera_frame=typer.Option(None, help="Bag: the camera's TF frame."),
        depth_kind=typer.Option(None, help="z (REP 118 depth; the bag default) or range "
                                "(along each ray; the folder default)."),
        mount=typer.Option("optical", help="Bag: the pose is the camera's (optical) or a "
                           "REP 103 body's with a camera looking down (down)."),
        world_frame=typer.Option(None, help="Bag: the poses' world, enu (REP 103) or ned "
                                 "(turned into ENU; the body then FRD); default: ned where "
                                 "the poses' frame ends in _ned."),
        tolerance=typer.Option(0.1, help="Largest gap (s) to a navigation sample for an "
                               "interpolated pose; images beyond it are skipped and counted."),
        stride=typer.Option(1, help="Use every N-th image."),
        max_frames=typer.Option(None, help="Stop after this many frames."),
        column=typer.Option(None, help="CSV column for a role, ROLE=NAME (repeatable)."),
    )


_TYPES = {"nav": Path | None, "ranges": Path | None, "camera": Path | None,
          "hfov": float | None, "image_topic": str | None, "depth_topic": str | None,
          "info_topic": str | None, "pose_topic": str | None, "altitude_topic": str | None,
          "fix_topic": str | None,
          "camera_frame": str | None, "depth_kind": str | None, "mount": str,
          "world_frame": str | None,
          "tolerance": float, "stride": int, "max_frames": int | None,
          "column": list[str] | None}


def reader_options(fn):
    """Give command ``fn(source, reader, ...)`` the shared reader options as its own (typer
    reads the signature), gathered into the dict ``reader``."""
    import functools
    import inspect

    sig = inspect.signature(fn)
    params = [p for p in sig.parameters.values() if p.name != "reader"]
    opts = _opts()
    extra = [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=opts[name],
                               annotation=_TYPES[name]) for name in opts]
    head, tail = params[:1], [p.replace(kind=inspect.Parameter.KEYWORD_ONLY)
                              for p in params[1:]]

    @functools.wraps(fn)
    def command(*args, **kw):
        reader = {name: kw.pop(name) for name in opts}
        return fn(*args, reader=reader, **kw)

    command.__signature__ = sig.replace(parameters=[*head, *extra, *tail])
    return command


@survey_app.command("info")
@reader_options
def survey_info(
    source: Path = typer.Argument(..., help=SOURCE_HELP),
    reader: dict | None = None,
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """What a survey holds: topics or columns, counts, rates, time span, extent, and what
    `survey map` would use.

    Example: reefscout survey info dive.bag
    """
    from rich.table import Table

    src = _open(source, reader)
    info = src.info()
    if as_json:
        print(json.dumps(info, indent=1, default=str))
        return
    console.print(f"[bold]{info['source']}[/bold] ({info['kind']})")
    if info.get("storage"):
        console.print(f"storage: {info['storage']}")
    if "topics" in info:
        t = Table("topic", "type", "messages", "rate (Hz)")
        for name, d in info["topics"].items():
            t.add_row(name, d["type"], str(d["messages"]), f"{d['rate_hz']:g}")
        console.print(t)
        console.print("uses: " + ", ".join(f"{k} {v}" for k, v in info["chosen"].items() if v))
    else:
        console.print("columns: " + ", ".join(f"{k}={v}" for k, v in info["columns"].items()))
        console.print(f"{info['images']} images, {info['rows']} navigation rows"
                      + (f", CRS {info['crs']}" if info.get("crs") else ""))
    if info.get("duration_s") is not None:
        console.print(f"time span {info['duration_s']:.1f} s")
    if info.get("extent"):
        e = info["extent"]
        console.print(f"extent x {e['x_m'][0]:.1f}..{e['x_m'][1]:.1f} m, y {e['y_m'][0]:.1f}.."
                      f"{e['y_m'][1]:.1f} m, z {e['z_m'][0]:.1f}..{e['z_m'][1]:.1f} m")
    for n in info.get("notes", []):
        console.print(f"note: {n}")


@survey_app.command("map")
@reader_options
def survey_map(
    source: Path = typer.Argument(..., help=SOURCE_HELP),
    reader: dict | None = None,
    out: Path = typer.Option(..., "--out", "-o", help="Output folder."),
    cell_m: float = typer.Option(0.5, help="Map cell size (m)."),
    sweeps: int = typer.Option(8, help="Gibbs refinement batches per frame."),
    calibration_frames: int = typer.Option(10, help="Frames the colour model is first fitted "
                                            "on."),
    calibration_growth: float = typer.Option(2.0, help="Refit the colour model, on a uniform "
                                             "sample of all frames read, each time their "
                                             "number has grown this many times; 0 fits once "
                                             "and freezes."),
    map_colour: str = typer.Option("first", help="Colour model whose corrections are "
                                   "mapped: first (the first fit all along: the same surface "
                                   "keeps its colour words) or current (the model of the "
                                   "moment). Previews and the MCAP show the current one."),
    pooled: bool = typer.Option(True, "--pooled/--online", help="Fit the colour model once, "
                                "on a sample of the whole survey (a first pass over it), and "
                                "map every frame with that fit; --online fits and refits as "
                                "the frames come, as a robot does (--calibration-frames, "
                                "--calibration-growth, --map-colour)."),
    raw: bool = typer.Option(False, "--raw", help="Map the frames as measured (no "
                             "DeepSeeColor)."),
    origin: str | None = typer.Option(None, help="LAT,LON of the local origin, for a survey "
                                      "navigated in metres (georeferences the exports)."),
    mcap: bool = typer.Option(True, "--mcap/--no-mcap", help="Write survey.mcap for "
                              "Foxglove."),
    vocab: Path | None = typer.Option(None, help="ORB vocabulary (`reefscout vocab build`; "
                                      "default the shipped one)."),
    encoding: str = typer.Option("linear", help=ENCODING_HELP),
    color_params: Path | None = typer.Option(None, help="DeepSeeColor parameters to start "
                                             "from (JSON, e.g. from `color correct "
                                             "--grey-patch`: its grey reference is kept)."),
    seed: int = typer.Option(0, min=0),
) -> None:
    """Map a survey: DeepSeeColor and the online topic model over every frame; writes the
    semantic map, GeoTIFFs (QGIS), a GeoJSON track, an MCAP for Foxglove and previews.
    Resumable: run it again after an interruption and it continues from its checkpoint.

    Example: reefscout survey map dive.bag -o maps/dive
    """
    from .._validate import positive_float, positive_int
    from ..color.encoding import ENCODINGS
    from ..errors import ConfigError
    from ..experiments.survey_map import map_survey
    from ..semantics.vocabulary import load_vocabulary

    # every option refused before the survey is opened (they were checked at the first frame)
    positive_float(cell_m, "--cell-m")
    positive_int(sweeps, "--sweeps", allow_zero=True)
    positive_int(calibration_frames, "--calibration-frames")
    if calibration_growth != 0 and not (positive_float(calibration_growth,
                                                       "--calibration-growth") > 1):
        raise ConfigError(f"--calibration-growth={calibration_growth}; expected a factor > 1, "
                          "or 0 to fit once and freeze")
    encoding = parse_one(encoding, ENCODINGS, "--encoding")
    map_colour = parse_one(map_colour, ("first", "current"), "--map-colour")
    src = _open(source, reader)
    geo = parse_origin(origin)
    if geo is not None and src.geo.is_geographic:
        raise InputError("--origin is for surveys navigated in metres; this one is already "
                         f"placed on the globe ({src.geo.crs}: latitude/longitude navigation "
                         "or GNSS fixes)")
    with progress_bar() as prog:
        colour = (prog.add_task("colour (pooled)", total=len(src)) if pooled and not raw
                  else None)
        task = prog.add_task("mapping", total=len(src))
        folder = map_survey(src, out, cell_m=cell_m, sweeps=sweeps,
                            calibration_frames=calibration_frames,
                            calibration_growth=calibration_growth or None,
                            map_colour=map_colour, pooled=pooled,
                            pooled_progress=(None if colour is None else lambda d, t: prog.update(
                                colour, completed=d, total=t)),
                            color_correct=not raw,
                            seed=seed, mcap=mcap, geo=geo,
                            vocabulary=load_vocabulary(vocab) if vocab else None,
                            encoding=encoding, color_params=color_params,
                            progress=lambda d, t: prog.update(task, completed=d, total=t))
    meta = json.loads((folder / "meta.json").read_text())
    console.print(f"{src.report.summary()}; {meta['topics']} topics")
    console.print(f"wrote {folder}: map.npz (+ map_model.npz for `reefscout fuse maps`), "
                  "map.png, previews.png, map_topics.tif / map_probs.tif / "
                  "map_perplexity.tif (QGIS), track.geojson"
                  + (", survey.mcap (Foxglove)" if mcap else "") + ", meta.json")
