"""File-level helpers shared by the loaders: existence/emptiness checks and JSON sidecars."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CorruptFileError, EmptyFileError, MissingFileError

__all__ = ["check_file", "load_npz", "npz_pair", "read_json", "save_npz", "write_json"]

FORMAT_VERSION = 1


def check_file(path: str | Path, what: str) -> Path:
    """Return ``Path(path)`` if it names a non-empty file, else raise a clear InputError."""
    p = Path(path)
    if not p.exists():
        raise MissingFileError(f"{what} file {p} does not exist")
    if p.is_dir():
        raise MissingFileError(f"{what} path {p} is a directory; expected a file")
    if p.stat().st_size == 0:
        raise EmptyFileError(f"{what} file {p} is empty (0 bytes)")
    return p


def write_json(path: str | Path, data: dict[str, Any]) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=_jsonable) + "\n")
    tmp.replace(p)  # atomic: a crash never leaves a half-written sidecar
    return p


def read_json(path: str | Path, what: str) -> dict[str, Any]:
    p = check_file(path, what)
    try:
        data = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CorruptFileError(f"{what} file {p} is not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise CorruptFileError(f"{what} file {p} holds a {type(data).__name__}; expected a JSON "
                               "object")
    return data


def npz_pair(path: str | Path) -> tuple[Path, Path]:
    """The ``(NAME.npz, NAME.json)`` of ``path`` given as ``NAME``, ``NAME.npz`` or
    ``NAME.json``; any other dot stays in the name (``robot.1`` -> ``robot.1.npz``: with
    ``with_suffix`` two robots ``robot.1`` and ``robot.2`` overwrote one ``robot.npz``)."""
    p = Path(path)
    if p.suffix in (".npz", ".json"):
        p = p.with_suffix("")
    return p.parent / f"{p.name}.npz", p.parent / f"{p.name}.json"


def save_npz(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any],
             kind: str) -> tuple[Path, Path]:
    """Write ``path.npz`` (compressed arrays) and ``path.json`` (metadata incl. ``kind``,
    format version and the shape/dtype of every array, checked on load); ``path`` may end in
    ``.npz`` or ``.json``, any other suffix is part of the name."""
    npz, json_path = npz_pair(path)
    npz.parent.mkdir(parents=True, exist_ok=True)
    tmp = npz.with_name(npz.name[:-len(".npz")] + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(npz)
    sidecar = dict(meta)
    sidecar.update(kind=kind, format_version=FORMAT_VERSION,
                   arrays={k: {"shape": list(v.shape), "dtype": str(v.dtype)}
                           for k, v in arrays.items()})
    js = write_json(json_path, sidecar)
    return npz, js


def load_npz(path: str | Path, kind: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a pair written by :func:`save_npz`, checking kind, version and array shapes."""
    p = Path(path)
    npz, json_path = npz_pair(p)
    if p.suffix not in ("", ".npz", ".json") and p.is_file() and not json_path.exists():
        raise CorruptFileError(f"{p} is not a {kind} file: reefscout saves one as NAME.npz "
                               "with NAME.json beside it")
    meta = read_json(json_path, f"{kind} sidecar")
    if meta.get("kind") != kind:
        raise CorruptFileError(f"{json_path} describes a {meta.get('kind')!r}; "
                               f"expected a {kind!r}")
    if meta.get("format_version", 0) > FORMAT_VERSION:
        raise CorruptFileError(f"{json_path} has format version {meta.get('format_version')}; "
                               f"this reefscout reads up to {FORMAT_VERSION} (upgrade "
                               "reefscout)")
    npz = check_file(npz, f"{kind} arrays")
    try:
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:
        raise CorruptFileError(f"{npz} could not be read as NPZ ({type(exc).__name__}: {exc})"
                               ) from None
    for name, spec in meta.get("arrays", {}).items():
        if name not in arrays:
            raise CorruptFileError(f"{npz} lacks array {name!r} listed in its sidecar")
        if list(arrays[name].shape) != spec["shape"] or str(arrays[name].dtype) != spec["dtype"]:
            raise CorruptFileError(f"{npz}: array {name!r} is {arrays[name].shape} "
                                   f"{arrays[name].dtype} but the sidecar says {spec['shape']} "
                                   f"{spec['dtype']}")
    return arrays, meta


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
