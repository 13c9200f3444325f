"""The helper scripts under scripts/ that are not experiments of their own."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True)


def test_run_snapshot_runs_the_sources_of_a_commit(tmp_path):
    """scripts/run_snapshot.sh unpacks a commit's src (not the working tree) into a folder of
    its own and runs ``python -m reefscout`` from it; a name that is no commit is an error."""
    if shutil.which("git") is None or _git("rev-parse", "--verify", "HEAD").returncode:
        pytest.skip("scripts/run_snapshot.sh needs a git checkout with a commit; none here")
    head = _git("rev-parse", "HEAD").stdout.decode().strip()
    env = {**os.environ, "REEFSCOUT_SNAPSHOTS": str(tmp_path), "PYTHON": sys.executable,
           "NICE": "0"}
    script = str(ROOT / "scripts" / "run_snapshot.sh")
    run = subprocess.run([script, "HEAD", "info"], env=env, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    assert "world presets" in run.stdout
    snap = tmp_path / head / "src" / "reefscout"
    committed = _git("show", f"{head}:src/reefscout/__init__.py").stdout
    assert (snap / "__init__.py").read_bytes() == committed
    assert sorted(p.name for p in (snap / "cli").glob("*.py")) == sorted(
        _git("ls-tree", "--name-only", f"{head}:src/reefscout/cli").stdout.decode().split())
    bad = subprocess.run([script, "no-such-commit", "info"], env=env, capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "not a commit" in bad.stderr
