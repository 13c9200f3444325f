"""Reading only the messages asked for from a bag's chunks (ROS 1, ROS 2 MCAP), and only a
message's head from a ROS 2 SQLite bag.

``rosbags`` reads a whole chunk to get one message out of it (ROS 1), or parses every record
of every chunk that holds one (MCAP).  A vehicle's bag interleaves its topics in every chunk
(an IMU at 100 Hz, a second camera, the navigation), so reading the navigation, or one
camera's images and depth, reads the whole bag.  Each message's place follows from the bag's
index:

* ROS 1: the chunk's data position plus the offset its index entry gives; the record there is
  parsed as rosbags' own ROS 1 record reader parses it;
* MCAP: each chunk's ``MessageIndex`` records (one per channel) give every message's log time
  and offset in the chunk's records; the ``Message`` record there is read alone.

In an uncompressed chunk that offset is a place in the file.  A compressed chunk (ROS 1: bz2,
lz4; MCAP: zstd, lz4) is decompressed as a stream, once per pass and only as far as the last
message asked of it ends, from only as much of the file as that needs.  A ROS 2 SQLite bag
already reads per topic, so it is read directly only lazily (below).  A ROS 2 bag split into
several storage files is read file after file, as rosbags reads it.  rosbag2's per-message
compression (zstd: each message a zstd frame, in either storage) is read the same way, and
each message decompressed on its own (lazily: its head from the frame's first bytes, the rest
only by ``read()``).  Other codecs, several bags in one reader, or a ``rosbags`` whose readers
are laid out otherwise go through :meth:`rosbags.highlevel.AnyReader.messages` (a bag compressed
file by file is decompressed once beforehand: :mod:`reefscout.field.unpack`).  Every way
yields the same ``(connection, timestamp_ns, bytes)`` in the same order
(``tests/test_field_records.py``).  rosbags checks an MCAP chunk's CRC over the whole chunk,
which a chunk read in part cannot be: here placing a frame reads only headers, unchecked, and
a frame's pixels (``Payload.read``) come from its chunk read whole and checked (its CRC,
and the codec's own checks), so a corrupt chunk is an error, never wrong pixels.

With ``lazy=True`` each message comes as a :class:`~reefscout.field.payload.Payload` instead:
on a direct path its first bytes (enough for a ``std_msgs/Header``) and where the rest lies
in the file, read again (an MCAP or compressed chunk: the chunk, decompressed and checked)
only by :meth:`~reefscout.field.payload.Payload.read`; otherwise the bytes rosbags read,
wrapped.  Placing a frame then reads ~4 kB of a 5 MB image and depth pair.  In a SQLite bag,
rosbags' own query (same ``WHERE`` and ``ORDER BY``, so the same order) selects each
message's row id and length instead of its data, the head is read through SQLite's
incremental BLOB I/O (the blob's first pages only), and the payload selects the row again
from a connection of its own.
"""

from __future__ import annotations

import collections
import heapq
import io
import itertools
import os
import struct
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from .payload import (
    HEAD_BYTES,
    MCAP_CODECS,
    ChunkPayload,
    Inflated,
    Payload,
    RowPayload,
    ZstdPayload,
    file_payload,
    read_exact,
    zstd_message,
)

__all__ = ["HEAD_BYTES", "Payload", "describe", "messages"]

_MCAP_MESSAGE, _MCAP_MESSAGE_INDEX = 0x05, 0x07
_MCAP_CHUNK_RECORDS = 9 + 40  # opcode, length, 3 x u64 + u32 + the compression's u32 length


def _plan(reader: Any) -> tuple[str, list, Any] | None:
    """``(kind, bags or storages, module)`` where a direct path applies, else ``None``.
    ROS 1: the reader's bags (several for a split recording: rosbags merges them by time, and
    so does :func:`messages`); ROS 2: the bag's storage files (a bag split into several:
    rosbags reads them one after the other, each in time order, and so does
    :func:`messages`)."""
    try:
        if not reader.is2:
            from rosbags.rosbag1 import reader as r1

            if not reader.readers or any(
                    bag.bio is None or any(_ros1_codec(r1, c) is None for c in bag.chunks.values())
                    for bag in reader.readers):
                return None
            r1.Header, r1.RecordType.MSGDATA, r1.read_uint32, r1.read_bytes, r1.ReaderError  # noqa: B018
            return "ros1", list(reader.readers), r1
        if len(reader.readers) != 1:
            return None
        from rosbags.rosbag2 import storage_mcap as sm
        from rosbags.rosbag2 import storage_sqlite3 as sq

        bag = reader.readers[0]
        if _message_codec(bag) is None:
            return None
        storages = list(getattr(bag.storage, "storages", [bag.storage]))
        if not storages:
            return None
        if all(isinstance(st, sq.Sqlite3Reader) for st in storages):
            if any(st.dbconn is None or not isinstance(st.path, Path) for st in storages):
                return None
            for st in storages:
                st.dbconn.blob_open  # noqa: B018
            return "sqlite", storages, sq
        if not all(isinstance(st, sm.McapReader) for st in storages):
            return None
        if any(st.bio is None or not st.chunks or any(c.compression not in MCAP_CODECS
                                                      for c in st.chunks) for st in storages):
            return None
        return "mcap", storages, sm
    except (ImportError, AttributeError, KeyError, TypeError):  # another rosbags layout
        return None


