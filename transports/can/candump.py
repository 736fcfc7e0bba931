"""candump ``-L`` logs (``.log``): the memory-dump format, read fast and without giving up.

A line is ``(TIMESTAMP) CHANNEL ID#DATA [R|T]`` (``ID##F DATA`` for CAN FD, ``ID#R[LEN]`` for a
remote frame), exactly what python-can's ``CanutilsLogReader`` reads and ``CanutilsLogWriter``
writes (tested frame for frame against both). python-can stops at the first line it cannot
parse; this reader counts such a line as garbage, names its line number, keeps its text on the
``unparsed`` channel, and reads on. A last line without its newline is a cut file: reported as
truncated, not decoded as a short frame.
"""

from __future__ import annotations

import gzip
import io
import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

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
)
from transports.can.candump_columns import RegularLines, regular_lines_of
from transports.unparsed import problem_frame

_CAN_ERR_BUSERROR = 0x00000080
_HEX = frozenset("0123456789abcdefABCDEF")


class BlockBuilder:
    """Frames of one stream gathered column-wise until a block is full: one at a time (``add``)
    or many at once (``add_columns``, the columns of a ``FrameBlock`` with line numbers)."""

    def __init__(self, stream: str) -> None:
        self.stream = stream
        self._chunks: list[FrameBlock] = []
        self._in_chunks = 0
        self._reset_frames()

    def _reset_frames(self) -> None:
        self.t: list[float] = []
        self.ids: list[int] = []
        self.payloads: list[bytes] = []
        self.flags: list[int] = []
        self.lines: list[int] = []

    def __len__(self) -> int:
        return self._in_chunks + len(self.t)

    def add(self, t_s: float, can_id: int, payload: bytes, flags: int, line: int) -> None:
        self.t.append(t_s)
        self.ids.append(can_id)
        self.payloads.append(payload)
        self.flags.append(flags)
        self.lines.append(line)

    def add_columns(self, block: FrameBlock) -> None:
        self._seal()
        self._chunks.append(block)
        self._in_chunks += len(block)

    def _seal(self) -> None:
        """The frames added one at a time become a chunk (so that chunks keep file order)."""
        n = len(self.t)
        if n == 0:
            return
        dlc = np.fromiter((len(p) for p in self.payloads), dtype=np.uint8, count=n)
        if bool(np.all(dlc == 8)):
            data = np.frombuffer(b"".join(self.payloads), dtype=np.uint8).reshape(n, 8).copy()
        else:
            data = np.zeros((n, max(8, int(dlc.max()))), dtype=np.uint8)
            for k, p in enumerate(self.payloads):
                data[k, : len(p)] = np.frombuffer(p, dtype=np.uint8)
        block = FrameBlock(
            np.array(self.t, dtype=np.float64),
            np.array(self.ids, dtype=np.uint32),
            dlc,
            data,
            np.array(self.flags, dtype=np.uint8),
            self.stream,
            "can",
            np.array(self.lines, dtype=np.int64),
        )
        self._reset_frames()
        self.add_columns(block)

    def build(self) -> FrameBlock:
        """The frames gathered (at least one), as one block; the builder starts again empty."""
        self._seal()
        block = FrameBlock.concatenate(self._chunks)
        self._chunks, self._in_chunks = [], 0
        return block


def stream_name(channel: object) -> str:
    """The stream of a bus channel: ``can0`` for 0 or "0" (as candump names them), else as is."""
    if channel is None:
        return ""
    if isinstance(channel, int) or (isinstance(channel, str) and channel.isdigit()):
        return f"can{int(channel)}"
    return str(channel)


def parse_line(text: str) -> tuple[float, str, int, bytes, int]:
    """``(t_s, stream, can_id with flags, payload, flags)``; ValueError says what is wrong."""
    stamp, channel, frame, direction = _fields(text)
    t_s = float(stamp[1:-1])
    can_id, data = _identifier(frame)
    can_id, payload, flags = _payload(data, can_id, FLAG_TX if direction in ("T", "t") else 0)
    return t_s, stream_name(channel), can_id, payload, flags


