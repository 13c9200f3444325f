"""Multi-robot map fusion experiment (thesis Sec. 3.4-3.5, Table 3.1, Figs. 3.5 and 3.7).

Two synthetic environments on a 4 x 3 grid of robot areas: #1 sparse phenomena over sand,
half of it in shade (every area sees similar things, under one light or the other); #2
twelve habitats, two per area, placed so that two robots share at most one (the robots see
very different things; see ``ENV2_HABITATS``).
Each robot surveys its own area (lawnmower, rendered frames) with its own online topic model;
random subsets of 1..N robots are fused with CLEAR (topic overlap, cosine), sequential
Hungarian (L1, L2, cosine) and ID-based matching, and scored by AMI against the ground-truth
habitats over the cells the subset observed.  A single robot that surveys the areas one after
another, with as many frames per area as a robot of the team, is the reference: its map after
n areas is scored against n fused robots.  Fig. 3.7: all robots' maps fused after each tenth
of their frames (``over_time.csv``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._plot import pyplot
from .._validate import image_width, positive_int
from ..errors import ConfigError
from ..parallel import run_jobs
from ..semantics.metrics import ami
from .output import ExperimentOutput

__all__ = ["METHODS", "make_environment", "run_fusion"]

METHODS = {"CLEAR-TO": ("clear", "overlap"), "CLEAR-cosine": ("clear", "cosine"),
           "Hungarian-L1": ("hungarian-l1", None), "Hungarian-L2": ("hungarian-l2", None),
           "Hungarian-cosine": ("hungarian-cosine", None), "ID-based": ("id", None)}
AREA_M = 9.0  # each robot's area is 9 x 9 m
GRID = (3, 4)  # rows x cols of robot areas
#: environment #1's lighting: shaded parts of the site reflect this share of the light of lit
#: ones; the shade is a smooth random field of this correlation length, cut at its median
SHADE_LEVEL = 0.5
SHADE_LENGTH_M = 10.0
#: environment #2's habitats (name, relief m, target concentration).  Sec. 3.5: "very little in
#: common between what any pair of robots observed": the 12 classes lie on a cycle in a random
#: order per world and area i holds classes i and i + 1 of it, so two areas share at most one
#: habitat and most share none, while a single robot covering all areas meets all 12
ENV2_HABITATS = (("sand", 0.0, 0.005), ("seagrass", 0.05, 0.02), ("reef", 0.8, 0.25),
                 ("rock", 0.4, 0.15), ("anomaly", 0.1, 0.05), ("algae", 0.05, 0.02),
                 ("sponge", 0.3, 0.1), ("softcoral", 0.4, 0.1), ("rubble", 0.1, 0.01),
                 ("silt", 0.0, 0.005), ("redalgae", 0.05, 0.02), ("kelp", 0.3, 0.05))


def make_environment(env: int, seed: int):
    """Environment #1 or #2 as a :class:`~reefscout.world.ReefWorld` (36 x 27 m)."""
    from scipy import ndimage

    from ..world.reef import _classes, generate_world, world_from_labels

    if env == 1:
        import dataclasses

        from ..world.habitat import smooth_field
        from ..world.reef import WorldConfig

        cfg = WorldConfig("fusion-env1", AREA_M * GRID[1], AREA_M * GRID[0],
                          _classes(0.04, 0.08, 0.04, 0.02), depth_m=9.0)
        world = generate_world(cfg, seed)
        # "sand in both shaded and well lit conditions" (Fig. 3.5a): half the site lies in
        # shade, in patches of about a robot's area, with soft edges
        g = np.random.default_rng([seed, 1])
        field = smooth_field(world.grid.shape, cfg.cell_m, SHADE_LENGTH_M, g, cfg.cell_m)
        lit = 1.0 / (1.0 + np.exp(-(field - np.median(field)) / 0.15))
        light = SHADE_LEVEL + (1.0 - SHADE_LEVEL) * lit
        return dataclasses.replace(world, tint=(world.tint * light[..., None]
                                                ).astype(np.float32))
    from ..world.habitat import HabitatClass

    rng = np.random.default_rng([seed, 2])
    classes = tuple(HabitatClass(name, 0.0, 1.0, relief, conc)
                    for name, relief, conc in ENV2_HABITATS)
    order = rng.permutation(len(classes))
    px = 0.1
    H, W = int(AREA_M * GRID[0] / px), int(AREA_M * GRID[1] / px)
    lab = np.zeros((H, W), np.int64)
    b = int(AREA_M / px)
    for r in range(GRID[0]):
        for c in range(GRID[1]):
            i = r * GRID[1] + c
            base, patch = order[i % len(order)], order[(i + 1) % len(order)]
            field = ndimage.gaussian_filter(rng.normal(size=(b, b)), 8)
            block = np.where(field > np.quantile(field, 0.6), patch, base)
            lab[r * b:(r + 1) * b, c * b:(c + 1) * b] = block
    return world_from_labels(lab, px, classes, seed, name="fusion-env2", depth_m=9.0)


