"""CAN log files as replay sources: every format python-can reads, registered by suffix.

candump ``.log`` (also ``.log.gz``) is read by :mod:`transports.can.candump`, fast and line by line
forgiving; ``.asc``, ``.blf``, ``.trc``, ``.csv``, ``.db`` (and ``.mf4`` where asammdf is
installed), plain or ``.gz``, by python-can's own readers. When one of those gives up on a bad
line of a text log, the line is counted as garbage and reading resumes after it (the reader
restarts with the file's header lines, so that its settings hold); a binary log that breaks
off is reported as truncated there. Frames leave in blocks per stream, the bus channel naming
the stream (``can0``; python-can's channel numbers 0, 1 ... become ``can0``, ``can1`` ...).
"""

from __future__ import annotations

import contextlib
import gzip
import re
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import can
from can.io.player import MESSAGE_READERS

from transports.base import (
    CAN_EFF_FLAG,
    CAN_ERR_FLAG,
    CAN_ID_MASK,
    CAN_RTR_FLAG,
    FLAG_BRS,
    FLAG_ESI,
    FLAG_FD,
    FLAG_TX,
    FrameBlock,
    Item,
    RawFrame,
    Transport,
)
from transports.can.candump import (
    BlockBuilder,
    open_text,
    pending_blocks,
    read_candump,
    stream_name,
    write_candump,
)
from transports.errors import RecordingError
from transports.unparsed import problem_frame

TEXT_FORMATS = (".asc", ".trc", ".csv")
PYTHON_CAN_FORMATS = (".asc", ".blf", ".trc", ".csv", ".db", ".mf4")
LOG_SUFFIXES = (".log", *PYTHON_CAN_FORMATS)
PATH_ONLY = (".db", ".mf4")  # python-can's readers of these open the file themselves
_PYCAN_CSV_HEADER = "timestamp,arbitration_id,extended,remote,error,dlc,data"


def log_format(path: Path) -> str:
    """The format suffix of a log (``.asc`` for ``run.asc.gz``)."""
    suffixes = [s.lower() for s in path.suffixes]
    if suffixes and suffixes[-1] == ".gz":
        suffixes = suffixes[:-1]
    return suffixes[-1] if suffixes else ""


def message_fields(msg: can.Message) -> tuple[float, int, bytes, int]:
    """``(t_s, can_id with flags, payload, flags)`` of a python-can message."""
    can_id = msg.arbitration_id & CAN_ID_MASK
    if msg.is_extended_id:
        can_id |= CAN_EFF_FLAG
    if msg.is_remote_frame:
        can_id |= CAN_RTR_FLAG
    if msg.is_error_frame:
        can_id |= CAN_ERR_FLAG
    flags = (
        (FLAG_FD if msg.is_fd else 0)
        | (FLAG_BRS if msg.bitrate_switch else 0)
        | (FLAG_ESI if msg.error_state_indicator else 0)
        | (0 if msg.is_rx else FLAG_TX)
    )
    payload = bytes(msg.data) if not msg.is_remote_frame else bytes(msg.dlc)
    return float(msg.timestamp), can_id, payload, flags


def to_message(frame: RawFrame | tuple[float, int, bytes, int], channel: Any = None) -> can.Message:
    """A python-can message for a frame (``RawFrame`` or the fields of ``message_fields``)."""
    if isinstance(frame, RawFrame):
        t_s, can_id, payload, flags = frame.t_s, frame.can_id, frame.data, 0
    else:
        t_s, can_id, payload, flags = frame
    remote = bool(can_id & CAN_RTR_FLAG)
    return can.Message(
        timestamp=t_s,
        arbitration_id=can_id & CAN_ID_MASK,
        is_extended_id=bool(can_id & CAN_EFF_FLAG),
        is_remote_frame=remote,
        is_error_frame=bool(can_id & CAN_ERR_FLAG),
        is_fd=bool(flags & FLAG_FD),
        bitrate_switch=bool(flags & FLAG_BRS),
        error_state_indicator=bool(flags & FLAG_ESI),
        is_rx=not flags & FLAG_TX,
        dlc=len(payload),
        data=None if remote else payload,
        channel=channel,
    )


class _Lines:
    """A text file for python-can's readers that knows which line they are on.

    ``replay`` lines (a restarted reader's header) come first and are not counted.
    """

    def __init__(self, f: Any, replay: list[str] | None = None) -> None:
        self.f = f
        self.replay = list(replay or [])
        self.line_no = 0
        self.last = ""
        self.history: list[str] | None = []
        self.name = getattr(f, "name", "")
        self.ended = False
        self.since: list[tuple[int, str]] = []  # (line number, text) read since the last frame

    def __iter__(self) -> _Lines:
        return self

    def __next__(self) -> str:
        if self.replay:
            return self.replay.pop(0)
        try:
            line: str = next(self.f)
        except StopIteration:
            self.ended = True
            raise
        self.line_no += 1
        self.last = line
        if self.history is not None:
            self.history.append(line)
        self.since.append((self.line_no, line))
        return line

    def readline(self) -> str:
        try:
            return next(self)
        except StopIteration:
            return ""

    def close(self) -> None:
        pass


