"""Semantic-mapping experiment: a robot surveys synthetic worlds (lawnmower, rendered frames)
and builds a map online; AMI of the label map against ground truth (Eq. 3.4.3,
``average_method="max"``) over time, against LDA and k-means baselines that ignore space, on
raw and on DeepSeeColor-corrected frames."""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import positive_int
from ..parallel import run_jobs
from ..semantics.metrics import ami
from .output import ExperimentOutput

__all__ = ["ami", "growth_fit", "run_mapping", "survey_job"]


def survey_job(params: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """One robot, one world: returns AMI over time, final AMIs, topic counts and timings.

    The world, the sensor noise and the sampler are seeded from ``params["world_seed"]`` so
    that raw and corrected runs of the same seed see the same world and frames (``rng``, the
    job's own generator from :func:`~reefscout.parallel.run_jobs`, is not needed)."""
    from ..color import DeepSeeColor
    from ..frame import Frame
    from ..semantics import TopicModel, TopicModelConfig
    from ..semantics.baselines import cell_word_counts, kmeans_labels, lda_labels
    from ..semantics.model import default_extractor
    from ..world import Renderer, generate_world, survey_trajectory

    ws = int(params["world_seed"])
    ms = int(params.get("model_seed", 0))  # another sampler stream over the same frames

    def stream(k: int) -> np.random.Generator:
        return np.random.default_rng([ws, k] if ms == 0 else [ws, k, ms])

    g_noise, g_model = np.random.default_rng([ws, 1]), stream(2)
    world = generate_world(params["preset"], ws)
    renderer = Renderer(world, params["water"])
    traj = survey_trajectory(world, params["frames"], altitude_m=2.5, spacing_m=2.0)
    model = TopicModel(world.grid, TopicModelConfig(**params.get("model", {})), rng=g_model,
                       extractor=default_extractor(world.grid, **params.get("words", {})))
    dsc = DeepSeeColor(rng=np.random.default_rng(0)) if params["corrected"] else None
    truth = world.cell_labels
    curve = []
    t_map = 0.0
    n_words = 0
    n_cal = min(10, len(traj))
    buffer: list[Frame] = []
    for i in range(len(traj)):
        f = renderer.render(traj.pose(i), g_noise, float(traj.t_s[i]))
        if dsc is not None:
            # calibrate on the first frames (pooled), then apply the frozen parameters: per-frame
            # streaming updates let the gray-world term follow the content (sand vs reef
            # frames) and made maps worse (AMI 0.27 vs 0.51 raw, 5 seeds)
            if i < n_cal:
                buffer.append(f)
                if i < n_cal - 1:
                    continue
                dsc.fit([b.image for b in buffer], [b.range_m for b in buffer], iters=800)
                todo = buffer
            else:
                todo = [f]
            todo = [Frame(dsc.correct(b.image, b.range_m, valid=b.valid).J, b.range_m, b.valid,
                          b.pose, b.intrinsics, b.timestamp_s, b.truth) for b in todo]
        else:
            todo = [f]
        for g in todo:
            t0 = time.perf_counter()
            rep = model.observe(g)
            model.refine(max_sweeps=params["sweeps"])
            t_map += time.perf_counter() - t0
            n_words += rep.n_words
        if (i + 1) % params["every"] == 0 or i == len(traj) - 1:
            sm = model.semantic_map()
            obs = sm.observed
            curve.append((i + 1, ami(truth[obs], sm.labels()[obs]), model.n_topics,
                          model.n_significant_topics()))
    sm = model.semantic_map(truth)
    obs = sm.observed
    counts, flat = cell_word_counts(model)
    k = world.n_classes
    t_truth = truth.reshape(-1)[flat]
    # the baselines' seed follows the world and the sampler seed, never the model's draws
    seed = int(stream(3).integers(1 << 30))
    return {
        "ami_topic_model": ami(truth[obs], sm.labels()[obs]),
        "ami_lda": ami(t_truth, lda_labels(counts, k, seed)),
        "ami_kmeans": ami(t_truth, kmeans_labels(counts, k, seed)),
        "curve": curve, "n_topics": model.n_topics,
        "n_significant": model.n_significant_topics(),
        "ms_per_frame": 1e3 * t_map / len(traj), "words_per_frame": n_words / len(traj),
        "words_refined_per_s": model.words_refined / max(t_map, 1e-9),
        "bytes_per_word": model.bytes_per_word, "labels": sm.labels(), "truth": truth,
        "observed_fraction": float(obs.mean()),
    }


def run_mapping(out: Path, *, seed: int = 0, quick: bool = False, progress=None,
                cluster: str | None = None, sampler_seeds: int | None = None) -> Path:
    """AMI of the topic model's map against LDA and k-means on the same cell words, raw and
    DeepSeeColor-corrected frames, over world seeds; each world is mapped with
    ``sampler_seeds`` sampler (and baseline) seeds (default 3, 1 with ``quick``), averaged per
    world, so that the spread over worlds is not inflated by one Gibbs chain's luck."""
    n_seeds = 2 if quick else 5
    n_samplers = (1 if quick else 3) if sampler_seeds is None else sampler_seeds
    positive_int(n_samplers, "sampler_seeds")
    params = {"preset": "small" if quick else "booby", "water": "coastal",
              "frames": 20 if quick else 150, "sweeps": 8, "every": 10 if quick else 15}
    exp = ExperimentOutput(out, "semantics-mapping", seed, {**params, "seeds": n_seeds,
                                                            "sampler_seeds": n_samplers})
    world_seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(
        n_seeds)]
    jobs = [{**params, "corrected": corr, "world_seed": ws, "model_seed": ms}
            for corr in (False, True) for ws in world_seeds for ms in range(n_samplers)]
    results = run_jobs(survey_job, jobs, seed=seed, backend="process", cluster=cluster,
                       progress=(lambda d, t: progress(f"{d}/{t} surveys")) if progress else None)
    for p, r in zip(jobs, results, strict=True):
        exp.add(frames="corrected" if p["corrected"] else "raw", world_seed=p["world_seed"],
                sampler_seed=p["model_seed"],
                ami_topic_model=r["ami_topic_model"], ami_lda=r["ami_lda"],
                ami_kmeans=r["ami_kmeans"], n_topics=r["n_topics"],
                n_significant_topics=r["n_significant"], ms_per_frame=r["ms_per_frame"],
                words_per_frame=r["words_per_frame"],
                words_refined_per_s=r["words_refined_per_s"],
                observed_fraction=r["observed_fraction"])
    _figures(exp, jobs, results)
    exp.folder.mkdir(parents=True, exist_ok=True)
    with (exp.folder / "curves.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frames_kind", "world_seed", "sampler_seed", "frames", "ami", "topics",
                    "topics_1pct"])
        for p, r in zip(jobs, results, strict=True):
            for row in r["curve"]:
                w.writerow(["corrected" if p["corrected"] else "raw", p["world_seed"],
                            p["model_seed"], *row])
    return exp.save("Semantic mapping: AMI against ground truth",
                    notes=_margin_notes(exp.rows, world_seeds) + "\n\n"
                    + _growth_notes(jobs, results)
                    + "\n\nBaselines use k = the number of true classes (an advantage they "
                    f"get). Memory: {results[0]['bytes_per_word']} bytes per stored word.")


