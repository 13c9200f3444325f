"""``reefscout demo`` and ``reefscout serve``: the end-to-end demo and the supervisor's page."""

from __future__ import annotations

import logging
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from ..errors import InputError
from ._common import console, progress_bar


def demo(
    out: Path = typer.Option(Path("demo-output"), "--out", "-o"),
    seed: int = typer.Option(0, min=0, help="Mission seed."),
    world: str = typer.Option("booby", help="World preset, or 'photo' (the TagLab 2014 "
                              "orthomosaic in ../shared/data as a photo-textured site)."),
    duration_s: float = typer.Option(1500.0, help="Mission duration T (s)."),
    bandwidth_kbps: float = typer.Option(3.3, help="Acoustic link bandwidth (kbit/s)."),
) -> None:
    """One end-to-end mission beside the pre-planned survey, with a report.

    Rendered frames -> DeepSeeColor -> online topic model -> EBRM queries to a simulated
    supervisor -> hotspot plans.

    Example: reefscout demo --out demo-output
    """
    from .._validate import positive_float
    from ..experiments.demo import photo_data_dir, run_demo

    # refused before the bar starts (a NaN duration was its total, and crashed it)
    duration_s = positive_float(duration_s, "--duration-s")
    bandwidth_kbps = positive_float(bandwidth_kbps, "--bandwidth-kbps")
    from ..errors import ConfigError
    from ..world import PRESETS

    if world != "photo" and world not in PRESETS:
        raise ConfigError(f"--world {world!r}; expected 'photo' or a preset: "
                          f"{', '.join(sorted(PRESETS))}")
    if world == "photo":
        photo_data_dir()  # its data, before the bar
    with progress_bar() as prog:
        task = prog.add_task("mission time (s)", total=duration_s)
        summary = run_demo(out, seed=seed, world=world, duration_s=duration_s,
                           bandwidth_kbps=bandwidth_kbps,
                           progress=lambda t, T: prog.update(task, completed=t))
    gain = 100 * (summary["found"] - summary["survey_found"]) / max(summary["survey_found"], 1)
    t = Table(title="reefscout demo")
    t.add_column("item")
    t.add_column("value")
    for k, v in (("targets found (adaptive)", summary["found"]),
                 ("targets found (pre-planned survey)", summary["survey_found"]),
                 ("improvement", f"{gain:+.1f} %"),
                 ("queries sent / answered", f"{summary['queries']} / {summary['labels']}"),
                 ("frames processed", summary["frames"]), ("topics learned", summary["topics"]),
                 ("map AMI vs ground truth", f"{summary['ami']:.3f}"),
                 ("wall time", f"{summary['wall_s']:.0f} s"),
                 ("report", f"{summary['folder']}/report.md")):
        t.add_row(k, str(v))
    Console().print(t)


