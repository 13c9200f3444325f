"""Where the optional real data lives (never shipped with the package)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["shared_data_dir"]


def shared_data_dir() -> Path | None:
    """The folder of real frames and label maps: ``$REEFSCOUT_DATA`` if set (set it to a
    missing path to disable the data), else ``../shared/data`` beside the reefscout checkout;
    None if that folder does not exist."""
    env = os.environ.get("REEFSCOUT_DATA")
    c = Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"
    return c if c.is_dir() else None