def growth_fit(frames: np.ndarray, topics: np.ndarray) -> dict[str, float]:
    """Least-squares fits of the topic count against ``log2(frames)`` and against ``frames``:
    ``{"per_doubling": slope of the log fit, "r2_log": ..., "r2_linear": ...}``."""
    frames, topics = np.asarray(frames, np.float64), np.asarray(topics, np.float64)

    def r2(x):
        A = np.column_stack([np.ones_like(x), x])
        coef, *_ = np.linalg.lstsq(A, topics, rcond=None)
        res = topics - A @ coef
        tot = ((topics - topics.mean()) ** 2).sum()
        return coef[1], (1 - (res ** 2).sum() / tot) if tot > 0 else 1.0

    slope, r2_log = r2(np.log2(frames))
    _, r2_lin = r2(frames)
    return {"per_doubling": float(slope), "r2_log": float(r2_log), "r2_linear": float(r2_lin)}


def _growth_notes(jobs, results) -> str:
    out = ["Topics in use against frames (mean curve over the runs):", ""]
    for corr, kind in ((False, "raw"), (True, "corrected")):
        curves = np.array([np.array(r["curve"])[:, [0, 2]]
                           for p, r in zip(jobs, results, strict=True) if p["corrected"] == corr])
        if not len(curves):
            continue
        f, k = curves[0, :, 0], curves[:, :, 1].mean(0)
        g = growth_fit(f, k)
        out.append(f"- {kind}: {k[0]:.1f} topics after {int(f[0])} frames, {k[-1]:.1f} after "
                   f"{int(f[-1])} (max of any run {int(curves[:, :, 1].max())}); "
                   f"{g['per_doubling']:.1f} more per doubling of the frames; R^2 of a fit "
                   f"in log(frames) {g['r2_log']:.2f} vs linear {g['r2_linear']:.2f}")
    return "\n".join(out)