def _message_codec(bag: Any) -> str | None:
    """A ROS 2 bag's per-message compression: "" for none, "zstd", or None where the
    messages are not read directly (rosbag2's file compression is undone before: see
    :mod:`reefscout.field.unpack`)."""
    mode = (bag.compression_mode or "").lower()
    if mode in ("", "none"):
        return ""
    if mode == "message" and (bag.compression_format or "").lower() == "zstd":
        return "zstd"
    return None


def messages(reader: Any, connections: Sequence[Any], *, lazy: bool = False
             ) -> Iterator[tuple[Any, int, Any]]:
    """The messages of ``connections`` in an open :class:`~rosbags.highlevel.AnyReader`, in
    time order, as ``AnyReader.messages(connections=connections)`` yields them: their bytes,
    or with ``lazy`` :class:`Payload` s (see the module's docstring)."""
    plan = _plan(reader)
    if plan is not None and plan[0] != "ros1" and _message_codec(reader.readers[0]):
        for conn, t, data in _ros2(plan, connections, lazy):  # each message a zstd frame
            if lazy:
                yield conn, t, ZstdPayload(data)
            else:  # (SQLite rows come as payloads)
                yield conn, t, zstd_message(data.read() if isinstance(data, Payload) else data)
    elif plan is None or (plan[0] == "sqlite" and not lazy):
        for conn, t, raw in reader.messages(connections=connections):
            yield conn, t, Payload.of(raw) if lazy else raw
    elif plan[0] == "ros1":  # several bags (a split recording) merged as AnyReader does
        by_bag = itertools.groupby(sorted(connections, key=lambda c: id(c.owner)),
                                   key=lambda c: c.owner)
        yield from heapq.merge(*(_ros1(bag, plan[2], list(conns), lazy)
                                 for bag, conns in by_bag), key=lambda m: m[1])
    else:
        yield from _ros2(plan, connections, lazy)


def _ros2(plan: tuple[str, list, Any], connections: Sequence[Any], lazy: bool
          ) -> Iterator[tuple[Any, int, Any]]:
    """A ROS 2 bag's messages as stored, one storage file after the other, as rosbags reads
    them (SQLite rows: always lazily)."""
    for st in plan[1]:
        yield from (_sqlite(st, connections) if plan[0] == "sqlite"
                    else _mcap(st, connections, lazy))


def describe(reader: Any) -> str:
    """How an open :class:`~rosbags.highlevel.AnyReader`'s bag is stored and whether it is
    read directly, in words (``survey info``): e.g. "ROS 2 MCAP, 2 files, zstd chunks; read
    directly"."""
    try:
        if not reader.is2:
            from rosbags.rosbag1 import reader as r1

            bags = list(reader.readers)
            codecs = {_ros1_codec(r1, c) for b in bags for c in b.chunks.values()}
            codecs = {"unknown" if c is None else c for c in codecs}
            kind, files = "ROS 1", len(bags)
        else:
            from rosbags.rosbag2 import storage_sqlite3 as sq

            bag = reader.readers[0]
            storages = list(getattr(bag.storage, "storages", [bag.storage]))
            sqlite = all(isinstance(st, sq.Sqlite3Reader) for st in storages)
            kind, files = ("ROS 2 SQLite" if sqlite else "ROS 2 MCAP"), len(storages)
            codecs = {""} if sqlite else {c.compression for st in storages
                                          for c in getattr(st, "chunks", [])}
            if bag.compression_mode not in ("", "none", None):
                codecs = {f"{bag.compression_format} per {bag.compression_mode}"}
    except (ImportError, AttributeError, TypeError):
        return "a bag laid out as this rosbags version does not say; read through rosbags"
    what = ", ".join(sorted(f"{c} chunks" if c and " per " not in c else c or "uncompressed"
                            for c in codecs)) or "no chunks"
    how = ("read directly" if _plan(reader) is not None
           else "read through rosbags (slower; each record keeps its messages' bytes)")
    return f"{kind}, {files} file{'s' * (files != 1)}, {what}; {how}"


