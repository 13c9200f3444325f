"""What the command groups share: the console, progress bars and option parsers."""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import timedelta

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from ..errors import InputError

console = Console(stderr=True)


#: where stderr is no terminal (a log file, ``nohup``), progress is a line this often (s)
PLAIN_PROGRESS_S = 60.0


class _Progress(Progress):
    """A rich progress bar.  Rich draws nothing but the final state where its console is no
    terminal, so there, for runs of hours into a log file, it also prints each task's state
    as a line: at the first update and then at most every ``interval_s`` seconds."""

    def __init__(self, *columns, interval_s: float, **kwargs):
        super().__init__(*columns, **kwargs)
        self.interval_s = float(interval_s)
        self._logged = -np.inf

    def update(self, task_id, **kwargs) -> None:
        super().update(task_id, **kwargs)
        self._log()

    def advance(self, task_id, advance: float = 1) -> None:
        super().advance(task_id, advance)
        self._log()

    def _log(self) -> None:
        now = time.monotonic()
        if self.console.is_terminal or now - self._logged < self.interval_s:
            return
        self._logged = now
        for t in self.tasks:
            line = t.description
            count = f"{t.completed:g}/{t.total:g}" if t.total is not None else ""
            if count and count not in line:  # the experiments' messages carry their count
                line += f" {count}"
            line += f" (elapsed {timedelta(seconds=round(t.elapsed or 0))}"
            if t.time_remaining is not None:
                line += f", ~{timedelta(seconds=round(t.time_remaining))} left"
            self.console.print(line + ")", highlight=False, markup=False)


def progress_bar(interval_s: float | None = None) -> Progress:
    """The commands' progress bar (a line every ``interval_s``, default ``PLAIN_PROGRESS_S``,
    where stderr is no terminal)."""
    return _Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                     TimeRemainingColumn(), console=console,
                     interval_s=PLAIN_PROGRESS_S if interval_s is None else interval_s)


_COUNT = re.compile(r"(\d+)/(\d+)")


@contextmanager
def reporting(what: str) -> Iterator[Callable[[str], None]]:
    """A progress bar for an experiment's ``progress(message)`` callback, which it yields: each
    message becomes the bar's text, and the last ``done/total`` count in it (``"missions:
    12/480 chunks"``) moves the bar and its time estimate."""
    with progress_bar() as prog:
        task = prog.add_task(what, total=None)

        def say(message: str) -> None:
            counts = _COUNT.findall(message)
            if counts:
                done, total = map(int, counts[-1])
                prog.update(task, description=message, completed=done, total=total)
            else:
                prog.update(task, description=message)

        yield say


def parse_list(text: str, allowed, what: str) -> list:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise InputError(f"{what} {bad or text!r} not recognised; expected a comma-separated "
                         f"list of {list(allowed)}")
    return items


PRIOR_HELP = ("alpha0,beta0 of the thesis' fixed Beta prior on every class's target "
              "concentration (Eqs. 6.4.4-6.4.6; with --reward beta); default 1,1 (flat).")
REWARD_HELP = ("Reward model: hier (a prior shared by the classes, learned from every label; "
               "the default of missions), beta (the thesis' fixed prior, see --prior; the "
               "default of reproductions) or logistic.")
FEATURES_HELP = ("Observe each cell's class mix over its image footprint (what the supervisor "
                 "answers about; the default) or at the cell alone (the thesis').")


def parse_reward(reward: str, prior: str | None) -> tuple[str, tuple[float, float]]:
    """``(--reward, --prior)`` checked together: a prior is the beta model's."""
    reward = parse_one(reward, ("hier", "beta", "logistic"), "--reward")
    prior_ab = parse_prior(prior)  # a malformed prior is refused as such first
    if prior is not None and reward != "beta":
        raise InputError(f"--prior {prior} is the thesis' fixed prior of --reward beta; "
                         f"--reward {reward} does not use it")
    return reward, prior_ab
IMAGE_TARGETS_HELP = ("What the simulated supervisor answers and the score counts: W,H (m) "
                       "of the image footprint, a location being a target when sea fans cover "
                       ">= 5 % of its image (the thesis' labels, Sec. 6.5.1); default the "
                       "camera's 2.887,2.165 (2.5 m altitude, 60 deg FOV); 'cell': a fan in "
                       "the cell itself.")


def parse_targets(text: str | None):
    """``--image-targets``: None -> the camera's footprint (the default); ``cell`` -> the cell
    rule (None in :class:`~reefscout.explore.config.MissionConfig`); ``W,H`` -> that
    footprint."""
    from ..explore.config import CAMERA_FOOTPRINT_M

    if text is None:
        return CAMERA_FOOTPRINT_M
    if text.strip().lower() == "cell":
        return None
    return parse_pair(text, "image footprint", "2.9,2.2 or cell")


def parse_floats(text: str, what: str) -> list[float]:
    """A comma-separated list of positive numbers, or a clear :class:`InputError`."""
    try:
        vals = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        vals = []
    if not vals or not all(v > 0 and np.isfinite(v) for v in vals):
        raise InputError(f"{what} {text!r} not recognised; expected a comma-separated list of "
                         "positive numbers")
    return vals


def parse_pair(text: str | None, what: str, example: str) -> tuple[float, float] | None:
    """``"a,b"`` -> two finite positive floats; ``None`` stays ``None``."""
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{what} {text!r} not recognised; expected two comma-separated "
                         f"positive numbers such as '{example}'") from None
    if not (a > 0 and b > 0 and np.isfinite(a) and np.isfinite(b)):
        raise InputError(f"{what} {text!r}; expected two finite numbers > 0")
    return a, b


