"""A ROS 2 bag compressed file by file, decompressed once for all the times it is opened.

rosbag2's ``compression_mode: file`` stores each storage file zstd-compressed whole
(``dive_0.mcap.zstd``).  ``rosbags`` decompresses every file into a temporary folder each time
the bag is opened, and a :class:`~reefscout.field.BagSource` opens its bag once to read the
navigation and again for every pass over the frames, so a large bag was decompressed two or
three times.  :func:`unpacked_bag` decompresses it once into a temporary bag folder (the
storage files as rosbags would write them there, and a ``metadata.yaml`` that says they are
not compressed), which the source then opens instead; the folder lives as long as the object
that holds it, and so as long as any record that reads its pixels from it.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from ..errors import CorruptFileError

__all__ = ["unpacked_bag"]


def unpacked_bag(path: str | Path) -> tempfile.TemporaryDirectory | None:
    """The bag folder ``path`` decompressed into a temporary bag folder, where its
    ``metadata.yaml`` says ``compression_mode: file`` (zstd); ``None`` for any other bag (or a
    metadata file rosbags will refuse: it says why when it opens the bag)."""
    p = Path(path)
    meta = p / "metadata.yaml"
    if not meta.is_file():
        return None
    from ruamel.yaml import YAML  # rosbags' own YAML library

    yaml = YAML(typ="safe")
    try:
        doc = yaml.load(meta.read_text())
        info = doc["rosbag2_bagfile_information"]
        mode = str(info.get("compression_mode") or "").lower()
        fmt = str(info.get("compression_format") or "").lower()
        rels = [str(r) for r in info.get("relative_file_paths") or []]
    except Exception:
        return None
    if mode != "file" or fmt != "zstd" or not rels:
        return None
    try:
        from compression import zstd  # Python >= 3.14
    except ImportError:
        from backports import zstd

    tmp = tempfile.TemporaryDirectory(prefix="reefscout-bag-")
    names = []
    try:
        for rel in rels:
            name = Path(rel).name.removesuffix(".zstd")  # (rosbags: the file's stem)
            with open(p / rel, "rb") as bio, zstd.open(bio, "rb") as src, \
                    open(Path(tmp.name) / name, "wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
            names.append(name)
    except (OSError, EOFError, zstd.ZstdError) as exc:
        tmp.cleanup()
        raise CorruptFileError(f"bag {p}: {rel} could not be decompressed ({exc}); it is "
                               "truncated or corrupt") from None
    info["compression_mode"] = info["compression_format"] = ""
    info["relative_file_paths"] = names
    for f in info.get("files") or []:
        f["path"] = Path(str(f["path"])).name.removesuffix(".zstd")
    with open(Path(tmp.name) / "metadata.yaml", "w") as f:
        yaml.dump(doc, f)
    return tmp
