"""``reefscout color``: DeepSeeColor colour correction (thesis ch. 4)."""

from __future__ import annotations

import contextlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import typer

from ..errors import InputError
from ._common import ENCODING_HELP, console, parse_one, print_results, progress_bar, reporting

color_app = typer.Typer(help="Underwater colour correction (DeepSeeColor, thesis ch. 4).",
                        no_args_is_help=True)


DEPTH_KIND_HELP = ("What the range maps hold: 'range' (distance along each pixel's ray, what "
                   "attenuation depends on; what reefscout writes) or 'z' (distance along the "
                   "optical axis: stereo and learned depth; converted with --hfov).")


def _check_dir(path: Path, what: str) -> None:
    if not path.exists():
        raise InputError(f"{what} {path} does not exist")
    if not path.is_dir():
        raise InputError(f"{what} {path} is a file; expected a folder")


@contextlib.contextmanager
def _range_warnings_printed():
    """The library's :class:`~reefscout.errors.ImplausibleRangeWarning` silenced: the commands
    print the same plausibility warnings themselves, once per file, as they load it."""
    import warnings

    from ..errors import ImplausibleRangeWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImplausibleRangeWarning)
        yield


def _range(range_map: Path, *, depth_kind: str, hfov: float, warn: bool = True):
    """``(range_m, valid)`` of a range map file (converted from z-depth when ``depth_kind ==
    'z'``), refusing one without a valid pixel and warning about implausible ranges."""
    from ..camera import CameraIntrinsics
    from ..io import load_range
    from ..pixels import range_warnings

    r, valid = load_range(range_map)
    if not valid.any():
        raise InputError(f"range map {range_map} has no valid pixel (all NaN, zero or "
                         "negative); expected ranges in metres")
    if depth_kind == "z":
        cam = CameraIntrinsics.from_fov(r.shape[1], r.shape[0], hfov)
        r = np.where(valid, cam.z_to_range(r), 0.0).astype(np.float32)
    if warn:
        for w in range_warnings(r, valid, f"range map {range_map.name}"):
            console.print(f"[yellow]warning:[/yellow] {w}")
    return r, valid


def _frame(image: Path, range_map: Path, *, resample: bool, depth_kind: str, hfov: float,
           warn: bool = True):
    """A :class:`~reefscout.frame.Frame` from an image file and its range map (see
    :func:`_range`)."""
    from ..frame import Frame
    from ..io import load_image

    img = load_image(image)
    r, valid = _range(range_map, depth_kind=depth_kind, hfov=hfov, warn=warn)
    return Frame.from_arrays(img, np.where(valid, r, np.nan),
                             resample="nearest" if resample else None)


INTENSITY_HELP = ("The exposure and balance term of Eq. (4.2.9): 'brightness' (the mean over "
                  "channels to 0.5; the balance left to the physics) or 'channel' (every "
                  "channel's mean to 0.5, a grey-world balance: the thesis; better only where "
                  "the scene is grey on average, docs/guide/color.md).")
RESIDUAL_HELP = ("Eq. (4.2.1)'s residual term: 'envelope' (fitted with the dark-pixel "
                 "envelope, not subtracted) or 'subtract' (the thesis; docs/guide/color.md).")
ATTENUATION_HELP = ("The attenuation coefficient: 'constant' per channel (Beer-Lambert) or "
                    "'range' (Eq. 4.2.6, the thesis).  The earlier defaults, better on a "
                    "grey-on-average scene: --attenuation range --residual subtract "
                    "--intensity channel.")
SETTING_DEFAULT = " Default: as in --params, else the library's (DSCConfig)."


def _config_changes(residual: str | None, intensity: str | None,
                    attenuation: str | None = None) -> dict:
    """The ``DSCConfig`` fields given on the command line, checked."""
    changes = {}
    if attenuation is not None:
        changes["attenuation"] = parse_one(attenuation, ("constant", "range"),
                                           "--attenuation")
    if residual is not None:
        changes["residual"] = parse_one(residual, ("subtract", "envelope"), "--residual")
    if intensity is not None:
        changes["intensity"] = parse_one(intensity, ("channel", "brightness"), "--intensity")
    return changes


def _grey_patch(text: str) -> tuple[int, int, int, int]:
    """``--grey-patch X,Y,W,H`` checked as four whole numbers, W and H positive."""
    try:
        x, y, w, h = (int(t) for t in text.split(","))
    except ValueError:
        raise InputError(f"--grey-patch {text!r}; expected X,Y,W,H in whole pixels") from None
    if x < 0 or y < 0 or w < 1 or h < 1:
        raise InputError(f"--grey-patch {text!r}; expected X, Y >= 0 and W, H >= 1")
    return x, y, w, h


