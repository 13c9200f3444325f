"""``reefscout world``: synthetic reef worlds."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from .._validate import MAX_IMAGE_WIDTH
from ..errors import InputError
from ._common import console, parse_name_values, progress_bar

world_app = typer.Typer(help="Synthetic reef worlds: generate, render frames.",
                        no_args_is_help=True)


@world_app.command("generate")
def world_generate(
    out: Path = typer.Option(..., "--out", "-o", help="Folder to write the world into."),
    preset: str = typer.Option("tektite", help="booby (32x30 m), tektite (60x45 m) or small."),
    seed: int = typer.Option(1, min=0, help="Random seed."),
    concentration_variation: float = typer.Option(
        0.0, help="s of theta_k(c) = theta_k exp(s g - s^2/2): targets vary across the site."),
    previews: bool = typer.Option(True, help="Write PNG previews."),
) -> None:
    """Generate a synthetic reef world (map files + PNG previews).

    Example: reefscout world generate --preset tektite --seed 1 --out worlds/tektite1
    """
    from ..io import write_json
    from ..runinfo import run_metadata
    from ..world import generate_world, save_world
    from ..world import preset as get_preset
    from ..world.preview import save_previews

    config = get_preset(preset).replace(concentration_variation=concentration_variation)
    with console.status(f"generating {preset} world (seed {seed})"):
        world = generate_world(config, seed)
        save_world(world, out)
        write_json(out / "meta.json", run_metadata(seed, {"preset": preset,
                                                          "config": config.to_dict()}))
        files = save_previews(world, out / "previews") if previews else []
    _print_world(world, out, files)


@world_app.command("from-labels")
def world_from_labels_cmd(
    labels: Path = typer.Argument(..., help="Label image (grey indices or colour-coded RGB)."),
    out: Path = typer.Option(..., "--out", "-o"),
    pixel_m: float = typer.Option(..., help="Metres per label pixel in the world (rescales)."),
    project: Path | None = typer.Option(None, help="The TagLab project (.json) the labels were "
                                        "exported from: names the classes by their colours."),
    seed: int = typer.Option(1, min=0),
    concentrations: str = typer.Option(
        "", help="Target concentration per class: comma-separated values in label order, or "
        "NAME=VALUE pairs (the others 0.02), e.g. 'Pocillopora=0.3'."),
) -> None:
    """Build a world whose habitat layout is a label raster, e.g. a TagLab map.

    Example: reefscout world from-labels VOS_label.png --project small_annotated_area_project.json
    --pixel-m 0.01 --concentrations Pocillopora=0.3 --out worlds/vos
    """
    from .._validate import positive_float
    from ..io import load_label_raster, taglab_class_names, write_json
    from ..runinfo import run_metadata
    from ..world import HabitatClass, save_world, world_from_labels
    from ..world.preview import save_previews

    pixel_m = positive_float(pixel_m, "--pixel-m")
    raster = load_label_raster(labels)
    k = raster.n_classes
    names = (taglab_class_names(project, raster) if project is not None
             else [f"class{i}" for i in range(k)])
    conc = _concentrations(concentrations, names)
    textures = ["sand", "reef", "rock", "seagrass", "anomaly"]
    classes = [HabitatClass(names[i], 0.0, 1.0, 0.3 * (i > 0), conc[i],
                            textures[i % len(textures)]) for i in range(k)]
    world = world_from_labels(raster.labels[::-1], pixel_m, classes, seed,
                              name=labels.stem)  # image row 0 is north
    save_world(world, out)
    write_json(out / "meta.json", run_metadata(seed, {"labels": str(labels),
                                                      "project": str(project or ""),
                                                      "pixel_m": pixel_m, "classes": names,
                                                      "concentrations": conc}))
    _print_world(world, out, save_previews(world, out / "previews"))


@world_app.command("from-mosaic")
def world_from_mosaic_cmd(
    mosaic: Path = typer.Argument(..., help="The orthomosaic (PNG/JPEG/TIFF, or a GeoTIFF "
                                  "whose transform gives the pixel size)."),
    labels: Path = typer.Argument(..., help="Its label raster (grey class indices, "
                                  "colour-coded, or a GeoTIFF): the mosaic's extent, or a "
                                  "larger one with --labels-window or georeferencing."),
    out: Path = typer.Option(..., "--out", "-o"),
    labels_window: str | None = typer.Option(
        None, help="X0,Y0,X1,Y1: the label raster's pixels the mosaic shows (a crop of a "
        "larger map; e.g. 64,32,2064,2032 for the TagLab 2014 crop in ../shared/data).  Two "
        "GeoTIFFs in one CRS are aligned by their transforms without it."),
    pixel_m: float | None = typer.Option(None, help="Metres per mosaic pixel in the world "
                                         "(rescales; default: the GeoTIFF's)."),
    target_class: str = typer.Option(..., help="The label class that is the target (name, "
                                     "with --project, or index)."),
    project: Path | None = typer.Option(None, help="The TagLab project (.json) naming the "
                                        "classes by their colours."),
    cell_fraction: float = typer.Option(0.05, help="A cell is a target where the class covers "
                                        "at least this fraction of it."),
    seed: int = typer.Option(1, min=0,
                             help="Seed of the relief (the bathymetry under the mosaic)."),
) -> None:
    """A photo-textured world: the sea floor's colour is a real orthomosaic (the water model on
    top), its habitats and targets the human labels, so that missions see real reef texture.

    Example: reefscout world from-mosaic 2014_RGB_cropped_2.png 2014_label.png
    --labels-window 64,32,2064,2032 --pixel-m 0.03 --target-class 1 -o worlds/plot2014
    """
    from ..io import load_image, load_label_raster, taglab_class_names, write_json
    from ..runinfo import run_metadata
    from ..world import save_world
    from ..world.mosaic import world_from_mosaic
    from ..world.preview import save_previews

    window = _parse_window(labels_window)
    rgb, mgeo = _read_mosaic(mosaic, load_image)
    raster, lgeo = _read_labels(labels, load_label_raster)
    if window is None and mgeo is not None and lgeo is not None:
        window = _geo_window(mosaic, mgeo, rgb.shape[:2], labels, lgeo, raster.labels.shape)
    if window is not None:
        raster = _crop_labels(raster, window, labels)
    if pixel_m is None:
        if mgeo is None:
            raise InputError(f"{mosaic} carries no pixel size; give --pixel-m")
        pixel_m = abs(float(mgeo[0].a))
    k = raster.n_classes
    names = (taglab_class_names(project, raster) if project is not None
             else [f"class{i}" for i in range(k)])
    if target_class in names:
        tc = names.index(target_class)
    elif target_class.isdigit() and int(target_class) < k:
        tc = int(target_class)
    else:
        raise InputError(f"--target-class {target_class!r}; the classes are {names} "
                         f"(or 0..{k - 1})")
    world = world_from_mosaic(rgb, raster.labels, pixel_m, tc, names=names, seed=seed,
                              cell_fraction=cell_fraction, name=mosaic.stem)
    world.meta.update(mosaic=str(mosaic), labels=str(labels))
    save_world(world, out)
    write_json(out / "meta.json", run_metadata(seed, {
        "mosaic": str(mosaic), "labels": str(labels), "pixel_m": pixel_m, "classes": names,
        "target_class": names[tc], "cell_fraction": cell_fraction}))
    _print_world(world, out, save_previews(world, out / "previews"))


def _parse_window(text: str | None) -> tuple[int, int, int, int] | None:
    """``--labels-window X0,Y0,X1,Y1`` as four ints with ``X0 < X1``, ``Y0 < Y1``, ``>= 0``."""
    if text is None:
        return None
    try:
        x0, y0, x1, y1 = (int(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--labels-window {text!r}; expected X0,Y0,X1,Y1 in pixels of the "
                         "label raster, e.g. 64,32,2064,2032") from None
    if min(x0, y0) < 0 or x1 <= x0 or y1 <= y0:
        raise InputError(f"--labels-window {text!r}; expected 0 <= X0 < X1 and 0 <= Y0 < Y1")
    return x0, y0, x1, y1


def _geo_window(mosaic: Path, mgeo, mshape, labels: Path, lgeo, lshape):
    """The label raster's pixel window ``(X0, Y0, X1, Y1)`` under the mosaic's bounds, for two
    GeoTIFFs; refuses other CRSs, or labels that do not cover the mosaic."""
    from rasterio.transform import array_bounds
    from rasterio.windows import from_bounds

    (mt, mcrs), (lt, lcrs) = mgeo, lgeo
    if mcrs != lcrs:
        raise InputError(f"{mosaic.name} is in {mcrs} and {labels.name} in {lcrs}; expected "
                         "one CRS (reproject one, e.g. with gdalwarp)")
    win = from_bounds(*array_bounds(*mshape, mt), transform=lt)
    x0, y0 = round(win.col_off), round(win.row_off)
    x1, y1 = round(win.col_off + win.width), round(win.row_off + win.height)
    if x0 == 0 and y0 == 0 and (y1, x1) == tuple(lshape):
        return None  # the same extent
    return x0, y0, x1, y1


def _crop_labels(raster, window, labels: Path):
    """``raster`` cut to ``window`` (its pixels), refused where the window leaves it."""
    x0, y0, x1, y1 = window
    h, w = raster.labels.shape
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
        raise InputError(f"the mosaic covers pixels x {x0}-{x1}, y {y0}-{y1} of {labels.name}, "
                         f"which is {w} x {h}: the labels do not cover the mosaic")
    return dataclasses.replace(raster, labels=raster.labels[y0:y1, x0:x1])


def _read_mosaic(path: Path, load_image):
    """``(rgb float (H, W, 3), (transform, crs) or None)``: a GeoTIFF through rasterio (its
    transform gives the pixel size and place), anything else as an image."""
    if path.suffix.lower() in (".tif", ".tiff"):
        import rasterio

        try:
            with rasterio.open(path) as src:
                if src.crs is not None and src.count >= 3:
                    arr = np.moveaxis(src.read([1, 2, 3]), 0, -1)
                    scale = 255.0 if arr.dtype == np.uint8 else float(np.iinfo(arr.dtype).max) \
                        if arr.dtype.kind == "u" else 1.0
                    return (arr / scale).astype(np.float32), (src.transform, src.crs)
        except rasterio.errors.RasterioIOError:
            pass
    return load_image(path), None


def _read_labels(path: Path, load_label_raster):
    if path.suffix.lower() in (".tif", ".tiff"):
        import rasterio

        from ..io.labels import LabelRaster

        try:
            with rasterio.open(path) as src:
                if src.crs is not None:
                    return (LabelRaster(src.read(1).astype(np.int32), None),
                            (src.transform, src.crs))
        except rasterio.errors.RasterioIOError:
            pass
    return load_label_raster(path), None


@world_app.command("from-map")
def world_from_map_cmd(
    semantic_map: Path = typer.Argument(..., help="A semantic map (MAP.npz from `survey map` "
                                        "or `map build`)."),
    out: Path = typer.Option(..., "--out", "-o"),
    concentrations: str = typer.Option(
        "", help="Target concentration per topic: comma-separated values in topic order, or "
        "NAME=VALUE pairs (the others 0.02), e.g. 'topic3=0.25'."),
    seed: int = typer.Option(1, min=0),
) -> None:
    """A world whose habitats are a surveyed map's topics, on the map's own grid, so that
    `mission run --world OUT --semantic-map MAP` simulates adaptive missions on your site.
    Cells the survey never saw take the nearest seen cell's topic; targets are drawn per
    topic at the concentrations given.  The survey's geographic reference goes with it.

    Example: reefscout world from-map maps/dive/map --concentrations topic2=0.3 -o worlds/dive
    """
    import json

    from scipy import ndimage

    from ..field.geo import GeoFrame
    from ..io import load_semantic_map, write_json
    from ..runinfo import run_metadata
    from ..world import HabitatClass, save_world, world_from_labels
    from ..world.preview import save_previews

    smap = load_semantic_map(semantic_map)
    if not smap.observed.any():
        raise InputError(f"semantic map {semantic_map} observed no cell")
    lab = smap.labels()
    _, (ri, ci) = ndimage.distance_transform_edt(~smap.observed, return_indices=True)
    lab = lab[ri, ci]  # unobserved cells: the nearest observed cell's topic
    used = np.unique(lab)
    names = list(smap.topic_names or [f"topic {k}" for k in range(smap.n_topics)])
    conc = _concentrations(concentrations, names)
    absent = [names[k] for k in range(len(names)) if conc[k] != 0.02 and k not in used]
    if absent:
        raise InputError(f"--concentrations names {absent}, which label no cell of the map; "
                         f"the topics on it are {[names[k] for k in used]}")
    textures = ["sand", "reef", "rock", "seagrass", "anomaly"]
    remap = np.full(smap.n_topics, -1)
    remap[used] = np.arange(len(used))
    classes = [HabitatClass(names[k], 0.0, 1.0, 0.3 * (i > 0), conc[k],
                            textures[i % len(textures)]) for i, k in enumerate(used)]
    g = smap.grid
    world = world_from_labels(remap[lab], g.cell_m, classes, seed, name=Path(out).name,
                              cell_m=g.cell_m)
    meta_path = Path(str(semantic_map)).with_suffix("").parent / "meta.json"
    geo = GeoFrame.local()
    if meta_path.exists():
        geo = GeoFrame.from_dict(json.loads(meta_path.read_text()).get("geo"))
    world = dataclasses.replace(world, origin_xy=tuple(g.origin_xy),
                                meta={**world.meta, "geo": geo.to_dict(),
                                      "semantic_map": str(semantic_map)})
    save_world(world, out)
    write_json(out / "meta.json", run_metadata(seed, {"semantic_map": str(semantic_map),
                                                      "classes": [c.name for c in classes],
                                                      "concentrations": conc}))
    _print_world(world, out, save_previews(world, out / "previews"))


def _concentrations(text: str, names: list[str]) -> list[float]:
    """``--concentrations``: values in label order, or NAME=VALUE pairs (others 0.02)."""
    k = len(names)
    if not text.strip():
        return [0.02] * k
    items = [t.strip() for t in text.split(",") if t.strip()]
    if all("=" in t for t in items):
        conc = [0.02] * k
        for name, v in parse_name_values(text, "--concentrations").items():
            if name not in names:
                raise InputError(f"--concentrations names {name!r}; the classes are "
                                 f"{names}")
            conc[names.index(name)] = v
    else:
        try:
            conc = [float(t) for t in items]
        except ValueError:
            raise InputError(f"--concentrations {text!r}: expected numbers or NAME=VALUE "
                             "pairs") from None
    if len(conc) != k:
        raise InputError(f"{len(conc)} concentrations for {k} classes {names}; expected one "
                         "each, or NAME=VALUE pairs")
    if not all(0 <= c <= 1 for c in conc):
        raise InputError(f"--concentrations {conc}; expected values in [0, 1]")
    return conc


def _print_world(world, out: Path, files: list[Path]) -> None:
    t = Table(title=f"world {world.config.name} -> {out}")
    tc = world.meta.get("target_class")  # a mosaic's: the targets are a class, not drawn
    for c in ("class", "area", "target concentration" if tc is None else "targets"):
        t.add_column(c)
    frac = world.fractions.reshape(-1, world.n_classes).mean(axis=0)
    for i, c in enumerate(world.config.classes):
        t.add_row(c.name, f"{frac[i]:.1%}", f"{c.target_concentration:g}" if tc is None
                  else "the target class" if i == tc else "")
    Console().print(t)
    console.print(f"{world.grid.rows} x {world.grid.cols} cells of {world.grid.cell_m} m, "
                  f"{int(world.targets.sum())} targets; previews: "
                  + ", ".join(str(f) for f in files))
    _note_mission_reach(world.grid)


def _note_mission_reach(grid) -> None:
    """Say so when a default mission can enter under 5 % of the site's cells (its path
    length over the cell size, one cell per step): a label map at too large a --pixel-m
    makes a site that a mission barely enters (the presets: 14-39 %)."""
    from ..explore.config import MissionConfig

    cfg = MissionConfig()
    reach, n = int(cfg.duration_s * cfg.speed_mps / grid.cell_m), grid.rows * grid.cols
    if reach < 0.05 * n:
        console.print(f"[yellow]note:[/] a default mission ({cfg.duration_s:g} s at "
                      f"{cfg.speed_mps:g} m/s) enters at most {reach} of these {n} cells "
                      f"({100 * reach / n:.1f} %); a smaller --pixel-m, a crop of the map or "
                      "a longer mission (--duration-s) covers more of it")


#: the highest camera ``world render`` flies (m above the sea floor)
MAX_ALTITUDE_M = 100.0


@world_app.command("render")
def world_render(
    world_dir: Path = typer.Argument(..., help="A folder written by `world generate`."),
    out: Path = typer.Option(..., "--out", "-o", help="Frame folder to write."),
    frames: int = typer.Option(50, help="Number of frames along a lawnmower survey."),
    water: str = typer.Option("coastal", help="clear, coastal, hard or turbid."),
    altitude: float = typer.Option(2.5, help="Camera altitude above the sea floor (m)."),
    spacing: float = typer.Option(2.0, help="Distance between survey legs (m)."),
    width: int = typer.Option(640, min=16, max=MAX_IMAGE_WIDTH, help="Frame width (px)."),
    height: int = typer.Option(480, min=16, max=MAX_IMAGE_WIDTH, help="Frame height (px)."),
    hfov: float = typer.Option(60.0, help="Horizontal field of view (degrees)."),
    seed: int = typer.Option(0, min=0, help="Seed of the sensor noise."),
) -> None:
    """Render camera frames along a lawnmower path, with ground truth, into a frame folder.

    Example: reefscout world render worlds/tektite1 --frames 100 --out frames/tektite1
    """
    from .._validate import positive_float, positive_int
    from ..camera import CameraIntrinsics
    from ..io import FrameWriter, write_json
    from ..runinfo import run_metadata
    from ..world import Renderer, load_world, survey_trajectory

    positive_int(frames, "--frames")
    positive_float(spacing, "--spacing")
    if not (np.isfinite(altitude) and 0 < altitude <= MAX_ALTITUDE_M):
        raise InputError(f"--altitude {altitude}; expected 0 to {MAX_ALTITUDE_M:g} m above the "
                         "sea floor (a camera sees nothing of it from much higher)")
    world = load_world(world_dir)
    intr = CameraIntrinsics.from_fov(width, height, hfov)
    renderer = Renderer(world, water, intr)
    traj = survey_trajectory(world, frames, altitude_m=altitude, spacing_m=spacing)
    rng = np.random.default_rng(seed)
    params = {"world": str(world_dir), "frames": frames, "water": water, "altitude_m": altitude,
              "spacing_m": spacing, "intrinsics": intr.to_dict()}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "meta.json", run_metadata(seed, params))
    shown = []
    with FrameWriter(out, meta={"world": str(world_dir), "water": renderer.water.to_dict()}) as w, \
            progress_bar() as prog:
        task = prog.add_task("rendering", total=len(traj))
        for i in range(len(traj)):
            f = renderer.render(traj.pose(i), rng, timestamp_s=float(traj.t_s[i]))
            w.write(f)
            if i % max(1, len(traj) // 4) == 0 and len(shown) < 4:
                shown.append(f)
            prog.advance(task)
    _contact_sheet(shown, out / "preview.png")
    console.print(f"wrote {len(traj)} frames to {out} (preview: {out / 'preview.png'})")


def _contact_sheet(frames, path: Path) -> None:
    from .._plot import pyplot

    plt = pyplot()

    if not frames:
        return
    fig, axes = plt.subplots(3, len(frames), figsize=(3.2 * len(frames), 7.5), squeeze=False)
    for j, f in enumerate(frames):
        axes[0, j].imshow(f.image)
        axes[0, j].set_title(f"t = {f.timestamp_s:.0f} s: measured I")
        axes[1, j].imshow(f.truth.J)
        axes[1, j].set_title("true colour J")
        axes[2, j].imshow(f.range_m, cmap="viridis")
        axes[2, j].set_title(f"range {f.range_m[f.valid].min():.1f}-"
                             f"{f.range_m[f.valid].max():.1f} m")
        for a in axes[:, j]:
            a.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
