"""`pipeline doctor` shows its progress on a terminal (issue 12, item 12): one line on stderr
that updates while the recording is read and the sensors judged, gone before the verdict;
nothing at all when stderr is not a terminal (scripts and tests see no change)."""

from __future__ import annotations

import os
import pty
import subprocess
import sys

from tests.conftest import ROOT, run_cli

JAR = ROOT / "recordings" / "jar-damaged"
ARGS = ("doctor", str(JAR), "--cal", str(JAR / "cal_true.json"), "--site", "31.32,48.68")
ARGS_ALL = (*ARGS, "--date", "2026-12-01")
CLEAR = "\r\x1b[K"


def _under_pty() -> tuple[int, str, str]:
    """The doctor with stderr on a pseudo-terminal (stdout a pipe): exit code, stdout, and
    what the terminal received."""
    leader, follower = pty.openpty()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with subprocess.Popen(
        [sys.executable, "-m", "pipeline", *ARGS_ALL],
        stdout=subprocess.PIPE,
        stderr=follower,
        env=env,
    ) as proc:
        os.close(follower)
        seen = b""
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:  # the other end closed: the process is done with the terminal
                break
            if not chunk:
                break
            seen += chunk
        os.close(leader)
        out, _ = proc.communicate(timeout=300)
    return proc.returncode, out.decode(), seen.decode()


def test_progress_on_a_terminal_and_nothing_elsewhere() -> None:
    code, out, terminal = _under_pty()
    plain = run_cli(*ARGS_ALL)
    assert code == plain.returncode == 1
    assert out == plain.stdout  # the verdict itself is the same
    # a line that updates: rewritten in place, what is read, then the judging, then cleared
    updates = [u for u in terminal.split(CLEAR) if u]
    assert updates[0].startswith(f"pipeline doctor: reading {JAR}")
    assert any("s of the tool's time" in u and "samples" in u for u in updates)
    assert any(u.startswith("pipeline doctor: judging the sensors") for u in updates)
    assert terminal.endswith(CLEAR)
    assert "\n" not in terminal  # no line left behind: the terminal is as it was
    # not a terminal: not a byte of it
    assert "\r" not in plain.stderr
    assert "reading" not in plain.stderr
    assert plain.stderr == ""
