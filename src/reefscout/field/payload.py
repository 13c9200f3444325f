"""A bag message's bytes, as placing a frame holds them and decoding reads them back.

:class:`Payload` is a message whose first :data:`HEAD_BYTES` are in memory and whose rest is
read again from the file when asked: at an offset of the file (an uncompressed ROS 1 chunk),
a row of a ROS 2 SQLite bag (:class:`RowPayload`), or a place in a chunk's records, the chunk
read whole, decompressed and checked (:class:`ChunkPayload`: MCAP, compressed ROS 1); or a
message compressed on its own, decompressed from another payload (:class:`ZstdPayload`:
rosbag2's per-message compression).
:class:`Inflated` decompresses a chunk as a stream, only as far as asked.  Where the messages
lie in each format is :mod:`reefscout.field.bag_direct`'s.
"""

from __future__ import annotations

import functools
import os
import sqlite3
import threading
import zlib
from pathlib import Path
from typing import Any

__all__ = ["HEAD_BYTES", "MCAP_CODECS", "ChunkPayload", "Inflated", "Payload", "RowPayload",
           "ZstdPayload", "file_payload", "read_exact", "zstd_message"]

#: bytes of a message read while placing it: a header with a frame_id of up to ~4 kB
HEAD_BYTES = 4096


class Payload:
    """A serialised message: ``head`` (its first bytes, all of it when short) now, the whole
    of it from :meth:`read`, which reads ``size`` bytes at ``offset`` of ``path`` again (a
    file closed meanwhile is reopened) or returns the bytes it was given."""

    __slots__ = ("_data", "head", "offset", "path", "size")

    def __init__(self, head: bytes, *, path: str | None = None, offset: int = 0,
                 size: int | None = None, data: bytes | None = None) -> None:
        self.head, self.path, self.offset = head, path, offset
        self.size = len(head) if size is None else size
        self._data = data

    @classmethod
    def of(cls, data: bytes | memoryview) -> Payload:
        """The payload of bytes already read (kept as they are: no copy)."""
        return cls(bytes(memoryview(data)[:HEAD_BYTES]), size=len(data), data=data)

    def read(self) -> bytes | memoryview:
        """The whole message."""
        if self._data is not None:
            return self._data
        if len(self.head) == self.size:
            return self.head
        with open(self.path, "rb") as f:
            data = read_exact(f, self.offset, self.size)
        return data

    def prefix(self, n: int) -> bytes:
        """The message's first ``n`` bytes (all of it where it is shorter), reading no more of
        the file than that where the message lies in it as it is."""
        n = min(n, self.size)
        if n <= len(self.head):
            return self.head[:n]
        if self._data is None and self.path is not None:
            with open(self.path, "rb") as f:
                return read_exact(f, self.offset, n)
        return bytes(memoryview(self.read())[:n])


class RowPayload(Payload):
    """A :class:`Payload` whose rest is the ``data`` of row ``offset`` of a ROS 2 SQLite
    bag's ``messages`` table at ``path``, read through a read-only connection of the calling
    thread's own (the reader's belongs to its thread, and may be closed by now)."""

    __slots__ = ()

    def read(self) -> bytes | memoryview:
        return self.head if len(self.head) == self.size else self._blob(self.size)

    def prefix(self, n: int) -> bytes:
        n = min(n, self.size)
        return self.head[:n] if n <= len(self.head) else self._blob(n)

    def _blob(self, n: int) -> bytes:
        """The row's first ``n`` bytes (its size checked against the one placed)."""
        try:
            with _connection(self.path).blobopen("messages", "data", self.offset,
                                                 readonly=True) as blob:
                if len(blob) != self.size:
                    raise OSError(f"message row {self.offset} changed size")
                return blob.read(n)
        except sqlite3.Error as exc:
            raise OSError(f"SQLite: {exc}") from None


_local = threading.local()


def _connection(path: str) -> sqlite3.Connection:
    """This thread's read-only connection to the SQLite file ``path``, opened once, as
    rosbags opens it (``immutable``: the file alone, so the rows it listed, whatever a
    write-ahead log beside it holds)."""
    conns = _local.__dict__.setdefault("conns", {})
    if path not in conns:
        conns[path] = sqlite3.connect(f"{Path(path).as_uri()}?immutable=1", uri=True,
                                      check_same_thread=False)
    return conns[path]