def _matched(storage_connections: Sequence[Any], connections: Sequence[Any]) -> dict[int, Any]:
    """The storage's connection ids for the bag's ``connections``, matched as rosbags' ROS 2
    reader matches them."""
    wanted = {}
    for x in storage_connections:
        for y in connections:
            if y.topic == x.topic and y.msgtype == x.msgtype and y.ext == x.ext and (
                    not x.digest or not y.digest or y.digest == x.digest):
                wanted[x.id] = y
                break
    return wanted


def _sqlite(st: Any, connections: Sequence[Any]) -> Iterator[tuple[Any, int, Payload]]:
    """rosbags' query (``Sqlite3Reader.messages``) with the row id and length for the data:
    the same rows in the same order; each message's head read by incremental BLOB I/O."""
    wanted = _matched(st.connections, connections)
    if not wanted:
        return
    ids = tuple(wanted)
    db, path = st.dbconn, str(st.path.absolute())
    cur = db.execute("SELECT messages.id,topics.id,messages.timestamp,length(messages.data) "
                     "FROM messages JOIN topics ON messages.topic_id=topics.id "
                     f"WHERE topics.id IN ({','.join('?' for _ in ids)}) ORDER BY timestamp",
                     ids)
    for rowid, cid, t, n in cur:
        blob = db.blob_open("main", "messages", "data", rowid, False)
        try:
            head = blob.read(min(n, HEAD_BYTES))
        finally:
            blob.close()
        yield wanted[cid], t, RowPayload(head, path=path, offset=rowid, size=n)


def _ros1_codec(r1: Any, chunk: Any) -> str | None:
    """A ROS 1 chunk's compression ("" for none), None for one not read directly."""
    for codec in ("", "bz2", "lz4"):
        if chunk.decompressor is r1.decompressors.get(codec or r1.Compression.NONE.value):
            return codec
    return None


def _ros1(bag: Any, r1: Any, connections: Sequence[Any], lazy: bool = False
          ) -> Iterator[tuple[Any, int, Any]]:
    connmap = {c.id: c for c in bag.connections}
    bio = bag.bio
    entries = heapq.merge(*(bag.indexes[c.id] for c in connections))
    codecs = {pos: _ros1_codec(r1, c) for pos, c in bag.chunks.items()}
    if any(codecs.values()):  # compressed chunks: each decompressed once, as far as asked
        entries = list(entries)
        left = collections.Counter(e.chunk_pos for e in entries)
    inflated: dict[int, Inflated] = {}
    for entry in entries:
        codec = codecs[entry.chunk_pos]
        if codec:
            yield _ros1_inflated(bag, r1, connmap, entry, codec, inflated, lazy)
            left[entry.chunk_pos] -= 1
            if not left[entry.chunk_pos]:
                del inflated[entry.chunk_pos]
            continue
        _ = bio.seek(bag.chunks[entry.chunk_pos].datapos + entry.offset)
        while True:  # a connection record may precede the message, as rosbags skips it
            header = r1.Header.read(bio)
            op = header.get_uint8("op")
            if op != r1.RecordType.CONNECTION:
                break
            _ = bio.seek(r1.read_uint32(bio), os.SEEK_CUR)
        if op != r1.RecordType.MSGDATA:
            raise r1.ReaderError("Expected to find message data.")
        n = r1.read_uint32(bio)
        data = file_payload(bio, bio.tell(), n) if lazy else r1.read_bytes(bio, n)
        yield connmap[header.get_uint32("conn")], entry.time, data


def _ros1_inflated(bag: Any, r1: Any, connmap: dict, entry: Any, codec: str,
                   inflated: dict, lazy: bool) -> tuple[Any, int, Any]:
    """The message of index ``entry`` in a compressed chunk, parsed as rosbags parses it, from
    the chunk's records decompressed as far as it ends (or its head, ``lazy``)."""
    chunk = bag.chunks[entry.chunk_pos]
    inf = inflated.get(entry.chunk_pos)
    if inf is None:
        inf = inflated[entry.chunk_pos] = Inflated(bag.bio, chunk.datapos, chunk.datasize,
                                                    codec)

    read = inf.take
    pos = entry.offset
    while True:  # a connection record may precede the message, as rosbags skips it
        (hlen,) = struct.unpack("<I", read(pos, 4))
        header = r1.Header.read(io.BytesIO(read(pos, 4 + hlen)))
        (n,) = struct.unpack("<I", read(pos + 4 + hlen, 4))
        pos += 8 + hlen
        op = header.get_uint8("op")
        if op != r1.RecordType.CONNECTION:
            break
        pos += n
    if op != r1.RecordType.MSGDATA:
        raise r1.ReaderError("Expected to find message data.")
    if not lazy:
        data = read(pos, n)
    else:
        data = ChunkPayload(read(pos, min(n, HEAD_BYTES)), path=bag.bio.name,
                            offset=chunk.datapos, size=n, at=pos, zsize=chunk.datasize,
                            codec=codec)  # (ROS 1 chunks have no CRC)
    return connmap[header.get_uint32("conn")], entry.time, data


