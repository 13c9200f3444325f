"""Our hand annotation of the colour charts' neutral rows in the Sea-thru frames of
``../shared/data`` (``data/seathru_charts.json``), for Table 4.1's protocol (Eq. 4.3.1)."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np

from ..color.metrics import gray_angular_error_deg

__all__ = ["chart_annotations", "chart_error_deg", "chart_frame", "neutral_mask", "neutral_rgb"]


def chart_annotations() -> dict:
    """``{frame id: {"images": [...], "charts": [{"name", "half", "y", "x": [6]}]}}``."""
    with resources.as_file(resources.files("reefscout.experiments") / "data"
                           / "seathru_charts.json") as p:
        return json.loads(p.read_text())["frames"]


def chart_frame(data_dir, fid: str, annotation: dict):
    """The annotated Sea-thru frame ``fid`` (its first image, range map resampled to it) from
    ``../shared/data`` (``data_dir``), as a :class:`~reefscout.frame.Frame`."""
    from ..io import load_frame

    st = data_dir / "seathru"
    return load_frame(st / "images" / annotation["images"][0],
                      st / "depth" / f"depth_{fid}.tif", resample="nearest")


def _windows(chart: dict) -> list[tuple[slice, slice]]:
    """The (rows, columns) slices of the chart's six neutral windows."""
    y, h = round(chart["y"]), chart["half"]
    return [(slice(y - h, y + h + 1), slice(round(x) - h, round(x) + h + 1)) for x in chart["x"]]


def neutral_rgb(image: np.ndarray, chart: dict) -> np.ndarray:
    """``(6, 3)`` mean RGB of the chart's six neutral windows in ``image (H, W, 3)``."""
    return np.array([image[w].reshape(-1, 3).mean(0) for w in _windows(chart)])


def neutral_mask(shape: tuple[int, int], chart: dict) -> np.ndarray:
    """``(H, W)`` bool: the chart's six neutral windows (a grey reference's region)."""
    m = np.zeros(shape, bool)
    for w in _windows(chart):
        m[w] = True
    return m


def chart_error_deg(image: np.ndarray, charts: list[dict]) -> float:
    """Eq. 4.3.1 on each neutral window's mean colour, averaged over a chart's six, then
    over ``charts``."""
    return float(np.mean([gray_angular_error_deg(neutral_rgb(image, c)).mean()
                          for c in charts]))