def _margin_notes(rows: list[dict], world_seeds: list[int]) -> str:
    """Per-world means (over sampler seeds), their mean +- sd over worlds, and the paired
    margin of the topic model over each baseline against the larger of the two spreads."""
    def sd(v):
        return float(np.std(v, ddof=1)) if len(v) > 1 else 0.0

    out = ["Per world: mean over sampler seeds; then mean +- sd over worlds.", ""]
    for kind in ("raw", "corrected"):
        if not any(r["frames"] == kind for r in rows):
            continue
        per = {m: np.array([np.mean([r[m] for r in rows
                                     if r["frames"] == kind and r["world_seed"] == ws])
                            for ws in world_seeds])
               for m in ("ami_topic_model", "ami_lda", "ami_kmeans")}
        for m, v in per.items():
            out.append(f"- {kind} {m}: {v.mean():.3f} +- {sd(v):.3f}")
        tm = per["ami_topic_model"]
        for m in ("ami_lda", "ami_kmeans"):
            d = tm - per[m]
            spread = max(sd(tm), sd(per[m]))
            verdict = "larger" if d.mean() > spread else "not larger"
            out.append(f"- {kind} margin over {m[4:]}: {d.mean():.3f} (paired sd {sd(d):.3f}); "
                       f"{verdict} than the spread over worlds ({spread:.3f})")
    return "\n".join(out)