def _area_poses(world, r: int, c: int, n_frames: int, t0: float = 0.0):
    from ..world.paths import _lawnmower_vertices, _length, _sample_polyline

    ext = (c * AREA_M, (c + 1) * AREA_M, r * AREA_M, (r + 1) * AREA_M)
    v = _lawnmower_vertices(ext, 1.5, 0.75)
    si = np.linspace(0, _length(v), n_frames)
    xy, yaw = _sample_polyline(v, si)
    z = world.seafloor_z(xy) + 2.5
    return [(x, y, zz, w, t0 + i) for i, ((x, y), zz, w) in enumerate(zip(xy, z, yaw,
                                                                          strict=True))]


def _map_fields(model) -> dict:
    """What :class:`~reefscout.fusion.RobotMap` holds of ``model``, as plain arrays."""
    from ..fusion import RobotMap

    m = RobotMap.from_topic_model(model)
    return {"descriptors": m.descriptors, "labels": m.labels, "last_seen": m.last_seen,
            "weights": m.weights, "ordinal_blocks": m.ordinal_blocks}


def _robot_map(result: dict):
    """The :class:`~reefscout.fusion.RobotMap` of a :func:`_robot_job` result."""
    from ..fusion import RobotMap

    return RobotMap(**{k: result[k] for k in ("descriptors", "labels", "last_seen", "weights",
                                              "ordinal_blocks")})


def _summary(scores: dict, by: str) -> list[dict]:
    """One row per ``(environment, method, by)`` key of ``scores``: the mean AMI over its
    values and a 95 % interval (1.96 standard errors)."""
    rows = []
    for (env, name, x), v in sorted(scores.items()):
        v = np.asarray(v, float)
        half = 1.96 * v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")
        m = float(np.nanmean(v))
        rows.append({"environment": env, "method": name, by: x, "ami": m,
                     "ci95": f"[{m - half:.3f}, {m + half:.3f}]", "n": len(v)})
    return rows


def _fused_ami(maps, truth: np.ndarray) -> dict[str, float]:
    """AMI against ``truth`` (R, C) over the cells the fused ``maps`` label, per method."""
    from ..fusion import fuse

    out = {}
    for name, (method, sim) in METHODS.items():
        fr = fuse(maps, method=method, similarity=sim or "cosine", threshold=0.75)
        o = fr.labels >= 0
        out[name] = ami(truth[o], fr.labels[o]) if o.any() else float("nan")
    return out


