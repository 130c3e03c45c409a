"""Message payloads of a ROS1 bag, read at the positions of the index rosbags already parsed.

``rosbags.rosbag1.Reader.messages`` reads and parses a whole chunk for the first message it
needs from it, and a second iterator (the other image stream) reads the same chunks again.
Here each message is found from its index entry (chunk data position + offset):

* uncompressed chunks (``none``): the file is memory-mapped and a payload is a view of its bytes
  there: nothing is copied, and only the pages a caller touches are read (the other streams'
  messages, or the depth outside the landmark windows, never are);
* compressed chunks (``bz2``, ``lz4``): each chunk is decompressed once into a small cache
  that every stream reads from; a payload is a view of its decompressed chunk.

The record header is checked against the index (a message record of that connection, at that
record time); anything else raises rosbags' :class:`~rosbags.rosbag1.ReaderError`. Payloads
are read-only ``uint8`` arrays that keep what they view alive: they stay valid after the reader
closes, and can be shared (a frame used for two output frames).

A mapped file that shrinks would kill the process (SIGBUS) when a page past its new end is touched.
So the file is mapped under a read *lease* (``F_SETLEASE``): another process that truncates it or
opens it for writing waits (at most ``/proc/sys/fs/lease-break-time``, 45 s by default) until this
process has let go of the file, and this process gets SIGIO (:func:`watch_recordings`); the next
payload read then raises :class:`RecordingChangedError`, and the conversion stops with an error instead
of reading a changing file. Where no lease can be had (a file of another user, a file system
without leases, one open for writing already) each payload is checked against the file's size.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import mmap
import os
import signal
import struct
import threading
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag1 import Reader, ReaderError
from rosbags.rosbag1.reader import Chunk, Compression, IndexData, RecordType, decompressors

logger = logging.getLogger(__name__)

_U32 = struct.Struct("<I")
_TIME = struct.Struct("<II")
_NO_COMPRESSION = decompressors[Compression.NONE.value]


class RecordingChangedError(ReaderError):
    """The file was truncated or opened for writing by another process while being read."""


class _LeaseBreaks:
    count = 0
    """SIGIO signals received: a lease of one of this process's recordings is being broken."""


def _on_lease_break(_signum: int, _frame: object) -> None:
    _LeaseBreaks.count += 1


def watch_recordings() -> bool:
    """Let recordings opened from now on be mapped under a lease (main thread only: it installs
    the SIGIO handler, whose default would end the process). Returns whether leases are in use."""
    if signal.getsignal(signal.SIGIO) is _on_lease_break:
        return True
    if threading.current_thread() is not threading.main_thread():
        return False
    if signal.getsignal(signal.SIGIO) not in (signal.SIG_DFL, None):
        return False  # someone else's SIGIO handler: leave it alone
    signal.signal(signal.SIGIO, _on_lease_break)
    return True


def _take_lease(fd: int) -> bool:
    """A read lease on ``fd`` if possible (see the module)."""
    if not hasattr(fcntl, "F_SETLEASE") or not watch_recordings():
        return False
    try:
        fcntl.fcntl(fd, fcntl.F_SETLEASE, fcntl.F_RDLCK)
    except OSError as err:  # EAGAIN: open for writing; EACCES: not our file; EINVAL: no leases here
        logger.debug("no lease on the recording (%s): payloads are checked against its size", err)
        return False
    return True


@dataclass(frozen=True)
class MessageReaderConfig:
    """How message records are read."""

    head_bytes: int = 128
    """Bytes read first at a record (its header and data length; a longer header costs a second read)."""
    cached_chunks: int = 2
    """Decompressed chunks kept (two cover the colour and depth streams of one time window)."""
    mapped_behind_bytes: int = 128 * 2**20
    """How far behind the latest message read the file stays mapped into the process. Every eighth
    of this, all pages further back go back to the page cache, so the resident memory stays flat in
    recording length; a payload still in use there reads its pages again when touched (once, for a
    frame touched once: pass 1's chunk buffers, ≈ 280 MB behind, are)."""

    def __post_init__(self) -> None:
        if self.head_bytes < 8 or self.cached_chunks < 1 or self.mapped_behind_bytes < 0:
            raise ValueError(
                f"MessageReaderConfig: head_bytes={self.head_bytes} (need ≥ 8), "
                f"cached_chunks={self.cached_chunks} (need ≥ 1) and "
                f"mapped_behind_bytes={self.mapped_behind_bytes} (need ≥ 0)"
            )