def _figures(exp: ExperimentOutput, jobs, results) -> None:
    import matplotlib.ticker as mticker

    from .._plot import pyplot

    plt = pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for p, r in zip(jobs, results, strict=True):
        c = np.array(r["curve"])
        style = "-" if not p["corrected"] else "--"
        axes[0].plot(c[:, 0], c[:, 1], style, color="C0" if not p["corrected"] else "C1",
                     alpha=0.7)
        axes[1].plot(c[:, 0], c[:, 2], style, color="C2", alpha=0.6)
        axes[1].plot(c[:, 0], c[:, 3], style, color="C3", alpha=0.6)
    axes[0].set_xlabel("frames")
    axes[0].set_ylabel("AMI (max)")
    axes[0].set_title("map quality over time (solid raw, dashed corrected)")
    axes[1].set_xscale("log")  # logarithmic growth is a straight line
    fmin, fmax = (min(r["curve"][0][0] for r in results), max(r["curve"][-1][0] for r in results))
    axes[1].set_xticks([f for f in (5, 10, 20, 40, 80, 160, 320, 640, 1280)
                        if fmin <= f <= fmax] or [fmin, fmax])
    axes[1].xaxis.set_major_formatter(mticker.ScalarFormatter())
    axes[1].xaxis.set_minor_formatter(mticker.NullFormatter())
    axes[1].set_xlabel("frames (log scale)")
    axes[1].set_ylabel("topics")
    axes[1].set_title("topics in use (green) / with >= 1% of words (red)")
    fig.tight_layout()
    fig.savefig(exp.figure_path("ami_and_topics.png"), dpi=100)
    plt.close(fig)
    r = results[0]
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    axes[0].imshow(np.ma.masked_less(r["labels"], 0), origin="lower", cmap="tab20",
                   interpolation="nearest")
    axes[0].set_title(f"topic map (AMI {r['ami_topic_model']:.2f})")
    axes[1].imshow(r["truth"], origin="lower", cmap="tab10", interpolation="nearest")
    axes[1].set_title("ground truth")
    for a in axes:
        a.axis("off")
    fig.tight_layout()
    fig.savefig(exp.figure_path("map.png"), dpi=100)
    plt.close(fig)


