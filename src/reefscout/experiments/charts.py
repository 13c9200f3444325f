"""Our hand annotation of the colour charts' neutral rows in the Sea-thru frames of
``../shared/data`` (``data/seathru_charts.json``), for Table 4.1's protocol (Eq. 4.3.1)."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np

from ..color.metrics import gray_angular_error_deg

__all__ = ["chart_annotations", "chart_error_deg", "neutral_rgb"]


def chart_annotations() -> dict:
    """``{frame id: {"images": [...], "charts": [{"name", "half", "y", "x": [6]}]}}``."""
    with resources.as_file(resources.files("reefscout.experiments") / "data"
                           / "seathru_charts.json") as p:
        return json.loads(p.read_text())["frames"]


def neutral_rgb(image: np.ndarray, chart: dict) -> np.ndarray:
    """``(6, 3)`` mean RGB of the chart's six neutral windows in ``image (H, W, 3)``."""
    y, h = round(chart["y"]), chart["half"]
    return np.array([image[y - h:y + h + 1, round(x) - h:round(x) + h + 1].reshape(-1, 3)
                     .mean(0) for x in chart["x"]])


def chart_error_deg(image: np.ndarray, charts: list[dict]) -> float:
    """Eq. 4.3.1 on each neutral window's mean colour, averaged over a chart's six, then
    over ``charts``."""
    return float(np.mean([gray_angular_error_deg(neutral_rgb(image, c)).mean()
                          for c in charts]))