def parse_prior(text: str | None) -> tuple[float, float]:
    """``"alpha0,beta0"`` of the Beta prior (Eqs. 6.4.4-6.4.6); ``None``: the mission default."""
    from ..explore.mission import MissionConfig

    pair = parse_pair(text, "prior alpha0,beta0", "1,1")
    return MissionConfig.prior if pair is None else pair


ENCODING_HELP = ("How the image stores intensities: 'linear' (reefscout's renders, raw "
                 "conversions) or 'srgb' (a camera's JPEG/PNG: linearised before the fit, the "
                 "corrected image encoded back).")


def parse_name_values(text: str, what: str) -> dict[str, float]:
    """``NAME=VALUE,...`` as a dict, each value a probability in [0, 1]."""
    out: dict[str, float] = {}
    for item in (t.strip() for t in text.split(",") if t.strip()):
        name, sep, value = item.rpartition("=")
        try:
            v = float(value)
        except ValueError:
            v = float("nan")
        if not sep or not name.strip() or not 0 <= v <= 1:
            raise InputError(f"{what} {text!r}: expected NAME=VALUE pairs with values in "
                             "[0, 1], e.g. reef=0.05,rock=0.25")
        out[name.strip()] = v
    if not out:
        raise InputError(f"{what} {text!r}: expected NAME=VALUE pairs")
    return out


def parse_one(text: str, allowed, what: str) -> str:
    """Exactly one item of a comma-separated option (``allowed`` None: anything)."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if len(items) != 1 or (allowed is not None and items[0] not in allowed):
        raise InputError(f"{what} {text!r}: expected exactly one"
                         + (f" of {list(allowed)}" if allowed is not None else " value"))
    return items[0]


SEMANTIC_MAP_HELP = ("Fly on this map from `map build --world` (its topics) instead of the "
                     "world's habitat classes.")


def mission_map(path, world) -> np.ndarray | None:
    """``--semantic-map``: the map to fly on (None without one), saying what was filled in."""
    if path is None:
        return None
    from ..explore.sources import load_mission_map

    Z, filled = load_mission_map(path, world)
    console.print(f"semantic map {path}: {Z.shape[-1]} topics"
                  + (f"; {filled:.1%} of the cells it never saw filled in by KNN extrapolation"
                     if filled else ""))
    return Z



@contextmanager
def written_atomically(path, *, folder: bool = False) -> Iterator:
    """Yield a temporary path beside ``path`` to write to; on success it replaces ``path``
    (a folder's files are moved into ``path``, which may exist), on failure it is removed:
    an interrupted or failed command leaves no half-written output behind."""
    import os
    import shutil
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")  # same suffix
    if folder:
        tmp.mkdir(exist_ok=True)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True) if tmp.is_dir() else tmp.unlink(missing_ok=True)
        raise
    if folder:
        path.mkdir(exist_ok=True)
        for f in tmp.iterdir():
            os.replace(f, path / f.name)
        tmp.rmdir()
    else:
        os.replace(tmp, path)


def parse_origin(text: str | None):
    """``--origin LAT,LON``: the :class:`~reefscout.field.geo.GeoFrame` with its local origin
    there (None without one)."""
    from ..field.geo import GeoFrame

    if text is None:
        return None
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--origin {text!r}; expected LAT,LON in decimal degrees") from None
    return GeoFrame.at_origin(lat, lon)


CLUSTER_HELP = ("Dask scheduler address (tcp://HOST:PORT or HOST:PORT): run the jobs on its "
                "workers.")


def check_cluster(address: str | None) -> str | None:
    """``--cluster``: a Dask scheduler address, its form checked as the command line is parsed
    (``distributed`` refused a malformed one only when the run connected, with a traceback);
    whether a scheduler answers there is known only when the run connects."""
    if address is None:
        return None
    from distributed.comm import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls", "ws", "wss"):
            host, port = parse_host_port(location)
            if not host or not 0 < int(port) < 65536:
                raise ValueError("no host" if not host else f"port {port}")
    except (ValueError, TypeError) as exc:
        raise typer.BadParameter(f"{address!r} is not a Dask scheduler address ({exc}); "
                                 "expected tcp://HOST:PORT, e.g. tcp://10.0.0.5:8786"
                                 ) from None
    return address


def given(ctx: typer.Context, names) -> list[str]:
    """Which of the parameters ``names`` the user set (on the command line or through the
    environment), as their option names."""
    out = []
    for name in names:
        src = ctx.get_parameter_source(name)
        if src is not None and src.name in ("COMMANDLINE", "ENVIRONMENT"):
            out.append("--" + name.replace("_", "-"))
    return out


def print_results(folder, *, tail: int | None = None) -> None:
    """An experiment's result: its ``table.md`` on stdout (the progress and messages are on
    stderr, so ``> table.md`` keeps just the table; ``tail``: only its last characters), then
    what it wrote, on stderr."""
    from pathlib import Path

    folder = Path(folder)
    table = (folder / "table.md").read_text()
    print(table if tail is None else table[-tail:])
    figs = sorted((folder / "figures").glob("*.png"))
    files = sorted(f.name for f in folder.iterdir() if f.is_file() and not f.name.startswith("."))
    console.print(f"wrote {folder}/: {', '.join(files)}"
                  + (f"; figures/ ({', '.join(f.name for f in figs)})" if figs else ""))
