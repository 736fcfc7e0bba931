"""CAN logs: candump read and written exactly as python-can does, every python-can format
replayable, bad lines counted with their line numbers instead of ending the read."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import can
import numpy as np
import pytest

from pipeline.sim import Scenario, simulate_run
from transports.base import CAN_ERR_FLAG, FrameBlock, Item, RawFrame, open_transport
from transports.can.candump import format_lines, read_candump
from transports.can.encoder import encode_samples
from transports.can.logs import CanLogTransport, message_fields, write_log
from transports.errors import RecordingError

CANDUMP = """\
(1796083200.000000) can0 110#0011223344556677 R
(1796083200.000200) can0 12345678#DEADBEEF T
(1796083200.000400) can0 111#R

(1796083200.000600) can0 112#R4 R
(1796083200.000800) can1 113##1001122334455667788990011 R
(1796083200.001000) can0 20000080#0000000000000000
(1796083200.001200) 0 120#0102 R
(1796083200.001400) can0 7FF# R
"""


def _items(path: Path) -> list[Item]:
    t = CanLogTransport(path)
    out: list[Item] = []
    while not t.at_end:
        out += t.receive_batch()
    return out


def _blocks(items: list[Item]) -> dict[str, FrameBlock]:
    by: dict[str, list[FrameBlock]] = {}
    for i in items:
        if isinstance(i, FrameBlock):
            by.setdefault(i.stream, []).append(i)
    return {k: FrameBlock.concatenate(v) for k, v in by.items()}


def _problems(items: list[Item]) -> list[dict[str, object]]:
    return [
        json.loads(i.data) for i in items if isinstance(i, RawFrame) and i.channel == "unparsed"
    ]


def test_candump_reader_agrees_with_python_can(tmp_path: Path) -> None:
    path = tmp_path / "all.log"
    path.write_text(CANDUMP)
    with can.LogReader(str(path)) as reader:
        theirs = list(reader)
    items = _items(path)
    assert _problems(items) == []
    ours = [
        (
            float(b.t_s[k]),
            int(b.can_id[k]),
            b.data[k, : b.dlc[k]].tobytes(),
            int(b.flags[k]),
            b.stream,
        )
        for b in (i for i in items if isinstance(i, FrameBlock))
        for k in range(len(b))
    ]
    want = sorted(
        (*message_fields(m), "can0" if m.channel in (None, 0) else str(m.channel)) for m in theirs
    )
    # error frames: python-can keeps only the flag; we keep the error class and data as logged
    err = [k for k, w in enumerate(want) if w[1] & CAN_ERR_FLAG]
    got = sorted(ours)
    assert len(err) == 1
    assert got[err[0]][1] == CAN_ERR_FLAG | 0x80
    assert [w for k, w in enumerate(want) if k not in err] == [
        g for k, g in enumerate(got) if k not in err
    ]


def test_candump_writer_writes_what_python_can_writes(tmp_path: Path) -> None:
    path = tmp_path / "all.log"
    path.write_text(CANDUMP)
    blocks = _blocks(_items(path))
    theirs = tmp_path / "theirs.log"
    with can.io.CanutilsLogWriter(str(theirs)) as w, can.LogReader(str(path)) as reader:
        for m in reader:
            w.on_message_received(m)
    ours = "".join("".join(format_lines(b)) for b in blocks.values())
    # python-can forgets an error frame's channel and writes its default, vcan0
    theirs_lines = theirs.read_text().replace(" vcan0 ", " can0 ").splitlines()
    assert sorted(ours.splitlines()) == sorted(theirs_lines)


def test_garbage_lines_are_counted_and_reading_goes_on(tmp_path: Path) -> None:
    lines = CANDUMP.splitlines()
    lines.insert(2, "hello world")
    lines.insert(5, "(12.5) can0 11G#00")
    lines.insert(7, "(1796083200.5) can0 110#00112")
    path = tmp_path / "bad.log"
    path.write_text("\n".join(lines) + "\n")
    with can.LogReader(str(path)) as reader, pytest.raises(ValueError, match="unpack"):
        list(reader)  # what python-can does with it
    items = _items(path)
    probs = _problems(items)
    assert [p["line"] for p in probs] == [3, 6, 8]
    assert all(p["what"] == "garbage" for p in probs)
    assert probs[0]["text"] == "hello world"
    assert sum(len(b) for b in _blocks(items).values()) == 8  # every good frame


def test_a_cut_log_is_reported_as_truncated_not_as_a_short_frame(tmp_path: Path) -> None:
    path = tmp_path / "cut.log"
    path.write_text(CANDUMP[:-3])  # "7FF# " with the newline cut off
    items = _items(path)
    probs = _problems(items)
    assert [(p["what"], p["line"]) for p in probs] == [("truncated", 9)]
    assert sum(len(b) for b in _blocks(items).values()) == 7


@functools.cache
def _sim_block() -> FrameBlock:
    run = simulate_run(Scenario(n_stations=2, station_s=20.0, drill_s=20.0))
    return encode_samples(run.samples, serial=77, t0_s=1796083200.0, stream="can0")


@pytest.mark.parametrize(
    "name", ["run.log", "run.asc", "run.blf", "run.trc", "run.csv", "run.log.gz", "run.asc.gz"]
)
def test_every_python_can_format_replays_the_same_frames(tmp_path: Path, name: str) -> None:
    block = _sim_block()
    path = tmp_path / name
    write_log(path, block)
    t = open_transport(str(path))
    assert isinstance(t, CanLogTransport)
    items: list[Item] = []
    while not t.at_end:
        items += t.receive_batch()
    assert _problems(items) == []
    got = FrameBlock.concatenate(list(_blocks(items).values()))
    assert len(got) == len(block)
    np.testing.assert_array_equal(got.can_id, block.can_id)
    np.testing.assert_array_equal(got.data, block.data)
    # some formats keep absolute times, some relative; all keep the spacing (to their resolution)
    resolution = 1e-3 if ".trc" in name else 1e-6
    np.testing.assert_allclose(np.diff(got.t_s), np.diff(block.t_s), atol=2 * resolution)


def test_python_can_text_formats_resume_after_a_bad_line(tmp_path: Path) -> None:
    block = _sim_block().select(slice(0, 50))
    path = tmp_path / "run.csv"
    write_log(path, block)
    lines = path.read_text().splitlines()
    lines.insert(10, "this,is,not,a,frame")
    lines.insert(20, "1.0,0x110,0,0,0,8,!!notbase64!!")
    path.write_text("\n".join(lines) + "\n")
    items = _items(path)
    assert [p["line"] for p in _problems(items)] == [11, 21]
    assert sum(len(b) for b in _blocks(items).values()) == 50


def test_a_cut_binary_log_keeps_what_came_before(tmp_path: Path) -> None:
    block = _sim_block()
    path = tmp_path / "run.blf"
    write_log(path, block)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    items = _items(path)
    probs = _problems(items)
    assert [p["what"] for p in probs] == ["truncated"]
    n = sum(len(b) for b in _blocks(items).values())
    assert 0 < n < len(block)
    got = FrameBlock.concatenate(list(_blocks(items).values()))
    np.testing.assert_array_equal(got.data, block.data[:n])


def test_not_a_can_log_is_a_clear_error(tmp_path: Path) -> None:
    bench = tmp_path / "bench.csv"
    bench.write_text("tilt_deg,v_a,v_b,v_c\n0,0,0,3\n")
    with pytest.raises(RecordingError, match="not a python-can CSV log"):
        _items(bench)
    with pytest.raises(RecordingError, match="no such file"):
        CanLogTransport(tmp_path / "missing.log")


def test_blocks_of_a_long_log_are_bounded(tmp_path: Path) -> None:
    path = tmp_path / "run.log"
    write_log(path, _sim_block())
    blocks = [i for i in read_candump(path, block_frames=1000) if isinstance(i, FrameBlock)]
    assert max(len(b) for b in blocks) == 1000
    assert blocks[0].index is not None
    assert blocks[0].index[0] == 1  # line numbers travel with the frames
