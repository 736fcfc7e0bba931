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
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import numpy as np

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
from transports.unparsed import problem_frame

_CAN_ERR_BUSERROR = 0x00000080
_HEX = frozenset("0123456789abcdefABCDEF")


class BlockBuilder:
    """Frames of one stream gathered column-wise until a block is full."""

    def __init__(self, stream: str) -> None:
        self.stream = stream
        self.t: list[float] = []
        self.ids: list[int] = []
        self.payloads: list[bytes] = []
        self.flags: list[int] = []
        self.lines: list[int] = []

    def __len__(self) -> int:
        return len(self.t)

    def add(self, t_s: float, can_id: int, payload: bytes, flags: int, line: int) -> None:
        self.t.append(t_s)
        self.ids.append(can_id)
        self.payloads.append(payload)
        self.flags.append(flags)
        self.lines.append(line)

    def build(self) -> FrameBlock:
        n = len(self.t)
        dlc = np.fromiter((len(p) for p in self.payloads), dtype=np.uint8, count=n)
        if n and bool(np.all(dlc == 8)):
            data = np.frombuffer(b"".join(self.payloads), dtype=np.uint8).reshape(n, 8).copy()
        else:
            data = np.zeros((n, max(8, int(dlc.max(initial=0)))), dtype=np.uint8)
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
        self.__init__(self.stream)  # type: ignore[misc]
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
    parts = text.split()
    if len(parts) == 4 and parts[3] in ("R", "T", "r", "t"):
        direction = parts[3]
    elif len(parts) == 3:
        direction = "R"
    else:
        raise ValueError("not '(TIME) CHANNEL ID#DATA [R|T]'")
    stamp, channel, frame = parts[0], parts[1], parts[2]
    if len(stamp) < 3 or stamp[0] != "(" or stamp[-1] != ")":
        raise ValueError("timestamp not in parentheses")
    t_s = float(stamp[1:-1])
    ident, sep, data = frame.partition("#")
    if not sep or not ident or len(ident) not in (3, 8) or not set(ident) <= _HEX:
        raise ValueError("no hexadecimal ID# (3 or 8 digits)")
    raw_id = int(ident, 16)
    flags = FLAG_TX if direction in ("T", "t") else 0
    can_id = raw_id & CAN_ID_MASK
    if len(ident) == 8:
        can_id |= CAN_EFF_FLAG
    if raw_id & CAN_ERR_FLAG and raw_id & _CAN_ERR_BUSERROR:
        can_id = CAN_ERR_FLAG | (raw_id & CAN_ID_MASK)
    if data[:1] == "#":  # CAN FD: ID##<flags nibble><data>
        if len(data) < 2 or data[1] not in _HEX:
            raise ValueError("CAN FD frame without its flags digit")
        fd = int(data[1], 16)
        flags |= FLAG_FD | (FLAG_BRS if fd & 1 else 0) | (FLAG_ESI if fd & 2 else 0)
        data = data[2:]
        max_len = 64
    elif data[:1] in ("R", "r"):
        length = int(data[1:]) if len(data) > 1 else 0
        if not 0 <= length <= 8:
            raise ValueError(f"remote frame length {length}")
        return t_s, stream_name(channel), can_id | CAN_RTR_FLAG, bytes(length), flags
    else:
        max_len = 8
    if len(data) % 2 or len(data) > 2 * max_len:
        raise ValueError(f"data {data!r} is not 0-{max_len} whole bytes of hex")
    return t_s, stream_name(channel), can_id, bytes.fromhex(data), flags


def open_text(path: Path) -> IO[str]:
    """A log as text (``.gz`` decompressed); undecodable bytes become U+FFFD, then garbage."""
    if path.suffix.lower() == ".gz":
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8", errors="replace")
    return path.open(encoding="utf-8", errors="replace", newline="")


def read_candump(path: str | Path, block_frames: int = 65536) -> Iterator[Item]:
    """Every frame of a candump log in blocks per stream; problems as ``unparsed`` frames."""
    path = Path(path)
    where = str(path)
    builders: dict[str, BlockBuilder] = {}
    last_t = 0.0
    line_no = 0
    with open_text(path) as f:
        try:
            for line_no, line in enumerate(f, start=1):
                text = line.strip()
                if not text:
                    continue
                if not line.endswith("\n"):
                    yield from pending_blocks(builders)
                    yield problem_frame(
                        last_t,
                        where,
                        "truncated",
                        "the file ends inside this line (cut, or still being written)",
                        line=line_no,
                        text=text,
                    )
                    break
                try:
                    t_s, stream, can_id, payload, flags = parse_line(text)
                except ValueError as exc:
                    yield from pending_blocks(builders)  # keep the file's order
                    yield problem_frame(
                        last_t,
                        where,
                        "garbage",
                        f"not a candump frame: {exc}",
                        line=line_no,
                        text=text,
                    )
                    continue
                last_t = t_s
                b = builders.get(stream)
                if b is None:
                    b = builders[stream] = BlockBuilder(stream)
                b.add(t_s, can_id, payload, flags, line_no)
                if len(b) >= block_frames:
                    yield b.build()
        except (EOFError, OSError, gzip.BadGzipFile) as exc:
            yield from pending_blocks(builders)
            yield problem_frame(
                last_t,
                where,
                "truncated",
                f"cannot read on after line {line_no}: {exc}",
                line=line_no,
            )
    yield from pending_blocks(builders)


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