def _fields(text: str) -> tuple[str, str, str, str]:
    """``(TIME)``, channel, ``ID#DATA`` and direction (``R`` where the line has none)."""
    parts = text.split()
    if len(parts) == 4 and parts[3] in ("R", "T", "r", "t"):
        direction = parts[3]
    elif len(parts) == 3:
        direction = "R"
    else:
        raise ValueError("not '(TIME) CHANNEL ID#DATA [R|T]'")
    stamp = parts[0]
    if len(stamp) < 3 or stamp[0] != "(" or stamp[-1] != ")":
        raise ValueError("timestamp not in parentheses")
    return stamp, parts[1], parts[2], direction


def _identifier(frame: str) -> tuple[int, str]:
    """The id of ``ID#DATA`` with its flags (an 8-digit id is extended), and ``DATA``."""
    ident, sep, data = frame.partition("#")
    if not sep or not ident or len(ident) not in (3, 8) or not set(ident) <= _HEX:
        raise ValueError("no hexadecimal ID# (3 or 8 digits)")
    raw_id = int(ident, 16)
    can_id = raw_id & CAN_ID_MASK
    if len(ident) == 8:
        can_id |= CAN_EFF_FLAG
    if raw_id & CAN_ERR_FLAG and raw_id & _CAN_ERR_BUSERROR:
        can_id = CAN_ERR_FLAG | (raw_id & CAN_ID_MASK)
    return can_id, data


def _payload(data: str, can_id: int, flags: int) -> tuple[int, bytes, int]:
    """``(can_id, payload, flags)`` of the part after ``#``: hex bytes, ``#<FD flags digit>``
    and up to 64 hex bytes (CAN FD), or ``R[LEN]`` (a remote frame)."""
    if data[:1] in ("R", "r"):
        length = int(data[1:]) if len(data) > 1 else 0
        if not 0 <= length <= 8:
            raise ValueError(f"remote frame length {length}")
        return can_id | CAN_RTR_FLAG, bytes(length), flags
    max_len = 8
    if data[:1] == "#":  # CAN FD: ID##<flags nibble><data>
        if len(data) < 2 or data[1] not in _HEX:
            raise ValueError("CAN FD frame without its flags digit")
        fd = int(data[1], 16)
        flags |= FLAG_FD | (FLAG_BRS if fd & 1 else 0) | (FLAG_ESI if fd & 2 else 0)
        data = data[2:]
        max_len = 64
    if len(data) % 2 or len(data) > 2 * max_len:
        raise ValueError(f"data {data!r} is not 0-{max_len} whole bytes of hex")
    return can_id, bytes.fromhex(data), flags


def open_text(path: Path, raw: IO[bytes] | None = None) -> IO[str]:
    """A log as text (``.gz`` decompressed); undecodable bytes become U+FFFD, then garbage.

    ``raw``: the file already open in binary, whose position says how far reading has got
    (:attr:`transports.can.logs.CanLogTransport.fraction_read`); else it is opened here.
    """
    if path.suffix.lower() == ".gz":
        gz = gzip.GzipFile(path, "rb", fileobj=raw)
        return io.TextIOWrapper(gz, encoding="utf-8", errors="replace")
    f = path.open("rb") if raw is None else raw
    return io.TextIOWrapper(f, encoding="utf-8", errors="replace", newline="")


_BATCH_BYTES = 1 << 20  # read at once, and parsed up to the last line end in it


def open_binary(path: Path, raw: IO[bytes] | None = None) -> IO[bytes] | gzip.GzipFile:
    """A log's bytes (``.gz`` decompressed); ``raw`` as :func:`open_text` takes it."""
    if path.suffix.lower() == ".gz":
        return gzip.GzipFile(path, "rb", fileobj=raw)
    return path.open("rb") if raw is None else raw


class LineBatch:
    """Consecutive whole lines of a log as bytes: line ``k`` is ``buf[starts[k]:ends[k]]``,
    its line end included."""

    def __init__(self, buf: NDArray[np.uint8], ends: NDArray[np.intp]) -> None:
        self.buf = buf
        self.ends = ends
        self.starts = np.concatenate([[0], ends[:-1]]).astype(np.intp)[: len(ends)]

    def __len__(self) -> int:
        return len(self.ends)

    def text(self, k: int) -> str:
        """Line ``k`` as text: undecodable bytes become U+FFFD (then it is garbage)."""
        return self.buf[self.starts[k] : self.ends[k]].tobytes().decode("utf-8", "replace")


