"""The candump reader's column-wise fast path is invisible: every line it takes gives what
``parse_line`` gives, and a log reads into the same blocks and problems, in the same order, as
when every line goes through ``parse_line``."""

from __future__ import annotations

import io
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from transports.base import FrameBlock, Item
from transports.can import candump
from transports.can.candump import parse_line, read_candump
from transports.can.candump_columns import RegularLines, regular_lines, regular_lines_of

HEX = "0123456789abcdefABCDEF"


@st.composite
def regular_line(draw: st.DrawFn) -> str:
    seconds = draw(st.integers(0, 10**12))
    places = draw(st.integers(1, 9))
    fraction = draw(st.integers(0, 10**places - 1))
    channel = draw(st.sampled_from(["can0", "can1", "0", "1", "vcan12", "/dev/ttyACM0"]))
    ident = draw(st.text(HEX, min_size=3, max_size=3))
    n_bytes = draw(st.integers(0, 8))
    data = draw(st.text(HEX, min_size=2 * n_bytes, max_size=2 * n_bytes))
    end = draw(st.sampled_from("RTrt"))
    return f"({seconds}.{fraction:0{places}d}) {channel} {ident}#{data} {end}\n"


OTHER_LINES = [
    "(1796083200.000200) can0 12345678#DEADBEEF T\n",  # extended
    "(1796083200.000400) can0 111#R\n",  # remote
    "(1796083200.000600) can0 112#R4 R\n",
    "(1796083200.000800) can1 113##1001122334455667788990011 R\n",  # CAN FD
    "(1796083200.001000) can0 20000080#0000000000000000\n",  # error frame
    "(1796083200.001200) 0 120#0102\n",  # no direction
    "(1796083200.001400) can0 110#0011223344556677 R\r\n",  # CRLF
    "(1796083200.001600)  can0 110#00 R\n",  # two spaces
    "(1796083200.001800) ca#n0 110#00 R\n",  # '#' in the channel
    "(1796083200.002000) can\xa00 110#00 R\n",  # a space str.split() sees
    "(1796083200.002200) can0 110#001 R\n",  # half a byte
    "(1796083200.002400) can0 11G#00 R\n",  # not hex
    "(1796083200.) can0 110#00 R\n",  # float() takes it, the fast path does not
    "(1_796.5) can0 110#00 R\n",
    "(1796083200.002600) can0 110#001122334455667788 R\n",  # 9 bytes
    "hello world\n",
    "\n",
    "   \n",
]


@given(st.lists(regular_line(), min_size=1, max_size=30))
def test_every_regular_line_gives_what_parse_line_gives(lines: list[str]) -> None:
    got = regular_lines(lines)
    assert got.ok.all()
    for k, line in enumerate(lines):
        t_s, stream, can_id, payload, flags = parse_line(line.strip())
        assert got.t_s[k].tobytes() == np.float64(t_s).tobytes()  # the same double, bit for bit
        assert candump.stream_name(got.channels[got.channel[k]]) == stream
        assert (int(got.can_id[k]), int(got.flags[k])) == (can_id, flags)
        assert got.data[k, : got.dlc[k]].tobytes() == payload


def test_other_lines_are_left_to_parse_line() -> None:
    assert not regular_lines(OTHER_LINES).ok.any()


def _no_regular_lines(text: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> RegularLines:
    everything = regular_lines_of(text, starts, lengths)
    everything.ok[:] = False
    return everything


def _same(a: Item, b: Item) -> bool:
    if isinstance(a, FrameBlock) and isinstance(b, FrameBlock):
        columns = ("t_s", "can_id", "dlc", "data", "flags", "index")
        return (a.stream, a.channel) == (b.stream, b.channel) and all(
            np.array_equal(getattr(a, c), getattr(b, c))
            and getattr(a, c).dtype == getattr(b, c).dtype
            for c in columns
        )
    return a == b


@given(
    st.lists(st.one_of(regular_line(), st.sampled_from(OTHER_LINES)), max_size=120),
    st.integers(1, 9),
    st.sampled_from(["", "(1796083200.5) can0 110#00 R", "(1796083200.5) can0"]),
)
def test_a_log_reads_as_it_does_line_by_line(lines: list[str], block_frames: int, cut: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.log"
        path.write_text("".join(lines) + cut, encoding="utf-8", newline="")
        fast = list(read_candump(path, block_frames))
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(candump, "regular_lines_of", _no_regular_lines)
            slow = list(read_candump(path, block_frames))
    assert len(fast) == len(slow)
    assert all(_same(a, b) for a, b in zip(fast, slow, strict=True))
    problems = [json.loads(i.data)["what"] for i in slow if not isinstance(i, FrameBlock)]
    assert problems.count("truncated") == (cut != "")


def test_batches_join_up(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A block that spans batches holds its frames in file order, with their line numbers."""
    monkeypatch.setattr(candump, "_BATCH_BYTES", 100)  # about 5 lines a batch
    lines = [f"({k}.5) can{k % 2} 110#{k:02x} R\n" for k in range(100)]
    path = tmp_path / "run.log"
    path.write_text("".join(lines))
    blocks = [b for b in read_candump(path, block_frames=30) if isinstance(b, FrameBlock)]
    assert [(b.stream, len(b)) for b in blocks] == [
        ("can0", 30),
        ("can1", 30),
        ("can0", 20),
        ("can1", 20),
    ]
    assert blocks[0].index is not None
    assert blocks[0].index.tolist() == list(range(1, 60, 2))
    assert blocks[0].data[:, 0].tolist() == list(range(0, 60, 2))


@settings(max_examples=200)
@given(
    st.lists(
        st.sampled_from(
            [b"(1.5) can0 110#00 R", b"\n", b"\r", b"\r\n", b"x", b"\xff\xfe", b"\xc3"]
        ),
        max_size=60,
    ),
    st.integers(1, 40),
)
def test_lines_are_split_and_decoded_as_a_text_file_reads_them(
    parts: list[bytes], batch_bytes: int
) -> None:
    """The byte batches hold the lines ``io.TextIOWrapper(newline="")`` gives, each decoded
    as it decodes them (U+FFFD for bytes that are not UTF-8), in any batch size."""
    data = b"".join(parts)
    text = list(io.TextIOWrapper(io.BytesIO(data), encoding="utf-8", errors="replace", newline=""))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(candump, "_BATCH_BYTES", batch_bytes)
        got = [b.text(k) for b, _ in candump._batches(io.BytesIO(data)) for k in range(len(b))]
    assert got == text
