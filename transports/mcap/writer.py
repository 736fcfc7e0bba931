"""The MCAP writer of the recorder: ``mcap.writer.Writer``'s file, byte for byte, made faster.

The ``mcap`` package's writer builds every record through a ``BytesIO`` a field at a time, a
dataclass per message, about 19 us a message: a replay that re-records 8,000 raw messages of
3 kB spent more in it than in decoding them. Here a message is one ``struct.pack`` of its
header and the payload appended to the open chunk's parts, and a full chunk is compressed
(zstd, the same call as ``mcap``'s, so the same bytes) and checked (CRC-32) on a worker thread
while the next chunk fills: both release the interpreter lock, so on a second core the
compression costs the run nothing. Closed chunks queue (up to ``MAX_QUEUED``) and go to the
file in order as each is compressed; whatever else is written (metadata, an attachment, the
summary, a flush) waits for the queue to be written first, so the records land in the order,
and at the offsets, that ``mcap``'s writer gives them.

What it writes is ``Writer(stream, chunk_size=..., compression=CompressionType.ZSTD)`` with
its defaults (every index, schemas and channels repeated in the summary, statistics, summary
offsets, CRCs of chunks and summary, no data-section CRC): tested equal to it byte for byte on
random sequences of calls. Layout: the MCAP specification (opcode, uint64 length, body;
strings uint32-length-prefixed, little-endian).
"""

from __future__ import annotations

import struct
import zlib
from collections import deque
from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import IO

import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 7, 8, 9, 10
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 11, 12, 13, 14, 15
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length; channel, sequence, log, publish time
_MESSAGE_FIXED = 22  # the message body's fields before its data
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
# chunks closed and not yet written, at most: a replay closes a batch's chunks in a burst (65,536
# frames: 6 chunks), compressed while the batch is decoded; 16 MB of records held at most
MAX_QUEUED = 32


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _string(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b)) + b


def _map(m: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in m.items())
    return _U32.pack(len(body)) + body


@dataclass
class _Chunk:
    """The open chunk: its records (as parts), their size, its messages' times and indexes."""

    parts: list[bytes] = field(default_factory=list)
    size: int = 0
    messages: int = 0
    t_start_ns: int = 0
    t_end_ns: int = 0
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)  # channel: (ns, at)

    def add(self, record: bytes) -> None:
        self.parts.append(record)
        self.size += len(record)


@dataclass(frozen=True)
class _Closed:
    """A chunk closed and handed to the worker: what its record needs besides the data."""

    t_start_ns: int
    t_end_ns: int
    raw_size: int
    index: dict[int, list[tuple[int, int]]]
    packed: Future[tuple[bytes, int]]  # compressed data, CRC-32 of the uncompressed


def _pack(zstd: zstandard.ZstdCompressor, data: bytes) -> tuple[bytes, int]:
    """A chunk's records compressed as ``zstandard.compress`` does (level 3: ``mcap``'s call)
    by a compressor made once, and their CRC-32. A compressor of its own lets the worker run
    with the interpreter lock released: ``zstandard.compress`` makes one each call, holding it."""
    return zstd.compress(data), zlib.crc32(data)