def _patch_mask(patch: tuple[int, int, int, int], valid: np.ndarray) -> np.ndarray:
    """The ``(H, W)`` mask of a ``--grey-patch`` rectangle, refused if it leaves the image or
    holds too few pixels with a valid range."""
    x, y, w, h = patch
    if x + w > valid.shape[1] or y + h > valid.shape[0]:
        raise InputError(f"--grey-patch {x},{y},{w},{h} leaves the {valid.shape[1]} x "
                         f"{valid.shape[0]} image")
    m = np.zeros(valid.shape, bool)
    m[y:y + h, x:x + w] = True
    if (m & valid).sum() < 4:
        raise InputError(f"--grey-patch {x},{y},{w},{h} has fewer than 4 pixels with a valid "
                         "range")
    return m


def _model(params: Path | None, changes: dict, **kw):
    """The command's DeepSeeColor: from ``--params`` (its saved settings, with ``changes``
    over them; its attenuation model cannot be changed) or from the library's defaults with
    ``changes``.  ``kw``: :class:`DeepSeeColor` arguments (``from_json`` takes no ``rng``)."""
    from ..color import DeepSeeColor, DSCConfig

    if params is None:
        return DeepSeeColor(DSCConfig(**changes), **kw)
    if not params.is_file():
        raise InputError(f"--params {params} is not a file")
    kw.pop("rng", None)
    dsc = DeepSeeColor.from_json(params, **kw)
    if changes.get("attenuation", dsc.config.attenuation) != dsc.config.attenuation:
        raise InputError(f"--attenuation {changes['attenuation']}: the parameters in "
                         f"{params} are of a {dsc.config.attenuation!r} attenuation model")
    dsc.config = replace(dsc.config, **changes)
    return dsc


def _depth_kind(depth_kind: str, hfov: float) -> str:
    from .._validate import positive_float

    depth_kind = parse_one(depth_kind, ("range", "z"), "--depth-kind")
    if not 0 < positive_float(hfov, "--hfov") < 180:
        raise InputError(f"--hfov {hfov}; expected a field of view in (0, 180) degrees")
    return depth_kind


