"""What the command groups share: the console, progress bars and option parsers."""

from __future__ import annotations

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from ..errors import InputError

console = Console(stderr=True)


def progress_bar() -> Progress:
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeRemainingColumn(), console=console)


def parse_list(text: str, allowed, what: str) -> list:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise InputError(f"{what} {bad or text!r} not recognised; expected a comma-separated "
                         f"list of {list(allowed)}")
    return items


PRIOR_HELP = ("alpha0,beta0 of the Beta prior on every class's target concentration "
               "(Eqs. 6.4.4-6.4.6); default 1,1 (flat).")
IMAGE_TARGETS_HELP = ("W,H: image footprint in m; a cell is a target when sea fans cover "
                       ">= 5 % of its image (the thesis' labels, Sec. 6.5.1), e.g. 2.9,2.2 "
                       "(2.5 m altitude, 60 deg FOV).")


def parse_pair(text: str | None, what: str, example: str) -> tuple[float, float] | None:
    """``"a,b"`` -> two finite positive floats; ``None`` stays ``None``."""
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{what} {text!r} not recognised; expected two comma-separated "
                         f"positive numbers such as '{example}'") from None
    if not (a > 0 and b > 0 and np.isfinite(a) and np.isfinite(b)):
        raise InputError(f"{what} {text!r}; expected two finite numbers > 0")
    return a, b


def parse_prior(text: str | None) -> tuple[float, float]:
    """``"alpha0,beta0"`` of the Beta prior (Eqs. 6.4.4-6.4.6); ``None``: the mission default."""
    from ..explore.mission import MissionConfig

    pair = parse_pair(text, "prior alpha0,beta0", "1,1")
    return MissionConfig.prior if pair is None else pair


def parse_one(text: str, allowed, what: str) -> str:
    """Exactly one item of a comma-separated option (``allowed`` None: anything)."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if len(items) != 1 or (allowed is not None and items[0] not in allowed):
        raise InputError(f"{what} {text!r}: expected exactly one"
                         + (f" of {list(allowed)}" if allowed is not None else " value"))
    return items[0]
