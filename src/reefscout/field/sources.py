"""One entry point for a survey on disk: :func:`open_survey` picks the reader by what
``source`` is (a ROS 1 ``.bag``, a ROS 2 bag folder, or an image folder with a navigation CSV)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import InputError, MissingFileError
from .bags import BagSource, split_bag_files
from .navcsv import NavFolderSource

__all__ = ["is_bag", "open_survey"]

_BAG_OPTIONS = {"image_topic", "depth_topic", "info_topic", "pose_topic", "altitude_topic",
                "camera_frame", "mount", "sync_s", "world_frame", "fix_topic"}
_CSV_OPTIONS = {"ranges", "camera", "columns", "angles"}


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` is a ROS bag: a ROS 1 ``.bag``, a ROS 2 bag folder or one of its
    storage files, or a folder of the ROS 1 bags of one split recording."""
    p = Path(path)
    return (p.is_file() and p.suffix.lower() == ".bag") or (p / "metadata.yaml").is_file() \
        or (p.is_file() and (p.parent / "metadata.yaml").is_file()) \
        or bool(split_bag_files(p))


def _is_frame_folder(p: Path) -> bool:
    """A folder :class:`reefscout.io.frames.FrameWriter` wrote (its ``folder.json`` says so)."""
    import json

    try:
        return json.loads((p / "folder.json").read_text()).get("kind") == "frames"
    except (OSError, ValueError, AttributeError):
        return False


def open_survey(source: str | Path, *, nav: str | Path | None = None, **options: Any):
    """A :class:`~reefscout.field.bags.BagSource` or
    :class:`~reefscout.field.navcsv.NavFolderSource` for ``source``; ``options`` are passed
    on (``None`` values dropped), and an option the chosen reader does not take is an error."""
    p = Path(source)
    if not p.exists():
        raise MissingFileError(f"survey {p} does not exist")
    opts = {k: v for k, v in options.items() if v is not None}
    if is_bag(p):
        if nav is not None:
            raise InputError("--nav is for image folders; a bag carries its own navigation")
        bad = set(opts) & _CSV_OPTIONS
        if bad:
            raise InputError(f"options {sorted(bad)} are for image folders, not bags")
        return BagSource(p, **opts)
    if not p.is_dir():
        raise InputError(f"{p} is neither a ROS bag (a .bag file, a folder of the .bag files of "
                         "one split recording, or a folder with metadata.yaml) nor an image "
                         "folder")
    if _is_frame_folder(p):
        raise InputError(f"{p} is a reefscout frame folder (posed, calibrated frames from "
                         f"`world render`): map it with `reefscout map build --frames {p}`; "
                         "`survey` reads ROS bags and image folders with a navigation CSV")
    if nav is None:
        csvs = sorted(p.glob("*.csv")) + sorted(p.parent.glob("*.csv"))
        if len(csvs) != 1:
            raise InputError(f"{p} is an image folder; give its navigation table with --nav "
                             f"CSV ({len(csvs)} CSV files found beside it)")
        nav = csvs[0]
    bad = set(opts) & _BAG_OPTIONS
    if bad:
        raise InputError(f"options {sorted(bad)} are for ROS bags, not image folders")
    return NavFolderSource(p, nav, **opts)
