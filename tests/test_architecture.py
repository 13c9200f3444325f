"""The import graph is the architecture (docs/architecture.md): layers import only downward,
siblings of a layer not each other, no module takes part in an import circle, and the
architecture page draws the package graph as it really is."""

import re
from pathlib import Path

import grimp
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

#: top to bottom; a tuple is a layer of independent siblings, a list one whose members may
#: import each other
LAYERS = [
    ("__main__",), ("cli",), ("supervisor",), ("experiments",), ("fleet",), ("explore",),
    ("color", "semantics", "fusion", "olp", "world", "field"), ("io",),
    ("frame", "trajectory", "semantic_map"), ("camera", "grid", "water", "pixels"),
    ["_plot", "_stats", "_threads", "_validate", "data", "parallel", "runinfo", "checkpoint",
     "errors"],
]
DOC = Path(__file__).parents[1] / "docs" / "architecture.md"


@pytest.fixture(scope="module")
def graph():
    return grimp.build_graph("reefscout")


def test_layers_import_only_downward(graph):
    layers = [grimp.Layer(*m, independent=isinstance(m, tuple)) for m in LAYERS]
    bad = graph.find_illegal_dependencies_for_layers(layers=layers, containers={"reefscout"})
    assert not bad, "upward or sibling imports:\n" + "\n".join(
        f"{d.importer} -> {d.imported}: " + "; ".join(
            " -> ".join(r.chain) if hasattr(r, "chain") else str(r) for r in d.routes)
        for d in bad)


def test_every_top_level_module_has_a_layer(graph):
    top = {m.split(".")[1] for m in graph.modules if m.count(".") >= 1}
    placed = {m for layer in LAYERS for m in layer}
    assert top == placed, f"not placed: {sorted(top - placed)}; gone: {sorted(placed - top)}"


def _module_cycles(graph) -> list[list[str]]:
    mods = sorted(graph.modules)
    index = {m: i for i, m in enumerate(mods)}
    rows, cols = [], []
    for m in mods:
        for imp in graph.find_modules_directly_imported_by(m):
            rows.append(index[m])
            cols.append(index[imp])
    adj = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(mods), len(mods)))
    n, lab = connected_components(adj, directed=True, connection="strong")
    return [[mods[i] for i in np.flatnonzero(lab == c)] for c in range(n)
            if (lab == c).sum() > 1]


def test_no_import_circles(graph):
    """Between modules (a package's ``__init__`` re-exporting its own modules is not a circle:
    the graph counts the modules, and re-exports point one way)."""
    assert _module_cycles(graph) == []


def test_the_cycle_finder_finds_a_circle():
    g = grimp.ImportGraph()
    for m in ("p", "p.a", "p.b", "p.c"):
        g.add_module(m)
    g.add_import(importer="p.a", imported="p.b")
    g.add_import(importer="p.b", imported="p.a")
    g.add_import(importer="p.c", imported="p.a")
    assert _module_cycles(g) == [["p.a", "p.b"]]


def package_edges(graph) -> set[tuple[str, str]]:
    """Direct imports between the top-level modules (base modules left out of the drawing)."""
    base = set(LAYERS[-1]) | {"__main__"}
    top = sorted({m.split(".")[1] for m in graph.modules if m.count(".") >= 1} - base)
    return {(a, b) for a in top for b in top if a != b and graph.direct_import_exists(
        importer=f"reefscout.{a}", imported=f"reefscout.{b}", as_packages=True)}


def test_the_architecture_page_draws_the_real_graph(graph):
    text = DOC.read_text()
    block = re.search(r"```mermaid\n(.*?)```", text, re.S)
    assert block, f"{DOC} has no mermaid graph"
    drawn = set(re.findall(r"^\s*(\w+) --> (\w+)\s*$", block.group(1), re.M))
    real = package_edges(graph)
    assert drawn == real, (f"drawn but not imported: {sorted(drawn - real)}; imported but not "
                           f"drawn: {sorted(real - drawn)} (if the change is intended, redraw "
                           "with `python scripts/architecture_graph.py`)")
