"""Every recorder chunks raw data by time (issue 12, item 3): at most 2 s of frames a message,
whoever wrote the file, so a file cut early still holds everything before the cut (the
simulator's recordings held one message per ~528 s: a cut in the first 12 % saved nothing),
and ``recover`` exits 1 when it saved nothing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import SeekingReader

from tests.conftest import ROOT, run_cli
from transports.base import FrameBlock
from transports.mcap.recorder import MAX_MESSAGE_S
from transports.mcap.source import McapTransport

RECORDINGS = ROOT / "recordings"
# what a cut costs beyond the 2 s of the message it falls in: the rest of the cut chunk's last
# zstd block (128 KiB of messages, ~40 of them at the simulator's 31 frames a second)
CUT_LOSS_S = 100.0


def _raw_spans(path: Path) -> list[tuple[float, float]]:
    """(first, last) frame time of every raw CAN message, s."""
    out = []
    with path.open("rb") as f:
        for _, channel, msg in SeekingReader(f).iter_messages():
            if channel.topic.startswith("/raw/can"):
                doc = json.loads(msg.data)
                out.append((doc["t_first_s"], doc["t_last_s"]))
    return out


def _assert_chunked_by_time(path: Path) -> None:
    spans = _raw_spans(path)
    assert len(spans) > 10
    longest = max(b - a for a, b in spans)
    assert longest <= MAX_MESSAGE_S
    assert longest > 0.9 * MAX_MESSAGE_S  # not split finer than it needs


def test_the_shipped_recordings_hold_2_s_a_message() -> None:
    for name in ("healthy", "jar-damaged"):
        path = RECORDINGS / name / "run.mcap"
        _assert_chunked_by_time(path)
        assert path.stat().st_size < 1_500_000  # small enough to ship


def test_replay_record_of_a_log_read_65536_frames_at_a_time(tmp_path: Path) -> None:
    out = tmp_path / "again.mcap"
    r = run_cli(
        "replay",
        RECORDINGS / "short-dump" / "run.log",
        "--cal",
        RECORDINGS / "short-dump" / "cal_true.json",
        "--record",
        out,
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    _assert_chunked_by_time(out)


def test_the_monitor_s_recording(tmp_path: Path) -> None:
    r = run_cli(
        "monitor", "--stations", "2", "--speed", "0", "--quiet", "--out", tmp_path, timeout=300
    )
    assert r.returncode == 0, r.stderr
    _assert_chunked_by_time(tmp_path / "run.mcap")


def _frames_read(path: Path) -> tuple[int, float]:
    """Frames replayed from a (cut) file, and the time of the last one, s since the first."""
    t = McapTransport(path)
    blocks: list[FrameBlock] = []
    while not t.at_end:
        blocks += [i for i in t.receive_batch() if isinstance(i, FrameBlock)]
    if not blocks:
        return 0, 0.0
    return sum(len(b) for b in blocks), float(blocks[-1].t_s[-1] - blocks[0].t_s[0])


@pytest.mark.parametrize("fraction", [0.02, 0.05, 0.12, 0.5])
def test_a_cut_early_in_a_simulated_recording_keeps_what_came_before(
    tmp_path: Path, fraction: float
) -> None:
    whole = RECORDINGS / "healthy" / "run.mcap"
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    _, whole_s = _frames_read(whole)
    n, read_s = _frames_read(cut)
    assert n > 0
    at_cut_s = fraction * whole_s  # the data is spread evenly over the file
    assert read_s > at_cut_s - CUT_LOSS_S
    r = run_cli("recover", cut, "-o", tmp_path / "saved.mcap")
    assert r.returncode == 0, r.stderr
    assert _frames_read(tmp_path / "saved.mcap")[0] == n


def test_recover_exits_1_when_it_saved_nothing(tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes((RECORDINGS / "healthy" / "run.mcap").read_bytes()[:200])
    r = run_cli("recover", cut, "-o", tmp_path / "saved.mcap")
    assert r.returncode == 1, r.stderr
    assert "saved nothing" in r.stderr
    assert "error" not in r.stderr  # not bad input: a file with nothing to save
