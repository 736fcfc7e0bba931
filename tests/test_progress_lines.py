"""Progress on every long command (issue 12, item 12): replay, record, mudpulse-decode and the
benchmarks show one line on stderr when it is a terminal, which updates, keeps the lines
written above it whole, and is cleared when done; without a terminal stdout and stderr are what
they were, byte for byte. The part of a file read is the transport's ``fraction_read``, held
here against the time of the frames read (the recordings are uniform in time)."""

from __future__ import annotations

import gzip
import io
import re
import sys
import time
import types
from collections.abc import Iterator
from pathlib import Path

import pytest

import benchmarks.run
from benchmarks.harness import Row
from pipeline.progress import REFRESH_S, ProgressLine, progress_line
from tests.conftest import ROOT, run_cli
from tests.terminal import CLEAR, OnTerminal, run_on_terminal
from transports.base import FrameBlock, Transport
from transports.can.candump import _BATCH_BYTES
from transports.can.logs import CanLogTransport, write_log
from transports.mcap.source import McapTransport
from transports.testing.memory import MemoryTransport

HEALTHY = ROOT / "recordings" / "healthy"
REF = ("--site", "31.32,48.68", "--date", "2026-12-01")
WALL = re.compile(r" in \d+\.\d s")  # the run's own wall time in its last line differs each run
PERCENT = re.compile(r": (\d+)% read, ")
SURVEYS = re.compile(r"(\d+) surveys? \(")

# How far ahead of the frames handed out a reader's file position may be, as a part of the file:
MCAP_AHEAD = 0.02  # a chunk (2 s of 4020) and the summary at the end (measured: within 0.013)
TEXT_AHEAD = 0.01  # python-can's text readers take a line at a time (8 KiB buffered)
# python-can reads a BLF log a container at a time: its writer's 128 KiB of 48-byte CAN_MESSAGE
# objects (object header 16 + 16 bytes, message 16)
BLF_CONTAINER_FRAMES = 128 * 1024 // 48
PYTHON_CAN_FRAMES = 20000  # the frames written for python-can's writers (slow: a frame a call)


@pytest.fixture(scope="module")
def healthy_frames() -> FrameBlock:
    """Every frame of the healthy recording, in file order."""
    with McapTransport(HEALTHY / "run.mcap") as t:
        blocks: list[FrameBlock] = []
        while not t.at_end:
            blocks += [i for i in t.receive_batch() if isinstance(i, FrameBlock)]
    return FrameBlock.concatenate(blocks)


@pytest.fixture(scope="module")
def candump_log(healthy_frames: FrameBlock, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The healthy recording's frames as a candump log: two of the runtime's batches."""
    path = tmp_path_factory.mktemp("log") / "run.log"
    write_log(path, healthy_frames, "can0")
    return path


def _ahead(t: Transport, max_frames: int) -> list[float]:
    """After every batch with frames, how far the part of the file read (``fraction_read``)
    is ahead of the part of the run's time handed out (the frames are even in time)."""
    seen: list[tuple[float, float]] = []  # (fraction read, time of the last frame out)
    t_first_s = None
    with t:
        while not t.at_end:
            blocks = [i for i in t.receive_batch(max_frames) if isinstance(i, FrameBlock)]
            if blocks:
                t_first_s = float(blocks[0].t_s[0]) if t_first_s is None else t_first_s
                fraction = t.fraction_read
                assert fraction is not None
                seen.append((fraction, float(blocks[-1].t_s[-1])))
    assert t_first_s is not None
    assert len(seen) > 10
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions)  # it never goes back
    assert all(0 <= f <= 1 for f in fractions)
    assert fractions[-1] == 1.0
    span_s = seen[-1][1] - t_first_s
    return [f - (t_s - t_first_s) / span_s for f, t_s in seen]


def test_an_mcap_file_is_read_as_far_as_its_frames_go(healthy_frames: FrameBlock) -> None:
    ahead = _ahead(McapTransport(HEALTHY / "run.mcap"), 4096)
    assert max(abs(a) for a in ahead) <= MCAP_AHEAD


def _text_bytes(path: Path) -> int:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rb") as f:
        return len(f.read())


@pytest.mark.parametrize("suffix", [".log", ".log.gz"])
def test_a_candump_log_is_read_as_far_as_its_frames_go(
    healthy_frames: FrameBlock, tmp_path: Path, suffix: str
) -> None:
    path = tmp_path / f"run{suffix}"
    write_log(path, healthy_frames, "can0")
    ahead = _ahead(CanLogTransport(path, block_frames=2048), 2048)
    # the candump reader reads _BATCH_BYTES of text at once: that far ahead, never behind
    # (a gzipped log: its compressed bytes, as even as the text they hold, within 1 %)
    batch = min(1.0, _BATCH_BYTES / _text_bytes(path))
    assert min(ahead) >= -0.01
    assert max(ahead) <= batch + 0.01
    assert max(ahead) > 0.5 * batch  # it is the file's position


