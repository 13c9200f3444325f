"""``reefscout fuse``: multi-robot topic fusion (thesis ch. 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from ._common import CLUSTER_HELP, check_cluster, console, parse_list, print_results, reporting

fuse_app = typer.Typer(help="Fuse several robots' topic maps (CLEAR, thesis ch. 3).",
                       no_args_is_help=True)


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
    from ..errors import InputError
    from ..fusion import RobotMap, fuse, shared_bytes
    from ..fusion.fuse import ORDINAL_SIGMA, check_fuse_options
    from ..io.files import npz_pair, write_json
    from ..semantics import TopicModel

    ordinal_sigma = ORDINAL_SIGMA if ordinal_sigma is None else ordinal_sigma
    thr = check_fuse_options(method, similarity, threshold, ordinal_sigma)
    for m in models:  # every file checked before any is read
        npz, sidecar = npz_pair(m)
        if not (npz.is_file() and sidecar.is_file()):
            raise InputError(f"{m}: expected a topic model saved by `reefscout map build` or "
                             f"TopicModel.save ({npz.name} with {sidecar.name} beside it)")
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
    from .._plot import pyplot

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
    width: int | None = typer.Option(None, help="Frame width in pixels (default 640; 320 "
                                     "with --quick); the height is 3/4 of it."),
    seed: int = typer.Option(0, min=0),
    environments: str = typer.Option("1,2", help="Which environments (1, 2 or 1,2)."),
    k_max: int | None = typer.Option(None, help="Topic cap of every robot's model, the "
                                     "single robot's too (default 8, the thesis' Sunshine "
                                     "maps: K = 8)."),
    cluster: str | None = typer.Option(None, callback=check_cluster, help=CLUSTER_HELP),
    fresh: bool = typer.Option(False, "--fresh", help="Discard the robot maps kept in "
                               "OUT/jobs.sqlite (an interrupted run resumes from them) and "
                               "start again."),
) -> None:
    """Table 3.1 / Figs. 3.5, 3.7: AMI of fused maps vs robots, CLEAR vs baselines.

    Example: reefscout fuse reproduce --quick
    """
    from ..experiments.fusion import fusion_settings, run_fusion

    envs = tuple(int(e) for e in parse_list(environments, ("1", "2"), "environments"))
    settings = dict(quick=quick, repeats=repeats, frames=frames, width=width,
                    environments=envs, **({} if k_max is None else {"k_max": k_max}))
    fusion_settings(**settings)  # checked before any work
    with reporting("mapping and fusing") as say:
        folder = run_fusion(out, seed=seed, cluster=cluster, fresh=fresh, progress=say,
                            **settings)
    print_results(folder, tail=3000)
