"""Where the optional real data lives (never shipped with the package)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["shared_data_dir"]


def shared_data_dir() -> Path | None:
    """The folder of real frames and label maps: ``$REEFSCOUT_DATA`` if set, else
    ``../shared/data`` beside the reefscout checkout; None if neither exists."""
    env = os.environ.get("REEFSCOUT_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(Path(__file__).resolve().parents[2].parent / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c
    return None