def line_ends(buf: NDArray[np.uint8]) -> NDArray[np.intp]:
    """Where every line of ``buf`` ends (just after it): at ``\n``, ``\r\n`` or a ``\r``
    alone, as a text file with ``newline=""`` splits them (a ``\r`` at the end of ``buf`` is
    a line end)."""
    nl = buf == ord("\n")
    end = nl | (buf == ord("\r"))
    end[:-1] &= ~(end[:-1] & ~nl[:-1] & nl[1:])  # the \r of \r\n is not an end of its own
    return np.flatnonzero(end).astype(np.intp) + 1


def read_candump(
    path: str | Path, block_frames: int = 65536, raw: IO[bytes] | None = None
) -> Iterator[Item]:
    """Every frame of a candump log in blocks per stream; problems as ``unparsed`` frames.

    The file is read in batches of ``_BATCH_BYTES``, as bytes: the regular lines parsed
    column-wise (:mod:`transports.can.candump_columns`), the others decoded and parsed one by
    one (``parse_line``), in file order, so that blocks and problems come out exactly as a
    line-by-line read of the text gives them. ``raw``: the file open in binary, as
    :func:`open_text` takes it.
    """
    path = Path(path)
    reader = _CandumpReader(str(path), block_frames)
    first = 1
    with open_binary(path, raw) as f:
        for batch, failure in _batches(f):
            yield from reader.lines(batch, first)
            first += len(batch)
            if reader.cut:
                break
            if failure is not None:
                yield from pending_blocks(reader.builders)
                yield problem_frame(
                    reader.last_t,
                    reader.where,
                    "truncated",
                    f"cannot read on after line {first - 1}: {failure}",
                    line=first - 1,
                )
    yield from pending_blocks(reader.builders)


def _batches(f: IO[bytes] | gzip.GzipFile) -> Iterator[tuple[LineBatch, BaseException | None]]:
    """The file's lines in batches (the last may end without its line end); a read that
    fails ends with the whole lines read before it and why."""
    rest = b""
    while True:
        try:
            chunk = f.read(_BATCH_BYTES)
        except (EOFError, OSError, gzip.BadGzipFile) as exc:
            buf = np.frombuffer(rest, dtype=np.uint8)
            # whole lines only: a \r at the very end may be the first half of a \r\n
            yield LineBatch(buf, line_ends(buf[:-1] if rest.endswith(b"\r") else buf)), exc
            return
        data = rest + chunk
        if not chunk:  # the end: what is left, a last line without its end included
            buf = np.frombuffer(data, dtype=np.uint8)
            ends = line_ends(buf)
            if not ends.size or ends[-1] < len(buf):
                ends = np.append(ends, len(buf)).astype(np.intp)
            if len(buf):
                yield LineBatch(buf, ends), None
            return
        cut = data.rfind(b"\n") + 1  # a \r just before the cut may still be a \r\n
        if cut == 0:
            rest = data
            continue
        buf = np.frombuffer(data, dtype=np.uint8, count=cut)
        rest = data[cut:]
        yield LineBatch(buf, line_ends(buf)), None


