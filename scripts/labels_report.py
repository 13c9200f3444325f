"""Markdown tables of the labels experiment (issue #28) from its results folders:

    python scripts/labels_report.py docs/results/labels-heldout/labels-*
"""

import csv
import sys
from pathlib import Path


def fmt(m, h):
    return "" if m in ("", None) else f"{float(m):+.1f} [{float(m) - float(h):+.1f}, " \
                                      f"{float(m) + float(h):+.1f}]"


def table(folder: Path) -> str:
    rows = list(csv.DictReader((folder / "results.csv").open()))
    out = [f"**{folder.name}** ({rows[0]['worlds']} worlds, {rows[0]['missions']} missions "
           "per arm)", "",
           "| arm | gain over the survey (%) | vs no labels | vs Most Recent | vs Sem. Div. |",
           "|---|---|---|---|---|"]
    for r in rows:
        if r["selector"] in ("ebrm", "none") or r["reward"] == "hier":
            out.append(f"| {r['arm']} | {fmt(r['gain_pct'], r['gain_ci95'])} | "
                       f"{fmt(r.get('vs_no_labels'), r.get('vs_no_labels_ci95'))} | "
                       f"{fmt(r.get('vs_recent'), r.get('vs_recent_ci95'))} | "
                       f"{fmt(r.get('vs_diversity'), r.get('vs_diversity_ci95'))} |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print("\n".join(table(Path(p)) for p in sys.argv[1:]))
