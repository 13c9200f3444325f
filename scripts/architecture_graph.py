"""Redraw the package graph in docs/architecture.md from the real imports (what
tests/test_architecture.py checks):  python scripts/architecture_graph.py"""

import re
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_architecture import DOC, package_edges  # noqa: E402

if __name__ == "__main__":
    edges = "\n".join(f"    {a} --> {b}" for a, b in sorted(package_edges(
        grimp.build_graph("reefscout"))))
    text = DOC.read_text()
    new = re.sub(r"```mermaid\ngraph TD\n.*?```", f"```mermaid\ngraph TD\n{edges}\n```", text,
                 flags=re.S)
    DOC.write_text(new)
    print(f"{DOC}: {'redrawn' if new != text else 'already up to date'}")
