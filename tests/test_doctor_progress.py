"""`pipeline doctor` shows its progress on a terminal (issue 12, item 12): one line on stderr
that updates while the recording is read and the sensors judged, gone before the verdict;
nothing at all when stderr is not a terminal (scripts and tests see no change)."""

from __future__ import annotations

from tests.conftest import ROOT, run_cli
from tests.terminal import CLEAR, run_on_terminal

JAR = ROOT / "recordings" / "jar-damaged"
ARGS = ("doctor", str(JAR), "--cal", str(JAR / "cal_true.json"), "--site", "31.32,48.68")
ARGS_ALL = (*ARGS, "--date", "2026-12-01")


def test_progress_on_a_terminal_and_nothing_elsewhere() -> None:
    tty = run_on_terminal(*ARGS_ALL)
    plain = run_cli(*ARGS_ALL)
    assert tty.code == plain.returncode == 1
    assert tty.stdout == plain.stdout  # the verdict itself is the same
    # a line that updates: rewritten in place, what is read, then the judging, then cleared
    drawn = tty.drawn
    assert drawn[0].startswith(f"pipeline doctor: reading {JAR}")
    reading = [d for d in drawn if "s of the tool's time" in d]
    assert reading, drawn
    assert all(d.startswith(f"pipeline doctor: reading {JAR}: ") for d in reading)
    assert any(d.startswith("pipeline doctor: judging the sensors") for d in drawn)
    assert drawn[-1].startswith("pipeline doctor: judging the sensors")
    assert tty.terminal.endswith(CLEAR)
    assert tty.lines == ""  # no line left behind: the terminal is as it was
    # not a terminal: not a byte of it
    assert plain.stderr == ""