@pytest.mark.parametrize(
    ("suffix", "ahead_at_most"),
    [(".asc", TEXT_AHEAD), (".blf", BLF_CONTAINER_FRAMES / PYTHON_CAN_FRAMES + TEXT_AHEAD)],
)
def test_logs_python_can_reads_are_read_as_far_as_their_frames_go(
    healthy_frames: FrameBlock, tmp_path: Path, suffix: str, ahead_at_most: float
) -> None:
    path = tmp_path / f"run{suffix}"
    write_log(path, healthy_frames.select(slice(0, PYTHON_CAN_FRAMES)), "can0")
    ahead = _ahead(CanLogTransport(path, block_frames=1024), 1024)
    assert min(ahead) >= -TEXT_AHEAD
    assert max(ahead) <= ahead_at_most


def test_a_live_source_does_not_say_how_much_is_read() -> None:
    assert MemoryTransport(live=True).fraction_read is None


def _same_elsewhere(tty: OnTerminal, plain_stderr: str) -> None:
    """What stays on the terminal is the plain run's stderr (its wall time aside): every line
    whole, none of the progress line left."""
    assert WALL.sub(" in T s", tty.lines) == WALL.sub(" in T s", plain_stderr)
    assert "\r" not in plain_stderr
    assert "\x1b" not in plain_stderr


def _replay_on_a_terminal(recording: Path, tmp_path: Path) -> list[str]:
    """The replay with stderr on a terminal and without: the same, but for the progress line."""
    args = ("replay", recording, "--cal", HEALTHY / "cal_true.json", *REF, "--surveys", "-")
    tty = run_on_terminal(*args)
    plain = run_cli(*args)
    assert tty.code == plain.returncode == 0, plain.stderr
    assert tty.stdout == plain.stdout  # the surveys, byte for byte
    _same_elsewhere(tty, plain.stderr)
    drawn = [d for d in tty.drawn if d.startswith("pipeline replay: ")]
    assert drawn == tty.drawn
    assert drawn[0].startswith(f"pipeline replay: reading {recording}")
    read = [int(m.group(1)) for d in drawn if (m := PERCENT.search(d))]
    assert read == sorted(read)
    assert read[-1] == 100
    surveys = [int(m.group(1)) for d in drawn if (m := SURVEYS.search(d))]
    assert surveys == sorted(surveys)
    assert 0 < surveys[-1] <= len(plain.stdout.splitlines()) - 1  # as far as it had got
    assert tty.after_last_drawing.startswith(CLEAR)  # cleared before the summary line
    return drawn


def test_replay_of_an_mcap_file_on_a_terminal(tmp_path: Path) -> None:
    drawn = _replay_on_a_terminal(HEALTHY / "run.mcap", tmp_path)
    assert any("s of the tool's time" in d and "frames" in d for d in drawn)


def test_replay_of_a_can_log_on_a_terminal(candump_log: Path, tmp_path: Path) -> None:
    _replay_on_a_terminal(candump_log, tmp_path)


def test_quiet_draws_no_progress_line_on_a_terminal(tmp_path: Path) -> None:
    """``--quiet`` means quiet on a terminal too: no line per survey, no progress line."""
    args = ("replay", HEALTHY / "run.mcap", "--cal", HEALTHY / "cal_true.json", *REF, "--quiet",
            "--surveys", tmp_path / "surveys.csv")  # fmt: skip
    tty = run_on_terminal(*args)
    assert tty.code == 0
    assert tty.drawn == []
    assert "\r" not in tty.lines
    assert "\x1b" not in tty.lines
    assert len((tmp_path / "surveys.csv").read_text().splitlines()) > 1  # it did the work


