"""Colour-correction experiments (thesis Sec. 4.3; the colour issue's tables).

* ``timing``: parameter-update time per image at 0.7, 1.1 and 2.4 MP for DeepSeeColor (CPU, and
  CUDA when present) and the Sea-thru baseline, with the backscatter / attenuation breakdown
  (Tables 4.2-4.3) and the full-frame apply time;
* ``quality``: scenes with known truth in several water types, gray patches near (< 3 m) and far
  (> 6 m): MAE, PSNR and gray-patch angular error (Eq. 4.3.1) of every method, and the quality
  cost of fitting on a range-stratified subsample instead of every pixel;
* ``real``: the real frames in ../shared/data (Sea-thru and FLSea): corrected outputs and a
  side-by-side figure.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..color import DeepSeeColor, DSCConfig
from ..color.baselines import SeaThru, contrast_stretch, gray_world
from ..color.metrics import mae, patch_angular_errors, psnr
from ..color.scenes import make_scene
from ..data import shared_data_dir
from ..io import load_frame, load_image, save_image
from .output import ExperimentOutput

__all__ = ["EXPERIMENTS", "natural_J", "run_quality", "run_real", "run_timing"]

log = logging.getLogger(__name__)
Progress = Callable[[str], None] | None


def natural_J(shape: tuple[int, int], rng: np.random.Generator) -> tuple[np.ndarray, str]:
    """The true-colour image for synthetic scenes: the colour-balanced TagLab reef
    orthomosaic crop when ../shared/data is present, else matplotlib's bundled in-air
    photograph (``grace_hopper.jpg``).  ``rng`` is unused (kept for a future random crop)."""
    data = shared_data_dir()
    if data is not None and (data / "taglab" / "2014_RGB_cropped_2.png").exists():
        J = load_image(data / "taglab" / "2014_RGB_cropped_2.png")
        src = "taglab-2014"
    else:
        from matplotlib import cbook

        J = load_image(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False))
        src = "matplotlib-grace_hopper"
    return cv2.resize(J, (shape[1], shape[0]), interpolation=cv2.INTER_AREA), src


def _time(fn: Callable[[], Any], repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def run_timing(out: Path, *, seed: int = 0, quick: bool = False,
               progress: Progress = None) -> Path:
    import torch

    sizes = [(684, 1026), (855, 1280), (1282, 1920)]  # 0.70, 1.09, 2.46 MP
    if quick:
        sizes = [(240, 320), (480, 640)]
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    exp = ExperimentOutput(out, "color-timing", seed, {"sizes": sizes, "devices": devices,
                                                       "quick": quick})
    rng = np.random.default_rng(seed)
    J0, src = natural_J(sizes[-1], rng)
    iters = 5 if quick else 30
    for h, w in sizes:
        if progress:
            progress(f"timing {w}x{h}")
        sc = make_scene(cv2.resize(J0, (w, h), interpolation=cv2.INTER_AREA), "hard", rng)
        mp = h * w / 1e6
        for dev in devices:
            dsc = DeepSeeColor(device=dev)
            dsc.fit(sc.image, sc.range_m, iters=3)  # warm up

            def update(d=dsc, s=sc):
                d.fit(s.image, s.range_m, iters=1)

            t_update = _time(update, iters)
            bs, ac = [], []
            for _ in range(iters):
                update()
                bs.append(dsc.last_step_s[0])
                ac.append(dsc.last_step_s[1])
            t_apply = _time(lambda d=dsc, s=sc: d.correct(s.image, s.range_m), max(3, iters // 3))
            exp.add(pixels_mp=round(mp, 2), method="DeepSeeColor", device=dev,
                    update_s=t_update, backscatter_ms=1e3 * float(np.median(bs)),
                    attenuation_ms=1e3 * float(np.median(ac)),
                    iteration_ms=1e3 * float(np.median(bs) + np.median(ac)),
                    apply_ms=1e3 * t_apply, max_hz=1.0 / (t_update + t_apply))
        st = SeaThru()
        t_st = _time(lambda st=st, s=sc: st.fit(s.image, s.range_m), 1)
        exp.add(pixels_mp=round(mp, 2), method="Sea-thru (ours)", device="cpu", update_s=t_st,
                backscatter_ms=1e3 * st.timings["backscatter_s"],
                attenuation_ms=1e3 * st.timings["attenuation_s"], iteration_ms="",
                apply_ms=1e3 * _time(lambda st=st, s=sc: st.correct(s.image, s.range_m), 1),
                max_hz=1.0 / t_st)
    _plot_timing(exp)
    return exp.save("Parameter-update time per image (Tables 4.2-4.3 style)",
                    notes=f"J: {src}. update_s = one DeepSeeColor iteration (both stages) on a "
                    "16384-pixel range-stratified subsample plus input validation; apply = "
                    "full-frame correction. Sea-thru: a full fit (its update).")


def _plot_timing(exp: ExperimentOutput) -> None:
    from .._plot import pyplot

    plt = pyplot()

    fig, ax = plt.subplots(figsize=(6, 4))
    for (method, dev), marker in zip(
            sorted({(r["method"], r["device"]) for r in exp.rows}), "osd^", strict=False):
        rows = [r for r in exp.rows if r["method"] == method and r["device"] == dev]
        ax.loglog([r["pixels_mp"] for r in rows], [r["update_s"] for r in rows], marker=marker,
                  label=f"{method} update ({dev})")
        if method == "DeepSeeColor":
            ax.loglog([r["pixels_mp"] for r in rows], [r["apply_ms"] / 1e3 for r in rows],
                      marker=marker, ls="--", label=f"{method} apply ({dev})")
    ax.set_xlabel("image size (MP)")
    ax.set_ylabel("time per image (s)")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(exp.figure_path("timing.png"), dpi=110)
    plt.close(fig)


def _methods(iters: int, seed: int) -> dict[str, Callable[[Any], np.ndarray]]:
    def dsc(cfg: DSCConfig) -> Callable[[Any], np.ndarray]:
        def run(sc):
            d = DeepSeeColor(cfg, rng=np.random.default_rng(seed)).fit(sc.image, sc.range_m,
                                                                       iters=iters)
            return d.correct(sc.image, sc.range_m).J
        return run

    def seathru(sc):
        st = SeaThru(rng=np.random.default_rng(seed)).fit(sc.image, sc.range_m)
        return st.correct(sc.image, sc.range_m).J

    return {"raw": lambda sc: sc.image, "gray-world": lambda sc: gray_world(sc.image),
            "contrast stretch": lambda sc: contrast_stretch(sc.image), "Sea-thru": seathru,
            "DeepSeeColor": dsc(DSCConfig()),
            "DeepSeeColor (earlier defaults)": dsc(DSCConfig.grey_world()),
            "DeepSeeColor (thesis losses)": dsc(DSCConfig.thesis()),
            "DeepSeeColor (all pixels)": dsc(DSCConfig(n_samples=0))}


def run_quality(out: Path, *, seed: int = 0, quick: bool = False,
                progress: Progress = None) -> Path:
    shape = (240, 320) if quick else (480, 640)
    waters = ["coastal", "hard"] if quick else ["clear", "coastal", "hard", "turbid"]
    iters = 300 if quick else 1000
    exp = ExperimentOutput(out, "color-quality", seed, {"shape": shape, "waters": waters,
                                                        "iters": iters, "quick": quick})
    rng = np.random.default_rng(seed)
    J, src = natural_J(shape, rng)
    methods = _methods(iters, seed)
    shown = {}
    for water in waters:
        sc = make_scene(J, water, rng)
        near = sc.patch_range_m < 3
        far = sc.patch_range_m > 6
        for name, fn in methods.items():
            if progress:
                progress(f"{water}: {name}")
            t0 = time.perf_counter()
            est = fn(sc)
            dt = time.perf_counter() - t0
            ang = patch_angular_errors(est, sc.patches)
            exp.add(water=water, method=name, mae=mae(est, sc.J), psnr_db=psnr(est, sc.J),
                    angle_near_deg=float(ang[near].mean()), angle_far_deg=float(ang[far].mean()),
                    angle_mean_deg=float(ang.mean()), time_s=dt)
            if water == "hard":
                shown[name] = est
        if water == "hard":
            shown["truth"] = sc.J
    _grid_figure(shown, exp.figure_path("hard_water.png"))
    return exp.save("Correction quality against known truth",
                    notes=f"J: {src}; range 1-8 m (oblique floor); gray patches 0.3/0.5/0.7 at "
                    "~1.5 m and ~7.5 m; 8-bit, read noise 0.003. Targets (hard water): mean "
                    "angle <= 5 deg, MAE <= 0.06.")


def _grid_figure(images: dict[str, np.ndarray], path: Path, ncols: int = 4) -> None:
    from .._plot import pyplot

    plt = pyplot()

    n = len(images)
    rows = (n + ncols - 1) // ncols
    fig, axes = plt.subplots(rows, ncols, figsize=(3.3 * ncols, 2.7 * rows), squeeze=False)
    for ax, (name, im) in zip(axes.ravel(), images.items(), strict=False):
        ax.imshow(np.clip(im, 0, 1))
        ax.set_title(name, fontsize=9)
    for ax in axes.ravel():
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _real_pairs(data: Path) -> list[tuple[str, Path, Path]]:
    st = data / "seathru"
    pairs = [(n, st / "images" / f"{n}.png", st / "depth" / f"depth_{n.split('_')[0]}.tif")
             for n in ("3374_bluegreen", "3390", "4856_bluegreen", "3047")]
    fl = data / "flsea"
    pairs += [(f"flsea_{n}", fl / "rgb" / f"{n}.tiff", fl / "depth" / f"{n}_depth.tif")
              for n in ("0000", "0004", "0008")]
    return [p for p in pairs if p[1].exists() and p[2].exists()]


def run_real(out: Path, *, seed: int = 0, quick: bool = False,
             progress: Progress = None) -> Path:
    data = shared_data_dir()
    exp = ExperimentOutput(out, "color-real", seed, {"quick": quick})
    if data is None:
        (out / "table.md").write_text("../shared/data is absent: nothing to correct.\n")
        log.warning("real-frame experiment skipped: ../shared/data is absent")
        return exp.save("Real frames", notes="skipped: ../shared/data is absent")
    pairs = _real_pairs(data)[: 2 if quick else None]
    iters = 200 if quick else 800
    panels = []
    for name, img_p, rng_p in pairs:
        if progress:
            progress(f"real frame {name}")
        f = load_frame(img_p, rng_p, resample="nearest")
        t0 = time.perf_counter()
        dsc = DeepSeeColor(rng=np.random.default_rng(seed)).fit(f.image, f.range_m,
                                                                valid=f.valid, iters=iters)
        J_dsc = dsc.correct(f.image, f.range_m, valid=f.valid).J
        t_dsc = time.perf_counter() - t0
        t0 = time.perf_counter()
        st = SeaThru(rng=np.random.default_rng(seed)).fit(f.image, f.range_m, valid=f.valid)
        J_st = st.correct(f.image, f.range_m, valid=f.valid).J
        t_st = time.perf_counter() - t0
        cs = contrast_stretch(f.image)
        for tag, im in (("deepseecolor", J_dsc), ("seathru", J_st), ("stretch", cs)):
            save_image(exp.figure_path(f"{name}_{tag}.jpg"), im)
        panels.append((name, f.image, cs, J_st, J_dsc))
        exp.add(frame=name, pixels_mp=round(f.image.shape[0] * f.image.shape[1] / 1e6, 2),
                valid_fraction=float(f.valid.mean()),
                range_m=f"{f.range_m[f.valid].min():.1f}-{f.range_m[f.valid].max():.1f}",
                dsc_fit_s=t_dsc, seathru_fit_s=t_st,
                dsc_red_gain_at_max_range=float(
                    1 / dsc.water().attenuation(np.array([f.range_m[f.valid].max()]))[0, 0]))
        dsc.to_json(out / f"{name}_deepseecolor.json")
    _side_by_side(panels, exp.figure_path("side_by_side.png"))
    return exp.save("Real frames (Sea-thru, FLSea)",
                    notes="No ground truth: inspect figures/side_by_side.png "
                    "(raw / contrast stretch / Sea-thru / DeepSeeColor).")


def _side_by_side(panels, path: Path) -> None:
    from .._plot import pyplot

    plt = pyplot()

    if not panels:
        return
    fig, axes = plt.subplots(len(panels), 4, figsize=(13, 2.6 * len(panels)), squeeze=False)
    for row, (name, *ims) in zip(axes, panels, strict=True):
        for ax, im, title in zip(row, ims, ("raw", "contrast stretch", "Sea-thru",
                                            "DeepSeeColor"), strict=True):
            ax.imshow(np.clip(im, 0, 1))
            ax.set_title(f"{name}: {title}", fontsize=8)
            ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


EXPERIMENTS = {"timing": run_timing, "quality": run_quality, "real": run_real}
