"""Reading only the messages asked for from a ROS 1 bag's uncompressed chunks.

``rosbags``' ROS 1 reader reads a whole chunk to get one message out of it.  A vehicle's bag
interleaves its topics in every chunk (an IMU at 100 Hz, a second camera, the navigation), so
reading the navigation, or one camera's images and depth, reads the whole bag.  Where a chunk
is stored uncompressed (the ROS 1 default), each message's place in the file is its chunk's
data position plus the offset the bag's index gives; :func:`messages` seeks there and reads
that record alone, with ``rosbags``' own record parsing.  Compressed chunks (bz2, lz4), ROS 2
bags, or a ``rosbags`` whose reader is laid out otherwise go through
:meth:`rosbags.highlevel.AnyReader.messages`; both ways yield the same
``(connection, timestamp_ns, bytes)`` in the same order (``tests/test_field_records.py``).
"""

from __future__ import annotations

import heapq
import os
from collections.abc import Iterator, Sequence
from typing import Any

__all__ = ["messages"]


def _plan(reader: Any) -> tuple[Any, Any] | None:
    """``(bag, record module)`` where the direct path applies, else ``None``."""
    try:
        from rosbags.rosbag1 import reader as r1

        if reader.is2 or len(reader.readers) != 1:
            return None
        bag = reader.readers[0]
        plain = r1.decompressors[r1.Compression.NONE.value]
        if bag.bio is None or any(c.decompressor is not plain for c in bag.chunks.values()):
            return None
        r1.Header, r1.RecordType.MSGDATA, r1.read_uint32, r1.read_bytes, r1.ReaderError  # noqa: B018
        return bag, r1
    except (ImportError, AttributeError, KeyError, TypeError):  # another rosbags layout
        return None


def messages(reader: Any, connections: Sequence[Any]) -> Iterator[tuple[Any, int, bytes]]:
    """The messages of ``connections`` in an open :class:`~rosbags.highlevel.AnyReader`, in
    time order, as ``AnyReader.messages(connections=connections)`` yields them."""
    plan = _plan(reader)
    if plan is None:
        yield from reader.messages(connections=connections)
        return
    bag, r1 = plan
    connmap = {c.id: c for c in bag.connections}
    bio = bag.bio
    for entry in heapq.merge(*(bag.indexes[c.id] for c in connections)):
        _ = bio.seek(bag.chunks[entry.chunk_pos].datapos + entry.offset)
        while True:  # a connection record may precede the message, as rosbags skips it
            header = r1.Header.read(bio)
            op = header.get_uint8("op")
            if op != r1.RecordType.CONNECTION:
                break
            _ = bio.seek(r1.read_uint32(bio), os.SEEK_CUR)
        if op != r1.RecordType.MSGDATA:
            raise r1.ReaderError("Expected to find message data.")
        data = r1.read_bytes(bio, r1.read_uint32(bio))
        yield connmap[header.get_uint32("conn")], entry.time, data