@color_app.command("correct")
def color_correct(
    image: Path = typer.Argument(..., help="Image file (PNG/JPEG/TIFF, 8/16 bit, or raw)."),
    range_map: Path = typer.Argument(..., help="Range map (float TIFF/NPY in m, 16-bit PNG mm)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output image, or folder with "
                             "--save-intermediates."),
    iters: int = typer.Option(800, help="Parameter-update iterations."),
    resample: bool = typer.Option(False, help="Resample a range map of another size (nearest)."),
    depth_kind: str = typer.Option("range", help=DEPTH_KIND_HELP),
    hfov: float = typer.Option(60.0, help="Horizontal field of view (deg) for --depth-kind z."),
    save_intermediates: bool = typer.Option(
        False, help="Also write direct signal, backscatter, attenuation gain and parameters."),
    encoding: str = typer.Option("linear", help=ENCODING_HELP),
    residual: str | None = typer.Option(None, help=RESIDUAL_HELP + SETTING_DEFAULT),
    intensity: str | None = typer.Option(None, help=INTENSITY_HELP + SETTING_DEFAULT),
    attenuation: str | None = typer.Option(None, help=ATTENUATION_HELP + SETTING_DEFAULT),
    params: Path | None = typer.Option(None, help="Start from these parameters (JSON; a grey "
                                       "reference saved in them is kept)."),
    grey_patch: str | None = typer.Option(None, help="X,Y,W,H: a rectangle (pixels from the "
                                          "top left) showing a surface known to be grey, to "
                                          "balance on (saved with the parameters)."),
    site_depth: float | None = typer.Option(
        None, help="Depth of the sea floor below the surface (m, e.g. the vehicle's depth "
        "plus its altitude): balance for the daylight's path down through the water, with "
        "the fitted attenuation (saved with the parameters; docs/guide/color.md)."),
    device: str = typer.Option("cpu", help="torch device: cpu or cuda."),
    threads: int = typer.Option(1, help="torch CPU threads (1: measured fastest beside other "
                                "work; more only on an idle many-core machine)."),
    seed: int = typer.Option(0, min=0),
) -> None:
    """Correct one image with DeepSeeColor.

    Example: reefscout color correct img.png depth.tif -o corrected.png --resample
    """
    from .._validate import positive_int
    from ..color import linear_to_srgb, srgb_to_linear
    from ..color.encoding import ENCODINGS
    from ..errors import UnsupportedFormatError
    from ..io import save_image
    from ..io.images import IMAGE_SUFFIXES
    from ._common import written_atomically

    # refuse what would fail only after the fit
    iters = positive_int(iters, "--iters")
    threads = positive_int(threads, "--threads")
    depth_kind = _depth_kind(depth_kind, hfov)
    srgb = parse_one(encoding, ENCODINGS, "--encoding") == "srgb"
    changes = _config_changes(residual, intensity, attenuation)
    if not save_intermediates and out.suffix.lower() not in IMAGE_SUFFIXES:
        raise UnsupportedFormatError(f"-o {out}: expected an image file ending in "
                                     f"{', '.join(IMAGE_SUFFIXES)} (or a folder with "
                                     "--save-intermediates)")
    dsc = _model(params, changes, device=device, rng=np.random.default_rng(seed),
                 threads=threads)
    patch = _grey_patch(grey_patch) if grey_patch is not None else None
    _site_depth(site_depth, grey_patch, dsc, params)
    frame = _frame(image, range_map, resample=resample, depth_kind=depth_kind, hfov=hfov)
    img = srgb_to_linear(frame.image) if srgb else frame.image
    region = _patch_mask(patch, frame.valid) if patch is not None else None
    with progress_bar() as prog, _range_warnings_printed():
        task = prog.add_task("fitting", total=iters)
        dsc.fit(img, frame.range_m, valid=frame.valid, iters=iters,
                progress=lambda done, total: prog.update(task, completed=done))
    if region is not None:
        gains = dsc.set_grey_reference(img, frame.range_m, region, valid=frame.valid)
        console.print("balanced on the grey patch: gains " + ", ".join(f"{g:.3f}" for g in gains)
                      + " (R, G, B)")
    if site_depth is not None:
        gains = dsc.set_ambient_depth(site_depth)
        console.print(f"balanced for daylight through {site_depth:g} m of water: gains "
                      + ", ".join(f"{g:.3f}" for g in gains) + " (R, G, B)")
    # one frame: the torch model at every pixel, not the numba tables (whose one-time load in
    # this fresh process would cost more than the whole frame; DeepSeeColor.correct)
    res = dsc.correct(img, frame.range_m, valid=frame.valid, intermediates=save_intermediates,
                      lut=False)
    corrected = linear_to_srgb(res.J) if srgb else res.J
    if save_intermediates:  # direct signal and backscatter stay linear intensities
        with written_atomically(out, folder=True) as tmp:
            save_image(tmp / "corrected.png", corrected)
            save_image(tmp / "direct.png", np.clip(res.direct, 0, 1))
            save_image(tmp / "backscatter.png", np.clip(res.backscatter, 0, 1))
            g = np.log(res.gain) / np.log(dsc.config.max_gain)  # log scale: 1x -> 0, max -> 1
            save_image(tmp / "attenuation_gain.png", np.clip(g, 0, 1))
            _scales_figure(tmp / "scales.png", res, dsc, frame)
            dsc.to_json(tmp / "parameters.json")
            if not res.valid.all():
                _save_invalid(tmp / "invalid.png", res.valid)
        console.print(f"wrote {out}/: corrected.png, direct.png, backscatter.png, "
                      "attenuation_gain.png (log scale: black 1x, white the maximum gain), "
                      "scales.png (the same with colour bars) and parameters.json"
                      + ("; invalid.png: white where the range was invalid (corrected at "
                         "a blend of the valid ranges around)" if not res.valid.all() else ""))
    else:
        with written_atomically(out) as tmp:
            save_image(tmp, corrected)
        said = f"wrote {out}"
        if not res.valid.all():
            mask = out.with_name(f"{out.stem}_invalid.png")
            with written_atomically(mask) as tmp:
                _save_invalid(tmp, res.valid)
            said += (f" and {mask.name} (white: {(~res.valid).mean():.1%} of the pixels had no "
                     "valid range and were corrected at a blend of those around)")
        console.print(said)
    w = dsc.water()
    console.print(f"red gain at {frame.range_m[frame.valid].max():.1f} m: "
                  f"{1 / w.attenuation(np.array([frame.range_m[frame.valid].max()]))[0, 0]:.1f}x;"
                  f" lost pixels: {res.lost.any(-1).mean():.1%}")