def serve(
    world: str = typer.Option("booby", help="World of the first mission: a preset, or a folder "
                              "from `world generate` / `world from-labels` (offered to "
                              "new missions under its folder name)."),
    bandwidth_kbps: float = typer.Option(3.3, help="Acoustic link bandwidth (kbit/s)."),
    duration_s: float = typer.Option(1500.0, help="The new mission's duration T (simulated "
                                     "s)."),
    host: str = typer.Option("127.0.0.1", help="Interface to listen on (loopback by default)."),
    port: int = typer.Option(8765),
    db: Path = typer.Option(Path("reefscout-supervisor.sqlite"), help="SQLite database."),
    speed: float = typer.Option(20.0, help="Simulated seconds per wall-clock second."),
    checkpoint_s: float = typer.Option(10.0, help="Wall seconds of flying between a mission's "
                                       "checkpoints, from which a restart resumes it instead "
                                       "of re-flying it (0: none)."),
    token: str | None = typer.Option(None, envvar="REEFSCOUT_TOKEN",
                                     help="The server's token, >= 16 characters (default: a "
                                     "new random one)."),
    public_read: bool = typer.Option(False, "--public-read", help="Let anyone who can reach "
                                     "the server read missions, maps and images without the "
                                     "token (a wall display); answers still need it."),
    allow_host: list[str] = typer.Option([], "--allow-host", help="Another Host name the page "
                                         "may be opened under (repeatable); the loopback "
                                         "names and --host are always allowed."),
    new_mission: bool = typer.Option(True, help="Start a mission if none is running."),
    robots: int = typer.Option(1, help="Robots in the new mission (a fleet answered by you; "
                               "1 to 8)."),
    sharing: str = typer.Option("all", help="What a fleet shares besides you: 'labels' (one "
                                "reward model and link) or 'all' (also one map)."),
    semantics: str = typer.Option("truth", help="What the robots know of the habitats: 'truth' "
                                  "(the world's classes) or 'learned' (topics of their own "
                                  "perception pipelines; ~20 s of CPU per robot-mission); "
                                  "--semantic-map makes it 'map'."),
    semantic_map: Path | None = typer.Option(None, help="Fly the new mission on this semantic "
                                             "map of --world (`survey map`, `map build "
                                             "--world`): its topics, not the world's classes."),
    foxglove: int | None = typer.Option(None, help="Also show the missions live on a Foxglove "
                                        "WebSocket on this port (on --host)."),
    reward: str = typer.Option("hier", help="The new mission's reward model: hier (a prior "
                               "shared by the classes, learned from every label) or beta (the "
                               "thesis' fixed flat prior; cheaper per decision)."),
    images: bool = typer.Option(True, help="Render each query's image (as sent, and "
                                "colour-corrected) for the page; --no-images saves ~4 s of CPU "
                                "at start (torch) and ~0.2 s a query on a slow computer."),
) -> None:
    """Serve the supervisor's web page: watch missions and answer the robots' queries.

    Running missions in the database are resumed (no answered label is lost).
    Example: reefscout serve --world tektite --bandwidth-kbps 1.65 --port 8765

    Example: reefscout serve --robots 3 --sharing all

    Example: reefscout serve --world worlds/vos   (a world from `reefscout world from-labels`)

    Example: reefscout serve --semantics learned   (robots that learn their own topics)

    Example: reefscout serve --world worlds/mysite --semantic-map survey-out/map   (your survey)
    """
    import uvicorn
    from pydantic import ValidationError

    from ..supervisor.app import NewMission, Supervisor, create_app
    from ..supervisor.guard import LOOPBACK, MIN_TOKEN_CHARS, host_names
    from ..world.reef import PRESETS

    if token is not None and len(token) < MIN_TOKEN_CHARS:
        raise InputError(f"--token: {len(token)} characters; at least {MIN_TOKEN_CHARS} are "
                         "needed (leave it out and the server makes a random one)")
    if not 0 < port < 65536:
        raise InputError(f"--port: {port} is not a TCP port (1-65535)")
    if not checkpoint_s >= 0 or checkpoint_s == float("inf"):
        raise InputError(f"--checkpoint-s: {checkpoint_s}; expected wall seconds >= 0 (0: no "
                         "checkpoints)")
    _check_bind(host, port)

    world_dir = None
    if world not in PRESETS:
        if not Path(world).exists():
            raise InputError(f"--world: {world!r} is neither a preset {sorted(PRESETS)} nor an "
                             "existing world folder")
        world_dir, world = Path(world), Path(world).resolve().name
    if semantic_map is not None:
        if semantics == "learned":
            raise InputError("--semantic-map gives the robots a map; --semantics learned makes "
                             "them learn their own: choose one")
        semantics = "map"
    elif semantics == "map":
        raise InputError("--semantics map needs --semantic-map PATH")
    try:
        spec = NewMission(name="mission" if robots == 1 else f"fleet of {robots}", world=world,
                          bandwidth_kbps=bandwidth_kbps, duration_s=duration_s,
                          robots=robots, sharing=sharing, semantics=semantics, reward=reward)
    except ValidationError as e:
        raise InputError("; ".join(f"--{'-'.join(map(str, err['loc'])).replace('_', '-')}: "
                                   f"{err['msg']}" for err in e.errors())) from None
    if semantic_map is not None:  # read and checked before the database is made
        from ..explore.sources import load_mission_map
        from ..world.files import load_world
        from ..world.reef import generate_world

        load_mission_map(semantic_map, load_world(world_dir) if world_dir is not None
                         else generate_world(world, spec.world_seed))
    fox = None
    if foxglove is not None:  # before the database: Supervisor makes it below
        from ..field.foxglove_out import FoxgloveLog, check_port

        fox = FoxgloveLog(port=check_port(foxglove, "--foxglove"), host=host)
        console.print(f"Foxglove: ws://{host}:{fox.port} (Open connection -> Foxglove "
                      "WebSocket)")
    # how each mission resumed (from its checkpoint, or re-flown from its answers) is logged
    logging.getLogger("reefscout.supervisor").setLevel(logging.INFO)
    sup = Supervisor(db, token=token, speed=speed, foxglove=fox, checkpoint_s=checkpoint_s,
                     images=images)
    try:
        if world_dir is not None:
            sup.add_world(world_dir, world)
        if semantic_map is not None:
            console.print(f"semantic map for {world}: {sup.add_semantic_map(world, semantic_map)}")
        resumed = sup.resume()
        if new_mission and not resumed:
            sup.create(spec)
    except BaseException:
        sup.shutdown()
        if fox is not None:
            fox.close()
        raise
    shown = host if host not in ("0.0.0.0", "::") else "127.0.0.1"
    url = f"http://{'[' + shown + ']' if ':' in shown else shown}:{port}/"
    console.print(f"supervisor page: {url}#token={sup.token}\n"
                  f"token (shown once; the page keeps it for its tab only): {sup.token}\n"
                  f"resumed missions: {resumed or 'none'}; database: {db}")
    if host not in LOOPBACK:
        console.print(
            f"[bold red]WARNING: listening on {host}, beyond this machine's loopback.[/bold red]"
            " Anyone on that network can reach the server; the token is all that stands "
            "between them and your missions, and it crosses the network in plain HTTP. Put it "
            "behind TLS (a reverse proxy) or an SSH tunnel, or bind 127.0.0.1.")
    if public_read:
        console.print("[yellow]--public-read: missions, maps, images and labellers' names "
                      "are readable without the token.[/yellow]")
    for mid, why in sup.not_resumed.items():
        console.print(f"[yellow]mission {mid} not resumed: {why}[/yellow]")
    app = create_app(sup, public_read=public_read, hosts=host_names(host, allow_host))
    try:
        # keep-alive 30 s, not uvicorn's 5: a client on a loaded ground-station computer can
        # stall for seconds between polls, and a connection closed just as it sends a request
        # comes back as "server disconnected without sending a response"
        uvicorn.run(app, host=host, port=port, log_level="warning", timeout_keep_alive=30)
    finally:
        sup.shutdown()
        if fox is not None:
            fox.close()


def _check_bind(host: str, port: int) -> None:
    """Refuse a host that does not resolve or a port already taken before the database is made
    and the token printed (the web server found either only when it started, after both)."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise InputError(f"--host {host!r} does not resolve ({exc.strerror}); expected an "
                         "address of this machine, e.g. 127.0.0.1") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds
        try:
            sock.bind(addr)
        except OSError as exc:
            raise InputError(f"cannot listen on {host}:{port} ({exc.strerror}): another server "
                             "there, or not an address of this machine; pick another --port "
                             "or --host") from None