class _Gather:
    """Messages of a python-can reader into blocks per stream; a problem keeps the file's order."""

    def __init__(self, where: str, block_frames: int) -> None:
        self.where = where
        self.block_frames = block_frames
        self.builders: dict[str, BlockBuilder] = {}
        self.last_t = 0.0
        self.count = 0

    def add(self, msg: can.Message, line: int) -> Iterator[Item]:
        t_s, can_id, payload, flags = message_fields(msg)
        self.last_t = t_s
        self.count += 1
        stream = stream_name(msg.channel)
        b = self.builders.get(stream)
        if b is None:
            b = self.builders[stream] = BlockBuilder(stream)
        b.add(t_s, can_id, payload, flags, line)
        if len(b) >= self.block_frames:
            yield b.build()

    def problem(self, what: str, detail: str, **place: Any) -> Iterator[Item]:
        yield from pending_blocks(self.builders)
        yield problem_frame(self.last_t, self.where, what, detail, **place)


def _python_can_items(
    path: Path, fmt: str, block_frames: int, raw: IO[bytes] | None
) -> Iterator[Item]:
    """``raw``: the file open in binary (None: python-can's reader opens the path itself)."""
    reader_cls = MESSAGE_READERS.get(fmt)
    if reader_cls is None:
        raise RecordingError(f"python-can has no reader for {fmt} files", where=str(path))
    gather = _Gather(str(path), block_frames)
    if fmt in TEXT_FORMATS:
        yield from _text_log(path, fmt, reader_cls, gather, raw)
    else:
        yield from _binary_log(path, fmt, reader_cls, gather, raw)
    yield from pending_blocks(gather.builders)


def _text_log(
    path: Path, fmt: str, reader_cls: Any, gather: _Gather, raw: IO[bytes] | None
) -> Iterator[Item]:
    """A text log through python-can's reader, started again after each line it cannot read."""
    with open_text(path, raw) as f:
        lines, header = _first_lines(f, fmt, gather.where)
        while True:
            try:
                for msg in reader_cls(lines):
                    if lines.history is not None:  # the lines before the first frame
                        header = lines.history[:-1]
                        lines.history = None
                    if fmt == ".asc":
                        yield from _skipped_garbage(lines.since[:-1], gather)
                    lines.since = []
                    yield from gather.add(msg, lines.line_no)
                if fmt == ".asc":
                    yield from _skipped_garbage(lines.since, gather)
                return
            except Exception as exc:
                yield from gather.problem(
                    "garbage",
                    f"python-can cannot read this line ({type(exc).__name__}: {exc})",
                    line=lines.line_no,
                    text=lines.last.strip(),
                )
                if lines.ended:
                    return
                lines = _resume(lines, header)


# what python-can's ASC reader skips on purpose: header, comments, events with a time stamp
_ASC_NOT_A_FRAME = re.compile(
    r"\s*($|//|(date|base|begin\s+triggerblock|end\s+triggerblock|(no\s+)?internal\s+events)\b"
    r"|\d+\.\d+\s+(?!\d+\s+\S+\s+(rx|tx)\b))",
    re.IGNORECASE,
)


def _skipped_garbage(skipped: list[tuple[int, str]], gather: _Gather) -> Iterator[Item]:
    """The lines python-can's ASC reader passed over without a word that are not what an ASC
    log holds besides frames (a frame line it cannot read, a torn line, binary junk): garbage,
    as the candump reader and python-can's other text readers count it."""
    for line_no, text in skipped:
        if not _ASC_NOT_A_FRAME.match(text):
            yield from gather.problem(
                "garbage",
                "python-can skips this line: not a frame, an event or a header line",
                line=line_no,
                text=text.strip(),
            )


def _first_lines(f: Any, fmt: str, where: str) -> tuple[_Lines, list[str]]:
    """The lines for python-can's reader and the header they start with (a CSV log's must be
    python-can's)."""
    if fmt != ".csv":
        return _Lines(f), []
    head = f.readline()
    if head.strip().lower() != _PYCAN_CSV_HEADER:
        raise RecordingError(
            f"not a python-can CSV log: the header is {head.strip()[:80]!r}, "
            f"not {_PYCAN_CSV_HEADER!r}",
            where=where,
            line=1,
        )
    lines = _Lines(f, [head])
    lines.line_no = 1
    lines.history = None
    return lines, [head]


def _binary_log(
    path: Path, fmt: str, reader_cls: Any, gather: _Gather, raw: IO[bytes] | None
) -> Iterator[Item]:
    """A binary log (plain or gzipped) through python-can's reader; where it breaks off, the
    rest is reported as truncated."""
    try:
        with contextlib.ExitStack() as stack:
            source: Any = path if raw is None else raw
            if path.suffix.lower() == ".gz":
                source = stack.enter_context(gzip.GzipFile(path, "rb", fileobj=raw))
            reader = reader_cls(source)
            for msg in reader:
                yield from gather.add(msg, gather.count + 1)
            yield from _short_of_its_header(path, reader, gather)
    except ImportError as exc:
        raise RecordingError(
            f"reading {fmt} logs needs an extra package: {exc}", where=gather.where
        ) from None
    except Exception as exc:
        yield from gather.problem(
            "truncated",
            f"python-can stops after frame {gather.count} ({type(exc).__name__}: {exc})",
            line=None,
        )