class ChunkedWriter:
    """Writes one MCAP file to ``stream`` (already open, at its start), zstd chunks of about
    ``chunk_size`` bytes. ``background``: compress on a worker thread (False: in the call, as
    ``mcap``'s writer does; the file is the same)."""

    def __init__(self, stream: IO[bytes], chunk_size: int, *, background: bool = True) -> None:
        self._stream = stream
        self._offset = 0
        self._chunk_size = chunk_size
        self._chunk = _Chunk()
        self._queued: deque[_Closed] = deque()  # closed, in file order, not yet written
        self._worker = ThreadPoolExecutor(1, "mcap-chunks") if background else None
        self._zstd = zstandard.ZstdCompressor(level=3)  # used by one thread: the worker, or this
        self._schemas: list[bytes] = []  # records, for the summary
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._attachment_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}  # messages by channel, in order of each's first
        self._messages = 0
        self._t_start_ns = 0
        self._t_end_ns = 0
        self._attachments = 0
        self._metadata = 0
        self._chunks = 0

    # --- the file ------------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._drain()
        self._stream.write(data)
        self._offset += len(data)

    def start(self, profile: str, library: str) -> None:
        self._write(MAGIC + _record(OP_HEADER, _string(profile) + _string(library)))

    # --- chunk records -------------------------------------------------------------------------
    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        body = _U16.pack(sid) + _string(name) + _string(encoding) + _U32.pack(len(data)) + data
        record = _record(OP_SCHEMA, body)
        self._schemas.append(record)
        self._chunk.add(record)
        self._maybe_close_chunk()
        return sid

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str]
    ) -> int:
        cid = len(self._channels) + 1
        body = (
            _U16.pack(cid)
            + _U16.pack(schema_id)
            + _string(topic)
            + _string(message_encoding)
            + _map(metadata)
        )
        record = _record(OP_CHANNEL, body)
        self._channels.append(record)
        self._chunk.add(record)
        self._maybe_close_chunk()
        return cid

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int
    ) -> None:
        if self._messages == 0 or log_time < self._t_start_ns:
            self._t_start_ns = log_time
        self._t_end_ns = max(self._t_end_ns, log_time)
        self._counts[channel_id] = self._counts.get(channel_id, 0) + 1
        self._messages += 1
        chunk = self._chunk
        if chunk.messages == 0 or log_time < chunk.t_start_ns:
            chunk.t_start_ns = log_time
        chunk.t_end_ns = max(chunk.t_end_ns, log_time)
        entries = chunk.index.get(channel_id)
        if entries is None:
            entries = chunk.index[channel_id] = []
        entries.append((log_time, chunk.size))
        chunk.messages += 1
        head = _MESSAGE_HEAD.pack(
            OP_MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time, publish_time
        )
        chunk.parts += (head, data)
        chunk.size += len(head) + len(data)
        if chunk.size > self._chunk_size:
            self.close_chunk()

    def _maybe_close_chunk(self) -> None:
        if self._chunk.size > self._chunk_size:
            self.close_chunk()

    def close_chunk(self) -> None:
        """The open chunk closed (it is written once compressed); a chunk of no message stays
        open, its schema and channel records going into the next."""
        chunk = self._chunk
        if chunk.messages == 0:
            return
        self._chunks += 1
        data = b"".join(chunk.parts)
        packed: Future[tuple[bytes, int]]
        if self._worker is not None:
            packed = self._worker.submit(_pack, self._zstd, data)
        else:
            packed = Future()
            packed.set_result(_pack(self._zstd, data))
        self._queued.append(
            _Closed(chunk.t_start_ns, chunk.t_end_ns, len(data), chunk.index, packed)
        )
        self._chunk = _Chunk()
        while self._queued and (self._queued[0].packed.done() or len(self._queued) > MAX_QUEUED):
            self._write_chunk(self._queued.popleft())

    def _drain(self) -> None:
        """Every chunk closed written to the file, in order (waiting for their compression)."""
        while self._queued:
            self._write_chunk(self._queued.popleft())

    def _write_chunk(self, closed: _Closed) -> None:
        """A closed chunk's record and its message indexes, once it is compressed."""
        compressed, crc = closed.packed.result()
        start = self._offset
        body = (
            struct.pack("<QQQI", closed.t_start_ns, closed.t_end_ns, closed.raw_size, crc)
            + _string("zstd")
            + _U64.pack(len(compressed))
        )
        head = struct.pack("<BQ", OP_CHUNK, len(body) + len(compressed))
        self._stream.write(head + body)
        self._stream.write(compressed)
        chunk_length = len(head) + len(body) + len(compressed)
        self._offset += chunk_length
        offsets = []
        indexes = []
        at = self._offset
        for cid, entries in closed.index.items():
            offsets.append(_U16.pack(cid) + _U64.pack(at))
            pairs = b"".join(struct.pack("<QQ", t, p) for t, p in entries)
            record = _record(OP_MESSAGE_INDEX, _U16.pack(cid) + _U32.pack(len(pairs)) + pairs)
            indexes.append(record)
            at += len(record)
        index_bytes = b"".join(indexes)
        self._stream.write(index_bytes)
        self._offset += len(index_bytes)
        offset_map = b"".join(offsets)
        self._chunk_indexes.append(
            _record(
                OP_CHUNK_INDEX,
                struct.pack("<QQQQ", closed.t_start_ns, closed.t_end_ns, start, chunk_length)
                + _U32.pack(len(offset_map))
                + offset_map
                + _U64.pack(len(index_bytes))
                + _string("zstd")
                + struct.pack("<QQ", len(compressed), closed.raw_size),
            )
        )

    # --- records outside the chunks ------------------------------------------------------------
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._drain()
        record = _record(OP_METADATA, _string(name) + _map(data))
        self._metadata += 1
        at = self._offset
        self._write(record)
        self._metadata_indexes.append(
            _record(OP_METADATA_INDEX, struct.pack("<QQ", at, len(record)) + _string(name))
        )

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        self._drain()
        body = (
            struct.pack("<QQ", log_time, create_time)
            + _string(name)
            + _string(media_type)
            + _U64.pack(len(data))
            + data
        )
        record = _record(OP_ATTACHMENT, body + _U32.pack(zlib.crc32(body)))
        self._attachments += 1
        at = self._offset
        self._write(record)
        self._attachment_indexes.append(
            _record(
                OP_ATTACHMENT_INDEX,
                struct.pack("<QQQQQ", at, len(record), log_time, create_time, len(data))
                + _string(name)
                + _string(media_type),
            )
        )

    def flush(self) -> None:
        """The open chunk closed and everything written; the stream flushed."""
        self.close_chunk()
        self._drain()
        self._stream.flush()

    def finish(self) -> None:
        """The last chunk, the summary and the footer written (the stream is left open)."""
        try:
            self.close_chunk()
            self._write(_record(OP_DATA_END, _U32.pack(0)))
        finally:
            if self._worker is not None:
                self._worker.shutdown()
        summary_start = self._offset
        statistics = _record(
            OP_STATISTICS,
            struct.pack(
                "<QHIIIIQQ",
                self._messages,
                len(self._schemas),
                len(self._channels),
                self._attachments,
                self._metadata,
                self._chunks,
                self._t_start_ns,
                self._t_end_ns,
            )
            + _U32.pack(10 * len(self._counts))
            + b"".join(_U16.pack(c) + _U64.pack(n) for c, n in self._counts.items()),
        )
        groups = (
            (OP_SCHEMA, self._schemas),
            (OP_CHANNEL, self._channels),
            (OP_STATISTICS, [statistics]),
            (OP_CHUNK_INDEX, self._chunk_indexes),
            (OP_ATTACHMENT_INDEX, self._attachment_indexes),
            (OP_METADATA_INDEX, self._metadata_indexes),
        )
        parts: list[bytes] = []
        offsets: list[bytes] = []
        at = summary_start
        for op, records in groups:
            group = b"".join(records)
            parts.append(group)
            offsets.append(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, at, len(group))))
            at += len(group)
        summary_offset_start = at
        summary = b"".join(parts + offsets)
        footer_head = struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(summary + footer_head + _U32.pack(crc) + MAGIC)


__all__ = ["ChunkedWriter"]
