"""PNG previews of a world: habitat classes, targets, bathymetry, target probability."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .reef import ReefWorld

__all__ = ["CLASS_COLOURS", "save_previews"]

CLASS_COLOURS = ["#e8d8a8", "#5a9e3a", "#c0603a", "#707070", "#e040a0", "#3070c0", "#a0a020",
                 "#20a0a0"]


def save_previews(world: ReefWorld, folder: str | Path, *, dpi: int = 110) -> list[Path]:
    """Write ``classes.png``, ``targets.png``, ``bathymetry.png`` and ``target_prob.png``."""
    from .._plot import pyplot

    plt = pyplot()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ext = world.grid.extent_xy
    names = world.class_names
    cmap = ListedColormap([CLASS_COLOURS[i % len(CLASS_COLOURS)] for i in range(len(names))])
    out = []

    def finish(fig, ax, name, title):
        ax.set_xlabel("x (m, east)")
        ax.set_ylabel("y (m, north)")
        ax.set_title(title)
        p = folder / name
        fig.savefig(p, dpi=dpi, bbox_inches="tight")
        plt.close(fig)
        out.append(p)

    fig, ax = plt.subplots(figsize=(7, 6))
    ax.imshow(world.fine_labels, origin="lower", extent=ext, cmap=cmap, vmin=-0.5,
              vmax=len(names) - 0.5, interpolation="nearest")
    frac = world.fractions.reshape(-1, len(names)).mean(axis=0)
    ax.legend(handles=[Patch(color=cmap(i), label=f"{n} ({frac[i]:.0%})")
                       for i, n in enumerate(names)], loc="upper right", fontsize=8)
    finish(fig, ax, "classes.png", f"{world.config.name}: habitat classes (seed {world.seed})")

    fig, ax = plt.subplots(figsize=(7, 6))
    ax.imshow(world.cell_labels, origin="lower", extent=ext, cmap=cmap, vmin=-0.5,
              vmax=len(names) - 0.5, interpolation="nearest", alpha=0.55)
    if len(world.fan_xy):
        ax.scatter(world.fan_xy[:, 0], world.fan_xy[:, 1], s=5, c="#5010a0", label="target")
    else:  # targets are cells (a labelled class): mark the target cells
        txy = world.grid.cell_to_world(np.argwhere(world.targets)).reshape(-1, 2)
        ax.scatter(txy[:, 0], txy[:, 1], s=3, c="#5010a0", marker="s", label="target cell")
    if len(world.fan_xy) or world.targets.any():
        ax.legend(loc="upper right", fontsize=8)
    finish(fig, ax, "targets.png", f"{int(world.targets.sum())} targets of interest")

    fig, ax = plt.subplots(figsize=(7, 6))
    im = ax.imshow(world.elevation_m, origin="lower", extent=ext, cmap="viridis")
    fig.colorbar(im, ax=ax, label="sea-floor elevation z (m)")
    finish(fig, ax, "bathymetry.png", "bathymetry")

    fig, ax = plt.subplots(figsize=(7, 6))
    im = ax.imshow(world.target_prob, origin="lower", extent=ext, cmap="magma",
                   vmin=0, vmax=max(1e-6, float(np.max(world.target_prob))))
    fig.colorbar(im, ax=ax, label="P(target in cell), Sec. 2.3.4")
    finish(fig, ax, "target_prob.png", "target probability per cell")
    return out