@dataclass(frozen=True, eq=False)
class BagMessage:
    """One message: its connection, record time (ns since the epoch), index entry and payload
    (the serialised ROS1 message, read-only)."""

    conn: Connection
    t_ns: int
    entry: IndexData
    payload: np.ndarray


class _MappedChunk:
    """An uncompressed chunk, read where it lies in the memory-mapped file."""

    def __init__(self, data: mmap.mmap, chunk: Chunk) -> None:
        self.data, self.start = data, chunk.datapos
        self.size = max(0, min(chunk.datasize, len(data) - chunk.datapos))  # a truncated file ends early

    def peek(self, pos: int, n: int) -> bytes:
        return self.data[self.start + pos : self.start + min(pos + n, self.size)]

    def read(self, pos: int, n: int) -> np.ndarray:
        if pos + n > self.size:
            raise ReaderError(f"Got only {max(0, self.size - pos)} of requested {n} bytes.")
        return np.frombuffer(self.data, dtype=np.uint8, count=n, offset=self.start + pos)


class _MemoryChunk:
    """A decompressed chunk held in memory."""

    def __init__(self, data: bytes) -> None:
        self.data, self.size = data, len(data)

    def peek(self, pos: int, n: int) -> bytes:
        return self.data[pos : pos + n]

    def read(self, pos: int, n: int) -> np.ndarray:
        return np.frombuffer(self.data, dtype=np.uint8, count=n, offset=pos)


def _header_fields(header: bytes) -> dict[bytes, bytes]:
    """``name=value`` fields of a record header (each preceded by its uint32 length)."""
    fields: dict[bytes, bytes] = {}
    pos, end = 0, len(header)
    while pos < end:
        if pos + 4 > end:
            raise ReaderError("Header field size could not be read.")
        (size,) = _U32.unpack_from(header, pos)
        pos += 4
        if pos + size > end:
            raise ReaderError("Declared field size is too large for header.")
        name, sep, value = header[pos : pos + size].partition(b"=")
        if not sep:
            raise ReaderError("Header field could not be parsed.")
        fields[name] = value
        pos += size
    return fields


