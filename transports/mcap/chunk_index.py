"""The chunk index of a whole MCAP file's summary: where every chunk is, when the walk breaks.

A file that was closed properly ends with a summary (the channels and schemas again, a chunk
index: each chunk's byte offset, length and first and last message times) and a footer that
points at it. The front-to-back walk of :mod:`transports.mcap.source` reads the file in the
order its records were written, as the frames arrived; one damaged byte in a record header (a
flipped bit in a chunk's length) would send it off into the middle of a chunk and end the
walk there. With the index it knows where each chunk starts and ends whatever its header says,
so it reads a chunk whose length is damaged in full, loses at most a chunk whose data is
damaged, and goes on at the next chunk. Layout: the MCAP specification (footer: opcode, uint64
length, summary start, summary offset start, CRC-32 of the summary through the footer's
offset field; chunk index: message start and end time, chunk start offset, chunk length, ...).
"""

from __future__ import annotations

import bisect
import struct
import zlib
from dataclasses import dataclass, field
from typing import IO

OP_FOOTER, OP_CHUNK_INDEX = 2, 8
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, crc
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQ")  # message start, end time; chunk start, length
_MAGIC_SIZE = 8
_MAX_SUMMARY = 1 << 28  # a summary beyond this is a damaged footer, not a summary


@dataclass(frozen=True)
class IndexedChunk:
    """One chunk as the summary places it: bytes ``start`` to ``start + length``, and the log
    times of its first and last message (ns, the source's clock)."""

    start: int
    length: int
    t_first_ns: int
    t_last_ns: int

    @property
    def end(self) -> int:
        return self.start + self.length


@dataclass
class ChunkIndex:
    """The chunks of a whole file by offset, where its summary ends, and the summary's other
    records (the channels and schemas: a chunk lost may have held their only other copy)."""

    chunks: list[IndexedChunk]
    summary_start: int
    summary_records: list[tuple[int, bytes]] = field(default_factory=list)  # (opcode, body)

    def __post_init__(self) -> None:
        self.chunks.sort(key=lambda c: c.start)
        self._starts = [c.start for c in self.chunks]

    @property
    def t0_ns(self) -> int:
        """The recording's first message time."""
        return min(c.t_first_ns for c in self.chunks)

    def at(self, offset: int) -> IndexedChunk | None:
        """The chunk that starts at ``offset``, if one does."""
        k = bisect.bisect_left(self._starts, offset)
        return self.chunks[k] if k < len(self.chunks) and self._starts[k] == offset else None

    def span_ns(self, chunk: IndexedChunk) -> tuple[int, int]:
        """The time span of the data ``chunk`` holds: from its first message to the next
        chunk's first (a message's data goes on until the next one), or its own last message."""
        k = self._starts.index(chunk.start)
        after = self.chunks[k + 1].t_first_ns if k + 1 < len(self.chunks) else chunk.t_last_ns
        return chunk.t_first_ns, max(after, chunk.t_last_ns)

    def next_landmark(self, offset: int) -> int | None:
        """Where the walk can go on after damage at ``offset``: the next chunk's start, else the
        summary (None past it)."""
        k = bisect.bisect_right(self._starts, offset)
        if k < len(self.chunks):
            return self._starts[k]
        return self.summary_start if offset < self.summary_start else None


def read_chunk_index(f: IO[bytes], size: int) -> ChunkIndex | None:
    """The index of ``f`` (``size`` bytes), or None: no footer (a cut file), no summary, a
    summary whose CRC fails, or no chunk in it. ``f``'s position is left where it was."""
    here = f.tell()
    try:
        return _read(f, size)
    finally:
        f.seek(here)


def _read(f: IO[bytes], size: int) -> ChunkIndex | None:
    footer_at = size - _MAGIC_SIZE - _FOOTER.size
    if footer_at <= _MAGIC_SIZE:
        return None
    f.seek(footer_at)
    tail = f.read(_FOOTER.size + _MAGIC_SIZE)
    if len(tail) != _FOOTER.size + _MAGIC_SIZE or tail[_FOOTER.size :] != b"\x89MCAP0\r\n":
        return None
    op, length, summary_start, _, crc = _FOOTER.unpack_from(tail)
    if op != OP_FOOTER or length != _FOOTER.size - 9:
        return None
    if not _MAGIC_SIZE < summary_start < footer_at or footer_at - summary_start > _MAX_SUMMARY:
        return None
    f.seek(summary_start)
    summary = f.read(footer_at - summary_start)
    if crc and zlib.crc32(tail[: _FOOTER.size - 4], zlib.crc32(summary)) != crc:
        return None  # a damaged summary would misplace every chunk: the walk goes without it
    records = _records(summary)
    if records is None:
        return None
    chunks = [
        IndexedChunk(start, length, t_first, t_last)
        for t_first, t_last, start, length in (
            _CHUNK_INDEX_HEAD.unpack_from(body) for op, body in records if op == OP_CHUNK_INDEX
        )
        if start + length <= summary_start
    ]
    if not chunks:
        return None
    return ChunkIndex(chunks, summary_start, [(op, b) for op, b in records if op != OP_CHUNK_INDEX])


def _records(summary: bytes) -> list[tuple[int, bytes]] | None:
    """The summary section's records, (opcode, body); None if they do not tile it."""
    out = []
    pos = 0
    while pos < len(summary):
        if pos + 9 > len(summary):
            return None
        op = summary[pos]
        (n,) = struct.unpack_from("<Q", summary, pos + 1)
        if pos + 9 + n > len(summary):
            return None
        body = summary[pos + 9 : pos + 9 + n]
        if op == OP_CHUNK_INDEX and n < _CHUNK_INDEX_HEAD.size:
            return None
        out.append((op, body))
        pos += 9 + n
    return out


__all__ = ["ChunkIndex", "IndexedChunk", "read_chunk_index"]