@pytest.fixture(scope="module")
def pressure(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mp")
    r = run_cli("simulate", "-o", out, "--stations", "3", "--outputs", "mudpulse")
    assert r.returncode == 0, r.stderr
    return out / "mudpulse.npz"


def test_mudpulse_decode_on_a_terminal(pressure: Path, tmp_path: Path) -> None:
    # paced (--speed) so that the decoding lasts about 0.5 s: the line has time to move
    args = ("mudpulse-decode", pressure, "--speed", "2000")
    tty = run_on_terminal(*args, "--frames", tmp_path / "tty.jsonl")
    plain = run_cli(*args, "--frames", tmp_path / "plain.jsonl")
    assert tty.code == plain.returncode == 0, plain.stderr
    assert (tmp_path / "tty.jsonl").read_bytes() == (tmp_path / "plain.jsonl").read_bytes()
    assert tty.stdout == plain.stdout == ""
    _same_elsewhere(tty, plain.stderr)
    drawn = tty.drawn
    assert drawn[0].startswith(f"pipeline mudpulse-decode: reading {pressure}")
    done = [int(m.group(1)) for d in drawn if (m := re.search(r": (\d+)% of 1000 s", d))]
    assert done == sorted(done)
    assert any(0 < p < 100 for p in done), drawn  # it updated on the way
    valid = [int(m.group(1)) for d in drawn if (m := re.search(r"\((\d+) valid\)", d))]
    assert valid == sorted(valid)
    total = re.search(r"(\d+) frames, (\d+) valid", plain.stderr)
    assert total is not None, plain.stderr
    assert 0 < valid[-1] <= int(total.group(2))  # the line counts up to the final summary's
    assert tty.after_last_drawing.startswith(CLEAR)


def test_record_on_a_terminal_while_nothing_comes(tmp_path: Path) -> None:
    """The line goes on while the bus is quiet; the "no frames" warnings stay whole above it."""

    def args(name: str) -> tuple[str | Path, ...]:
        out = tmp_path / name / "quiet.mcap"
        out.parent.mkdir()
        return ("record", "can:virtual:nobody-sends-here", "-o", out, "--idle-timeout", "2.5",
                "--warn-idle", "1")  # fmt: skip

    tty = run_on_terminal(*args("tty"))
    plain = run_cli(*args("plain"), timeout=60)
    assert tty.code == plain.returncode == 0, plain.stderr
    _same_elsewhere(tty, plain.stderr.replace("/plain/", "/tty/"))
    out = tmp_path / "tty" / "quiet.mcap"
    drawn = tty.drawn
    prefix = f"pipeline record: recording to {out}: 0 s of the tool's time, 0 frames, 0 surveys"
    assert all(d.startswith(prefix) for d in drawn), drawn
    elapsed = [int(d.rsplit("(", 1)[1].split()[0]) for d in drawn]
    assert elapsed == sorted(elapsed)
    assert elapsed[-1] >= 2  # drawn again while nothing came
    assert tty.after_last_drawing.startswith(CLEAR)


class _Terminal(io.StringIO):
    """A terminal stand-in for in-process tests (its width unknown: 80 columns)."""

    def isatty(self) -> bool:
        return True


def test_the_line_is_cut_to_the_terminal_and_drawn_at_most_every_refresh(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clock = [100.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])
    screen = _Terminal()
    line = ProgressLine("pipeline replay", screen)
    line.update("x" * 200)
    drawn = screen.getvalue()
    assert drawn == "\r" + ("pipeline replay: " + "x" * 200)[:79] + "\x1b[K"  # no wrapping
    clock[0] += REFRESH_S / 2
    line.update("not yet")
    assert screen.getvalue() == drawn
    clock[0] += REFRESH_S  # since the last draw: 1.5 x REFRESH_S
    line.update("now")
    assert screen.getvalue().endswith("\rpipeline replay: now (0 s)\x1b[K")
    line.clear()
    assert screen.getvalue().endswith(CLEAR)


def test_what_is_written_meanwhile_goes_above_the_line(monkeypatch: pytest.MonkeyPatch) -> None:
    screen = _Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    with progress_line("pipeline replay") as line:
        assert line is not None
        line.show("12% read")
        print("pipeline replay: warning: one line", file=sys.stderr)
    assert sys.stderr is screen  # given back
    assert screen.getvalue() == (
        "\rpipeline replay: 12% read (0 s)\x1b[K"
        + CLEAR
        + "pipeline replay: warning: one line\n"
        + "\rpipeline replay: 12% read (0 s)\x1b[K"
        + CLEAR
    )
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # not a terminal: nothing
    with progress_line("pipeline replay") as none:
        assert none is None


def test_benchmarks_say_each_one_as_it_starts_and_ends(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = types.ModuleType("benchmarks.bench_fake")

    def rows() -> Iterator[Row]:
        yield Row("first", 1.0, "peer", 1.0)
        yield Row("second", 2.0, "peer", 1.0)

    fake.rows = rows  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "benchmarks.bench_fake", fake)
    monkeypatch.setattr(benchmarks.run, "_modules", lambda only: iter(["benchmarks.bench_fake"]))
    assert benchmarks.run.main([]) == 0
    plain = capsys.readouterr()
    assert plain.err == "# benchmarks.bench_fake\n"  # not a terminal: as it always was
    screen = _Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    assert benchmarks.run.main([]) == 0
    assert capsys.readouterr().out == plain.out  # the table
    shown = screen.getvalue()
    drawn = re.findall(r"\r([^\r\n\x1b]+)\x1b\[K", shown)
    assert drawn[0].startswith("python -m benchmarks.run: benchmarks.bench_fake (1 of 1) (")
    assert "benchmarks.bench_fake (1 of 1): 2 rows" in drawn[-1]
    ended = re.sub(r"\r[^\r\n\x1b]*\x1b\[K", "", shown)
    assert re.fullmatch(r"# benchmarks\.bench_fake: 2 rows in \d+\.\d s\n", ended), ended
    assert shown.endswith(CLEAR)
