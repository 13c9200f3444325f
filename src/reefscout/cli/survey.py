"""``reefscout survey``: a real survey (a ROS bag, or images + a navigation CSV) in, a semantic
map and the field's formats out."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from ..errors import InputError
from ._common import console, parse_origin, progress_bar

survey_app = typer.Typer(help="Your own survey: ROS 1/2 bags, or an image folder with a "
                         "navigation CSV.", no_args_is_help=True)

SOURCE_HELP = ("A ROS 1 .bag, a ROS 2 bag folder (.db3 or .mcap storage), or an image folder "
               "(with --nav).")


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


def _open(source: Path, nav, ranges, camera, hfov, image_topic, depth_topic, info_topic,
          pose_topic, altitude_topic, camera_frame, depth_kind, mount, tolerance, stride,
          max_frames, column):
    from ..field.sources import is_bag, open_survey

    bag = is_bag(source)
    return open_survey(
        source, nav=nav, ranges=ranges, camera=camera, hfov_deg=hfov,
        image_topic=image_topic, depth_topic=depth_topic, info_topic=info_topic,
        pose_topic=pose_topic, altitude_topic=altitude_topic, camera_frame=camera_frame,
        depth_kind=depth_kind or ("z" if bag else "range"),
        mount=mount if bag else None, tolerance_s=tolerance, stride=stride,
        max_frames=max_frames, columns=_columns(column))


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
        camera_frame=typer.Option(None, help="Bag: the camera's TF frame."),
        depth_kind=typer.Option(None, help="z (REP 118 depth; the bag default) or range "
                                "(along each ray; the folder default)."),
        mount=typer.Option("optical", help="Bag: the pose is the camera's (optical) or a "
                           "REP 103 body's with a camera looking down (down)."),
        tolerance=typer.Option(0.1, help="Largest gap (s) to a navigation sample for an "
                               "interpolated pose; images beyond it are skipped and counted."),
        stride=typer.Option(1, help="Use every N-th image."),
        max_frames=typer.Option(None, help="Stop after this many frames."),
        column=typer.Option(None, help="CSV column for a role, ROLE=NAME (repeatable)."),
    )


_O = _opts()


@survey_app.command("info")
def survey_info(
    source: Path = typer.Argument(..., help=SOURCE_HELP),
    nav: Path | None = _O["nav"], ranges: Path | None = _O["ranges"],
    camera: Path | None = _O["camera"], hfov: float | None = _O["hfov"],
    image_topic: str | None = _O["image_topic"], depth_topic: str | None = _O["depth_topic"],
    info_topic: str | None = _O["info_topic"], pose_topic: str | None = _O["pose_topic"],
    altitude_topic: str | None = _O["altitude_topic"],
    camera_frame: str | None = _O["camera_frame"], depth_kind: str | None = _O["depth_kind"],
    mount: str = _O["mount"], tolerance: float = _O["tolerance"], stride: int = _O["stride"],
    max_frames: int | None = _O["max_frames"], column: list[str] | None = _O["column"],
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """What a survey holds: topics or columns, counts, rates, time span, extent, and what
    `survey map` would use.

    Example: reefscout survey info dive.bag
    """
    from rich.table import Table

    src = _open(source, nav, ranges, camera, hfov, image_topic, depth_topic, info_topic,
                pose_topic, altitude_topic, camera_frame, depth_kind, mount, tolerance, stride,
                max_frames, column)
    info = src.info()
    if as_json:
        print(json.dumps(info, indent=1, default=str))
        return
    console.print(f"[bold]{info['source']}[/bold] ({info['kind']})")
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
def survey_map(
    source: Path = typer.Argument(..., help=SOURCE_HELP),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder."),
    nav: Path | None = _O["nav"], ranges: Path | None = _O["ranges"],
    camera: Path | None = _O["camera"], hfov: float | None = _O["hfov"],
    image_topic: str | None = _O["image_topic"], depth_topic: str | None = _O["depth_topic"],
    info_topic: str | None = _O["info_topic"], pose_topic: str | None = _O["pose_topic"],
    altitude_topic: str | None = _O["altitude_topic"],
    camera_frame: str | None = _O["camera_frame"], depth_kind: str | None = _O["depth_kind"],
    mount: str = _O["mount"], tolerance: float = _O["tolerance"], stride: int = _O["stride"],
    max_frames: int | None = _O["max_frames"], column: list[str] | None = _O["column"],
    cell_m: float = typer.Option(0.5, help="Map cell size (m)."),
    sweeps: int = typer.Option(8, help="Gibbs refinement batches per frame."),
    calibration_frames: int = typer.Option(10, help="Frames the colour model is fitted on."),
    raw: bool = typer.Option(False, "--raw", help="Map the frames as measured (no "
                             "DeepSeeColor)."),
    origin: str | None = typer.Option(None, help="LAT,LON of the local origin, for a survey "
                                      "navigated in metres (georeferences the exports)."),
    mcap: bool = typer.Option(True, "--mcap/--no-mcap", help="Write survey.mcap for "
                              "Foxglove."),
    vocab: Path | None = typer.Option(None, help="ORB vocabulary (`reefscout vocab build`; "
                                      "default the shipped one)."),
    seed: int = typer.Option(0),
) -> None:
    """Map a survey: DeepSeeColor and the online topic model over every frame; writes the
    semantic map, GeoTIFFs (QGIS), a GeoJSON track, an MCAP for Foxglove and previews.
    Resumable: run it again after an interruption and it continues from its checkpoint.

    Example: reefscout survey map dive.bag -o maps/dive
    """
    from ..experiments.survey_map import map_survey
    from ..semantics.vocabulary import load_vocabulary

    src = _open(source, nav, ranges, camera, hfov, image_topic, depth_topic, info_topic,
                pose_topic, altitude_topic, camera_frame, depth_kind, mount, tolerance, stride,
                max_frames, column)
    geo = parse_origin(origin)
    if geo is not None and src.geo.is_geographic:
        raise InputError("--origin is for surveys navigated in metres; this one has "
                         "latitude/longitude")
    with progress_bar() as prog:
        task = prog.add_task("mapping", total=len(src))
        folder = map_survey(src, out, cell_m=cell_m, sweeps=sweeps,
                            calibration_frames=calibration_frames, color_correct=not raw,
                            seed=seed, mcap=mcap, geo=geo,
                            vocabulary=load_vocabulary(vocab) if vocab else None,
                            progress=lambda d, t: prog.update(task, completed=d, total=t))
    meta = json.loads((folder / "meta.json").read_text())
    console.print(f"{src.report.summary()}; {meta['topics']} topics")
    console.print(f"wrote {folder}: map.npz (+ map_model.npz for `reefscout fuse maps`), "
                  "map.png, previews.png, map_topics.tif / map_probs.tif / "
                  "map_perplexity.tif (QGIS), track.geojson"
                  + (", survey.mcap (Foxglove)" if mcap else "") + ", meta.json")
