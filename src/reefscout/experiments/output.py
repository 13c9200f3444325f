"""The results folder every experiment writes (DESIGN.md): results.csv, table.md, figures/,
meta.json (seed, version, git revision, parameters, machine)."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..io.files import write_json
from ..runinfo import run_metadata

__all__ = ["ExperimentOutput", "markdown_table", "mean_half"]


def mean_half(v) -> tuple[float, float]:
    """Mean and 95 % half-width (normal approximation, 1.96 standard errors) of a sample;
    the half-width is NaN for fewer than two values."""
    v = np.asarray(v, np.float64)
    if len(v) < 2:
        return float(v.mean()) if len(v) else float("nan"), float("nan")
    return float(v.mean()), float(1.959964 * v.std(ddof=1) / np.sqrt(len(v)))


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str] | None = None,
                   floatfmt: str = ".3g") -> str:
    if not rows:
        return "(no rows)\n"
    cols = list(columns or rows[0].keys())

    def fmt(v: Any) -> str:  # None: not measured (e.g. map segment --no-lda's LDA)
        return "-" if v is None else format(v, floatfmt) if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


class ExperimentOutput:
    """Collects rows and figures for one experiment run and writes them on :meth:`save`."""

    def __init__(self, folder: str | Path, name: str, seed: int, parameters: dict[str, Any]):
        self.folder = Path(folder)
        self.name = name
        self.seed = seed
        self.parameters = parameters
        self.rows: list[dict[str, Any]] = []
        (self.folder / "figures").mkdir(parents=True, exist_ok=True)
        # provenance first, so a crashed run still says what it was; taken once, at the
        # start: the code that ran is the code that was there then (a checkout edited or
        # committed to during a long run must not stamp its results with the later code)
        self.meta = run_metadata(seed, parameters, experiment=name, status="running")
        write_json(self.folder / "meta.json", self.meta)

    def add(self, **row: Any) -> None:
        self.rows.append(row)

    def figure_path(self, name: str) -> Path:
        return self.folder / "figures" / name

    def write_rows(self, name: str, rows: Sequence[dict[str, Any]],
                   columns: Sequence[str] | None = None) -> Path:
        """Write ``rows`` as ``name`` (CSV) in the results folder; ``columns`` default to the
        first row's keys, and keys beyond them are left out."""
        cols = list(columns or (rows[0].keys() if rows else []))
        path = self.folder / name
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        return path

    def save(self, title: str, notes: str = "", columns: Sequence[str] | None = None) -> Path:
        cols = list(columns or (self.rows[0].keys() if self.rows else []))
        self.write_rows("results.csv", self.rows, cols)
        (self.folder / "table.md").write_text(f"# {title}\n\n" + markdown_table(self.rows, cols)
                                              + (f"\n{notes}\n" if notes else ""))
        import datetime as _dt

        write_json(self.folder / "meta.json", {
            **self.meta, "status": "complete",
            "finished_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")})
        return self.folder
