"""The ``reefscout`` command line (typer + rich)."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from . import __version__
from .errors import InputError

app = typer.Typer(help="reefscout: human-in-the-loop adaptive visual exploration for "
                       "underwater robots.", no_args_is_help=True, add_completion=False)
world_app = typer.Typer(help="Synthetic reef worlds: generate, render frames.",
                        no_args_is_help=True)
app.add_typer(world_app, name="world")
color_app = typer.Typer(help="Underwater colour correction (DeepSeeColor, thesis ch. 4).",
                        no_args_is_help=True)
app.add_typer(color_app, name="color")
map_app = typer.Typer(help="Unsupervised semantic maps (online spatiotemporal topic model).",
                      no_args_is_help=True)
app.add_typer(map_app, name="map")
olp_app = typer.Typer(help="Online-learning library experiments (thesis ch. 5).",
                      no_args_is_help=True)
app.add_typer(olp_app, name="olp")
fuse_app = typer.Typer(help="Fuse several robots' topic maps (CLEAR, thesis ch. 3).",
                       no_args_is_help=True)
app.add_typer(fuse_app, name="fuse")
mission_app = typer.Typer(help="Adaptive exploration missions with a simulated supervisor "
                               "(thesis ch. 6).", no_args_is_help=True)
app.add_typer(mission_app, name="mission")
console = Console(stderr=True)


def _progress() -> Progress:
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeRemainingColumn(), console=console)


@app.command()
def info() -> None:
    """Versions, available backends, presets and whether the shared data is present."""
    import numba

    from .world import PRESETS, WATER_TYPES

    t = Table(title=f"reefscout {__version__}")
    t.add_column("item")
    t.add_column("value")
    t.add_row("python", sys.version.split()[0])
    t.add_row("numpy", np.__version__)
    t.add_row("numba", f"{numba.__version__} ({numba.config.NUMBA_NUM_THREADS} threads)")
    try:
        import torch

        dev = "cuda" if torch.cuda.is_available() else "cpu"
        t.add_row("torch", f"{torch.__version__} ({dev})")
    except ImportError:
        t.add_row("torch", "not installed (needed by reefscout.color)")
    try:
        import distributed

        t.add_row("dask distributed", distributed.__version__)
    except ImportError:
        t.add_row("dask distributed", "not installed")
    t.add_row("world presets", ", ".join(
        f"{k} ({v.width_m:g}x{v.height_m:g} m)" for k, v in PRESETS.items()))
    t.add_row("water types", ", ".join(WATER_TYPES))
    from .data import shared_data_dir

    shared = shared_data_dir()
    t.add_row("shared data", str(shared) if shared else "absent (set REEFSCOUT_DATA)")
    Console().print(t)


@world_app.command("generate")
def world_generate(
    out: Path = typer.Option(..., "--out", "-o", help="Folder to write the world into."),
    preset: str = typer.Option("tektite", help="booby (32x30 m), tektite (60x45 m) or small."),
    seed: int = typer.Option(1, help="Random seed."),
    concentration_variation: float = typer.Option(
        0.0, help="s of theta_k(c) = theta_k exp(s g - s^2/2): targets vary across the site."),
    previews: bool = typer.Option(True, help="Write PNG previews."),
) -> None:
    """Generate a synthetic reef world (map files + PNG previews).

    Example: reefscout world generate --preset tektite --seed 1 --out worlds/tektite1
    """
    from .io import write_json
    from .runinfo import run_metadata
    from .world import generate_world, save_world
    from .world import preset as get_preset
    from .world.preview import save_previews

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
    seed: int = typer.Option(1),
    concentrations: str = typer.Option(
        "", help="Comma-separated target concentration per label value (default 0.02 each)."),
) -> None:
    """Build a world whose habitat layout is a label raster, e.g. a TagLab map.

    Example: reefscout world from-labels VOS_label.png --pixel-m 0.01 --out worlds/vos
    """
    from .io import load_label_raster, write_json
    from .runinfo import run_metadata
    from .world import HabitatClass, save_world, world_from_labels
    from .world.preview import save_previews

    raster = load_label_raster(labels)
    k = raster.n_classes
    conc = [float(c) for c in concentrations.split(",")] if concentrations else [0.02] * k
    if len(conc) != k:
        raise InputError(f"{len(conc)} concentrations for {k} label values; expected one each")
    textures = ["sand", "reef", "rock", "seagrass", "anomaly"]
    classes = [HabitatClass(f"class{i}", 0.0, 1.0, 0.3 * (i > 0), conc[i],
                            textures[i % len(textures)]) for i in range(k)]
    world = world_from_labels(raster.labels[::-1], pixel_m, classes, seed,
                              name=labels.stem)  # image row 0 is north
    save_world(world, out)
    write_json(out / "meta.json", run_metadata(seed, {"labels": str(labels),
                                                      "pixel_m": pixel_m,
                                                      "concentrations": conc}))
    _print_world(world, out, save_previews(world, out / "previews"))


def _print_world(world, out: Path, files: list[Path]) -> None:
    t = Table(title=f"world {world.config.name} -> {out}")
    for c in ("class", "area", "target concentration"):
        t.add_column(c)
    frac = world.fractions.reshape(-1, world.n_classes).mean(axis=0)
    for i, c in enumerate(world.config.classes):
        t.add_row(c.name, f"{frac[i]:.1%}", f"{c.target_concentration:g}")
    Console().print(t)
    console.print(f"{world.grid.rows} x {world.grid.cols} cells of {world.grid.cell_m} m, "
                  f"{int(world.targets.sum())} targets; previews: "
                  + ", ".join(str(f) for f in files))


@world_app.command("render")
def world_render(
    world_dir: Path = typer.Argument(..., help="A folder written by `world generate`."),
    out: Path = typer.Option(..., "--out", "-o", help="Frame folder to write."),
    frames: int = typer.Option(50, help="Number of frames along a lawnmower survey."),
    water: str = typer.Option("coastal", help="clear, coastal, hard or turbid."),
    altitude: float = typer.Option(2.5, help="Camera altitude above the sea floor (m)."),
    spacing: float = typer.Option(2.0, help="Distance between survey legs (m)."),
    width: int = typer.Option(640),
    height: int = typer.Option(480),
    hfov: float = typer.Option(60.0, help="Horizontal field of view (degrees)."),
    seed: int = typer.Option(0, help="Seed of the sensor noise."),
) -> None:
    """Render camera frames along a lawnmower path, with ground truth, into a frame folder.

    Example: reefscout world render worlds/tektite1 --frames 100 --out frames/tektite1
    """
    from .camera import CameraIntrinsics
    from .io import FrameWriter, write_json
    from .runinfo import run_metadata
    from .world import Renderer, load_world, survey_trajectory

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
            _progress() as prog:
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
    from ._plot import pyplot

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


@color_app.command("correct")
def color_correct(
    image: Path = typer.Argument(..., help="Image file (PNG/JPEG/TIFF, 8/16 bit, or raw)."),
    range_map: Path = typer.Argument(..., help="Range map (float TIFF/NPY in m, 16-bit PNG mm)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output image, or folder with "
                             "--save-intermediates."),
    iters: int = typer.Option(800, help="Parameter-update iterations."),
    resample: bool = typer.Option(False, help="Resample a range map of another size (nearest)."),
    save_intermediates: bool = typer.Option(
        False, help="Also write direct signal, backscatter, attenuation gain and parameters."),
    params: Path | None = typer.Option(None, help="Start from these parameters (JSON)."),
    device: str = typer.Option("cpu", help="torch device: cpu or cuda."),
    seed: int = typer.Option(0),
) -> None:
    """Correct one image with DeepSeeColor.

    Example: reefscout color correct img.png depth.tif -o corrected.png --resample
    """
    from .color import DeepSeeColor
    from .io import load_frame, save_image

    frame = load_frame(image, range_map, resample="nearest" if resample else None)
    dsc = (DeepSeeColor.from_json(params, device=device) if params else
           DeepSeeColor(device=device, rng=np.random.default_rng(seed)))
    with _progress() as prog:
        task = prog.add_task("fitting", total=iters)
        dsc.fit(frame.image, frame.range_m, valid=frame.valid, iters=iters,
                progress=lambda done, total: prog.update(task, completed=done))
    res = dsc.correct(frame.image, frame.range_m, valid=frame.valid,
                      intermediates=save_intermediates)
    if save_intermediates:
        out.mkdir(parents=True, exist_ok=True)
        save_image(out / "corrected.png", res.J)
        save_image(out / "direct.png", np.clip(res.direct, 0, 1))
        save_image(out / "backscatter.png", np.clip(res.backscatter, 0, 1))
        g = np.log(res.gain) / np.log(dsc.config.max_gain)  # log scale: 1x -> 0, max -> 1
        save_image(out / "attenuation_gain.png", np.clip(g, 0, 1))
        dsc.to_json(out / "parameters.json")
        console.print(f"wrote corrected, direct, backscatter, attenuation_gain and parameters "
                      f"to {out}")
    else:
        save_image(out, res.J)
        console.print(f"wrote {out}")
    w = dsc.water()
    console.print(f"red gain at {frame.range_m[frame.valid].max():.1f} m: "
                  f"{1 / w.attenuation(np.array([frame.range_m[frame.valid].max()]))[0, 0]:.1f}x;"
                  f" lost pixels: {res.lost.any(-1).mean():.1%}")


@color_app.command("stream")
def color_stream(
    folder: Path = typer.Argument(..., help="A frame folder (reefscout world render), or a "
                                  "folder of images with --ranges."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder for the corrected frames."),
    ranges: Path | None = typer.Option(None, help="Folder of range maps, matched to the images "
                                       "in sorted order."),
    first_iters: int = typer.Option(500, help="Iterations on the first frame."),
    iters: int = typer.Option(5, help="Warm-started iterations on each later frame."),
    resample: bool = typer.Option(False, help="Resample range maps of another size."),
    device: str = typer.Option("cpu"),
) -> None:
    """Correct a sequence, warm-starting parameters and optimiser state frame to frame.

    Example: reefscout color stream frames/tektite1 -o corrected/ --iters 5
    """
    from .color import DeepSeeColor
    from .io import FrameFolder, load_frame, save_image
    from .io.images import IMAGE_SUFFIXES
    from .io.ranges import RANGE_SUFFIXES

    if (folder / "folder.json").exists():
        ff = FrameFolder(folder)
        items = [(f"{i:06d}", (lambda i=i: ff[i])) for i in range(len(ff))]
    else:
        if ranges is None:
            raise InputError(f"{folder} is not a frame folder; pass --ranges DIR with one range "
                             "map per image")
        imgs = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        rngs = sorted(p for p in ranges.iterdir() if p.suffix.lower() in RANGE_SUFFIXES)
        if len(imgs) != len(rngs) or not imgs:
            raise InputError(f"{len(imgs)} images in {folder} but {len(rngs)} range maps in "
                             f"{ranges}; expected the same, non-zero number")
        items = [(i.stem, (lambda i=i, r=r: load_frame(
            i, r, resample="nearest" if resample else None))) for i, r in zip(imgs, rngs,
                                                                                strict=True)]
    out.mkdir(parents=True, exist_ok=True)
    dsc = DeepSeeColor(device=device)
    with _progress() as prog:
        task = prog.add_task("correcting", total=len(items))
        for k, (name, get) in enumerate(items):
            f = get()
            dsc.fit(f.image, f.range_m, valid=f.valid, iters=first_iters if k == 0 else iters,
                    resample_every=50 if k == 0 else 0)
            save_image(out / f"{name}.png", dsc.correct(f.image, f.range_m, valid=f.valid).J)
            prog.advance(task)
    dsc.to_json(out / "parameters.json")
    console.print(f"wrote {len(items)} corrected frames to {out}")


@color_app.command("reproduce")
def color_reproduce(
    name: str = typer.Argument("all", help="timing, quality, real or all."),
    out: Path = typer.Option(Path("results/color"), "--out", "-o"),
    quick: bool = typer.Option(False, help="Small sizes for CI."),
    seed: int = typer.Option(0),
) -> None:
    """Reproduce the colour experiments (Tables 4.1-4.3 style) into results folders.

    Example: reefscout color reproduce quality --out results/color
    """
    from .experiments.color import EXPERIMENTS

    names = list(EXPERIMENTS) if name == "all" else [name]
    for n in names:
        if n not in EXPERIMENTS:
            raise InputError(f"unknown experiment {n!r}; expected one of {list(EXPERIMENTS)} "
                             "or all")
        with console.status(f"color {n}") as status:
            folder = EXPERIMENTS[n](out / n, seed=seed, quick=quick,
                                    progress=lambda msg, n=n, s=status: s.update(
                                        f"color {n}: {msg}"))
        console.print((folder / "table.md").read_text())


@map_app.command("build")
def map_build(
    out: Path = typer.Option(..., "--out", "-o", help="Map path (writes MAP.npz, MAP.json, "
                             "MAP.png)."),
    world: Path | None = typer.Option(None, help="A world folder: render a survey of it."),
    frames: Path | None = typer.Option(None, help="A frame folder (e.g. `world render`)."),
    n_frames: int = typer.Option(150, help="Frames to render with --world."),
    water: str = typer.Option("coastal", help="Water type with --world."),
    budget: float = typer.Option(0.03, help="Refinement seconds per frame (wall clock)."),
    sweeps: int | None = typer.Option(None, help="Refine a fixed number of batches per frame "
                                      "instead of --budget seconds: the same map for the "
                                      "same seed on any machine."),
    seed: int = typer.Option(0),
) -> None:
    """Build a semantic map online from a world survey or a frame folder.

    Example: reefscout map build --world worlds/booby1 --out maps/booby1
    """
    from .grid import GridSpec
    from .io import FrameFolder, save_semantic_map
    from .semantics import TopicModel
    from .world import Renderer, load_world, survey_trajectory

    if (world is None) == (frames is None):
        raise InputError("give exactly one of --world DIR or --frames DIR")
    truth = names = None
    if world is not None:
        w = load_world(world)
        grid, truth, names = w.grid, w.cell_labels, w.class_names
        renderer = Renderer(w, water)
        traj = survey_trajectory(w, n_frames)
        noise = np.random.default_rng(seed)
        source = [(lambda i=i: renderer.render(traj.pose(i), noise, float(traj.t_s[i])))
                  for i in range(len(traj))]
    else:
        ff = FrameFolder(frames)
        wdir = ff.meta.get("world")
        if wdir and Path(wdir).exists():
            w = load_world(wdir)
            grid, truth, names = w.grid, w.cell_labels, w.class_names
        else:  # the area the cameras flew over, with a margin for the footprint
            xy = np.array([e["pose"]["translation"][:2] for e in ff.entries if e.get("pose")])
            if xy.size == 0:
                raise InputError(f"frames in {frames} have no poses; expected posed frames")
            lo, hi = xy.min(0) - 4.0, xy.max(0) + 4.0
            grid = GridSpec.from_extent(*(hi - lo), 0.5, tuple(lo))
        source = [(lambda i=i: ff[i]) for i in range(len(ff))]
    model = TopicModel(grid, rng=np.random.default_rng(seed))
    with _progress() as prog:
        task = prog.add_task("mapping", total=len(source))
        for get in source:
            model.observe(get())
            model.refine(budget, max_sweeps=sweeps)
            prog.advance(task)
    smap = model.semantic_map(truth, names)
    save_semantic_map(out, smap)
    model.save(Path(str(out) + "_model"))
    _map_png(smap, Path(str(out) + ".png"))
    msg = f"{model.n_topics} topics ({model.n_significant_topics()} with >= 1% of words)"
    if truth is not None:
        from .experiments.semantics import ami

        obs = smap.observed
        msg += f"; AMI against ground truth {ami(truth[obs], smap.labels()[obs]):.3f}"
    console.print(f"wrote {out}.npz/.json/.png: {msg}")


def _map_png(smap, path: Path) -> None:
    from ._plot import pyplot

    plt = pyplot()

    n = 2 if smap.truth is not None else 1
    fig, axes = plt.subplots(1, n, figsize=(5 * n, 4.5), squeeze=False)
    ext = smap.grid.extent_xy
    axes[0, 0].imshow(np.ma.masked_less(smap.labels(), 0), origin="lower", extent=ext,
                      cmap="tab20", interpolation="nearest")
    axes[0, 0].set_title(f"topics ({smap.n_topics})")
    if smap.truth is not None:
        axes[0, 1].imshow(smap.truth, origin="lower", extent=ext, cmap="tab10",
                          interpolation="nearest")
        axes[0, 1].set_title("ground truth")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


@map_app.command("reproduce")
def map_reproduce(
    out: Path = typer.Option(Path("results/semantics/mapping"), "--out", "-o"),
    quick: bool = typer.Option(False),
    seed: int = typer.Option(0),
    cluster: str | None = typer.Option(None, help="Dask scheduler address, e.g. "
                                       "tcp://host:8786."),
    sampler_seeds: int | None = typer.Option(None, help="Sampler (and baseline) seeds per "
                                             "world, averaged (default 3; 1 with --quick)."),
) -> None:
    """AMI of online maps vs LDA / k-means, raw vs DeepSeeColor-corrected frames.

    Example: reefscout map reproduce --out results/semantics/mapping
    """
    from .experiments.semantics import run_mapping, segment_real_frames

    with console.status("mapping surveys") as status:
        folder = run_mapping(out, seed=seed, quick=quick, cluster=cluster,
                             sampler_seeds=sampler_seeds,
                             progress=lambda m, s=status: s.update(f"mapping: {m}"))
        console.print((folder / "table.md").read_text())
        status.update("segmenting the real frames in ../shared/data")
        real = segment_real_frames(out.parent / "real_frames", seed=seed)
    console.print((real / "table.md").read_text())


@olp_app.command("reproduce")
def olp_reproduce(
    name: str = typer.Argument(..., help="table-5.11, table-5.12, table-5.13, table-5.14, "
                               "two-arm, gauss-5, beta-10, bai, samples, trial or pricing."),
    out: Path = typer.Option(Path("results/olp"), "--out", "-o"),
    trials: int | None = typer.Option(None, help="Trials (default: the thesis' count)."),
    quick: bool = typer.Option(False, help="Few trials (and shorter sweeps) for a smoke run."),
    seed: int = typer.Option(0),
    cluster: str | None = typer.Option(None, help="Dask scheduler address."),
) -> None:
    """Reproduce a table or figure of thesis ch. 5 (EBRM and baselines) with 95 % intervals.

    Example: reefscout olp reproduce table-5.11 --trials 2000
    """
    from .experiments.olp import EXPERIMENTS, run_experiment

    if name not in EXPERIMENTS:
        raise InputError(f"unknown experiment {name!r}; expected one of {list(EXPERIMENTS)}")
    with console.status(f"olp {name}") as status:
        folder = run_experiment(name, out / name, seed=seed, trials=trials, quick=quick,
                                cluster=cluster, progress=lambda m, s=status: s.update(m))
    console.print((folder / "table.md").read_text())
    figs = sorted((folder / "figures").glob("*.png"))
    if figs:
        console.print(f"figures: {', '.join(str(f) for f in figs)}")


@app.command()
def demo(
    out: Path = typer.Option(Path("demo-output"), "--out", "-o"),
    seed: int = typer.Option(0, help="Mission seed."),
    world: str = typer.Option("booby", help="World preset."),
    duration_s: float = typer.Option(1500.0, help="Mission duration T (s)."),
    bandwidth_kbps: float = typer.Option(3.3, help="Acoustic link bandwidth (kbit/s)."),
) -> None:
    """One end-to-end mission: rendered frames -> DeepSeeColor -> online topic model -> EBRM
    queries to a simulated supervisor -> hotspot plans, beside the pre-planned survey.

    Example: reefscout demo --out demo-output
    """
    from .experiments.demo import run_demo

    with _progress() as prog:
        task = prog.add_task("mission time (s)", total=duration_s)
        summary = run_demo(out, seed=seed, world=world, duration_s=duration_s,
                           bandwidth_kbps=bandwidth_kbps,
                           progress=lambda t, T: prog.update(task, completed=t))
    gain = 100 * (summary["found"] - summary["survey_found"]) / max(summary["survey_found"], 1)
    t = Table(title="reefscout demo")
    t.add_column("item")
    t.add_column("value")
    for k, v in (("targets found (adaptive)", summary["found"]),
                 ("targets found (pre-planned survey)", summary["survey_found"]),
                 ("improvement", f"{gain:+.1f} %"),
                 ("queries sent / answered", f"{summary['queries']} / {summary['labels']}"),
                 ("frames processed", summary["frames"]), ("topics learned", summary["topics"]),
                 ("map AMI vs ground truth", f"{summary['ami']:.3f}"),
                 ("wall time", f"{summary['wall_s']:.0f} s"),
                 ("report", f"{summary['folder']}/report.md")):
        t.add_row(k, str(v))
    Console().print(t)


@app.command()
def serve(
    world: str = typer.Option("booby", help="World preset of the first mission."),
    bandwidth_kbps: float = typer.Option(3.3, help="Acoustic link bandwidth (kbit/s)."),
    host: str = typer.Option("127.0.0.1", help="Interface to listen on (loopback by default)."),
    port: int = typer.Option(8765),
    db: Path = typer.Option(Path("reefscout-supervisor.sqlite"), help="SQLite database."),
    speed: float = typer.Option(20.0, help="Simulated seconds per wall-clock second."),
    token: str | None = typer.Option(None, envvar="REEFSCOUT_TOKEN",
                                     help="Labelling token (default: a new random one)."),
    new_mission: bool = typer.Option(True, help="Start a mission if none is running."),
) -> None:
    """Serve the supervisor's web page: watch missions and answer the robots' queries.

    Running missions in the database are resumed (no answered label is lost).
    Example: reefscout serve --world tektite --bandwidth-kbps 1.65 --port 8765
    """
    import uvicorn

    from .supervisor.app import NewMission, Supervisor, create_app

    sup = Supervisor(db, token=token, speed=speed)
    resumed = sup.resume()
    if new_mission and not resumed:
        sup.create(NewMission(name="mission", world=world, bandwidth_kbps=bandwidth_kbps))
    url = f"http://{host}:{port}/"
    console.print(f"supervisor page: {url}?token={sup.token}\n"
                  f"labelling token (shown once): {sup.token}\n"
                  f"resumed missions: {resumed or 'none'}; database: {db}")
    try:
        uvicorn.run(create_app(sup), host=host, port=port, log_level="warning")
    finally:
        sup.shutdown()


@fuse_app.command("maps")
def fuse_maps(
    models: list[Path] = typer.Argument(..., help="Topic models saved by TopicModel.save."),
    method: str = typer.Option("clear", help="clear, hungarian-l1/-l2/-cosine or id."),
    similarity: str = typer.Option("cosine", help="cosine or overlap (CLEAR)."),
    threshold: str = typer.Option("0.75", help="Similarity threshold sigma, or 'auto'."),
    ordinal_sigma: float | None = typer.Option(None, help="Blur (bins) of hue/intensity "
                                               "words before topics are compared; 0 = bin "
                                               "by bin (default: fusion.ORDINAL_SIGMA, 2)."),
    out: Path = typer.Option(Path("fused"), "--out", "-o"),
) -> None:
    """Match the robots' topics and write the fused map (NPZ + PNG + JSON).

    Example: reefscout fuse maps r1.npz r2.npz r3.npz --threshold auto -o fused/
    """
    from .fusion import RobotMap, fuse, shared_bytes
    from .fusion.fuse import ORDINAL_SIGMA
    from .io.files import write_json
    from .semantics import TopicModel

    thr: float | str = threshold if threshold == "auto" else float(threshold)
    ordinal_sigma = ORDINAL_SIGMA if ordinal_sigma is None else ordinal_sigma
    robots = [RobotMap.from_topic_model(TopicModel.load(m)) for m in models]
    res = fuse(robots, method=method, similarity=similarity, threshold=thr,
               ordinal_sigma=ordinal_sigma)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "fused.npz", labels=res.labels, descriptors=res.descriptors)
    write_json(out / "fusion.json", {"method": method, "similarity": similarity,
                                     "threshold": res.threshold,
                                     "ordinal_sigma": ordinal_sigma,
                                     "correspondences": [c.tolist() for c in
                                                         res.correspondences],
                                     "shared_bytes": [shared_bytes(r) for r in robots],
                                     "models": [str(m) for m in models]})
    from ._plot import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.imshow(np.ma.masked_less(res.labels, 0), origin="lower", cmap="tab20",
              interpolation="nearest")
    ax.set_title(f"fused map: {res.descriptors.shape[0]} global topics ({method})")
    fig.savefig(out / "fused.png", dpi=110)
    plt.close(fig)
    console.print(f"{len(robots)} robots -> {res.descriptors.shape[0]} global topics "
                  f"(threshold {res.threshold:.3f}); wrote {out}/fused.npz, fused.png")


@fuse_app.command("reproduce")
def fuse_reproduce(
    out: Path = typer.Option(Path("results/fusion"), "--out", "-o"),
    quick: bool = typer.Option(False, help="320 px frames, 25 per robot, one repeat."),
    repeats: int | None = typer.Option(None, help="Repeats (thesis: 24)."),
    frames: int | None = typer.Option(None, help="Frames per robot (thesis: 250)."),
    seed: int = typer.Option(0),
    environments: str = typer.Option("1,2", help="Which environments (1, 2 or 1,2)."),
    k_max: int | None = typer.Option(None, help="Topic cap of every robot's model, the "
                                     "single robot's too (default 8, the thesis' Sunshine "
                                     "maps: K = 8)."),
    cluster: str | None = typer.Option(None, help="Dask scheduler address."),
    fresh: bool = typer.Option(False, "--fresh", help="Discard the robot maps kept in "
                               "OUT/jobs.sqlite (an interrupted run resumes from them) and "
                               "start again."),
) -> None:
    """Table 3.1 / Figs. 3.5, 3.7: AMI of fused maps vs robots, CLEAR vs baselines.

    Example: reefscout fuse reproduce --quick
    """
    from .experiments.fusion import run_fusion

    envs = tuple(int(e) for e in _parse_list(environments, ("1", "2"), "environments"))
    with console.status("mapping and fusing") as status:
        folder = run_fusion(out, seed=seed, quick=quick, repeats=repeats, frames=frames,
                            environments=envs, cluster=cluster, fresh=fresh,
                            **({} if k_max is None else {"k_max": k_max}),
                            progress=lambda m, s=status: s.update(m))
    console.print((folder / "table.md").read_text()[-3000:])


def _parse_list(text: str, allowed, what: str) -> list:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise InputError(f"{what} {bad or text!r} not recognised; expected a comma-separated "
                         f"list of {list(allowed)}")
    return items


_PRIOR_HELP = ("alpha0,beta0 of the Beta prior on every class's target concentration "
               "(Eqs. 6.4.4-6.4.6); default 1,1 (flat).")
_IMAGE_TARGETS_HELP = ("W,H: image footprint in m; a cell is a target when sea fans cover "
                       ">= 5 % of its image (the thesis' labels, Sec. 6.5.1), e.g. 2.9,2.2 "
                       "(2.5 m altitude, 60 deg FOV).")


def _parse_pair(text: str | None, what: str, example: str) -> tuple[float, float] | None:
    """``"a,b"`` -> two finite positive floats; ``None`` stays ``None``."""
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{what} {text!r} not recognised; expected two comma-separated "
                         f"positive numbers such as '{example}'") from None
    if not (a > 0 and b > 0 and np.isfinite(a) and np.isfinite(b)):
        raise InputError(f"{what} {text!r}; expected two finite numbers > 0")
    return a, b


def _parse_prior(text: str | None) -> tuple[float, float]:
    """``"alpha0,beta0"`` of the Beta prior (Eqs. 6.4.4-6.4.6); ``None``: the mission default."""
    from .explore.mission import MissionConfig

    pair = _parse_pair(text, "prior alpha0,beta0", "1,1")
    return MissionConfig.prior if pair is None else pair


@mission_app.command("run")
def mission_run(
    world: str = typer.Option("tektite", help="World preset or a folder from `world generate`."),
    world_seed: int = typer.Option(2023, help="Seed for a preset world."),
    mission: str = typer.Option("search", help="search or sample."),
    duration_s: float = typer.Option(1500.0, help="Mission duration T in seconds."),
    selector: str = typer.Option("ebrm", help="ebrm, recent, diversity or every."),
    bandwidth_kbps: float = typer.Option(3.3, help="Acoustic link bandwidth in kbit/s."),
    predictor: str = typer.Option("knn", help="knn or oracle."),
    seed: int = typer.Option(0, help="Mission seed (start cell, query candidates)."),
    prior: str | None = typer.Option(None, help=_PRIOR_HELP),
    image_targets: str | None = typer.Option(None, help=_IMAGE_TARGETS_HELP),
    out: Path = typer.Option(Path("results/mission"), "--out", "-o"),
) -> None:
    """Run one mission beside the pre-planned survey and write a report (PNG + JSON log).

    Example: reefscout mission run --world tektite --bandwidth-kbps 1.65 --selector ebrm
    """
    from .experiments.mission_report import load_world, write_mission_report
    from .explore.mission import MissionConfig, run_mission, survey_baseline

    w = load_world(world, world_seed)
    cfg = MissionConfig(mission=mission, duration_s=duration_s, selector=selector,
                        predictor=predictor, bandwidth_bps=bandwidth_kbps * 1000,
                        prior=_parse_prior(prior),
                        image_targets=_parse_pair(image_targets, "image footprint", "2.9,2.2"))
    with console.status("simulating the mission"):
        res = run_mission(w, cfg, np.random.default_rng(seed))
        base = survey_baseline(w, cfg, np.random.default_rng(seed))
    folder = write_mission_report(out, w, cfg, res, base, seed=seed)
    gain = 100 * (res.found - base.found) / max(base.found, 1)
    console.print(f"targets: adaptive {res.found}, survey {base.found} ({gain:+.1f} %); "
                  f"{len(res.queries)} queries; report in {folder}")


@mission_app.command("reproduce")
def mission_reproduce(
    what: str = typer.Argument("tables", help="tables (Tables 6.1-6.2), runtime (Figs. "
                               "6.12-6.13) or pipeline (full-pipeline missions over seeds "
                               "against ground-truth semantics)."),
    out: Path = typer.Option(Path("results/explore"), "--out", "-o"),
    missions: int | None = typer.Option(None, help="Missions per table cell (thesis: 1500); "
                                        "for pipeline the number of seeds (default 20)."),
    quick: bool = typer.Option(False, help="8 missions per cell on a subset of cells "
                               "(pipeline: 2 seeds)."),
    worlds: str | None = typer.Option(None, help="Comma-separated world presets (default "
                                      "booby,tektite; pipeline: one, default booby)."),
    predictors: str = typer.Option("knn,oracle", help="knn and/or oracle."),
    kinds: str = typer.Option("search,longer,sample", help="Mission rows."),
    selectors: str | None = typer.Option(None, help="Query selectors (default "
                                         "ebrm,recent,diversity; pipeline: one, default "
                                         "ebrm)."),
    bandwidths_kbps: str | None = typer.Option(None, help="Bandwidths (default "
                                               "13.2,6.6,3.3,1.65,0.825; pipeline: one, "
                                               "default 3.3 as in the demo)."),
    sources: str = typer.Option("pipeline,pipeline-raw,truth", help="pipeline only: "
                                "semantic sources (pipeline = corrected frames, pipeline-raw "
                                "= raw frames, truth = ground-truth classes)."),
    every: bool = typer.Option(True, help="Include the Every Obs. (396 kbit/s) reference "
                               "row (the costliest: a query per observation)."),
    hard: bool = typer.Option(True, "--hard/--soft", help="pipeline only: give the mission "
                              "each cell's most frequent topic (one-hot) or its topic "
                              "proportions."),
    seed: int = typer.Option(0, help="Base seed (pipeline: the first mission seed)."),
    prior: str | None = typer.Option(None, help=_PRIOR_HELP),
    world_seed: int | None = typer.Option(None, help="Seed of the synthetic worlds "
                                          "(default 2023, the thesis' survey year)."),
    n_worlds: int = typer.Option(1, help="Fly each cell's missions over this many worlds "
                                 "(seeds world-seed, world-seed + 1, ...) instead of one."),
    image_targets: str | None = typer.Option(None, help=_IMAGE_TARGETS_HELP),
    cluster: str | None = typer.Option(None, help="Dask scheduler address."),
    fresh: bool = typer.Option(False, "--fresh", help="tables: discard the finished "
                               "missions kept in OUT/tables/jobs.sqlite (an interrupted run "
                               "resumes from them) and start again."),
) -> None:
    """Reproduce the exploration tables or the run-time figures of thesis ch. 6, or measure
    the full pipeline's gain over seeds.

    Tables keep every finished chunk of missions in OUT/tables/jobs.sqlite: run the same
    command again after an interruption, or with more --missions, and only what is missing
    is flown.

    Example: reefscout mission reproduce tables --worlds tektite --predictors knn
    --kinds search --missions 200

    Example: reefscout mission reproduce pipeline --missions 20 --bandwidths-kbps 3.3
    """
    from .experiments.explore import MISSIONS, WORLD_SEED, run_runtime, run_tables, table_cells

    ws = WORLD_SEED if world_seed is None else world_seed
    if what == "runtime":
        folder = run_runtime(out / "runtime", seed=seed)
    elif what == "tables":
        bws = [float(b) * 1000 for b in (bandwidths_kbps or "13.2,6.6,3.3,1.65,0.825")
               .split(",") if b.strip()]
        cells = table_cells(_parse_list(worlds or "booby,tektite", ("booby", "tektite",
                                                                    "small"), "worlds"),
                            _parse_list(predictors, ("knn", "oracle"), "predictors"),
                            _parse_list(kinds, tuple(MISSIONS), "mission kinds"),
                            _parse_list(selectors or "ebrm,recent,diversity",
                                        ("ebrm", "recent", "diversity"), "selectors"),
                            bws, every=every, prior=_parse_prior(prior),
                            image_targets=_parse_pair(image_targets, "image footprint",
                                                      "2.9,2.2"))
        n = missions or (8 if quick else 1500)
        with _progress() as prog:
            task = prog.add_task("missions", total=None)
            folder = run_tables(out / "tables", cells=cells, missions=n, seed=seed,
                                cluster=cluster, world_seed=ws, n_worlds=n_worlds,
                                fresh=fresh,
                                progress=lambda m: prog.update(task, description=m))
    elif what == "pipeline":
        from .experiments.pipeline_missions import SOURCES, run_pipeline_missions

        world = _parse_one(worlds or "booby", ("booby", "tektite", "small"), "world")
        selector = _parse_one(selectors or "ebrm", ("ebrm", "recent", "diversity"),
                              "selector")
        kbps = _parse_one(bandwidths_kbps or "3.3", None, "bandwidth")
        try:
            kbps = float(kbps)
        except ValueError:
            raise InputError(f"bandwidth {kbps!r} is not a number (kbit/s)") from None
        if n_worlds != 1:
            raise InputError("--n-worlds applies to tables; the pipeline missions fly one "
                             "world (pick it with --world-seed)")
        mission = {"prior": _parse_prior(prior)}
        targets_rule = _parse_pair(image_targets, "image footprint", "2.9,2.2")
        if targets_rule is not None:
            mission["image_targets"] = targets_rule
        with _progress() as prog:
            task = prog.add_task("missions", total=None)
            folder = run_pipeline_missions(
                out / "pipeline", seeds=missions or (2 if quick else 20), first_seed=seed,
                world=world, world_seed=ws, bandwidth_kbps=kbps, selector=selector,
                sources=_parse_list(sources, SOURCES, "sources"), cluster=cluster,
                mission=mission, pipeline={"hard": hard},
                progress=lambda m: prog.update(task, description=m))
    else:
        raise InputError(f"unknown target {what!r}; expected 'tables', 'runtime' or "
                         "'pipeline'")
    console.print((folder / "table.md").read_text())


def _parse_one(text: str, allowed, what: str) -> str:
    """Exactly one item of a comma-separated option (``allowed`` None: anything)."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if len(items) != 1 or (allowed is not None and items[0] not in allowed):
        raise InputError(f"{what} {text!r}: expected exactly one"
                         + (f" of {list(allowed)}" if allowed is not None else " value"))
    return items[0]


def main() -> None:
    """Entry point: turns :class:`InputError` into a one-line message and exit code 2."""
    logging.basicConfig(level=logging.WARNING)
    try:
        app()
    except InputError as exc:
        console.print(f"[red]error:[/red] {escape(str(exc))}", soft_wrap=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
