"""A report of one mission beside the pre-planned survey: ``report.md`` + ``mission.png`` (ground
truth, the robot's semantic map, its final reward map, both trajectories with queries marked,
targets found over time), ``log.json`` (config; queries with their values and labels; plans;
for the mission and the survey the time of each find in s, the path as cells with times in
s and the samples taken; the final reward model) and ``meta.json`` (seed, version,
parameters)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from .._plot import pyplot
from ..explore.mission import mission_targets
from ..io.files import write_json
from ..runinfo import run_metadata

__all__ = ["write_mission_report"]


def _final_maps(world, res, semantic_map):
    from ..explore.extrapolate import KNNExtrapolator

    Z = np.asarray(world.fractions if semantic_map is None else semantic_map, float)
    visited = np.zeros(world.grid.shape, bool)
    visited[res.path[:, 0], res.path[:, 1]] = True
    Zt = KNNExtrapolator()(Z * visited[..., None], visited)
    R = res.model.predict(Zt)
    return Z, Zt, R


def _class_names(world, semantic_map, k: int) -> list[str]:
    """What the mission's classes are called: the world's habitats where it flew on them,
    ``topic i`` where it flew on a learned map."""
    if semantic_map is None and len(world.class_names) == k:
        return list(world.class_names)
    return [f"topic {i}" for i in range(k)]


def write_mission_report(out: Path, world, cfg, res, base, *, seed: int,
                         semantic_map: np.ndarray | None = None, title: str = "Mission",
                         extra_md: str = "", inputs: dict | None = None) -> Path:
    """Write the report folder ``out``; returns it.  ``inputs``: what the mission was flown
    on (world, semantic map files), recorded in ``meta.json`` beside the configuration."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _Z, Zt, R = _final_maps(world, res, semantic_map)
    targets = mission_targets(world, cfg)  # what the mission counted
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(15, 9))
    grid = world.grid
    ext = dict(origin="lower", interpolation="nearest", extent=grid.extent_xy)
    ax = axes[0, 0]
    ax.imshow(world.cell_labels, cmap="tab10", vmin=0, vmax=9, **ext)
    tr = grid.cell_to_world(np.argwhere(targets)).reshape(-1, 2)
    ax.scatter(tr[:, 0], tr[:, 1], s=2, c="k", label="targets")
    from matplotlib.patches import Patch

    cmap = plt.get_cmap("tab10")
    handles = [Patch(color=cmap(i % 10), label=name) for i, name in enumerate(world.class_names)]
    ax.legend(handles=[*handles, *ax.get_legend_handles_labels()[0]], fontsize=7,
              loc="upper right", framealpha=0.8)
    ax.set_title("ground truth: habitats and targets")
    names = _class_names(world, semantic_map, Zt.shape[-1])
    shown = Zt.argmax(-1)
    axes[0, 1].imshow(shown, cmap="tab10", vmin=0, vmax=9, **ext)
    axes[0, 1].legend(handles=[Patch(color=cmap(i % 10), label=names[i])
                               for i in np.unique(shown)], fontsize=7, loc="upper right",
                      framealpha=0.8)
    axes[0, 1].set_title("robot's semantic map (observed + KNN extrapolation)")
    for a in axes[0]:
        a.set(xlabel="x (m)", ylabel="y (m)")
    axes[1, 0].set(xlabel="x (m)", ylabel="y (m)")
    im = axes[0, 2].imshow(R, cmap="viridis", vmin=0, **ext)
    fig.colorbar(im, ax=axes[0, 2], fraction=0.04, label="expected targets per cell")
    axes[0, 2].set_title("final reward map R(x) (Eq. 6.4.11)")
    ax = axes[1, 0]
    ax.imshow(targets, cmap="Greys", alpha=0.35, **ext)
    bxy, rxy = grid.cell_to_world(base.path), grid.cell_to_world(res.path)
    ax.plot(bxy[:, 0], bxy[:, 1], color="0.5", lw=0.8, label="survey")
    ax.plot(rxy[:, 0], rxy[:, 1], color="C3", lw=0.9, label="adaptive")
    q = np.array([qq["cell"] for qq in res.queries]).reshape(-1, 2)
    if len(q):
        q = grid.cell_to_world(q)[:, ::-1]  # (y, x): in the (row, col) order used below
    if len(q):
        lab = np.array([qq["label"] if qq["label"] is not None else -1 for qq in res.queries])
        for v, c, name in ((1, "gold", "query: interesting"), (0, "C0", "query: not"),
                           (-1, "w", "query: unanswered")):
            m = lab == v
            if m.any():
                ax.scatter(q[m, 1], q[m, 0], s=30, c=c, edgecolors="k", zorder=3, label=name)
    ax.set_title("trajectories and queries")
    ax.legend(fontsize=7, loc="best", framealpha=0.8)  # not over a corner's queries
    ax = axes[1, 1]
    for r, name, c in ((res, "adaptive", "C3"), (base, "survey", "0.5")):
        ax.step(np.r_[0, r.found_t], np.arange(len(r.found_t) + 1), where="post", color=c,
                label=f"{name}: {r.found}")
    for qq in res.queries:
        if qq["label"] is not None:
            ax.axvline(qq["arrival_s"], color="gold", lw=0.5, alpha=0.6)
    ax.set_xlim(0, cfg.duration_s)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("targets found")
    ax.set_title("targets found over time (gold: labels arrive)")
    ax.legend(fontsize=7)
    ax = axes[1, 2]
    lo, hi = res.model.interval()
    k = np.arange(res.model.k)
    ax.bar(k, res.model.mean, yerr=[res.model.mean - lo, hi - res.model.mean], capsize=3)
    many = res.model.k > 8  # numbers only, at most 16 of them: names would overlap
    kt = k[::int(np.ceil(res.model.k / 16))] if many else k
    ax.set_xticks(kt, [str(i) if many or i >= len(names) else names[i] for i in kt],
                  rotation=30 if 4 < res.model.k <= 8 else 0,
                  ha="right" if 4 < res.model.k <= 8 else "center", fontsize=8)
    ax.set_xlabel("semantic class" if semantic_map is None else "topic of the robot's map")
    ax.set_ylabel("target concentration rho_k (95 % interval)")
    ax.set_title("learned reward model (Eqs. 6.4.4-6.4.6)")
    gain = 100 * (res.found - base.found) / max(base.found, 1)
    fig.suptitle(f"{title}: {res.found} targets vs {base.found} for the survey ({gain:+.1f} %), "
                 f"{len(res.queries)} queries at {cfg.bandwidth_bps / 1000:g} kbit/s")
    fig.tight_layout()
    fig.savefig(out / "mission.png", dpi=110)
    plt.close(fig)
    log = {"config": asdict(cfg), "found": res.found, "survey_found": base.found,
           "found_t_s": list(res.found_t), "survey_found_t_s": list(base.found_t),
           "queries": res.queries, "plans": res.plans,
           "path": {"cells": res.path.tolist(), "t_s": res.times.tolist()},
           "survey_path": {"cells": base.path.tolist(), "t_s": base.times.tolist()},
           "samples": [list(map(int, c)) for c in res.samples],
           "survey_samples": [list(map(int, c)) for c in base.samples],
           "model": res.model.to_dict()}
    write_json(out / "log.json", log)
    write_json(out / "meta.json", run_metadata(seed, {**asdict(cfg), **(inputs or {})},
                                                 experiment="mission"))
    rows = ["| # | sent (s) | label arrives (s) | cell | value (targets) | label |",
            "|---|---|---|---|---|---|"]
    for i, qq in enumerate(res.queries):
        v = qq["value"]
        rows.append(f"| {i + 1} | {qq['sent_s']:.0f} | {qq['arrival_s']:.0f} | "
                    f"{tuple(int(c) for c in qq['cell'])} | "
                    f"{'' if v != v else f'{v:.2f}'} | "
                    f"{'-' if qq['label'] is None else int(qq['label'])} |")
    (out / "report.md").write_text(
        f"# {title}\n\n"
        f"World `{world.config.name}` ({world.grid.shape[0]} x {world.grid.shape[1]} cells of "
        f"{world.grid.cell_m} m), {cfg.mission} mission of {cfg.duration_s:.0f} s at "
        f"{cfg.speed_mps} m/s, selector `{cfg.selector}`, {cfg.bandwidth_bps / 1000:g} kbit/s, "
        f"predictor `{cfg.predictor}`, seed {seed}.\n\n"
        f"**Targets found: {res.found} (adaptive) vs {base.found} (pre-planned survey), "
        f"{gain:+.1f} %.**\n\n![mission](mission.png)\n\n{extra_md}\n"
        f"## Query log\n\n" + "\n".join(rows) + "\n")
    return out
