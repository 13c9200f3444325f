"""``reefscout mission``: adaptive exploration missions (thesis ch. 6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from ..errors import InputError
from ._common import (
    CLUSTER_HELP,
    FEATURES_HELP,
    IMAGE_TARGETS_HELP,
    PRIOR_HELP,
    REWARD_HELP,
    SEMANTIC_MAP_HELP,
    check_cluster,
    console,
    given,
    mission_map,
    parse_floats,
    parse_list,
    parse_name_values,
    parse_one,
    parse_origin,
    parse_prior,
    parse_reward,
    parse_targets,
    print_results,
    reporting,
)

mission_app = typer.Typer(help="Adaptive exploration missions with a simulated supervisor "
                               "(thesis ch. 6).", no_args_is_help=True)


@mission_app.command("run")
def mission_run(
    world: str = typer.Option("tektite", help="World preset or a folder from `world generate`."),
    world_seed: int = typer.Option(2023, min=0, help="Seed for a preset world."),
    mission: str = typer.Option("search", help="search or sample."),
    duration_s: float = typer.Option(1500.0, help="Mission duration T in seconds."),
    selector: str = typer.Option("ebrm", help="ebrm, recent, diversity, every or none (a "
                                 "robot without labels)."),
    bandwidth_kbps: float = typer.Option(3.3, help="Acoustic link bandwidth in kbit/s."),
    predictor: str = typer.Option("knn", help="knn or oracle."),
    seed: int = typer.Option(0, min=0, help="Mission seed (start cell, query candidates)."),
    reward: str = typer.Option("hier", help=REWARD_HELP),
    prior: str | None = typer.Option(None, help=PRIOR_HELP),
    image_targets: str | None = typer.Option(None, help=IMAGE_TARGETS_HELP),
    image_features: bool = typer.Option(True, "--image-features/--cell-features",
                                        help=FEATURES_HELP),
    semantic_map: Path | None = typer.Option(None, help=SEMANTIC_MAP_HELP),
    origin: str | None = typer.Option(None, help="LAT,LON of the world's origin (0, 0): "
                                      "georeferences mission.geojson and writes the last plan "
                                      "as a vehicle mission (plan.plan, plan.waypoints)."),
    depth_m: float | None = typer.Option(None, help="Vehicle depth (m) for plan.plan / "
                                         "plan.waypoints (default 2.5 m above the mean "
                                         "sea floor)."),
    foxglove: int | None = typer.Option(None, help="Serve the mission live on a Foxglove "
                                        "WebSocket on this port (127.0.0.1; 0 picks one)."),
    mcap: bool = typer.Option(True, "--mcap/--no-mcap", help="Write mission.mcap for "
                              "Foxglove."),
    out: Path = typer.Option(Path("results/mission"), "--out", "-o"),
) -> None:
    """Run one mission beside the pre-planned survey and write a report (PNG + JSON log,
    mission.geojson, mission.mcap for Foxglove).

    Example: reefscout mission run --world tektite --bandwidth-kbps 1.65 --selector ebrm

    Example: reefscout mission run --world worlds/booby1 --semantic-map maps/booby1
    """
    from ..experiments.mission_report import write_mission_report
    from ..explore.mission import MissionConfig
    from ..explore.simulate import survey_baseline
    from ..world.files import open_world

    reward, prior_ab = parse_reward(reward, prior)
    if foxglove is not None:
        from ..field.foxglove_out import check_port

        check_port(foxglove, "--foxglove")
    w = open_world(world, world_seed)
    Z = mission_map(semantic_map, w)
    cfg = MissionConfig(mission=mission, duration_s=duration_s, selector=selector,
                        predictor=predictor, bandwidth_bps=bandwidth_kbps * 1000,
                        reward=reward, prior=prior_ab, image_features=image_features,
                        image_targets=parse_targets(image_targets))
    geo = parse_origin(origin)
    if geo is None and (w.meta or {}).get("geo"):  # a world from a georeferenced survey
        from ..field.geo import GeoFrame

        geo = GeoFrame.from_dict(w.meta["geo"])
    if depth_m is not None and (not np.isfinite(depth_m) or depth_m < 0):
        raise InputError(f"--depth-m {depth_m}; expected a depth >= 0 m")
    from ..experiments.mission_exports import fly_recorded, write_mission_exports
    from ..field.foxglove_out import FoxgloveLog

    out.mkdir(parents=True, exist_ok=True)
    log = FoxgloveLog(out / "mission.mcap" if mcap else None, port=foxglove) \
        if (mcap or foxglove is not None) else None
    if log is not None and log.port is not None:
        console.print(f"Foxglove: open ws://127.0.0.1:{log.port} in Foxglove (Open "
                      "connection -> Foxglove WebSocket)")
    try:
        with console.status("simulating the mission"):
            res, rec = fly_recorded(w, cfg, np.random.default_rng(seed), semantic_map=Z,
                                    log=log)
            base = survey_baseline(w, cfg, np.random.default_rng(seed))
    except BaseException:
        if log is not None:
            log.__exit__(RuntimeError, None, None)
        raise
    if log is not None:
        log.close()
    folder = write_mission_report(out, w, cfg, res, base, seed=seed, semantic_map=Z,
                                  inputs={"world": world, "world_seed": world_seed,
                                          "semantic_map": semantic_map and str(semantic_map),
                                          "origin": origin})
    write_mission_exports(folder, w, cfg, res, rec, geo=geo, depth_m=depth_m)
    gain = 100 * (res.found - base.found) / max(base.found, 1)
    console.print(f"targets: adaptive {res.found}, survey {base.found} ({gain:+.1f} %); "
                  f"{len(res.queries)} queries; report in {folder}")


@mission_app.command("reproduce")
def mission_reproduce(
    ctx: typer.Context,
    what: str = typer.Argument("tables", help="tables (Tables 6.1-6.2), runtime (Figs. "
                               "6.12-6.13), pipeline (full-pipeline missions over seeds "
                               "against ground-truth semantics) or labels (each selector and "
                               "reward model against the robot without labels, over a family "
                               "of worlds)."),
    out: Path = typer.Option(Path("results/explore"), "--out", "-o"),
    missions: int | None = typer.Option(None, min=1, help="Missions per table cell (thesis: 1500); "
                                        "for pipeline the number of seeds (default 20)."),
    quick: bool = typer.Option(False, help="8 missions per cell on a subset of cells "
                               "(pipeline: 2 seeds)."),
    worlds: str | None = typer.Option(None, help="Comma-separated world presets (default "
                                      "booby,tektite; pipeline: one, default booby)."),
    predictors: str = typer.Option("knn,oracle", help="knn and/or oracle."),
    kinds: str = typer.Option("search,longer,sample", help="Mission rows."),
    selectors: str | None = typer.Option(None, help="Query selectors (default "
                                         "ebrm,recent,diversity; pipeline: one, default "
                                         "ebrm)."),
    bandwidths_kbps: str | None = typer.Option(None, help="Bandwidths (default "
                                               "13.2,6.6,3.3,1.65,0.825; pipeline: one, "
                                               "default 3.3 as in the demo)."),
    sources: str = typer.Option("pipeline,pipeline-raw,truth", help="pipeline only: "
                                "semantic sources (pipeline = corrected frames, pipeline-raw "
                                "= raw frames, truth = ground-truth classes)."),
    every: bool = typer.Option(True, help="Include the Every Obs. (396 kbit/s) reference "
                               "row (the costliest: a query per observation)."),
    hard: bool = typer.Option(True, "--hard/--soft", help="pipeline only: give the mission "
                              "each cell's most frequent topic (one-hot) or its topic "
                              "proportions."),
    textures: str = typer.Option("procedural", help="pipeline only: the rendered classes' "
                                 "textures, 'procedural' or 'real' (quilted from the TagLab "
                                 "mosaic's human-labelled classes in ../shared/data)."),
    map_colour: str = typer.Option("first", help="pipeline only: the colour model whose "
                                   "corrections are mapped, 'first' (the first fit all along) "
                                   "or 'current' (refitted along the stream)."),
    seed: int = typer.Option(0, min=0, help="Base seed (pipeline: the first mission seed)."),
    reward: str = typer.Option("beta", help=REWARD_HELP + " (tables, pipeline)"),
    prior: str | None = typer.Option(None, help=PRIOR_HELP),
    world_seed: int | None = typer.Option(None, min=0, help="Seed of the synthetic worlds "
                                          "(default 2023, the thesis' survey year)."),
    n_worlds: int = typer.Option(1, min=1, help="Fly each cell's missions over this many worlds "
                                 "(seeds world-seed, world-seed + 1, ...) instead of one."),
    image_targets: str | None = typer.Option(None, help=IMAGE_TARGETS_HELP),
    image_features: bool | None = typer.Option(
        None, "--image-features/--cell-features", help="Observe each cell's class mix over "
        "its image footprint, or at the cell alone (default: tables and pipeline the "
        "thesis' cell, labels the image, MissionConfig's default)."),
    family_seeds: str = typer.Option("heldout", help="labels only: the worlds, 'dev' (seeds "
                                     "100-131, for choosing), 'heldout' (7000-7031, for "
                                     "reporting) or FIRST,COUNT."),
    rewards: str = typer.Option("beta,hier", help="labels only: reward models (beta = the "
                                "thesis' fixed prior, hier = the learned shared prior)."),
    answer_likelihood: str = typer.Option("bernoulli", help="labels only: what an answer "
                                          "tells the reward model, 'bernoulli' (Eq. 6.4.21) "
                                          "or 'image' (the image rule's own likelihood)."),
    variation: float = typer.Option(0.0, help="labels only: concentration variation across "
                                    "the site (the world's concentration_variation)."),
    concentrations: str | None = typer.Option(
        None, help="labels only: NAME=VALUE,... target concentrations replacing the family's "
        "for those classes (e.g. reef=0.05,rock=0.25: a family whose rich class is another)."),
    cluster: str | None = typer.Option(None, callback=check_cluster, help=CLUSTER_HELP),
    fresh: bool = typer.Option(False, "--fresh", help="tables: discard the finished "
                               "missions kept in OUT/tables/jobs.sqlite (an interrupted run "
                               "resumes from them) and start again."),
) -> None:
    """Reproduce the tables or run-time figures of thesis ch. 6, or the pipeline's gain.

    Tables keep every finished chunk of missions in OUT/tables/jobs.sqlite: run the same
    command again after an interruption, or with more --missions, and only what is missing
    is flown.

    Example: reefscout mission reproduce tables --worlds tektite --predictors knn
    --kinds search --missions 200

    Example: reefscout mission reproduce pipeline --missions 20 --bandwidths-kbps 3.3
    """
    from ..experiments.explore import MISSIONS, WORLD_SEED, run_runtime, run_tables, table_cells
    from ..explore.config import MissionConfig

    what = parse_one(what, tuple(_REPRODUCE_OPTIONS), "target")
    unused = given(ctx, sorted(_ALL_REPRODUCE_OPTIONS - _REPRODUCE_OPTIONS[what]))
    if unused:  # a pipeline-only option given to tables was silently ignored
        raise InputError(f"{', '.join(unused)} {'is' if len(unused) == 1 else 'are'} not read "
                         f"by `mission reproduce {what}` (each option's help says which "
                         "targets read it)")
    ws = WORLD_SEED if world_seed is None else world_seed
    rw, prior_ab = parse_reward(reward, prior)  # refused before any work
    if what == "runtime":
        folder = run_runtime(out / "runtime", seed=seed)
    elif what == "tables":
        bws = [b * 1000 for b in parse_floats(bandwidths_kbps or "13.2,6.6,3.3,1.65,0.825",
                                              "bandwidths (kbit/s)")]
        cells = table_cells(parse_list(worlds or "booby,tektite", ("booby", "tektite",
                                                                    "small"), "worlds"),
                            parse_list(predictors, ("knn", "oracle"), "predictors"),
                            parse_list(kinds, tuple(MISSIONS), "mission kinds"),
                            parse_list(selectors or "ebrm,recent,diversity",
                                        ("ebrm", "recent", "diversity"), "selectors"),
                            bws, every=every, prior=prior_ab, reward=rw,
                            image_targets=parse_targets(image_targets),
                            **({} if image_features is None
                               else {"image_features": image_features}))
        n = missions or (8 if quick else 1500)
        with reporting("missions") as say:
            folder = run_tables(out / "tables", cells=cells, missions=n, seed=seed,
                                cluster=cluster, world_seed=ws, n_worlds=n_worlds,
                                fresh=fresh, progress=say)
    elif what == "pipeline":
        from ..experiments.pipeline_missions import SOURCES, run_pipeline_missions

        world = parse_one(worlds or "booby", ("booby", "tektite", "small"), "world")
        selector = parse_one(selectors or "ebrm", ("ebrm", "recent", "diversity"),
                              "selector")
        kbps = parse_one(bandwidths_kbps or "3.3", None, "bandwidth")
        try:
            kbps = float(kbps)
        except ValueError:
            raise InputError(f"bandwidth {kbps!r} is not a number (kbit/s)") from None
        mission = {"reward": rw, "prior": prior_ab, "image_features":
                   MissionConfig.thesis().image_features if image_features is None
                   else image_features}
        mission["image_targets"] = parse_targets(image_targets)
        textures = parse_one(textures, ("procedural", "real"), "textures")
        map_colour = parse_one(map_colour, ("first", "current"), "--map-colour")
        pipeline = ({"hard": hard} | ({"textures": "real"} if textures == "real" else {})
                    | ({"map_colour": "current"} if map_colour == "current" else {}))
        if textures == "real":  # before any mission: the workers would find it missing late
            from ..world.texture_bank import taglab_data_dir

            taglab_data_dir()
        with reporting("missions") as say:
            folder = run_pipeline_missions(
                out / "pipeline", seeds=missions or (2 if quick else 20), first_seed=seed,
                world=world, world_seed=ws, bandwidth_kbps=kbps, selector=selector,
                sources=parse_list(sources, SOURCES, "sources"), cluster=cluster,
                mission=mission, pipeline=pipeline, progress=say)
    elif what == "labels":
        from ..experiments.labels import DEV_SEEDS, HELDOUT_SEEDS, default_arms, run_labels

        family = parse_one(worlds or "tektite", ("booby", "tektite", "small"), "world")
        if family_seeds in ("dev", "heldout"):
            ws_list = DEV_SEEDS if family_seeds == "dev" else HELDOUT_SEEDS
        else:
            parts = family_seeds.split(",")
            try:
                first, count = (int(p) for p in parts) if len(parts) == 2 else (-1, 0)
            except ValueError:
                first, count = -1, 0
            if first < 0 or count < 1:
                raise InputError(f"--family-seeds {family_seeds!r}; expected 'dev', 'heldout' "
                                 "or FIRST,COUNT: the first world seed (>= 0) and how many "
                                 "worlds (>= 1), e.g. 9300,128")
            ws_list = tuple(range(first, first + count))
        if not 0 <= variation <= 3:
            raise InputError(f"--variation {variation}; expected 0 .. 3")
        conc = (parse_name_values(concentrations, "--concentrations") if concentrations
                else None)
        arms = default_arms(
            tuple(b * 1000 for b in parse_floats(bandwidths_kbps or "13.2,1.65,0.825",
                                                  "bandwidths (kbit/s)")),
            tuple(parse_list(selectors or "ebrm,recent,diversity",
                             ("ebrm", "recent", "diversity"), "selectors")),
            tuple(parse_list(rewards, ("beta", "hier", "logistic"), "reward models")))
        if prior is not None and "beta" not in rewards:
            raise InputError("--prior is the fixed prior of the beta reward model; add beta "
                             "to --rewards")
        mission = {"prior": parse_prior(prior), "image_targets": parse_targets(image_targets),
                   "answer_likelihood": parse_one(answer_likelihood, ("bernoulli", "image"),
                                                  "answer likelihood")}
        if image_features is not None:
            mission["image_features"] = image_features
        with reporting("worlds") as say:
            name = f"labels-{family}" + (f"-v{variation:g}" if variation else "") + (
                "-" + "-".join(f"{k}{v:g}" for k, v in sorted(conc.items())) if conc else "")
            folder = run_labels(out / name,
                                family=family, seeds=ws_list, variation=variation,
                                missions_per_world=missions or (1 if quick else 2),
                                arms=arms, seed=seed, mission=mission, cluster=cluster,
                                concentrations=conc, progress=say)
    print_results(folder)


#: the options each ``mission reproduce`` target reads (any other given is refused)
_COMMON_REPRODUCE = {"out", "seed"}
_REPRODUCE_OPTIONS = {
    "runtime": _COMMON_REPRODUCE,
    "tables": _COMMON_REPRODUCE | {
        "quick", "missions", "worlds", "predictors", "kinds", "selectors", "bandwidths_kbps",
        "every", "reward", "prior", "world_seed", "n_worlds", "image_targets", "image_features",
        "cluster", "fresh"},
    "pipeline": _COMMON_REPRODUCE | {
        "quick", "missions", "worlds", "selectors", "bandwidths_kbps", "sources", "hard",
        "textures", "map_colour", "reward", "prior", "world_seed", "image_targets",
        "image_features", "cluster"},
    "labels": _COMMON_REPRODUCE | {
        "quick", "missions", "worlds", "selectors", "bandwidths_kbps", "prior", "image_targets",
        "image_features", "family_seeds", "rewards", "answer_likelihood", "variation",
        "concentrations", "cluster"},
}
_ALL_REPRODUCE_OPTIONS = set().union(*_REPRODUCE_OPTIONS.values())

