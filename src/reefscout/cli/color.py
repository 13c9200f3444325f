"""``reefscout color``: DeepSeeColor colour correction (thesis ch. 4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from ..errors import InputError
from ._common import console, progress_bar, reporting

color_app = typer.Typer(help="Underwater colour correction (DeepSeeColor, thesis ch. 4).",
                        no_args_is_help=True)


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
    threads: int = typer.Option(1, help="torch CPU threads (1: measured fastest beside other "
                                "work; more only on an idle many-core machine)."),
    seed: int = typer.Option(0),
) -> None:
    """Correct one image with DeepSeeColor.

    Example: reefscout color correct img.png depth.tif -o corrected.png --resample
    """
    from .._validate import positive_int
    from ..color import DeepSeeColor
    from ..errors import UnsupportedFormatError
    from ..io import load_frame, save_image
    from ..io.images import IMAGE_SUFFIXES

    # refuse what would fail only after the fit
    iters = positive_int(iters, "--iters")
    threads = positive_int(threads, "--threads")
    if not save_intermediates and out.suffix.lower() not in IMAGE_SUFFIXES:
        raise UnsupportedFormatError(f"-o {out}: expected an image file ending in "
                                     f"{', '.join(IMAGE_SUFFIXES)} (or a folder with "
                                     "--save-intermediates)")
    frame = load_frame(image, range_map, resample="nearest" if resample else None)
    dsc = (DeepSeeColor.from_json(params, device=device, threads=threads) if params else
           DeepSeeColor(device=device, rng=np.random.default_rng(seed), threads=threads))
    with progress_bar() as prog:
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
    from ..color import DeepSeeColor
    from ..io import FrameFolder, load_frame, save_image
    from ..io.images import IMAGE_SUFFIXES
    from ..io.ranges import RANGE_SUFFIXES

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
    with progress_bar() as prog:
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
    from ..experiments.color import EXPERIMENTS

    names = list(EXPERIMENTS) if name == "all" else [name]
    for n in names:
        if n not in EXPERIMENTS:
            raise InputError(f"unknown experiment {n!r}; expected one of {list(EXPERIMENTS)} "
                             "or all")
        with reporting(f"color {n}") as say:
            folder = EXPERIMENTS[n](out / n, seed=seed, quick=quick,
                                    progress=lambda msg, n=n, say=say: say(f"color {n}: {msg}"))
        console.print((folder / "table.md").read_text())
