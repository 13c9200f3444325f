"""Provenance written next to every result: seed, version, git revision, source fingerprint,
parameters, machine."""

from __future__ import annotations

import datetime as _dt
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from . import __version__
from .checkpoint import source_fingerprint

__all__ = ["git_revision", "run_metadata"]


def git_revision() -> str | None:
    """The git commit of the reefscout checkout (``+dirty`` if modified), or None."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, capture_output=True, text=True, timeout=5).stdout
        return rev + ("+dirty" if dirty.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def run_metadata(seed: Any, parameters: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """A JSON-ready dict for ``meta.json``."""
    import numpy as np

    return {
        "seed": seed,
        "reefscout_version": __version__,
        "git_revision": git_revision(),
        "source_sha256": source_fingerprint(),  # the code, also outside a git checkout
        "parameters": parameters,
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0],
                    "numpy": np.__version__, "cpus": os.cpu_count(),
                    "processor": platform.machine()},
        "command": " ".join(sys.argv),
        **extra,
    }