def _robot_job(params, rng):
    """One robot's map of its area(s), as :func:`_map_fields`; a robot of the team (one area)
    also keeps its map after each number of frames in ``params["marks"]`` (``over_time``, for
    Fig. 3.7), the single robot its labels after each area (``labels_after_area``)."""
    from ..camera import CameraIntrinsics, Pose
    from ..semantics import TopicModel, TopicModelConfig
    from ..world.render import Renderer

    env, wseed, areas, frames, width = (params[k] for k in
                                        ("env", "world_seed", "areas", "frames", "width"))
    world = make_environment(env, wseed)
    renderer = Renderer(world, "coastal", CameraIntrinsics.from_fov(width, width * 3 // 4, 60))
    model = TopicModel(world.grid, TopicModelConfig(k_max=params["k_max"]), rng=rng)
    g_noise = np.random.default_rng([wseed, params["robot"] + 1])
    marks = set(params.get("marks", ())) if len(areas) == 1 else set()
    t = 0.0
    after_area, over_time = [], []  # what a robot that stopped there would have
    for r, c in areas:
        for i, (x, y, z, yaw, ts) in enumerate(_area_poses(world, r, c, frames, t), start=1):
            f = renderer.render(Pose.look_down(x, y, z, yaw), g_noise, ts)
            model.observe(f)
            model.refine(max_sweeps=8)
            if i in marks:
                over_time.append(_map_fields(model))
        t += frames
        if len(areas) > 1:
            after_area.append(_map_fields(model)["labels"])
    out = _map_fields(model)
    if len(areas) > 1:
        out["labels_after_area"] = np.stack(after_area).astype(np.int16)
    else:
        out["over_time"] = over_time
    return out


def fusion_settings(*, quick: bool = False, repeats: int | None = None,
                    frames: int | None = None, width: int | None = None,
                    environments: tuple[int, ...] = (1, 2), k_max: int = 8) -> tuple:
    """:func:`run_fusion`'s settings checked, defaults filled in (``None``: the default; 0 is
    refused, not read as the default): ``(repeats, frames, width, environments, k_max)``."""
    from ..semantics.model import TopicModelConfig

    k_max = TopicModelConfig(k_max=k_max).k_max  # its own checks (an integer, not too many)
    environments = tuple(sorted(set(environments)))
    if not environments or not set(environments) <= {1, 2}:
        raise ConfigError(f"environments={environments!r}; expected a non-empty subset of "
                          "(1, 2)")
    repeats = positive_int(repeats, "repeats") if repeats is not None else (1 if quick else 24)
    frames = positive_int(frames, "frames") if frames is not None else (25 if quick else 250)
    width = image_width(width, "width") if width is not None else (320 if quick else 640)
    return repeats, frames, width, environments, k_max


def run_fusion(out: Path, *, seed: int = 0, quick: bool = False, repeats: int | None = None,
               frames: int | None = None, width: int | None = None, subsets: int = 5,
               environments: tuple[int, ...] = (1, 2), k_max: int = 8,
               cluster: str | None = None, progress=None, fresh: bool = False) -> Path:
    """Table 3.1 and Figs. 3.5/3.7 into ``out`` (``width``: frame width in px, default 640, or
    320 when ``quick``; ``environments``: a subset of ``(1, 2)``;
    ``k_max``: every robot's topic cap, the single robot's included; 8 as the thesis' Sunshine
    maps, K = 8, Figs. 6.4 and 6.7 -- with 32 a single robot can give each of environment #2's
    12 habitats its own topic, which no robot of the team needs).

    Each robot's map is kept in ``out/jobs.sqlite`` as it finishes, so the same call after an
    interruption maps only the robots still missing (``fresh=True`` deletes the file first)."""
    repeats, frames, width, environments, k_max = fusion_settings(
        quick=quick, repeats=repeats, frames=frames, width=width, environments=environments,
        k_max=k_max)
    from ..fusion import shared_bytes
    from ..fusion.fuse import ORDINAL_SIGMA

    n_robots = GRID[0] * GRID[1]
    areas = [(r, c) for r in range(GRID[0]) for c in range(GRID[1])]
    # Fig. 3.7: the whole team's fused map after each tenth of its frames
    marks = sorted({int(m) for m in np.linspace(frames / 10, frames, 10).round()} - {0})
    jobs = []
    for env in environments:
        for rep in range(repeats):
            wseed = 1000 * env + rep
            for i, a in enumerate(areas):
                jobs.append(dict(env=env, world_seed=wseed, rep=rep, robot=i, areas=[a],
                                 frames=frames, width=width, k_max=k_max, marks=marks))
            jobs.append(dict(env=env, world_seed=wseed, rep=rep, robot=-1, areas=areas,
                             frames=frames, width=width, k_max=k_max))
    exp = ExperimentOutput(out, "fusion", seed, {"repeats": repeats, "frames": frames,
                                                 "environments": list(environments),
                                                 "k_max": k_max,
                                                 "robots": n_robots, "width": width,
                                                 "subsets_per_size": subsets,
                                                 "over_time_frames": marks})
    store = Path(out) / "jobs.sqlite"
    if fresh:
        store.unlink(missing_ok=True)
    res = run_jobs(_robot_job, jobs, seed=seed, cluster=cluster,
                   backend="process" if len(jobs) > 1 else "serial", checkpoint=store,
                   progress=(lambda d, t: progress(f"robot maps: {d}/{t}")) if progress
                   else None)
    rng = np.random.default_rng(seed)
    scores: dict = {}
    over_time: dict = {}  # (env, method, frames per robot) -> AMI per repeat
    sizes: list[int] = []
    for env in environments:
        for rep in range(repeats):
            truth = make_environment(env, 1000 * env + rep).cell_labels
            team = [r for j, r in zip(jobs, res, strict=True)
                    if j["env"] == env and j["rep"] == rep and j["robot"] >= 0]
            robots = [_robot_map(r) for r in team]
            single = next(r for j, r in zip(jobs, res, strict=True)
                          if j["env"] == env and j["rep"] == rep and j["robot"] < 0)
            # the single robot after n areas, scored over what it has seen (Sec. 3.4.2: "the
            # quality of the map it produced after exploring the same area as the N fused
            # robots")
            for n, lab in enumerate(single["labels_after_area"], start=1):
                obs = lab >= 0
                scores.setdefault((env, "single robot", n), []).append(
                    ami(truth[obs], lab[obs]))
            sizes += [shared_bytes(m) for m in robots]
            for k, mark in enumerate(marks):
                maps = [_robot_map(r["over_time"][k]) for r in team]
                for name, score in _fused_ami(maps, truth).items():
                    over_time.setdefault((env, name, mark), []).append(score)
            for n in range(1, n_robots + 1):
                for _ in range(1 if n == n_robots else subsets):
                    pick = sorted(rng.choice(n_robots, n, replace=False))
                    for name, score in _fused_ami([robots[i] for i in pick], truth).items():
                        scores.setdefault((env, name, n), []).append(score)
    for row in _summary(scores, "robots"):
        exp.add(**row)
    time_rows = _summary(over_time, "frames")
    exp.write_rows("over_time.csv", time_rows)
    _plot(exp)
    _plot_over_time(exp, time_rows)
    return exp.save("Table 3.1 / Figs. 3.5, 3.7: AMI of fused maps",
                    notes=f"Shared per robot: median {int(np.median(sizes))} bytes (float16 "
                          "descriptors + zlib label map; thesis: 10-100 kB). Threshold 0.75; "
                          "over_time.csv: all robots fused after each tenth of their frames "
                          "(Fig. 3.7). "
                          f"hue/intensity words blurred by {ORDINAL_SIGMA:g} bins before "
                          "topics are compared (every method).")


def _plot(exp: ExperimentOutput) -> None:
    plt = pyplot()
    envs = sorted({r["environment"] for r in exp.rows})
    fig, axes = plt.subplots(1, len(envs), figsize=(5.5 * len(envs), 4), squeeze=False)
    axes = axes[0]
    for ax, env in zip(axes, envs, strict=True):
        for name in METHODS:
            rows = sorted((r for r in exp.rows if r["environment"] == env
                           and r["method"] == name), key=lambda r: r["robots"])
            x = [r["robots"] for r in rows]
            (line,) = ax.plot(x, [r["ami"] for r in rows], "o-", label=name)
            lo, hi = _bounds(rows)
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.12, lw=0)
        single = sorted((r for r in exp.rows if r["environment"] == env
                         and r["method"] == "single robot"), key=lambda r: r["robots"])
        if single:
            x = [r["robots"] for r in single]
            ax.plot(x, [r["ami"] for r in single], "s--", color="k",
                    label="single robot, same area")
            lo, hi = _bounds(single)
            ax.fill_between(x, lo, hi, color="k", alpha=0.06, lw=0)
        ax.set_xlabel("robots fused")
        ax.set_ylabel("AMI vs ground truth (95 % interval shaded)")
        ax.set_title(f"environment #{env}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(exp.figure_path("ami_vs_robots.png"), dpi=120)
    plt.close(fig)


def _plot_over_time(exp: ExperimentOutput, rows: list[dict]) -> None:
    """Fig. 3.7: AMI of all robots' fused map against the frames each robot has taken."""
    plt = pyplot()
    envs = sorted({r["environment"] for r in rows})
    fig, axes = plt.subplots(1, len(envs), figsize=(5.5 * len(envs), 4), squeeze=False)
    for ax, env in zip(axes[0], envs, strict=True):
        for name in METHODS:
            mine = [r for r in rows if r["environment"] == env and r["method"] == name]
            x = [r["frames"] for r in mine]
            (line,) = ax.plot(x, [r["ami"] for r in mine], "o-", label=name)
            lo, hi = _bounds(mine)
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.12, lw=0)
        ax.set_xlabel("images per robot")
        ax.set_ylabel("AMI of all robots' fused map (95 % interval)")
        ax.set_title(f"environment #{env}")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(exp.figure_path("ami_over_time.png"), dpi=120)
    plt.close(fig)


def _bounds(rows) -> np.ndarray:
    """Lower and upper ends of the rows' ``ci95`` strings, shape (2, len(rows))."""
    return np.array([[float(v) for v in r["ci95"].strip("[]").split(",")] for r in rows]).T