def read_exact(bio: Any, pos: int, n: int) -> bytes:
    """The ``n`` bytes at ``pos`` of the open file ``bio`` (an ``OSError`` where it ends first)."""
    _ = bio.seek(pos)
    b = bio.read(n)
    if len(b) != n:
        raise OSError(f"the file ends at {pos + len(b)} inside a record (truncated?)")
    return b


@functools.cache
def _zstd() -> Any:
    """The zstd module rosbags decompresses with (found once: a failed import is not cached,
    and its search of ``sys.path`` cost more than the decompression)."""
    try:
        from compression import zstd  # Python >= 3.14
    except ImportError:
        from backports import zstd
    return zstd


def _decompressor(codec: str) -> Any:
    """A streaming decompressor (``decompress(data, max_length)``, ``needs_input``, ``eof``)
    for a chunk compression (MCAP: zstd, lz4; ROS 1: bz2, lz4), from the libraries rosbags
    reads them with."""
    if codec == "zstd":
        return _zstd().ZstdDecompressor()
    if codec == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor()
    if codec == "bz2":
        import bz2

        return bz2.BZ2Decompressor()
    raise OSError(f"unsupported chunk compression {codec!r}")


#: the chunk compressions read directly (others go through rosbags)
MCAP_CODECS = ("", "zstd", "lz4")


class Inflated:
    """The records of the compressed chunk of ``size`` bytes at ``pos`` of the file ``bio``,
    decompressed only as far as :meth:`upto` has asked, from only as much of the file as
    that needs (read :data:`PIECE` bytes at a time)."""

    PIECE = 1 << 18

    def __init__(self, bio: Any, pos: int, size: int, codec: str) -> None:
        self._d, self.buf = _decompressor(codec), bytearray()
        self._bio, self._pos, self._end = bio, pos, pos + size

    def take(self, pos: int, n: int) -> bytes:
        """The ``n`` bytes at ``pos`` of the records, decompressed."""
        return bytes(self.upto(pos + n)[pos:pos + n])

    def upto(self, n: int) -> bytearray:
        """The records' first ``n`` bytes (at least), decompressed."""
        d = self._d
        while len(self.buf) < n:
            if d.eof:
                raise OSError(f"a compressed chunk holds {len(self.buf)} bytes, not {n}")
            data = b""
            if d.needs_input:
                if self._pos >= self._end:
                    raise OSError("a compressed chunk ends early (truncated?)")
                k = min(self.PIECE, self._end - self._pos)
                data = read_exact(self._bio, self._pos, k)
                self._pos += k
            try:
                self.buf += d.decompress(data, max_length=n - len(self.buf))
            except Exception as exc:  # zstd.ZstdError, lz4's RuntimeError: corrupt data
                raise OSError(f"a compressed chunk does not decompress ({exc})") from None
        return self.buf


class ChunkPayload(Payload):
    """A :class:`Payload` inside a chunk (MCAP, or compressed ROS 1): ``size`` bytes at ``at``
    of the records that the ``zsize`` bytes at ``offset`` of ``path`` hold (``codec``: as
    compressed; "" for none).  :meth:`read` takes the whole chunk, checked as rosbags checks
    it (its ``crc``, where the chunk has one, and the codec's own checks), so no pixel comes
    from a chunk that fails them; the thread keeps the last chunk it read, as a frame's image
    and depth usually share one."""

    __slots__ = ("at", "codec", "crc", "zsize")

    def __init__(self, head: bytes, *, path: str, offset: int, size: int, at: int,
                 zsize: int, codec: str = "", crc: int = 0) -> None:
        super().__init__(head, path=path, offset=offset, size=size)
        self.at, self.zsize, self.codec, self.crc = at, zsize, codec, crc

    def read(self) -> bytes | memoryview:
        if len(self.head) == self.size:
            return self.head
        recs = _chunk(self.path, self.offset, self.zsize, self.codec, self.crc)
        if len(recs) < self.at + self.size:
            raise OSError(f"the chunk at {self.offset} holds {len(recs)} bytes, not "
                          f"{self.at + self.size}")
        return memoryview(recs)[self.at:self.at + self.size]

    def prefix(self, n: int) -> bytes:
        n = min(n, self.size)
        if n <= len(self.head):
            return self.head[:n]
        if self.codec:  # a compressed chunk: read whole, as by read()
            return bytes(memoryview(self.read())[:n])
        with open(self.path, "rb") as f:  # unchecked, as the head is (placing)
            return read_exact(f, self.offset + self.at, n)