def _short_of_its_header(path: Path, reader: Any, gather: _Gather) -> Iterator[Item]:
    """BLF says in its header how big it is and how many frames it holds: a file cut short."""
    expected_size = getattr(reader, "file_size", None)
    actual = path.stat().st_size
    if isinstance(expected_size, int) and path.suffix.lower() != ".gz" and actual < expected_size:
        yield problem_frame(
            gather.last_t,
            gather.where,
            "truncated",
            f"the file has {actual} of its {expected_size} bytes: read {gather.count} "
            f"frames of {getattr(reader, 'object_count', '?')}",
            offset=actual,
        )


def _resume(lines: _Lines, header: list[str]) -> _Lines:
    """The same file, positioned after the bad line, with the header replayed first."""
    out = _Lines(lines.f, header)
    out.line_no = lines.line_no
    out.history = None
    return out


class CanLogTransport(Transport):
    """A CAN log as a finite source: blocks of frames in file order, then ``at_end``."""

    scheme = "can-log"

    def __init__(self, path: str | Path, block_frames: int = 65536) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise RecordingError("no such file", where=str(self.path))
        self.format = log_format(self.path)
        if self.format not in LOG_SUFFIXES:
            raise RecordingError(
                f"not a CAN log format python-can reads ({self.format or 'no suffix'})",
                where=str(self.path),
            )
        self._size = self.path.stat().st_size
        self._raw: IO[bytes] | None = None
        self._items = self._read(block_frames)
        self._frames: list[RawFrame] = []
        self._ended = False
        self._closed = False

    def _read(self, block_frames: int) -> Iterator[Item]:
        """The log's items, read from the file opened here in binary (where python-can's reader
        takes a file object), so that its position says how far reading has got."""
        if self.format in PATH_ONLY:
            yield from _python_can_items(self.path, self.format, block_frames, None)
            return
        with self.path.open("rb") as raw:
            self._raw = raw
            if self.format == ".log":
                yield from read_candump(self.path, block_frames, raw)
            else:
                yield from _python_can_items(self.path, self.format, block_frames, raw)

    def _next_item(self) -> Item | None:
        if self._ended or self._closed:
            return None
        try:
            return next(self._items)
        except StopIteration:
            self._ended = True
            return None

    def receive_batch(self, max_frames: int = 4096, timeout_s: float | None = None) -> list[Item]:
        out: list[Item] = list(self._frames)
        self._frames.clear()
        n = len(out)
        while n < max_frames:
            item = self._next_item()
            if item is None:
                break
            out.append(item)
            n += 1 if isinstance(item, RawFrame) else len(item)
        return out

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        while not self._frames:
            item = self._next_item()
            if item is None:
                return None
            self._frames.extend([item] if isinstance(item, RawFrame) else item.frames())
        return self._frames.pop(0)

    @property
    def at_end(self) -> bool:
        return self._closed or (self._ended and not self._frames)

    @property
    def fraction_read(self) -> float | None:
        """Bytes read of the file's size (for a ``.gz`` log, of the compressed file's): the
        position of the file the reader reads; None for the formats read by path."""
        if self._ended:
            return 1.0
        if self.format in PATH_ONLY:
            return None
        if self._raw is None:
            return 0.0  # not opened yet: nothing read
        if self._raw.closed:
            return 1.0  # the reader is done with it
        return min(1.0, self._raw.tell() / max(1, self._size))

    def close(self) -> None:
        self._closed = True


def open_gzipped(spec: str) -> Transport:
    """A gzipped log (``run.log.gz``, ``run.asc.gz`` ...): the transport of ``.gz`` files."""
    inner = log_format(Path(spec))
    if inner == ".mcap":
        raise RecordingError(
            "gzipped MCAP: decompress it first (MCAP compresses its own chunks)", where=spec
        )
    return CanLogTransport(spec)


def write_log(path: str | Path, block: FrameBlock, channel: str | None = None) -> None:
    """Write frames as a log in the format of ``path``'s suffix (python-can's writers)."""
    path = Path(path)
    fmt = log_format(path)
    if fmt == ".log":
        write_candump(path, block, channel)
        return
    if fmt not in PYTHON_CAN_FORMATS:
        raise RecordingError(f"cannot write {fmt or 'suffixless'} logs", where=str(path))
    chan: Any = channel if channel is not None else 0
    ids = block.can_id.tolist()
    with can.Logger(str(path)) as writer:
        for k, t in enumerate(block.t_s.tolist()):
            payload = block.data[k, : int(block.dlc[k])].tobytes()
            writer.on_message_received(
                to_message((t, int(ids[k]), payload, int(block.flags[k])), chan)
            )
