"""The end-to-end demo (``make demo`` -> ``reefscout demo``): one adaptive target-search
mission on the booby preset with the full pipeline (rendered frames -> DeepSeeColor -> online
topic model -> EBRM queries over a 3.3 kbit/s link -> hotspot plans), beside the pre-planned
survey, written up as a report."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .._plot import pyplot
from ..explore.mission import MissionConfig
from ..explore.pipeline import PerceptionPipeline
from ..explore.simulate import run_mission, survey_baseline
from ..io.jpeg import decode_jpeg
from ..world.reef import generate_world
from .mission_report import write_mission_report
from .pipeline_missions import learned_map_ami

__all__ = ["run_demo"]


class _Progress:
    """Passes visits through to the pipeline and reports mission time."""

    def __init__(self, pipe: PerceptionPipeline, duration_s: float, progress):
        self.pipe, self.duration_s, self.progress = pipe, duration_s, progress
        self.k = pipe.k

    def visit(self, cell, t):
        self.pipe.visit(cell, t)
        if self.progress:
            self.progress(min(t, self.duration_s), self.duration_s)

    def current(self):
        return self.pipe.current()


def photo_data_dir() -> Path:
    """The folder ``--world photo`` reads the TagLab mosaic from (``../shared/data`` or
    ``$REEFSCOUT_DATA``); ``MissingFileError`` naming both where there is none, so that the
    command can refuse before any work."""
    from ..data import shared_data_dir
    from ..errors import MissingFileError

    d = shared_data_dir()
    if d is None:
        raise MissingFileError("--world photo needs the TagLab mosaic in ../shared/data (or "
                               "$REEFSCOUT_DATA); make your own with `reefscout world "
                               "from-mosaic`")
    return d


def demo_world(name: str):
    """A preset (seed 2023), or ``"photo"``: the TagLab 2014 plot's orthomosaic and labels in
    ../shared/data as a 30 m photo-textured site (:mod:`reefscout.world.mosaic`)."""
    if name != "photo":
        return generate_world(name, 2023)
    from ..world.mosaic import taglab_2014_photo_world

    return taglab_2014_photo_world(photo_data_dir())


def run_demo(out: Path, *, seed: int = 0, world: str = "booby", duration_s: float = 1500.0,
             bandwidth_kbps: float = 3.3, selector: str = "ebrm", progress=None) -> dict:
    """Run the demo into ``out``; returns a summary dict (also in ``out/report.md``)."""
    t_start = time.perf_counter()
    w = demo_world(world)
    cfg = MissionConfig(duration_s=duration_s, bandwidth_bps=bandwidth_kbps * 1000,
                        selector=selector)
    pipe = PerceptionPipeline(w, rng=np.random.default_rng([seed, 1]))
    source = _Progress(pipe, duration_s, progress)
    res = run_mission(w, cfg, np.random.default_rng(seed), semantic_map=source)
    base = survey_baseline(w, cfg, np.random.default_rng(seed))
    Z = pipe.current()
    score, n_mapped = learned_map_ami(w, pipe)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _query_strip(out / "queries.png", pipe, res)
    sec = pipe.seconds
    n = max(pipe.n_frames, 1)
    wall = time.perf_counter() - t_start
    extra = (f"## Pipeline\n\n{pipe.n_frames} frames ({pipe.renderer.intrinsics.width} x "
             f"{pipe.renderer.intrinsics.height}) rendered, colour-corrected and mapped "
             f"online: render {1e3 * sec['render'] / n:.0f} ms, DeepSeeColor "
             f"{1e3 * sec['color'] / n:.0f} ms, topic model {1e3 * sec['topics'] / n:.0f} ms "
             f"per frame; {pipe.topics.n_topics} topics; AMI of the learned map against the "
             f"ground-truth habitats over the {n_mapped} mapped cells: {score:.3f}. "
             f"Wall time {wall:.0f} s.\n\n"
             + seed_distribution(out, cfg, world, seed, res.found, base.found)
             + "\n\n![queries](queries.png)\n\n")
    write_mission_report(out, w, cfg, res, base, seed=seed, semantic_map=Z,
                         title="reefscout demo: adaptive target search, full pipeline",
                         extra_md=extra)
    return {"found": res.found, "survey_found": base.found, "queries": len(res.queries),
            "labels": sum(q["label"] is not None for q in res.queries), "frames": pipe.n_frames,
            "topics": pipe.topics.n_topics, "ami": score, "wall_s": wall, "folder": str(out)}


DEMO_SEEDS = "demo_seeds.json"


def seed_distribution(out: Path, cfg, world: str, seed: int, found: int, survey_found: int,
                      reference: Path | None = None) -> str:
    """Where this mission's gain over the survey falls among the same mission's over many
    seeds (``reference``, default the shipped ``data/demo_seeds.json``, made by the command it
    names), as Markdown, with a histogram ``out/seeds.png``; for another configuration, how
    to make such a file."""
    import json
    from importlib import resources

    one = ("One mission is one draw: with a dozen binary answers the outcome varies widely "
           "from seed to seed.")
    if reference is not None:
        ref = json.loads(Path(reference).read_text())
    else:
        with resources.as_file(resources.files("reefscout.experiments") / "data"
                               / DEMO_SEEDS) as p:
            ref = json.loads(p.read_text()) if p.exists() else None
    want = {"world": world, "bandwidth_kbps": round(cfg.bandwidth_bps / 1000, 6),
            "selector": cfg.selector, "duration_s": cfg.duration_s, "reward": cfg.reward,
            "image_features": cfg.image_features}
    if ref is None or {k: ref["config"].get(k) for k in want} != want:
        return (f"{one}  No distribution over seeds is shipped for this configuration; "
                f"`reefscout mission reproduce pipeline --missions 20 --sources pipeline "
                f"--worlds {world} --bandwidths-kbps {want['bandwidth_kbps']:g} --selectors "
                f"{cfg.selector} --reward {cfg.reward} "
                f"--{'image' if cfg.image_features else 'cell'}-features` makes one.")
    gains = np.array([100 * (r["found"] - r["survey_found"]) / max(r["survey_found"], 1)
                      for r in ref["rows"]])
    gain = 100 * (found - survey_found) / max(survey_found, 1)
    q1, med, q3 = np.percentile(gains, [25, 50, 75])
    below = int((gains < gain).sum())
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 2.6))
    ax.hist(gains, bins=12, color="0.7", edgecolor="0.3")
    ax.axvline(gain, color="C3", lw=2, label=f"this mission (seed {seed}): {gain:+.1f} %")
    ax.axvline(0, color="k", lw=0.8, ls=":")
    ax.set_xlabel("targets found beyond the survey (%)")
    ax.set_ylabel("seeds")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "seeds.png", dpi=100)
    plt.close(fig)
    seeds = [r["seed"] for r in ref["rows"]]
    return (f"{one}  Over seeds {min(seeds)}-{max(seeds)} of this configuration "
            f"({len(gains)} missions; made by `{ref['command']}` at {ref['commit']}): gain "
            f"median {med:+.1f} % (quartiles {q1:+.1f} to {q3:+.1f} %), ahead of the survey "
            f"in {int((gains > 0).sum())} of {len(gains)}; this mission's {gain:+.1f} % is "
            f"above {below} of them.\n\n![seeds](seeds.png)")


def _query_strip(path: Path, pipe: PerceptionPipeline, res, max_n: int = 8) -> None:
    """The first queries: the JPEG as received, and corrected by the colour model the robot
    has at the end (refitted along the stream: :meth:`PerceptionPipeline.thumbnail`)."""
    qs = [q for q in res.queries if tuple(q["cell"]) in pipe.images][:max_n]
    if not qs:
        return
    plt = pyplot()
    fig, axes = plt.subplots(2, len(qs), figsize=(2.4 * len(qs), 4.2), squeeze=False)
    for i, q in enumerate(qs):
        raw = pipe.images[tuple(q["cell"])][0]
        corrected = pipe.thumbnail(q["cell"])
        axes[0, i].imshow(decode_jpeg(raw))
        axes[1, i].imshow(corrected)
        lab = "?" if q["label"] is None else ("interesting" if q["label"] else "not")
        axes[0, i].set_title(f"t={q['sent_s']:.0f}s: {lab}", fontsize=8)
        for a in axes[:, i]:
            a.set_xticks([])
            a.set_yticks([])
    axes[0, 0].set_ylabel("as received (50 kB)")
    axes[1, 0].set_ylabel("DeepSeeColor")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