class _CandumpReader:
    """One read of a log: the blocks being gathered per stream, the time of the last frame."""

    def __init__(self, where: str, block_frames: int) -> None:
        self.where = where
        self.block_frames = block_frames
        self.builders: dict[str, BlockBuilder] = {}
        self.last_t = 0.0
        self.cut = False  # the file ended inside a line: nothing after it is read

    def _builder(self, stream: str) -> BlockBuilder:
        b = self.builders.get(stream)
        if b is None:
            b = self.builders[stream] = BlockBuilder(stream)
        return b

    def lines(self, batch: LineBatch, first_line: int) -> Iterator[Item]:
        """The frames and problems of consecutive lines, the first of them line ``first_line``."""
        if not len(batch):
            return
        regular = regular_lines_of(batch.buf, batch.starts, batch.ends - batch.starts)
        edges = [0, *(np.flatnonzero(np.diff(regular.ok)) + 1).tolist(), len(batch)]
        for a, b in itertools.pairwise(edges):
            if regular.ok[a]:
                yield from self._regular(regular, a, b, first_line)
                continue
            for k in range(a, b):
                yield from self._line(batch.text(k), first_line + k)
                if self.cut:
                    return

    def _regular(self, regular: RegularLines, a: int, b: int, first_line: int) -> Iterator[Item]:
        """Lines ``a:b`` of the batch, all regular, into their streams' blocks in file order:
        a block leaves when its builder fills, at the line that fills it."""
        names = [stream_name(c) for c in regular.channels]
        streams = list(dict.fromkeys(names))
        sid = np.array([streams.index(n) for n in names], dtype=np.intp)[regular.channel[a:b]]
        order = np.unique(sid, return_index=True)
        rows = {
            streams[s]: a + np.flatnonzero(sid == s)
            for _, s in sorted(zip(order[1].tolist(), order[0].tolist(), strict=True))
        }
        fills = []  # (line in the batch, stream, rows up to the one that fills its builder)
        for stream, mine in rows.items():
            room = self.block_frames - len(self._builder(stream))
            fills += [
                (int(mine[k]), stream, k + 1) for k in range(room - 1, mine.size, self.block_frames)
            ]
        taken = dict.fromkeys(rows, 0)
        for _, stream, upto in sorted(fills):
            self.builders[stream].add_columns(
                _columns(regular, rows[stream][taken[stream] : upto], stream, first_line)
            )
            taken[stream] = upto
            yield self.builders[stream].build()
        for stream, mine in rows.items():
            if taken[stream] < mine.size:
                self.builders[stream].add_columns(
                    _columns(regular, mine[taken[stream] :], stream, first_line)
                )
        self.last_t = float(regular.t_s[b - 1])

    def _line(self, line: str, line_no: int) -> Iterator[Item]:
        """One line read on its own: a frame, a problem (garbage, the cut end), or nothing."""
        text = line.strip()
        if not text:
            return
        if not line.endswith("\n"):
            self.cut = True
            yield from pending_blocks(self.builders)
            yield problem_frame(
                self.last_t,
                self.where,
                "truncated",
                "the file ends inside this line (cut, or still being written)",
                line=line_no,
                text=text,
            )
            return
        try:
            t_s, stream, can_id, payload, flags = parse_line(text)
        except ValueError as exc:
            yield from pending_blocks(self.builders)  # keep the file's order
            yield problem_frame(
                self.last_t,
                self.where,
                "garbage",
                f"not a candump frame: {exc}",
                line=line_no,
                text=text,
            )
            return
        self.last_t = t_s
        b = self._builder(stream)
        b.add(t_s, can_id, payload, flags, line_no)
        if len(b) >= self.block_frames:
            yield b.build()


def _columns(
    regular: RegularLines, rows: NDArray[np.intp], stream: str, first_line: int
) -> FrameBlock:
    return FrameBlock(
        regular.t_s[rows],
        regular.can_id[rows],
        regular.dlc[rows],
        regular.data[rows],
        regular.flags[rows],
        stream,
        "can",
        (first_line + rows).astype(np.int64),
    )


def pending_blocks(builders: dict[str, BlockBuilder]) -> Iterator[FrameBlock]:
    """The frames gathered so far, so that what follows comes after them."""
    for b in builders.values():
        if len(b):
            yield b.build()


def format_lines(block: FrameBlock, channel: str | None = None) -> Iterator[str]:
    """candump ``-L`` lines of a block, as python-can's ``CanutilsLogWriter`` writes them."""
    hexdata = block.data.tobytes().hex().upper()
    width = 2 * block.data.shape[1]
    chan = channel or block.stream or "can0"
    for k in range(len(block)):
        cid = int(block.can_id[k])
        flags = int(block.flags[k])
        end = " T\n" if flags & FLAG_TX else " R\n"
        head = f"({float(block.t_s[k]):f}) {chan} "
        if cid & CAN_ERR_FLAG:
            yield f"{head}{CAN_ERR_FLAG | _CAN_ERR_BUSERROR:08X}#\n"
            continue
        ident = f"{cid & CAN_ID_MASK:08X}" if cid & CAN_EFF_FLAG else f"{cid & CAN_ID_MASK:03X}"
        if cid & CAN_RTR_FLAG:
            yield f"{head}{ident}#R{end}"
            continue
        fd = ""
        if flags & FLAG_FD:
            fd = f"#{(1 if flags & FLAG_BRS else 0) | (2 if flags & FLAG_ESI else 0):X}"
        start = k * width
        yield f"{head}{ident}#{fd}{hexdata[start : start + 2 * int(block.dlc[k])]}{end}"


def write_candump(path: str | Path, block: FrameBlock, channel: str | None = None) -> None:
    path = Path(path)
    opener = gzip.open if path.suffix.lower() == ".gz" else open
    with opener(path, "wt", encoding="ascii", newline="") as f:
        f.writelines(format_lines(block, channel))
