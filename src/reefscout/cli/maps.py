"""``reefscout map``: unsupervised semantic maps (thesis ch. 2.2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from ..errors import InputError
from ._common import (
    CLUSTER_HELP,
    check_cluster,
    console,
    print_results,
    progress_bar,
    reporting,
    written_atomically,
)

map_app = typer.Typer(help="Unsupervised semantic maps (online spatiotemporal topic model).",
                      no_args_is_help=True)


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
    vocab: Path | None = typer.Option(None, help="ORB vocabulary (`reefscout vocab build`; "
                                      "default the shipped one)."),
    seed: int = typer.Option(0, min=0),
) -> None:
    """Build a semantic map online from a world survey or a frame folder.

    Example: reefscout map build --world worlds/booby1 --out maps/booby1
    """
    from .._validate import positive_float, positive_int
    from ..grid import GridSpec
    from ..io import FrameFolder, save_semantic_map
    from ..semantics import TopicModel
    from ..world import Renderer, load_world, survey_trajectory

    if (world is None) == (frames is None):
        raise InputError("give exactly one of --world DIR or --frames DIR")
    positive_float(budget, "--budget", allow_zero=True)
    positive_int(n_frames, "--n-frames")
    if sweeps is not None:
        positive_int(sweeps, "--sweeps")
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
    from ..semantics.model import default_extractor
    from ..semantics.vocabulary import load_vocabulary

    model = TopicModel(grid, rng=np.random.default_rng(seed),
                       extractor=default_extractor(grid, load_vocabulary(vocab)) if vocab
                       else None)
    with progress_bar() as prog:
        task = prog.add_task("mapping", total=len(source))
        for get in source:
            model.observe(get())
            model.refine(budget, max_sweeps=sweeps)
            prog.advance(task)
    smap = model.semantic_map(truth, names)
    save_semantic_map(out, smap)
    model.save(Path(str(out) + "_model"))
    from ..experiments.map_figure import map_figure

    map_figure(smap, Path(str(out) + ".png"))
    msg = f"{model.n_topics} topics ({model.n_significant_topics()} with >= 1% of words)"
    if truth is not None:
        from ..semantics.metrics import ami

        obs = smap.observed
        msg += f"; AMI against ground truth {ami(truth[obs], smap.labels()[obs]):.3f}"
    console.print(f"wrote {out}.npz + .json (the map), {out}.png (a figure) and "
                  f"{out}_model.npz + .json (the topic model, for `reefscout fuse maps`): {msg}")


@map_app.command("segment")
def map_segment(
    images: list[Path] = typer.Argument(..., help="Photos (PNG/JPEG/TIFF) or folders of them."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder."),
    labels: list[Path] | None = typer.Option(None, "--labels", help="Human label masks, paired "
                                             "with the photos by name (grey class indices or "
                                             "colour-coded); repeatable, or a folder."),
    width: int = typer.Option(480, help="Photos are resized to this many pixels wide."),
    cell_m: float = typer.Option(0.08, help="Cell size (m) of the assumed 2 m, 60 degree view."),
    vocab: Path | None = typer.Option(None, help="ORB vocabulary (`reefscout vocab build`; "
                                      "default the shipped one)."),
    seed: int = typer.Option(0, min=0),
    lda: bool = typer.Option(True, "--lda/--no-lda", help="Also fit the LDA baseline "
                             "(~90 % of the time per photo)."),
) -> None:
    """Score the topic model on your own photos: each photo mapped alone (a 60 degree camera 2 m
    above a flat floor), an overlay per photo beside k-means (CIELAB) and LDA on the same
    cells, and with label masks the AMI of each against them.

    Example: reefscout map segment photos/*.jpg --labels masks/ -o results/segment
    """
    from .._validate import image_width, positive_float
    from ..experiments.output import ExperimentOutput
    from ..io.images import image_files
    from ..io.pairing import pair_by_name, split_masks
    from ..semantics.vocabulary import load_vocabulary

    image_width(width, "--width")
    vocabulary = load_vocabulary(vocab)
    positive_float(cell_m, "--cell-m")
    images = image_files(images, "photos")
    masks: dict = {}
    if labels:
        # photos and masks may share a folder: plot.png and plot_label.png
        images, files = split_masks(images, image_files(labels, "label masks"))
        if not images:
            raise InputError("every file given as a photo is a label mask (a label word, "
                             "e.g. _label or mask_, in its name); give the photos too")
        masks = dict(pair_by_name(images, files, what="label mask", every_image=False))
        for photo, mask in masks.items():  # a mask of another photo's shape: refused before
            _check_mask_size(photo, mask)  # any photo is segmented
    with written_atomically(out, folder=True) as tmp:  # a photo that fails leaves no folder
        _segment_all(ExperimentOutput(tmp, "map-segment", seed, {
            "width": width, "cell_m": cell_m, "images": [str(p) for p in images],
            "vocab": vocab and str(vocab), "lda": lda}), images, masks, seed=seed,
            width=width, cell_m=cell_m, vocabulary=vocabulary, lda=lda)
    print_results(out)


def _check_mask_size(photo: Path, mask: Path) -> None:
    """Refuse (``ShapeError``) a label mask whose size cannot be its photo's, from the two
    files' headers; files whose header Pillow cannot read are checked when they are loaded."""
    from PIL import Image, UnidentifiedImageError

    from ..experiments.segment import check_mask_shape

    try:
        with Image.open(photo) as a, Image.open(mask) as b:
            (w, h), (mw, mh) = a.size, b.size
    except (OSError, UnidentifiedImageError, ValueError):
        return
    check_mask_shape((mh, mw), (h, w), f"label mask {mask.name} of {photo.name}")


def _segment_all(exp, images, masks, *, seed, width, cell_m, vocabulary, lda=True) -> None:
    """:func:`map_segment`'s work, into ``exp``: each photo segmented, its overlay and row, the
    table with the mean AMI of each method over the labelled photos."""
    from ..experiments.output import mean_half
    from ..experiments.segment import check_mask, overlay_figure, segment_image
    from ..io import load_image, load_label_raster

    with progress_bar() as prog:
        task = prog.add_task("segmenting", total=len(images))
        for p in images:
            image = load_image(p)
            mask = None
            if p in masks:
                mask = check_mask(load_label_raster(masks[p]).labels, image.shape[:2],
                                  name=f"label mask {masks[p].name} of {p.name}")
            res = segment_image(image, mask, seed=seed, width=width, cell_m=cell_m,
                                vocabulary=vocabulary, lda=lda)
            if res.mask is not None and res.ami["topic model"] is None:
                console.print(f"[yellow]warning:[/] label mask {masks[p].name} of {p.name} "
                              "has one class: nothing to score, the photo is segmented only")
            overlay_figure(p.name, res, exp.figure_path(f"{p.stem}_overlay.png"))
            exp.add(image=p.name, topics=len(np.unique(res.topics[res.topics >= 0])),
                    words=res.n_words, **{f"AMI {k}": v for k, v in res.ami.items()})
            prog.advance(task)
    rows = exp.rows
    notes = "One fresh topic model per photo (issue #26's protocol); baselines on its cells."
    scored = [r for r in rows if r["AMI topic model"] is not None]
    if scored:
        summary = []
        for k in ("topic model", "k-means (CIELAB)", "LDA"):
            vals = [r[f"AMI {k}"] for r in scored if r[f"AMI {k}"] is not None]
            if not vals:  # --no-lda
                continue
            m, half = mean_half(vals)
            summary.append(f"{k} {m:.3f}" + (f" +- {half:.3f}" if len(scored) > 1 else ""))
        notes += (f" Mean AMI over {len(scored)} labelled photos (+- the 95 % interval): "
                  + "; ".join(summary) + ".")
    exp.save("Segmentation of photos", notes=notes)


@map_app.command("reproduce")
def map_reproduce(
    out: Path = typer.Option(Path("results/semantics/mapping"), "--out", "-o"),
    quick: bool = typer.Option(False),
    seed: int = typer.Option(0, min=0),
    cluster: str | None = typer.Option(None, callback=check_cluster, help=CLUSTER_HELP),
    sampler_seeds: int | None = typer.Option(None, min=1, help="Sampler (and baseline) seeds per "
                                             "world, averaged (default 3; 1 with --quick)."),
) -> None:
    """AMI of online maps vs LDA / k-means, raw vs DeepSeeColor-corrected frames.

    Example: reefscout map reproduce --out results/semantics/mapping
    """
    from ..experiments.semantics import run_mapping, segment_real_frames

    with reporting("mapping surveys") as say:
        folder = run_mapping(out, seed=seed, quick=quick, cluster=cluster,
                             sampler_seeds=sampler_seeds, progress=lambda m: say(f"mapping: {m}"))
        say("segmenting the real frames in ../shared/data")
        real = segment_real_frames(out / "real_frames", seed=seed)
    print_results(folder)
    print_results(real)
