"""The ``reefscout`` command line (typer + rich): one module per command group."""

from __future__ import annotations

import gc
import logging
import shutil
import sys

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .. import __version__
from ..errors import InputError
from ._common import console
from .color import color_app
from .fleet import fleet_app
from .fuse import fuse_app
from .maps import map_app
from .mission import mission_app
from .olp import olp_app
from .serve import demo, serve
from .survey import survey_app
from .vocab import vocab_app
from .world import world_app

__all__ = ["app", "main"]

app = typer.Typer(help="reefscout: human-in-the-loop adaptive visual exploration for "
                       "underwater robots.", no_args_is_help=True, add_completion=False)
def _version(value: bool) -> None:
    if value:
        typer.echo(f"reefscout {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """reefscout: human-in-the-loop adaptive visual exploration for underwater robots."""


app.add_typer(world_app, name="world")
app.add_typer(color_app, name="color")
app.add_typer(map_app, name="map")
app.add_typer(olp_app, name="olp")
app.add_typer(fuse_app, name="fuse")
app.add_typer(mission_app, name="mission")
app.add_typer(fleet_app, name="fleet")
app.add_typer(survey_app, name="survey")
app.add_typer(vocab_app, name="vocab")


@app.command()
def info() -> None:
    """Versions, available backends, presets and whether the shared data is present."""
    import numba

    from ..world import PRESETS, WATER_TYPES

    t = Table(title=f"reefscout {__version__}")
    t.add_column("item")
    t.add_column("value")
    t.add_row("python", sys.version.split()[0])
    t.add_row("numpy", np.__version__)
    t.add_row("numba", f"{numba.__version__} ({numba.config.NUMBA_NUM_THREADS} threads)")
    try:
        import torch

        dev = "cuda" if torch.cuda.is_available() else "cpu"
        t.add_row("torch", f"{torch.__version__} ({dev})")
    except ImportError:
        t.add_row("torch", "not installed (needed by reefscout.color)")
    try:
        import distributed

        t.add_row("dask distributed", distributed.__version__)
    except ImportError:
        t.add_row("dask distributed", "not installed")
    t.add_row("world presets", ", ".join(
        f"{k} ({v.width_m:g}x{v.height_m:g} m)" for k, v in PRESETS.items()))
    t.add_row("water types", ", ".join(WATER_TYPES))
    from ..data import shared_data_dir

    shared = shared_data_dir()
    t.add_row("shared data", str(shared) if shared else "absent (set REEFSCOUT_DATA)")
    Console().print(t)


app.command()(demo)
app.command()(serve)

#: below this many columns ``--help`` is click's plain layout: rich's panels give the option
#: names, their ``--no-`` forms, types and help a column each, and at 80 columns cut the long
#: names ("--save-intermed…"); the plain layout wraps the help under whole names
RICH_HELP_COLUMNS = 110


def _plain_help_if_narrow(typer_app: typer.Typer, columns: int) -> None:
    """Every command's help in click's plain layout where the terminal (or ``COLUMNS``) is
    narrower than :data:`RICH_HELP_COLUMNS`, or is no terminal (help piped to a file)."""
    if columns >= RICH_HELP_COLUMNS:
        return
    typer_app.rich_markup_mode = None
    for group in typer_app.registered_groups:
        _plain_help_if_narrow(group.typer_instance, columns)


_plain_help_if_narrow(app, shutil.get_terminal_size((80, 24)).columns)


def main() -> None:
    """Entry point: turns :class:`InputError` and file-system errors (a missing file, a file
    where a folder was expected, no permission) into a one-line message and exit code 2.

    The command's objects are frozen out of the garbage collector before the interpreter
    exits (:func:`gc.freeze`): its last collection would otherwise walk torch's and numba's
    module graphs for ~0.4 s after every command that imported them, with nothing left to
    write.  The exit is the normal one otherwise (``atexit`` handlers, flushed streams)."""
    logging.basicConfig(level=logging.WARNING)
    try:
        app()
    except InputError as exc:
        console.print(f"[red]error:[/red] {escape(str(exc))}", soft_wrap=True)
        sys.exit(2)
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        console.print(f"[red]error:[/red] {escape(where + (exc.strerror or str(exc)))}",
                      soft_wrap=True)
        sys.exit(2)
    finally:
        gc.freeze()