def segment_real_frames(out: Path, *, seed: int = 0, hfov_deg: float = 60.0,
                        cell_m: float = 0.25, sweeps: int = 30) -> Path:
    """Map the real RGB-D frames of ../shared/data with *one* topic model and draw every pixel
    of each frame in the colour of the topic of the cell it falls in.

    These frames have no poses or intrinsics: a ``hfov_deg`` pinhole looking down is assumed.
    Each Sea-thru frame (separate scenes) gets its own patch of one shared world, side by side;
    the FLSea frames (one sequence from a slowly moving camera) share one patch.  Sharing one
    model makes topics, and so colours, comparable across frames.  A cell's label is the
    argmax of its neighbourhood-smoothed topic mixture (the model's own theta); ``sweeps``
    Gibbs sweeps follow the online pass.
    """
    from ..camera import CameraIntrinsics, Pose
    from ..data import shared_data_dir
    from ..frame import Frame
    from ..grid import GridSpec
    from ..io import load_frame
    from ..semantics import TopicModel

    exp = ExperimentOutput(out, "semantics-real-frames", seed, {"hfov_deg": hfov_deg,
                                                                 "cell_m": cell_m,
                                                                 "sweeps": sweeps})
    data = shared_data_dir()
    if data is None:
        return exp.save("Real-frame segmentation", notes="skipped: ../shared/data is absent")
    st, fl = data / "seathru", data / "flsea"
    groups = [[(n, st / "images" / f"{n}.png", st / "depth" / f"depth_{n.split('_')[0]}.tif")]
              for n in ("3374_bluegreen", "3390", "4856_bluegreen", "3047")]
    groups.append([(f"flsea_{n}", fl / "rgb" / f"{n}.tiff", fl / "depth" / f"{n}_depth.tif")
                   for n in ("0000", "0002", "0004", "0006", "0008", "0010")])
    posed, pts, x0 = [], [], 0.0
    for group in groups:  # place the group at the origin, then shift it right of the last
        probes = []
        for name, ip, rp in group:
            f = load_frame(ip, rp, resample="nearest")
            K = CameraIntrinsics.from_fov(f.shape[1], f.shape[0], hfov_deg)
            probe = Frame(f.image, f.range_m, f.valid, Pose.look_down(0, 0, 0), K, 0.0)
            probes.append((name, probe, probe.points_world()[0][:, :2]))
        lo_x = min(float(p[:, 0].min()) for *_, p in probes)
        hi_x = max(float(p[:, 0].max()) for *_, p in probes)
        dx = x0 - lo_x
        for name, f, p in probes:
            posed.append((name, Frame(f.image, f.range_m, f.valid, Pose.look_down(dx, 0, 0),
                                      f.intrinsics, float(len(posed)))))
            pts.append(p + np.array([dx, 0.0]))
        x0 += hi_x - lo_x + 2 * cell_m
    allp = np.concatenate(pts)
    lo, hi = allp.min(0) - cell_m, allp.max(0) + cell_m
    grid = GridSpec.from_extent(*(hi - lo), cell_m, tuple(lo))
    model = TopicModel(grid, rng=np.random.default_rng(seed))
    reports = []
    for _, fr in posed:
        reports.append(model.observe(fr))
        model.refine(max_sweeps=20)
    model.sweep(sweeps)
    # colour index of each cell: its smoothed-argmax topic, topics ranked by size (big first)
    rank = np.empty(len(model.nk), np.int64)
    rank[np.argsort(-model.nk, kind="stable")] = np.arange(len(model.nk))
    cell_colour = np.append(rank[model._theta(np.arange(model.n_cells)).argmax(1)], -1)
    id_map = np.full(grid.shape, -1, np.int64)  # -1 picks cell_colour's trailing -1
    rc = model.cell_rc
    id_map[rc[:, 0], rc[:, 1]] = np.arange(model.n_cells)
    panels = []
    for (name, fr), p, rep in zip(posed, pts, reports, strict=True):
        rc = grid.world_to_cell(p)
        ok = grid.contains(rc)
        cid = np.full(len(rc), -1)
        cid[ok] = id_map[rc[ok, 0], rc[ok, 1]]
        img = np.full(fr.shape, -1, np.int64)
        v, u = np.nonzero(fr.valid)
        img[v, u] = cell_colour[cid]
        panels.append((name, fr.image, img))
        present, counts = np.unique(img[img >= 0], return_counts=True)
        exp.add(frame=name, words=rep.n_words, surprise=rep.perplexity,
                valid_pixels=int(fr.valid.sum()), cells=model.n_cells,
                topics=model.n_topics, significant_topics=model.n_significant_topics(),
                topics_in_frame=len(present),
                labelled_fraction=float((img >= 0).sum() / max(1, fr.valid.sum())),
                main_topic_share=float(counts.max() / counts.sum()) if len(counts) else 0.0)
    _real_figure(panels, exp.figure_path("segmentation.png"))
    return exp.save("Real-frame segmentation (Sea-thru, FLSea)",
                    notes=f"One model over all frames; assumed {hfov_deg:g} degree pinhole "
                    f"looking down; cells of {cell_m} m; {model.n_words} words, "
                    f"{model.n_significant_topics()} topics with >= 1 % of them. Colour = "
                    "topic of the pixel's cell (neighbourhood-smoothed argmax), ranked by "
                    "size; see figures/segmentation.png.")


def _real_figure(panels, path: Path) -> None:
    """Each frame beside its segmentation overlay (topic colours over a grey image)."""
    from .._plot import pyplot

    plt = pyplot()
    cmap = plt.get_cmap("tab20")
    n = len(panels)
    cols = 4
    rows = (n + cols // 2 - 1) // (cols // 2)
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 2.4 * rows), squeeze=False)
    for i, (name, img, lab) in enumerate(panels):
        a0, a1 = axes.ravel()[2 * i], axes.ravel()[2 * i + 1]
        a0.imshow(img)
        a0.set_title(name, fontsize=8)
        grey = img.astype(np.float64).mean(-1, keepdims=True)
        grey = grey / max(grey.max(), 1e-9)
        rgb = np.repeat(grey, 3, -1)
        colour = cmap(np.maximum(lab, 0) % 20)[..., :3]
        blend = np.where(lab[..., None] >= 0, 0.35 * rgb + 0.65 * colour, 0.5 * rgb)
        a1.imshow(blend)
        a1.set_title(f"{name}: topics ({len(np.unique(lab[lab >= 0]))})", fontsize=8)
    for ax in axes.ravel():
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