class IndexedMessageReader:
    """Reads message payloads of an open rosbags :class:`Reader` by its index (while it is open)."""

    def __init__(self, reader: Reader, config: MessageReaderConfig | None = None) -> None:
        self.config = config or MessageReaderConfig()
        self._reader = reader
        self._cache: OrderedDict[int, _MemoryChunk] = OrderedDict()
        self._map: mmap.mmap | None = None
        self._released = 0
        """File offset up to which the mapping was last given back (page-aligned)."""
        self._leased = False
        self._breaks_seen = 0

    def messages(self, conn: Connection) -> Iterator[BagMessage]:
        """Every message of ``conn`` in record-time order (the order of rosbags' ``messages()``)."""
        for entry in self._reader.indexes[conn.id]:
            yield BagMessage(conn, entry.time, entry, self.payload(conn, entry))

    def payload(self, conn: Connection, entry: IndexData) -> np.ndarray:
        """The serialised message of ``conn`` that index ``entry`` points at (read-only view)."""
        chunk = self._chunk(entry.chunk_pos)
        pos = entry.offset
        while True:
            header, data_pos, data_len = self._record(chunk, pos)
            op = header.get(b"op", b"")
            if len(op) != 1:
                raise ReaderError(f"Record at chunk offset {pos} has no valid 'op' field.")
            if op[0] != RecordType.CONNECTION:
                break
            pos = data_pos + data_len
        if op[0] != RecordType.MSGDATA:
            raise ReaderError("Expected to find message data.")
        conn_field, time_field = header.get(b"conn", b""), header.get(b"time", b"")
        if len(conn_field) != 4 or len(time_field) != 8:
            raise ReaderError(f"Message record at chunk offset {pos} lacks valid 'conn'/'time' fields.")
        if _U32.unpack(conn_field)[0] != conn.id:
            raise ReaderError(
                f"the index points at a message of connection {_U32.unpack(conn_field)[0]}, not {conn.id}"
            )
        sec, nsec = _TIME.unpack(time_field)
        if sec * 10**9 + nsec != entry.time:
            raise ReaderError(
                f"record time {sec * 10**9 + nsec} ns does not match the index ({entry.time} ns)"
            )
        if isinstance(chunk, _MappedChunk):
            self._check_unchanged(chunk.start + data_pos + data_len)
            self._release_behind(chunk.start + data_pos)
        return chunk.read(data_pos, data_len)

    def _check_unchanged(self, end: int) -> None:
        """Raise :class:`RecordingChangedError` if the mapped file is being changed (its lease broken)
        or, without a lease, no longer reaches ``end``."""
        if self._leased:
            if _LeaseBreaks.count == self._breaks_seen:
                return
            self._breaks_seen = _LeaseBreaks.count
            assert self._reader.bio is not None
            if fcntl.fcntl(self._reader.bio.fileno(), fcntl.F_GETLEASE) == fcntl.F_RDLCK:
                return  # another recording's lease
        elif self._reader.bio is not None and os.fstat(self._reader.bio.fileno()).st_size >= end:
            return
        raise RecordingChangedError("the file was truncated or opened for writing while being read")

    def _release_behind(self, offset: int) -> None:
        """Give every page more than ``mapped_behind_bytes`` before file ``offset`` back to the page
        cache (also those touched again since the last time; unmapped ranges cost nothing), in steps
        of an eighth of that; a pass that starts again starts afresh."""
        assert self._map is not None
        if offset < self._released:
            self._released = 0
        behind = self.config.mapped_behind_bytes
        end = (offset - behind) // mmap.PAGESIZE * mmap.PAGESIZE
        if end - self._released > behind // 8:
            self._map.madvise(mmap.MADV_DONTNEED, 0, end)
            self._released = end

    def close(self) -> None:
        """Drop the file mapping (payloads still in use keep it until they are gone)."""
        self._cache.clear()
        if self._map is not None:
            with contextlib.suppress(BufferError):  # arrays view it: it closes with the last one
                self._map.close()
            self._map = None

    def _record(self, chunk: _MappedChunk | _MemoryChunk, pos: int) -> tuple[dict[bytes, bytes], int, int]:
        """(header fields, data position, data length) of the record at chunk offset ``pos``."""
        head = chunk.peek(pos, self.config.head_bytes)
        if len(head) < 4:
            raise ReaderError(f"Record at chunk offset {pos} runs past the end of its chunk.")
        (header_len,) = _U32.unpack_from(head, 0)
        data_pos = pos + 8 + header_len
        if data_pos > chunk.size:
            raise ReaderError(
                f"Record header of {header_len} bytes at chunk offset {pos} runs past the end of its "
                f"chunk ({chunk.size} bytes)."
            )
        if len(head) < 8 + header_len:
            head = chunk.peek(pos, 8 + header_len)
            if len(head) < 8 + header_len:
                raise ReaderError(f"Got only {len(head)} of requested {8 + header_len} bytes.")
        (data_len,) = _U32.unpack_from(head, 4 + header_len)
        if data_pos + data_len > chunk.size:
            raise ReaderError(
                f"Record data of {data_len} bytes at chunk offset {pos} runs past the end of its "
                f"chunk ({chunk.size} bytes)."
            )
        return _header_fields(head[4 : 4 + header_len]), data_pos, data_len

    def _chunk(self, chunk_pos: int) -> _MappedChunk | _MemoryChunk:
        if self._reader.bio is None:  # closed: its file descriptor may be another file's by now
            raise ReaderError("Reader is not open.")
        fd = self._reader.bio.fileno()
        chunk = self._reader.chunks[chunk_pos]
        if chunk.decompressor is _NO_COMPRESSION:
            if self._map is None:
                self._leased = _take_lease(fd)
                self._breaks_seen = _LeaseBreaks.count
                self._map = mmap.mmap(fd, 0, access=mmap.ACCESS_READ)
            return _MappedChunk(self._map, chunk)
        cached = self._cache.get(chunk_pos)
        if cached is not None:
            self._cache.move_to_end(chunk_pos)
            return cached
        raw = os.pread(fd, chunk.datasize, chunk.datapos)
        if len(raw) != chunk.datasize:
            raise ReaderError(f"Got only {len(raw)} of requested {chunk.datasize} bytes.")
        try:
            cached = _MemoryChunk(chunk.decompressor(raw))
        except (OSError, ValueError, RuntimeError, EOFError) as err:  # bz2 and lz4 errors
            raise ReaderError(f"The chunk at byte {chunk_pos} cannot be decompressed ({err}).") from None
        self._cache[chunk_pos] = cached
        while len(self._cache) > self.config.cached_chunks:
            self._cache.popitem(last=False)
        return cached
