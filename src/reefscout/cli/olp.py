"""``reefscout olp``: the online-learning experiments (thesis ch. 5)."""

from __future__ import annotations

from pathlib import Path

import typer

from ..errors import InputError
from ._common import CLUSTER_HELP, check_cluster, print_results, reporting

olp_app = typer.Typer(help="Online-learning library experiments (thesis ch. 5).",
                      no_args_is_help=True)


@olp_app.command("reproduce")
def olp_reproduce(
    name: str = typer.Argument(..., help="table-5.11, table-5.12, table-5.13, table-5.14, "
                               "two-arm, gauss-5, beta-10, bai, samples, trial or pricing."),
    out: Path = typer.Option(Path("results/olp"), "--out", "-o"),
    trials: int | None = typer.Option(None, help="Trials (default: the thesis' count)."),
    quick: bool = typer.Option(False, help="Few trials (and shorter sweeps) for a smoke run."),
    seed: int = typer.Option(0, min=0),
    cluster: str | None = typer.Option(None, callback=check_cluster, help=CLUSTER_HELP),
) -> None:
    """Reproduce a table or figure of thesis ch. 5 (EBRM and baselines) with 95 % intervals.

    Example: reefscout olp reproduce table-5.11 --trials 2000
    """
    from .._validate import positive_int
    from ..experiments.olp import EXPERIMENTS, run_experiment

    if name not in EXPERIMENTS:
        raise InputError(f"unknown experiment {name!r}; expected one of {list(EXPERIMENTS)}")
    if trials is not None:
        positive_int(trials, "--trials")
    with reporting(f"olp {name}") as say:
        folder = run_experiment(name, out / name, seed=seed, trials=trials, quick=quick,
                                cluster=cluster, progress=say)
    print_results(folder)
