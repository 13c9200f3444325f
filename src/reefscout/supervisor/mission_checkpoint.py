"""Checkpoints of a live supervised mission (not :mod:`reefscout.checkpoint`, the
experiments' finished jobs), so that a restarted server resumes it from where it was instead
of re-flying it (a learned fleet's perception pipelines cost minutes of CPU to fly again).

A checkpoint is the simulated mission (:class:`~reefscout.explore.mission.Mission` or
:class:`~reefscout.fleet.Fleet`, with its perception pipelines) pickled between two steps and
compressed (zlib), with the state of its :class:`~reefscout.supervisor.live.HumanSupervisor`
beside it.  What the server holds outside the mission (the world, the supervisor, the
observer that stores its events) is pickled by name (:meth:`pickle.Pickler.persistent_id`)
and handed back on loading, so the loaded mission talks to the new process.  Renderers and
topic models pickle what they are made from, not their caches (``Renderer.__getstate__``,
``TopicModel.__getstate__``), which keeps a learned 3-robot fleet's checkpoint at a few MB.

A checkpoint is used only by the code that wrote it (:func:`code_digest`: the package's
sources, Python's and NumPy's versions); one from other code is ignored and the mission is
re-flown from its stamped answers, as before checkpoints.  Loading a checkpoint is
equivalent to re-flying: the mission after it is bit-identical (tested in
``tests/test_supervisor_checkpoint.py``).

Trust: a checkpoint is a pickle, and loading a pickle runs code.  The database is the
server's own file (created 0600, :mod:`reefscout.supervisor.store`); whoever can write it can
already change what the server does.  Do not load a database from someone you do not trust
(``serve --checkpoint-s 0`` reads none and writes none).
"""

from __future__ import annotations

import functools
import hashlib
import io
import pickle
import sys
import zlib

import numpy as np

__all__ = ["CheckpointError", "code_digest", "compress", "dumps", "loads", "pickled"]


class CheckpointError(RuntimeError):
    """A checkpoint could not be written or read back (the mission is then re-flown)."""


@functools.cache
def code_digest() -> str:
    """A digest of everything a pickled mission depends on: the package's sources
    (:func:`reefscout.checkpoint.source_fingerprint`), and Python's and NumPy's versions."""
    from ..checkpoint import source_fingerprint

    key = f"{source_fingerprint()}|{sys.version}|numpy {np.__version__}"
    return hashlib.sha256(key.encode()).hexdigest()[:32]


class _Pickler(pickle.Pickler):
    def __init__(self, f, externals: dict[str, object]):
        super().__init__(f, protocol=pickle.HIGHEST_PROTOCOL)
        self._names = {id(obj): name for name, obj in externals.items()}

    def persistent_id(self, obj):
        return self._names.get(id(obj))


class _Unpickler(pickle.Unpickler):
    def __init__(self, f, externals: dict[str, object]):
        super().__init__(f)
        self._externals = externals

    def persistent_load(self, pid):
        try:
            return self._externals[pid]
        except KeyError:
            raise pickle.UnpicklingError(f"the checkpoint refers to {pid!r}, which the "
                                         "loader was not given") from None


def pickled(obj, externals: dict[str, object]) -> bytes:
    """``obj`` pickled (not compressed), with each object of ``externals`` (by identity)
    written as its name only: the part that must see the mission between two steps."""
    buf = io.BytesIO()
    try:
        _Pickler(buf, externals).dump(obj)
    except Exception as e:  # an unpicklable part (a user's own, say)
        raise CheckpointError(f"the mission cannot be pickled ({type(e).__name__}: {e})") \
            from e
    return buf.getvalue()


def compress(raw: bytes) -> bytes:
    """:func:`pickled`'s bytes as stored (zlib level 1: ~5x smaller, ~0.1 s for a learned
    fleet's 13 MB; releases the GIL, so it can run beside the mission)."""
    return zlib.compress(raw, 1)


def dumps(obj, externals: dict[str, object]) -> bytes:
    """``obj`` pickled and compressed (:func:`pickled`, :func:`compress`)."""
    return compress(pickled(obj, externals))


def loads(data: bytes, externals: dict[str, object]):
    """The object :func:`dumps` wrote, with its external names replaced by ``externals``."""
    try:
        return _Unpickler(io.BytesIO(zlib.decompress(data)), externals).load()
    except Exception as e:
        raise CheckpointError(f"the checkpoint cannot be read ({type(e).__name__}: {e})") \
            from e