def _site_depth(depth_m: float | None, grey_patch: str | None, dsc, params) -> None:
    """``--site-depth`` refused before any work: negative or not finite, or beside another
    balance (``--grey-patch``, or ``--params`` carrying a grey reference)."""
    if depth_m is None:
        return
    if not (np.isfinite(depth_m) and depth_m >= 0):
        raise InputError(f"--site-depth {depth_m}; expected metres below the surface, >= 0")
    if grey_patch is not None:
        raise InputError("--site-depth and --grey-patch both set the colour balance; give one")
    if not np.allclose(dsc.white_balance, 1.0):
        raise InputError(f"--params {params} carries a grey reference and --site-depth sets "
                         "the colour balance too; give one")


def _scales_figure(path: Path, res, dsc, frame) -> None:
    """Backscatter and attenuation gain with colour bars (their units), and the range map in
    metres."""
    from .._plot import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    im = ax[0].imshow(np.where(frame.valid, frame.range_m, np.nan), cmap="viridis")
    fig.colorbar(im, ax=ax[0], label="range (m)")
    im = ax[1].imshow(res.backscatter.mean(-1), cmap="magma", vmin=0)
    fig.colorbar(im, ax=ax[1], label="backscatter (mean of R, G, B; image units 0-1)")
    im = ax[2].imshow(res.gain[..., 0], cmap="inferno", vmin=1)
    fig.colorbar(im, ax=ax[2], label="red attenuation gain (x)")
    for a, t in zip(ax, ("range map", "backscatter B(z)", "gain 1 / A_red(z)"), strict=True):
        a.set_title(t)
        a.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