def _mcap(st: Any, connections: Sequence[Any], lazy: bool = False
          ) -> Iterator[tuple[Any, int, Any]]:
    """rosbags' order: by log time, then by chunk position, then by place in the chunk (its
    per-chunk stable sort by log time, merged across chunks by ``(time, chunk offset)``).

    A compressed chunk is decompressed once per call, as far as its last message asked for
    (its first :data:`HEAD_BYTES` with ``lazy``), and the messages taken from it are held
    until their turn (a chunk spans a short stretch of time, so one or two chunks at once)."""
    wanted = _matched(st.connections, connections)
    bio = st.bio
    entries = []  # (log time, chunk start, offset in the chunk's records, channel)
    chunks = {c.chunk_start_offset: c for c in st.chunks}
    for c in st.chunks:
        for ch in wanted:
            at = c.message_index_offsets.get(ch)
            if at is None or not c.channel_count.get(ch, 0):
                continue
            op, _length, cid, size = struct.unpack("<BQHI", read_exact(bio, at, 15))
            if op != _MCAP_MESSAGE_INDEX or cid != ch:
                raise OSError(f"no message index for channel {ch} at {at} (corrupt MCAP?)")
            pairs = struct.unpack(f"<{size // 8}Q", read_exact(bio, at + 15, size))
            entries += [(pairs[i], c.chunk_start_offset, pairs[i + 1], ch)
                        for i in range(0, len(pairs), 2)]
    entries.sort()
    mine: dict[int, list[tuple[int, int, int]]] = {}  # compressed chunk start -> its entries
    for t, start, off, ch in entries:
        if chunks[start].compression:
            mine.setdefault(start, []).append((off, ch, t))
    inflated: dict[int, dict[int, Any]] = {}  # chunk start -> {offset: message}
    crcs: dict[int, int] = {}  # chunk start -> its CRC (lazy, uncompressed chunks)
    for log_time, start, off, ch in entries:
        c = chunks[start]
        if c.compression:
            if start not in inflated:
                inflated[start] = _inflate(bio, c, sorted(mine.pop(start)), lazy)
            held = inflated[start]
            data = held.pop(off)
            if not held:
                del inflated[start]
            yield wanted[ch], log_time, data
            continue
        pos = start + _MCAP_CHUNK_RECORDS + off
        op, length, cid, _seq, t, _pub = struct.unpack("<BQHIQQ", read_exact(bio, pos, 31))
        if op != _MCAP_MESSAGE or cid != ch or t != log_time:
            raise OSError(f"no message of channel {ch} at {pos} (corrupt MCAP index?)")
        if not lazy:
            yield wanted[ch], log_time, read_exact(bio, pos + 31, length - 22)
            continue
        n = length - 22
        if start not in crcs:
            crcs[start] = _mcap_crc(bio, c)
        yield wanted[ch], log_time, ChunkPayload(
            read_exact(bio, pos + 31, min(n, HEAD_BYTES)), path=bio.name,
            offset=start + _MCAP_CHUNK_RECORDS, size=n, at=off + 31, zsize=c.compressed_size,
            crc=crcs[start])


def _mcap_crc(bio: Any, c: Any) -> int:
    """The CRC-32 an MCAP chunk gives for its uncompressed records (0: none)."""
    return struct.unpack("<I", read_exact(bio, c.chunk_start_offset + 9 + 24, 4))[0]


def _inflate(bio: Any, c: Any, mine: list[tuple[int, int, int]], lazy: bool
             ) -> dict[int, Any]:
    """The messages at offsets ``mine`` (``(offset, channel, log time)``, ascending) of the
    compressed chunk ``c``: their bytes, or with ``lazy`` :class:`ChunkPayload` s."""
    pos = c.chunk_start_offset + _MCAP_CHUNK_RECORDS + len(c.compression)
    inf = Inflated(bio, pos, c.compressed_size, c.compression)
    crc = _mcap_crc(bio, c) if lazy else 0
    out = {}
    for off, ch, log_time in mine:
        buf = inf.upto(off + 31)
        op, length, cid, _seq, t, _pub = struct.unpack_from("<BQHIQQ", buf, off)
        if op != _MCAP_MESSAGE or cid != ch or t != log_time:
            raise OSError(f"no message of channel {ch} at {off} of the chunk at "
                          f"{c.chunk_start_offset} (corrupt MCAP index?)")
        n, at = length - 22, off + 31
        if not lazy:
            out[off] = inf.take(at, n)
            continue
        out[off] = ChunkPayload(inf.take(at, min(n, HEAD_BYTES)), path=bio.name, offset=pos,
                                size=n, at=at, zsize=c.compressed_size, codec=c.compression,
                                crc=crc)
    return out
