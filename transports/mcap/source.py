"""Reading MCAP recordings front to back, whole or cut, and replaying their raw channels.

A recording the pipeline wrote while it crashed, or one cut at any byte, has no summary and a
last chunk that breaks off; the indexed readers give up on it. This reader walks the records
in file order (the order the frames arrived) and, at a cut, decompresses what the partial
chunk holds (zstd decodes a cut frame up to its last whole block) and keeps every whole record
in it. So a cut file replays everything before the cut, and ``recover`` writes it out as a
clean, indexed file. Record layout: the MCAP specification (opcode, uint64 length, body;
strings and byte arrays length-prefixed, little-endian).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import struct
import zlib
from collections.abc import Container, Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, NamedTuple

import zstandard

from transports.base import Item, RawFrame, Transport
from transports.errors import RecordingError
from transports.frame_json import decode_can_block, decode_can_blocks, decode_raw_frame
from transports.mcap.chunk_index import ChunkIndex, IndexedChunk, read_chunk_index
from transports.mcap.format import RAW_KIND
from transports.mcap.recorder import LIBRARY, PROFILE
from transports.mcap.writer import ChunkedWriter
from transports.unparsed import problem_frame

try:  # lz4 chunks only where the optional lz4 package is installed (the pipeline writes zstd)
    import lz4.frame as lz4_frame  # type: ignore[import-untyped,import-not-found,unused-ignore]
except ImportError:  # pragma: no cover - depends on the environment
    lz4_frame = None

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_ATTACHMENT, OP_METADATA, OP_DATA_END = 9, 12, 15
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_MSG_HEAD = struct.Struct("<HIQQ")
_RECORD_MSG_HEAD = struct.Struct("<BQHIQQ")  # a record's opcode and length, a message's head
_MAX_RECORD = 1 << 31  # a length beyond this is a damaged file, not a record
# hex characters of a classic frame in a raw CAN block (time 16, id 8, dlc 2, flags 2, data
# 16): a message's length over it is about its frames, enough to size a batch
_HEX_BYTES_PER_FRAME = 44
# frames of consecutive raw CAN messages joined into one block, at most (s of receive time): no
# limit but the frames the caller asks for, the fastest (the runtime takes each batch one station
# at a time, whatever it holds: how the frames are batched changes nothing it gives)
BLOCK_S = math.inf
# raw channels read ahead of the frames, in a walk of their own: the rig's depth feed, whose lines
# a loaded live run records late (after the frames of the stations they date), so that every
# station finds the depth at its time whatever the lines' place in the file
AHEAD = ("wits",)
# the chunks ``recover`` writes: ``mcap.writer.Writer``'s default size, so that its file is the one
# that writer gave (``ChunkedWriter`` writes it byte for byte)
RECOVER_CHUNK_BYTES = 1024 * 1024


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


class Message(NamedTuple):  # a tuple: a replay makes one per raw message, and it is made fast
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class Metadata:
    name: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class Attachment:
    log_time: int
    create_time: int
    name: str
    media_type: str
    data: bytes


@dataclass(frozen=True)
class Damage:
    """Damage the walk stepped over, in its place in the file: where (byte offset), what it cost
    (one line), and the first message time it concerns (s, the source's clock)."""

    offset: int
    detail: str
    t_s: float


Record = Schema | Channel | Message | Metadata | Attachment | Damage


@dataclass
class ScanStatus:
    """How the walk ended: whole file, or where and why it stopped."""

    size: int = 0
    complete: bool = False  # footer and closing magic found
    stopped_at: int | None = None  # byte offset of the first record not read whole
    reason: str = ""
    salvaged: int = 0  # messages recovered from a partial chunk
    messages: int = 0
    chunks: int = 0
    problems: list[str] = field(default_factory=list)
    damaged: list[str] = field(default_factory=list)  # what the walk stepped over, and its cost
    orphans: int = 0  # messages recover could not copy: their channel's definition was lost
    t0_ns: int | None = None  # the first message's time: the index's, else the first one read


class _TruncatedError(Exception):
    pass


def _str(buf: memoryview, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise _TruncatedError
    return bytes(buf[pos + 4 : end]).decode("utf-8", errors="replace"), end


def _map(buf: memoryview, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise _TruncatedError
    out: dict[str, str] = {}
    p = pos + 4
    while p < end:
        k, p = _str(buf, p)
        v, p = _str(buf, p)
        out[k] = v
    return out, end


def _parse(op: int, body: memoryview) -> Record | None:
    """One record's body (None for records a replay does not need: indexes, statistics)."""
    try:
        if op == OP_MESSAGE:
            cid, seq, log_time, pub = _MSG_HEAD.unpack_from(body, 0)
            return Message(cid, seq, log_time, pub, bytes(body[_MSG_HEAD.size :]))
        if op == OP_SCHEMA:
            (sid,) = _U16.unpack_from(body, 0)
            name, p = _str(body, 2)
            enc, p = _str(body, p)
            (n,) = _U32.unpack_from(body, p)
            if p + 4 + n > len(body):
                raise _TruncatedError
            return Schema(sid, name, enc, bytes(body[p + 4 : p + 4 + n]))
        if op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, p = _str(body, 4)
            enc, p = _str(body, p)
            meta, p = _map(body, p)
            return Channel(cid, sid, topic, enc, meta)
        if op == OP_METADATA:
            name, p = _str(body, 0)
            meta, p = _map(body, p)
            return Metadata(name, meta)
        if op == OP_ATTACHMENT:
            log_time, create_time = struct.unpack_from("<QQ", body, 0)
            name, p = _str(body, 16)
            media, p = _str(body, p)
            (n,) = _U64.unpack_from(body, p)
            if p + 8 + n > len(body):
                raise _TruncatedError
            return Attachment(log_time, create_time, name, media, bytes(body[p + 8 : p + 8 + n]))
    except struct.error:
        raise _TruncatedError from None
    return None


def _inner(
    data: bytes, status: ScanStatus, partial: bool, wanted: Container[int] | None
) -> Iterator[Record]:
    """The records of a chunk's decompressed data (of a partial chunk: the whole ones).

    Messages of channels not ``wanted`` are counted but not parsed (None: every channel).
    """
    buf = memoryview(data)
    pos, size = 0, len(buf)
    head = _RECORD_MSG_HEAD.unpack_from
    last_full = size - _RECORD_MSG_HEAD.size  # a whole message head fits before it
    while pos + 9 <= size:
        if pos <= last_full:  # a record's head and, if it is a message, its fields: one call
            op, n, cid, seq, log_time, pub = head(data, pos)
        else:  # near the end: a message here (22 bytes of head at least) runs past it, below
            op = buf[pos]
            (n,) = _U64.unpack_from(buf, pos + 1)
        end = pos + 9 + n
        if end > size:
            if not partial:
                status.problems.append(f"chunk record at {pos} runs past the chunk's end")
            return
        if op == OP_MESSAGE and n >= _MSG_HEAD.size:  # most records: parsed here, at once
            if status.t0_ns is None:
                status.t0_ns = log_time
            status.messages += 1
            status.salvaged += partial
            if wanted is None or cid in wanted:
                yield Message(cid, seq, log_time, pub, data[pos + _RECORD_MSG_HEAD.size : end])
            pos = end
            continue
        if (  # a message too short to parse, of a channel not wanted: counted, left unread
            op == OP_MESSAGE
            and n >= 2
            and wanted is not None
            and _U16.unpack_from(buf, pos + 9)[0] not in wanted
        ):
            status.messages += 1
            status.salvaged += partial
            pos = end
            continue
        try:
            rec = _parse(op, buf[pos + 9 : end])
        except _TruncatedError:
            status.problems.append(f"damaged record (opcode {op}) inside a chunk")
            return
        if rec is not None:  # a schema, a channel (a message too short raised above)
            yield rec
        pos = end


def _decompress(compression: str, data: bytes, size: int | None) -> bytes:
    """A chunk's records; for a cut chunk (``size`` None) as much as can be decoded."""
    if compression == "":
        return data
    if compression == "zstd":
        if size is not None:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        return zstandard.ZstdDecompressor().decompressobj().decompress(data)
    if compression == "lz4" and lz4_frame is not None:
        return bytes(lz4_frame.decompress(data))
    raise RecordingError(f"chunk compression {compression!r} is not supported")


def _chunk(
    body: memoryview,
    status: ScanStatus,
    partial: bool,
    validate_crc: bool,
    wanted: Container[int] | None = None,
    *,
    at: int,
    span_ns: tuple[int, int] | None = None,
) -> Iterator[Record]:
    """A chunk's records; a whole chunk that cannot be read is one :class:`Damage` (``at``: its
    byte offset; ``span_ns``: the time span of its data, from the index, else its own header's
    first and last message times)."""
    try:
        t_first, t_last, size, crc = struct.unpack_from("<QQQI", body, 0)
        compression, p = _str(body, 28)
        (n,) = _U64.unpack_from(body, p)
    except (struct.error, _TruncatedError):
        if span_ns is not None:
            yield _lost(status, at, "has a damaged header", span_ns)
        return  # a cut fell inside the chunk's header: nothing in it can be read
    span_ns = span_ns or (t_first, t_last)
    records = bytes(body[p + 8 : p + 8 + n])
    try:
        data = _decompress(compression, records, None if partial else size)
    except (zstandard.ZstdError, RecordingError, ValueError) as exc:
        if partial:
            status.problems.append(f"chunk cannot be decompressed ({exc})")
        else:
            yield _lost(status, at, f"cannot be decompressed ({exc})", span_ns)
        return
    if not partial and validate_crc and crc and zlib.crc32(data) != crc:
        yield _lost(status, at, "fails its CRC check (damaged)", span_ns)
        return
    status.chunks += 1
    yield from _inner(data, status, partial, wanted)


def _lost(status: ScanStatus, at: int, why: str, span_ns: tuple[int, int]) -> Damage:
    """A chunk left out, with the time span of its data (s since the first message)."""
    t0 = status.t0_ns if status.t0_ns is not None else span_ns[0]
    text = (
        f"chunk at byte {at} {why}: the data it held, from {(span_ns[0] - t0) / 1e9:.1f} s to "
        f"{(span_ns[1] - t0) / 1e9:.1f} s (since the recording's first message), is lost"
    )
    status.damaged.append(text)
    return Damage(at, text, span_ns[0] / 1e9)


def scan(
    f: IO[bytes],
    status: ScanStatus,
    validate_crc: bool = True,
    wanted: Container[int] | None = None,
) -> Iterator[Record]:
    """Every record a replay needs, in file order; ``status`` says how the walk ended.

    ``wanted``: the channel ids whose messages to parse (a live set: the caller may add ids
    as their channel records go by); None for all. In a whole file, damage is stepped over with
    the summary's chunk index (:mod:`transports.mcap.chunk_index`), each time a
    :class:`Damage` in the records' place.
    """
    head = f.read(len(MAGIC))
    if head != MAGIC:
        raise RecordingError("not an MCAP file (no MCAP magic at the start)")
    yield from _Walk(f, status, validate_crc, wanted).records()


class _Walk:
    """The records of a file front to back, with its chunk index (if it has one) as a guide."""

    def __init__(
        self, f: IO[bytes], status: ScanStatus, validate_crc: bool, wanted: Container[int] | None
    ) -> None:
        self.f, self.status, self.validate_crc, self.wanted = f, status, validate_crc, wanted
        self.index = read_chunk_index(f, status.size)
        if self.index is not None:
            status.t0_ns = self.index.t0_ns
        self._summary_given = False

    def records(self) -> Iterator[Record]:
        pos: int | None = len(MAGIC)
        while pos is not None:
            pos = yield from self._step(pos)

    def _step(self, pos: int) -> Generator[Record, None, int | None]:
        """The records of the record at ``pos``; where the walk goes next (None: it ends)."""
        if self.index is not None and (chunk := self.index.at(pos)) is not None:
            return (yield from self._indexed_chunk(self.index, chunk))
        self.f.seek(pos)
        header = _record_header(self.f.read(9))
        if isinstance(header, str) or self._out_of_place(pos, *header):
            return (yield from self._skip(pos, header))
        op, n = header
        body = self.f.read(n)
        whole = len(body) == n
        if op == OP_CHUNK:
            yield from _chunk(
                memoryview(body), self.status, not whole, self.validate_crc, self.wanted, at=pos
            )
        elif whole and op == OP_FOOTER:
            self.status.complete = self.f.read(len(MAGIC)) == MAGIC
            if not self.status.complete:
                self._stop(pos, "the footer is not followed by the MCAP magic")
            return None
        elif whole:
            yield from _top_level(op, body, pos, self.status, self.wanted)
        if not whole:
            cut = f"the file ends inside a record (opcode {op}, {len(body)} of {n} bytes)"
            self._stop(pos, cut)
            return None
        return pos + 9 + n

    def _stop(self, pos: int, reason: str) -> None:
        self.status.stopped_at, self.status.reason = pos, reason

    def _out_of_place(self, pos: int, op: int, n: int) -> bool:
        """A record the index says cannot be there: a chunk it does not list, or one that runs
        into the next chunk."""
        if self.index is None:
            return False
        landmark = self.index.next_landmark(pos)
        return op == OP_CHUNK or (landmark is not None and pos + 9 + n > landmark)

    def _skip(self, pos: int, header: tuple[int, int] | str) -> Generator[Record, None, int | None]:
        """Damage outside the chunks: on at the next chunk the index knows, or the walk ends."""
        why = header if isinstance(header, str) else f"damaged record header ({_said(header)})"
        landmark = self.index.next_landmark(pos) if self.index is not None else None
        if landmark is None or why == _END:
            self._stop(pos, why)
            return None
        text = f"{why} at byte {pos}: skipped to byte {landmark} by the chunk index; no chunk lost"
        self.status.damaged.append(text)
        yield Damage(pos, text, (self.status.t0_ns or 0) / 1e9)
        yield from self._summary_records()
        return landmark

    def _indexed_chunk(
        self, index: ChunkIndex, chunk: IndexedChunk
    ) -> Generator[Record, None, int]:
        """A chunk where the index places it, read to the length the index gives."""
        self.f.seek(chunk.start)
        header = _record_header(self.f.read(9))
        body = self.f.read(chunk.length - 9)
        records = _chunk(
            memoryview(body),
            self.status,
            False,
            self.validate_crc,
            self.wanted,
            at=chunk.start,
            span_ns=index.span_ns(chunk),
        )
        first = next(records, None)
        if isinstance(first, Damage):
            yield first
            yield from self._summary_records()
            return chunk.end
        if header != (OP_CHUNK, chunk.length - 9):
            said = header if isinstance(header, str) else _said(header)
            text = (
                f"chunk at byte {chunk.start}: its record header is damaged ({said}; the index "
                f"says opcode {OP_CHUNK}, length {chunk.length - 9}): read by the chunk index, "
                "nothing lost"
            )
            self.status.damaged.append(text)
            yield Damage(chunk.start, text, chunk.t_first_ns / 1e9)
        if first is not None:
            yield first
        yield from records
        return chunk.end

    def _summary_records(self) -> Iterator[Record]:
        """The summary's schemas and channels, once, after damage: the chunk lost or skipped may
        have held the only other copy of a channel the rest of the file uses."""
        if self._summary_given or self.index is None:
            return
        self._summary_given = True
        for op, body in self.index.summary_records:
            if op in (OP_SCHEMA, OP_CHANNEL):
                with contextlib.suppress(_TruncatedError):
                    rec = _parse(op, memoryview(body))
                    if rec is not None:
                        yield rec


_END = "the file ends without its footer"


def _said(header: tuple[int, int]) -> str:
    return f"opcode {header[0]}, length {header[1]}"


def _record_header(header: bytes) -> tuple[int, int] | str:
    """``(opcode, length)`` of a record, or why the walk cannot read it: the end of the file, a
    cut header, a damaged one."""
    if len(header) == 0:
        return _END
    if len(header) < 9:
        return "the file ends inside a record header"
    op = header[0]
    (n,) = _U64.unpack_from(header, 1)
    if n > _MAX_RECORD or op == 0:
        return f"damaged record header (opcode {op}, length {n})"
    return op, n


def _top_level(
    op: int, body: bytes, pos: int, status: ScanStatus, wanted: Container[int] | None
) -> Iterator[Record]:
    """A whole record outside the chunks: the ones a replay needs, parsed; the rest skipped."""
    if op == OP_MESSAGE and wanted is not None and _U16.unpack_from(body, 0)[0] not in wanted:
        status.messages += 1
        return
    if op not in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_METADATA, OP_ATTACHMENT):
        return
    try:
        rec = _parse(op, memoryview(body))
    except _TruncatedError:
        status.problems.append(f"damaged record (opcode {op}) at byte {pos}")
        return
    if rec is not None:
        if isinstance(rec, Message):
            status.messages += 1
        yield rec


def _summary_channels(records: list[tuple[int, bytes]]) -> Iterator[Channel]:
    """The channels a file's summary lists (those it cannot read left out)."""
    for op, body in records:
        if op == OP_CHANNEL:
            with contextlib.suppress(_TruncatedError):
                rec = _parse(op, memoryview(body))
                if isinstance(rec, Channel):
                    yield rec


def _ahead(channel: Channel) -> bool:
    """Whether ``channel`` is a raw channel read ahead of the frames (``AHEAD``)."""
    meta = channel.metadata
    return meta.get("mwd.kind") == RAW_KIND and meta.get("mwd.channel") in AHEAD


def status_text(status: ScanStatus, where: str) -> str:
    """One line for a warning about a recording that did not end properly."""
    salvaged = f", {status.salvaged} messages saved from the cut chunk" if status.salvaged else ""
    return (
        f"{where}: truncated at byte {status.stopped_at} of {status.size}: {status.reason} "
        f"(a crash, or a copy cut short); read {status.messages} messages before the cut"
        f"{salvaged}"
    )


class McapTransport(Transport):
    """Replays the raw channels of an MCAP recording in file order; derived channels are not
    read (the replay computes them afresh). A cut file ends with a ``truncated`` problem.

    The channels of ``AHEAD`` (the rig's depth feed) are the exception: read first, in a walk of
    their own, and handed out right after the recording's first message (which starts the run's
    clock, as the tool's first frame started the live run's), before anything a station could
    come from.
    """

    scheme = "mcap"

    def __init__(
        self, path: str | Path, validate_crc: bool = True, block_s: float = BLOCK_S
    ) -> None:
        self.path = Path(path)
        self.block_s = block_s
        if not self.path.is_file():
            raise RecordingError("no such file", where=str(self.path))
        self._f = self.path.open("rb")
        self.status = ScanStatus(size=self.path.stat().st_size)
        try:
            self._raw: dict[int, tuple[str, str, bool]] = {}  # id -> channel, stream, block?
            self._records = scan(self._f, self.status, validate_crc, self._raw)
            first = next(self._records, None)
        except RecordingError as exc:
            self._f.close()
            raise RecordingError(exc.message, where=str(self.path)) from None
        self._pushback = [first] if first is not None else []
        self._ahead_ids: set[int] = set()  # the channels read ahead, skipped in file order
        self._ahead = self._read_ahead(validate_crc)
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.metadata: list[Metadata] = []
        self.raw_messages = 0
        self._last_t = 0.0
        self._ended = False
        self._closed = False
        self._frames: list[RawFrame] = []

    def _read_ahead(self, validate_crc: bool) -> list[Item]:
        """Every message of the ``AHEAD`` channels, in file order, from a walk of its own (none
        where the summary names no such channel); their ids go to ``_ahead_ids``."""
        frames: list[Item] = []
        with self.path.open("rb") as f, contextlib.suppress(RecordingError):
            index = read_chunk_index(f, self.status.size)
            if index is not None and not any(
                _ahead(c) for c in _summary_channels(index.summary_records)
            ):
                return frames
            f.seek(0)
            wanted = self._ahead_ids
            for rec in scan(f, ScanStatus(size=self.status.size), validate_crc, wanted):
                if isinstance(rec, Channel) and _ahead(rec):
                    wanted.add(rec.id)
                elif isinstance(rec, Message) and rec.channel_id in wanted:
                    try:
                        frames.append(decode_raw_frame(rec.data))
                    except RecordingError as exc:
                        t_s = rec.log_time / 1e9
                        text = f"{exc.message} (a depth feed's message)"
                        frames.append(problem_frame(t_s, str(self.path), "garbage", text))
        return frames

    def _next_record(self) -> Record | None:
        if self._pushback:
            return self._pushback.pop()
        return next(self._records, None)

    def _item(self, rec: Record) -> Item | None:
        if isinstance(rec, Damage):
            return problem_frame(rec.t_s, str(self.path), "damaged", rec.detail, offset=rec.offset)
        if isinstance(rec, Message):
            raw = self._raw.get(rec.channel_id)
            if raw is None:
                return None
            self.raw_messages += 1
            try:
                if raw[2]:
                    block = decode_can_block(rec.data)
                    if len(block) == 0:
                        return None
                    self._last_t = float(block.t_s[-1])
                    return block
                frame = decode_raw_frame(rec.data)
                self._last_t = frame.t_s
                return frame
            except RecordingError as exc:
                return problem_frame(
                    self._last_t,
                    str(self.path),
                    "garbage",
                    f"{exc.message} (message {self.raw_messages})",
                )
        if isinstance(rec, Channel):
            self.channels[rec.id] = rec
            if rec.metadata.get("mwd.kind") == RAW_KIND and rec.id not in self._ahead_ids:
                is_block = rec.metadata.get("mwd.format", "").startswith("mwd-raw-can-block")
                self._raw[rec.id] = (
                    rec.metadata.get("mwd.channel", ""),
                    rec.metadata.get("mwd.stream", ""),
                    is_block,
                )
        elif isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Metadata):
            self.metadata.append(rec)
        return None

    def _end_items(self) -> list[Item]:
        self._ended = True
        self._f.close()
        out: list[Item] = []
        for p in self.status.problems:
            out.append(problem_frame(self._last_t, str(self.path), "garbage", p))
        if not self.status.complete:
            out.append(
                problem_frame(
                    self._last_t,
                    str(self.path),
                    "truncated",
                    status_text(self.status, str(self.path)).split(": ", 1)[1],
                    offset=self.status.stopped_at,
                )
            )
        if not self._raw and not self._ahead_ids:
            out.append(
                problem_frame(
                    self._last_t,
                    str(self.path),
                    "unreadable",
                    "no raw channels: not a recording the pipeline can replay "
                    "(it replays the /raw/... channels it records)",
                )
            )
        return out

    def receive_batch(self, max_frames: int = 4096, timeout_s: float | None = None) -> list[Item]:
        """Up to about ``max_frames`` frames in file order; consecutive messages of one raw CAN
        channel come as one block (:meth:`_blocks`), so that everything after the read sees
        a few large blocks, as from a log, not one per message. A block that took the batch's
        frames ends it: what its frame count (estimated from the messages' sizes) left over
        goes to the next batch, not to a small block of its own, each of which costs the
        decoder and the stages a block's fixed work."""
        out: list[Item] = list(self._frames)
        self._frames.clear()
        n = len(out)
        while n < max_frames and not self._ended and not self._closed:
            rec = self._next_record()
            if rec is None:
                out += self._ahead  # a file of nothing else
                self._ahead = []
                out.extend(self._end_items())
                break
            full = False
            if isinstance(rec, Message) and self._raw.get(rec.channel_id, ("", "", False))[2]:
                # the first message alone when the lines read ahead follow it
                items, full = self._blocks(rec, 0 if self._ahead else max_frames - n)
            else:
                item = self._item(rec)
                items = [] if item is None else [item]
            out += items
            n += sum(1 if isinstance(item, RawFrame) else len(item) for item in items)
            if items and self._ahead:
                out += self._ahead
                n += len(self._ahead)
                self._ahead = []
            if full:
                break
        return out

    def _blocks(self, first: Message, max_frames: int) -> tuple[list[Item], bool]:
        """``first`` and the messages of its channel right after it (up to about
        ``max_frames`` frames), decoded together; where one of them is not as the recorder
        writes them (damaged), each on its own, as ``_item`` reads it. Also whether the
        messages taken reached ``max_frames``."""
        run = [first]
        frames = 0
        until_ns = (
            first.log_time + round(self.block_s * 1e9) if self.block_s < math.inf else math.inf
        )
        while frames < max_frames:
            rec = self._next_record()
            if rec is None:
                break
            if (
                not isinstance(rec, Message)
                or rec.channel_id != first.channel_id
                or rec.log_time >= until_ns
            ):
                self._pushback.append(rec)
                break
            run.append(rec)
            frames += len(rec.data) // _HEX_BYTES_PER_FRAME
        full = max_frames > 0 and frames >= max_frames
        block = decode_can_blocks([m.data for m in run])
        if block is None:
            return [item for m in run if (item := self._item(m)) is not None], full
        self.raw_messages += len(run)
        if len(block) == 0:
            return [], full
        self._last_t = float(block.t_s[-1])
        return [block], full

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        while not self._frames:
            if self._ended or self._closed:
                return None
            for item in self.receive_batch(1):
                self._frames.extend([item] if isinstance(item, RawFrame) else item.frames())
        return self._frames.pop(0)

    @property
    def at_end(self) -> bool:
        return self._closed or (self._ended and not self._frames)

    @property
    def fraction_read(self) -> float | None:
        """The open file's position against its size (the walk reads front to back)."""
        if self._ended:
            return 1.0
        if self._f.closed:
            return None
        return min(1.0, self._f.tell() / max(1, self.status.size))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._f.close()


def recover(src: str | Path, dst: str | Path) -> ScanStatus:
    """Write everything ``src`` holds (whole or cut) to ``dst`` as a clean, indexed MCAP file."""
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise RecordingError(
            "recover writes a new file: give an output path other than the input", where=str(src)
        )
    status = ScanStatus(size=src.stat().st_size)
    with src.open("rb") as f:
        records = scan(f, status)
        try:
            first = next(records, None)
        except RecordingError as exc:
            raise RecordingError(exc.message, where=str(src)) from None
        with dst.open("wb") as g:
            copy = _Copy(ChunkedWriter(g, RECOVER_CHUNK_BYTES))
            for rec in itertools.chain([first] if first is not None else [], records):
                copy.record(rec)
            copy.writer.finish()
    if copy.orphans:
        status.orphans = copy.orphans
        status.problems.append(f"{copy.orphans} messages of channels whose definition was lost")
    return status


class _Copy:
    """Records into a new MCAP file, with the schema and channel ids its writer gives them."""

    def __init__(self, writer: ChunkedWriter) -> None:
        self.writer = writer
        self.writer.start(profile=PROFILE, library=LIBRARY)
        self.schemas: dict[int, int] = {}
        self.channels: dict[int, int] = {}
        self.orphans = 0  # messages whose channel record was lost

    def record(self, rec: Record) -> None:
        w = self.writer
        if isinstance(rec, Schema):
            if rec.id not in self.schemas:
                self.schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
        elif isinstance(rec, Channel):
            if rec.id not in self.channels:
                self.channels[rec.id] = w.register_channel(
                    rec.topic,
                    rec.message_encoding,
                    self.schemas.get(rec.schema_id, 0),
                    rec.metadata,
                )
        elif isinstance(rec, Message):
            cid = self.channels.get(rec.channel_id)
            if cid is None:
                self.orphans += 1
                return
            w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
        elif isinstance(rec, Metadata):
            w.add_metadata(rec.name, rec.metadata)
        elif isinstance(rec, Attachment):
            w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