@color_app.command("stream")
def color_stream(
    folder: Path = typer.Argument(..., help="A frame folder (reefscout world render), or a "
                                  "folder of images with --ranges."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder for the corrected frames."),
    ranges: Path | None = typer.Option(None, help="Folder of range maps, paired with the "
                                       "images by file name (3047.png with 3047.tif, "
                                       "3047_range.tif or depth_3047.png)."),
    first_iters: int = typer.Option(500, help="Iterations on the first frame."),
    iters: int = typer.Option(5, help="Warm-started iterations on each later frame."),
    resample: bool = typer.Option(False, help="Resample range maps of another size."),
    depth_kind: str = typer.Option("range", help=DEPTH_KIND_HELP),
    hfov: float = typer.Option(60.0, help="Horizontal field of view (deg) for --depth-kind z."),
    encoding: str = typer.Option("linear", help=ENCODING_HELP),
    residual: str | None = typer.Option(None, help=RESIDUAL_HELP + " Default: DSCConfig's."),
    intensity: str | None = typer.Option(None, help=INTENSITY_HELP + " Default: DSCConfig's."),
    attenuation: str | None = typer.Option(None, help=ATTENUATION_HELP
                                           + " Default: DSCConfig's."),
    params: Path | None = typer.Option(None, help="Start from these parameters (JSON, e.g. "
                                       "from color correct --grey-patch: its grey reference "
                                       "is kept)."),
    pooled: bool = typer.Option(False, "--pooled", help="Fit once on a uniform sample of the "
                                "whole sequence (32 frames, --first-iters iterations), then "
                                "correct every frame with that fit: for a recorded dive, "
                                "instead of a fit on the first frame carried along."),
    site_depth: float | None = typer.Option(
        None, help="Depth of the sea floor below the surface (m): balance for the "
        "daylight's path down, with the fitted attenuation (as color correct)."),
    device: str = typer.Option("cpu"),
) -> None:
    """Correct a sequence, warm-starting parameters and optimiser state frame to frame (or,
    with --pooled, by one fit on a sample of the whole sequence).

    Example: reefscout color stream frames/tektite1 -o corrected/ --iters 5
    """
    from .._validate import positive_int
    from ..color import linear_to_srgb, srgb_to_linear
    from ..color.encoding import ENCODINGS
    from ..io import FrameFolder, save_image
    from ..io.images import IMAGE_SUFFIXES
    from ..io.pairing import pair_by_name, pair_key
    from ..io.ranges import RANGE_SUFFIXES
    from ._common import written_atomically

    # everything that can be refused is refused before the first (slow) frame
    first_iters = positive_int(first_iters, "--first-iters")
    iters = positive_int(iters, "--iters")
    depth_kind = _depth_kind(depth_kind, hfov)
    srgb = parse_one(encoding, ENCODINGS, "--encoding") == "srgb"
    # read (and refused if corrupt) before any frame
    dsc = _model(params, _config_changes(residual, intensity, attenuation), device=device)
    _site_depth(site_depth, None, dsc, params)
    _check_dir(folder, "frame folder")
    if (folder / "folder.json").exists():
        ff = FrameFolder(folder)
        if not len(ff):
            raise InputError(f"frame folder {folder} holds no frames")
        items = [(f"{i:06d}", (lambda i=i: ff[i])) for i in range(len(ff))]
    else:
        if ranges is None:
            raise InputError(f"{folder} is not a frame folder; pass --ranges DIR with one range "
                             "map per image")
        _check_dir(ranges, "--ranges")
        files = sorted(folder.iterdir())
        rngs = [p for p in sorted(ranges.iterdir()) if p.suffix.lower() in RANGE_SUFFIXES]
        if ranges.resolve() == folder.resolve():  # one folder: range maps say so by name
            rngs = [p for p in rngs if pair_key(p.stem) != p.stem.lower()]
        imgs = [p for p in files if p.suffix.lower() in IMAGE_SUFFIXES and p not in rngs]
        if not imgs:
            raise InputError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in {folder}")
        pairs = pair_by_name(imgs, rngs)
        with progress_bar() as prog:  # every range map checked before any correction
            task = prog.add_task("checking range maps", total=len(pairs))
            for _, r in pairs:
                _range(r, depth_kind=depth_kind, hfov=hfov)
                prog.advance(task)
        items = [(i.stem, (lambda i=i, r=r: _frame(i, r, resample=resample,
                                                   depth_kind=depth_kind, hfov=hfov,
                                                   warn=False))) for i, r in pairs]
    n_marked = 0
    with written_atomically(out, folder=True) as tmp, progress_bar() as prog, \
            _range_warnings_printed():
        if pooled:
            from ..color import StreamCalibration

            cal = StreamCalibration(first_frames=len(items), iters=first_iters, growth=None,
                                    start=dsc)  # its settings (and device) are dsc's
            task = prog.add_task("sampling the sequence", total=len(items))
            for _, get in items:
                f = get()
                cal.add(srgb_to_linear(f.image) if srgb else f.image, f.range_m, f.valid)
                prog.advance(task)
            dsc = cal.model
            if site_depth is not None:
                dsc.set_ambient_depth(site_depth)
        task = prog.add_task("correcting", total=len(items))
        for k, (name, get) in enumerate(items):
            f = get()
            img = srgb_to_linear(f.image) if srgb else f.image
            if not pooled:
                dsc.fit(img, f.range_m, valid=f.valid, iters=first_iters if k == 0 else iters,
                        resample_every=50 if k == 0 else 0)
                if site_depth is not None:  # with the attenuation as now fitted
                    dsc.set_ambient_depth(site_depth)
            res = dsc.correct(img, f.range_m, valid=f.valid)
            save_image(tmp / f"{name}.png", linear_to_srgb(res.J) if srgb else res.J)
            if not res.valid.all():
                _save_invalid(tmp / f"{name}_invalid.png", res.valid)
                n_marked += 1
            prog.advance(task)
        dsc.to_json(tmp / "parameters.json")
    console.print(f"wrote {len(items)} corrected frames (NAME.png) and parameters.json to {out}"
                  + (f"; {n_marked} with pixels of no valid range, marked white in "
                     "NAME_invalid.png (corrected at a blend of the valid ranges around)"
                     if n_marked else ""))


def _save_invalid(path, valid) -> None:
    """White where the range was invalid, black elsewhere (8-bit PNG)."""
    import cv2

    cv2.imwrite(str(path), np.where(valid, 0, 255).astype(np.uint8))


@color_app.command("reproduce")
def color_reproduce(
    name: str = typer.Argument("all", help="timing, quality, real or all."),
    out: Path = typer.Option(Path("results/color"), "--out", "-o"),
    quick: bool = typer.Option(False, help="Small sizes for a smoke run."),
    seed: int = typer.Option(0, min=0),
) -> None:
    """Reproduce the colour experiments (timing, quality on known true colour, real frames).

    Example: reefscout color reproduce quality --out results/color
    """
    from ..experiments.color import EXPERIMENTS

    names = list(EXPERIMENTS) if name == "all" else [parse_one(name, (*EXPERIMENTS, "all"),
                                                                "experiment")]
    for n in names:
        with reporting(f"color {n}") as say:
            folder = EXPERIMENTS[n](out / n, seed=seed, quick=quick,
                                    progress=lambda msg, n=n, say=say: say(f"color {n}: {msg}"))
        print_results(folder)
