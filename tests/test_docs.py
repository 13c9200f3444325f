"""The docs' code runs as written: every ```python block of the pages below, in order, in one
namespace per page (a newcomer pastes them one after the other)."""

import re
from pathlib import Path

import numpy as np
import pytest

DOCS = Path(__file__).parents[1] / "docs"


def _blocks(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), re.S)


@pytest.mark.parametrize("page", ["extending.md"])
def test_the_code_on_the_page_runs(page, capsys):
    blocks = _blocks(DOCS / page)
    assert blocks, f"{page} has no python blocks"
    ns: dict = {"__name__": "__docs__"}
    for i, code in enumerate(blocks):
        exec(compile(code, f"{page}[block {i}]", "exec"), ns)
    out = capsys.readouterr().out
    assert "targets" in out


@pytest.mark.slow  # ~40 s: 2000 trials of a 10-arm bandit, as the page shows
def test_the_olp_guide_runs_as_pasted():
    """Every block of the online-learning guide, pasted in order into a fresh interpreter (they
    used ``np`` without importing it)."""
    ns: dict = {"__name__": "__docs__"}
    for i, code in enumerate(_blocks(DOCS / "guide" / "olp.md")):
        exec(compile(code, f"olp.md[block {i}]", "exec"), ns)
    assert np.isfinite(ns["res"][0].mean) and ns["table"].regret > 0


def test_the_extending_examples_are_short_and_leave_explore_alone():
    """The issue's promise: a query selector in under 50 lines, by following the page."""
    selector = next(b for b in _blocks(DOCS / "extending.md") if "class MostUncertain" in b)
    assert len(selector.strip().splitlines()) < 50
    assert "reefscout.explore." not in selector.replace("from reefscout.explore import", "")


@pytest.mark.slow
@pytest.mark.timeout(1800)  # 127 s idle; make test-all runs it beside three other workers
def test_the_demo_page_states_what_the_demo_prints(tmp_path):
    """docs/guide/demo.md's seed-0 result is the demo's own (about two minutes): one of the
    results the page states, each observed on a machine it names (the same code gives
    another on another processor; a third is a failure until the page records it)."""
    import json

    from reefscout.experiments.demo import run_demo

    text = (DOCS / "guide" / "demo.md").read_text()
    stated = re.findall(
        r"\*\*(\d+) targets against (\d+) for the survey \(([-+]\d+\.\d) %\)\*\*", text)
    assert stated, "demo.md has no seed-0 result line"
    run_demo(tmp_path, seed=0)
    log = json.loads((tmp_path / "log.json").read_text())
    found, base = log["found"], log["survey_found"]
    got = (str(found), str(base), f"{100 * (found - base) / base:+.1f}")
    assert got in stated, (f"the demo gave {got}; demo.md states {stated}: record this "
                           "machine's result there")


def test_the_run_jobs_snippet_runs_as_a_script(tmp_path):
    """Pasted into a file and run, the parallel sweep works (local processes import the job
    function from the script by name)."""
    import subprocess
    import sys

    code = _blocks(DOCS / "guide" / "parallel.md")[0]
    (tmp_path / "sweep.py").write_text(code)
    p = subprocess.run([sys.executable, "sweep.py"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    means = [float(v) for v in p.stdout.split()]
    assert len(means) == 8
    np.testing.assert_allclose(means, np.linspace(0, 1, 8), atol=4 / np.sqrt(1000))  # 4 sd


def test_every_results_folder_a_page_reads_from_is_in_the_repository():
    """A folder cited as ``docs/results/NAME`` is in the repository (docs/guide/index.md:
    "the files a page's table was read from"), with its meta.json."""
    root = DOCS.parent
    cited = {m for page in DOCS.rglob("*.md") if "results" not in page.parts
             for m in re.findall(r"docs/results/[\w.*/-]+", page.read_text())}
    assert cited, "no page cites docs/results/ (the pattern or the pages changed)"
    for ref in sorted(cited):
        hits = [p for p in root.glob(ref.rstrip("/")) if p.is_dir()]
        assert hits, f"{ref} is cited but not in the repository"
        for p in hits:
            assert list(p.rglob("meta.json")), f"{p} has no meta.json"
