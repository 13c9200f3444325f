"""Saving and loading worlds: ``DIR/world.npz`` (arrays) + ``DIR/world.json`` (config, seed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import CorruptFileError, MissingFileError
from ..io.files import load_npz, save_npz
from .reef import PRESETS, ReefWorld, WorldConfig, generate_world

__all__ = ["load_world", "open_world", "save_world"]

_ARRAYS = ("fine_labels", "elevation_m", "fractions", "concentration", "target_prob",
           "targets", "fan_xy", "fan_phase", "tint")


def save_world(world: ReefWorld, folder: str | Path) -> Path:
    """Write the world into ``folder`` (created if needed); returns the sidecar path."""
    folder = Path(folder)
    arrays = {k: np.asarray(getattr(world, k)) for k in _ARRAYS}
    if world.albedo is not None:
        arrays["albedo"] = np.asarray(world.albedo, np.uint8)
    meta = {"config": world.config.to_dict(), "seed": world.seed,
            **({"albedo_m": float(world.albedo_m)} if world.albedo is not None else {}),
            "origin_xy": list(world.origin_xy), "reefscout_version": __version__,
            "grid": world.grid.to_dict(), "n_targets": int(world.targets.sum()),
            **({"meta": world.meta} if world.meta else {})}
    _, js = save_npz(folder / "world", arrays, meta, "world")
    return js


def load_world(folder: str | Path) -> ReefWorld:
    """Read a world written by :func:`save_world` (or ``reefscout world generate``)."""
    folder = Path(folder)
    if not folder.exists() and not folder.with_suffix(".json").exists():
        raise MissingFileError(f"world folder {folder} does not exist; expected a folder "
                               "written by `reefscout world generate`")
    base = folder / "world" if folder.is_dir() else folder
    arrays, meta = load_npz(base, "world")
    try:
        config = WorldConfig.from_dict(meta["config"])
        world = ReefWorld(config=config, seed=meta.get("seed"),
                          origin_xy=tuple(meta.get("origin_xy", (0.0, 0.0))),
                          meta=meta.get("meta", {}), albedo=arrays.get("albedo"),
                          albedo_m=meta.get("albedo_m"), **{k: arrays[k] for k in _ARRAYS})
    except KeyError as exc:
        raise CorruptFileError(f"world in {folder} lacks {exc}") from None
    f = config.fine_factor
    if world.fine_labels.shape != (world.grid.rows * f, world.grid.cols * f):
        raise CorruptFileError(f"world in {folder}: fine raster {world.fine_labels.shape} does "
                               f"not match the {world.grid.shape} cell grid at factor {f}")
    return world


def open_world(name_or_folder: str | Path, seed: int = 0) -> ReefWorld:
    """A preset world (:data:`~reefscout.world.PRESETS`) generated with ``seed``, or a world
    folder written by :func:`save_world` (``seed`` is then ignored: the folder holds its own)."""
    if str(name_or_folder) in PRESETS:
        return generate_world(str(name_or_folder), seed)
    path = Path(name_or_folder)
    if not path.exists():
        raise MissingFileError(f"world {str(name_or_folder)!r} is neither a preset "
                               f"{sorted(PRESETS)} nor an existing folder")
    return load_world(path)
