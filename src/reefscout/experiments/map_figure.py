"""Figures of semantic maps: the map (and its ground truth) with a legend, axes in metres;
raw beside corrected frames of a survey."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["map_figure", "preview_figure"]


def map_figure(smap, path: Path) -> Path:
    """The map (and the ground truth) with a legend per topic/class, axes in metres."""
    from matplotlib.patches import Patch

    from .._plot import pyplot

    plt = pyplot()
    n = 2 if smap.truth is not None else 1
    fig, axes = plt.subplots(1, n, figsize=(6 * n, 4.8), squeeze=False)
    ext = smap.grid.extent_xy
    panels = [(smap.labels(), "tab20", 20, f"topics ({smap.n_topics})",
               smap.topic_names or [f"topic {k}" for k in range(smap.n_topics)])]
    if smap.truth is not None:
        k = int(smap.truth.max()) + 1
        panels.append((smap.truth, "tab10", 10, "ground truth",
                       smap.class_names or [f"class {j}" for j in range(k)]))
    for ax, (lab, cmap, nc, title, names) in zip(axes[0], panels, strict=True):
        cm = plt.get_cmap(cmap)
        ax.imshow(np.ma.masked_less(lab, 0), origin="lower", extent=ext, cmap=cmap, vmin=0,
                  vmax=nc - 1, interpolation="nearest")
        ax.set_title(title)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        shown = [j for j in range(len(names)) if (lab == j).any()][:nc]
        ax.legend(handles=[Patch(color=cm(j % nc), label=str(names[j])) for j in shown],
                  loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def preview_figure(pairs, path: Path) -> Path:
    """Up to four ``(raw, corrected)`` image pairs, one row each."""
    from .._plot import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(len(pairs), 2, figsize=(8, 3 * len(pairs)), squeeze=False)
    for row, (raw, cor) in zip(axes, pairs, strict=True):
        for ax, img, title in ((row[0], raw, "as measured"), (row[1], cor, "DeepSeeColor")):
            ax.imshow(np.clip(img, 0, 1))
            ax.set_title(title, fontsize=9)
            ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