def _chunk(path: str, pos: int, zsize: int, codec: str, crc: int) -> bytes:
    """The records of the chunk of ``zsize`` bytes at ``pos`` of ``path``, decompressed and,
    with a ``crc``, checked against it (this thread's last one kept)."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise OSError(f"the bag's file is gone ({exc})") from None
    key = (path, pos, zsize, st.st_ino, st.st_size, st.st_mtime_ns)  # (the same file's)
    last = getattr(_local, "chunk", None)
    if last is not None and last[0] == key:
        return last[1]
    _local.chunk = None
    with open(path, "rb") as f:
        data = read_exact(f, pos, zsize)
    if codec:
        d = _decompressor(codec)
        try:
            data = d.decompress(data)
        except Exception as exc:  # zstd.ZstdError, lz4's RuntimeError, bz2's OSError
            raise OSError(f"the chunk at {pos} does not decompress ({exc})") from None
        if not d.eof:
            raise OSError(f"the chunk at {pos} ends early (truncated?)")
    if crc and zlib.crc32(data) != crc:
        raise OSError(f"the chunk at {pos} fails its checksum (corrupt)")
    _local.chunk = (key, data)
    return data


def zstd_message(data: bytes | memoryview) -> bytes:
    """A message compressed on its own by rosbag2 (zstd), decompressed as rosbags does."""
    zstd = _zstd()
    try:
        return zstd.decompress(data)
    except zstd.ZstdError as exc:
        raise OSError(f"a compressed message does not decompress ({exc})") from None


class ZstdPayload(Payload):
    """A message compressed on its own (rosbag2's per-message compression, zstd), whose
    compressed bytes are the payload ``inner``: ``head`` and ``size`` are the decompressed
    message's, its head decompressed from as little of ``inner`` as gives it (its first
    bytes, or 4x more at a time); :meth:`read` decompresses the whole message as rosbags
    does, and checks its length against the size its frame gives."""

    __slots__ = ("inner",)

    def __init__(self, inner: Payload) -> None:
        head, size = _zstd_head(inner)
        inner.head = b""  # (the compressed head is not needed again: half the memory held)
        self.inner = inner
        super().__init__(head, size=size)

    def read(self) -> bytes | memoryview:
        if len(self.head) == self.size:
            return self.head
        data = zstd_message(self.inner.read())
        if len(data) != self.size:
            raise OSError(f"a compressed message holds {len(data)} bytes, not {self.size} "
                          "(changed since it was placed?)")
        return data


def _zstd_head(inner: Payload) -> tuple[bytes, int]:
    """``(head, size)`` of the message that the zstd frame ``inner`` holds."""
    zstd = _zstd()
    n = len(inner.head)
    while True:
        data = inner.head if n == len(inner.head) else inner.prefix(n)
        try:
            size = zstd.get_frame_info(data).decompressed_size
            out = zstd.ZstdDecompressor().decompress(data, max_length=HEAD_BYTES)
        except zstd.ZstdError as exc:
            raise OSError(f"a compressed message does not decompress ({exc})") from None
        if size is not None and len(out) >= min(size, HEAD_BYTES):
            return bytes(out[:HEAD_BYTES]), size
        if n >= inner.size:
            break
        n = min(inner.size, 4 * n)
    whole = zstd_message(inner.read())  # a frame that does not give its size
    return bytes(whole[:HEAD_BYTES]), len(whole)


def file_payload(bio: Any, pos: int, n: int) -> Payload:
    """A :class:`Payload` for the ``n`` bytes at ``pos`` of the file ``bio``: their first
    :data:`HEAD_BYTES` read, the rest left where it is."""
    return Payload(read_exact(bio, pos, min(n, HEAD_BYTES)), path=bio.name, offset=pos, size=n)
