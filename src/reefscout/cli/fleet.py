"""``reefscout fleet``: several robots on one reef with one supervisor."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from ._common import (
    CLUSTER_HELP,
    SEMANTIC_MAP_HELP,
    check_cluster,
    console,
    mission_map,
    parse_floats,
    parse_list,
    print_results,
    reporting,
)

fleet_app = typer.Typer(help="Several robots sharing labels, a map and the link to one "
                             "supervisor.", no_args_is_help=True)

SHARING_HELP = ("none (independent robots, the channel split between them), labels (one "
                "reward model and one link, fleet-wide query values) or all (labels and one "
                "map of seen cells).")

CLAIMS_HELP = "With sharing all: plans leave out the cells the other robots' plans will cover."
SPLIT_HELP = ("Robot i flies the i-th strip of the coarse survey (and of the baseline's "
              "surveys).")


@fleet_app.command("run")
def fleet_run(
    world: str = typer.Option("tektite", help="World preset or a folder from `world generate`."),
    world_seed: int = typer.Option(2023, min=0, help="Seed for a preset world."),
    robots: int = typer.Option(3, help="Number of robots."),
    sharing: str = typer.Option("all", help=SHARING_HELP),
    duration_s: float = typer.Option(1500.0, help="Mission duration T in seconds."),
    selector: str = typer.Option("ebrm", help="ebrm, recent, diversity, every or none (a "
                                 "fleet without labels)."),
    bandwidth_kbps: float = typer.Option(3.3, help="The whole acoustic channel, kbit/s."),
    predictor: str = typer.Option("knn", help="knn or oracle."),
    seed: int = typer.Option(0, min=0, help="Seed (start cells, query candidates)."),
    claims: bool = typer.Option(True, help=CLAIMS_HELP),
    split_survey: bool = typer.Option(True, help=SPLIT_HELP),
    semantic_map: Path | None = typer.Option(None, help=SEMANTIC_MAP_HELP),
    out: Path = typer.Option(Path("results/fleet-run"), "--out", "-o"),
) -> None:
    """Run one fleet mission beside the same robots flying the survey; write a report.

    Example: reefscout fleet run --robots 3 --sharing all --bandwidth-kbps 3.3
    """
    from ..experiments.fleet import write_fleet_report
    from ..explore.mission import MissionConfig
    from ..fleet import FleetConfig, fleet_survey_baseline, run_fleet
    from ..world.files import open_world

    w = open_world(world, world_seed)
    cfg = MissionConfig(duration_s=duration_s, selector=selector, predictor=predictor,
                        bandwidth_bps=bandwidth_kbps * 1000)
    fcfg = FleetConfig(robots, sharing, claims, split_survey)
    Z = mission_map(semantic_map, w)
    with console.status(f"simulating {robots} robots"):
        res = run_fleet(w, cfg, fcfg, np.random.default_rng(seed), semantic_map=Z)
        base = fleet_survey_baseline(w, cfg, fcfg, np.random.default_rng(seed))
    folder = write_fleet_report(out, w, cfg, fcfg, res, base, seed=seed,
                                inputs={"world": world, "world_seed": world_seed,
                                        "semantic_map": semantic_map and str(semantic_map)})
    gain = 100 * (res.found - base.found) / max(base.found, 1)
    console.print(f"targets: fleet {res.found} ({', '.join(str(r.found) for r in res.robots)} "
                  f"first found by each robot), survey {base.found} ({gain:+.1f} %); "
                  f"{len(res.queries)} queries; report in {folder}")


@fleet_app.command("reproduce")
def fleet_reproduce(
    out: Path = typer.Option(Path("results/fleet"), "--out", "-o"),
    missions: int | None = typer.Option(None, min=1, help="Missions per cell (default 100)."),
    quick: bool = typer.Option(False, help="6 missions per cell, fleets of 1 and 2."),
    robots: str = typer.Option("1,2,4", help="Fleet sizes."),
    sharing: str = typer.Option("none,labels,all", help=SHARING_HELP),
    selectors: str = typer.Option("ebrm,recent", help="Query selectors."),
    bandwidths_kbps: str = typer.Option("3.3", help="Bandwidths of the whole channel."),
    worlds: str = typer.Option("tektite", help="World presets."),
    predictor: str = typer.Option("knn", help="knn or oracle."),
    sources: str = typer.Option("truth", help="Semantic maps: truth (the world's classes), "
                                "pipeline (each robot's own perception pipeline, topics fused "
                                "by CLEAR; ~20 s of CPU per robot-mission), pipeline-unfused "
                                "(robot topic numbers at face value)."),
    seed: int = typer.Option(0, min=0, help="Base seed."),
    claims: bool = typer.Option(True, help=CLAIMS_HELP),
    split_survey: bool = typer.Option(True, help=SPLIT_HELP),
    cluster: str | None = typer.Option(None, callback=check_cluster, help=CLUSTER_HELP),
    fresh: bool = typer.Option(False, "--fresh", help="Discard the finished missions kept "
                               "in OUT/jobs.sqlite and start again."),
) -> None:
    """% more targets than the survey by fleet size and what the robots share.

    Example: reefscout fleet reproduce --missions 100 --robots 1,2,4

    Example: reefscout fleet reproduce --worlds booby --robots 1,2 --sharing all
    --selectors ebrm --sources truth,pipeline,pipeline-unfused --missions 10
    """
    from ..experiments.fleet import SOURCES, fleet_cells, run_fleet_experiment
    from ..fleet import SHARING

    ns = [int(n) for n in parse_list(robots, [str(i) for i in range(1, 33)], "fleet sizes")]
    if quick:
        ns = [n for n in ns if n <= 2] or [1, 2]
    cells = fleet_cells(parse_list(worlds, ("booby", "tektite", "small"), "worlds"), ns,
                        tuple(parse_list(sharing, SHARING, "sharing modes")),
                        parse_list(selectors, ("ebrm", "recent", "diversity"), "selectors"),
                        [b * 1000 for b in parse_floats(bandwidths_kbps, "bandwidths")],
                        parse_list(predictor, ("knn", "oracle"), "predictor")[0],
                        claim_plans=claims, split_survey=split_survey,
                        sources=parse_list(sources, SOURCES, "semantic sources"))
    n = missions or (6 if quick else 100)
    with reporting("fleets") as say:
        folder = run_fleet_experiment(out, cells=cells, missions=n, seed=seed,
                                      cluster=cluster, fresh=fresh, progress=say)
    print_results(folder)

