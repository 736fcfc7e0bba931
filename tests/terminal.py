"""A command with its stderr on a pseudo-terminal, as a user at a shell sees it, and what the
terminal received taken apart: the progress line's drawings (:mod:`pipeline.progress`) and the
lines written above it."""

from __future__ import annotations

import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import tempfile
import termios
import tty
from dataclasses import dataclass
from pathlib import Path

from tests.conftest import ROOT

CLEAR = "\r\x1b[K"
# a drawing: back to the line's start, the text, erase what an older, longer text left
_DRAWING = re.compile(r"\r([^\r\n\x1b]*)\x1b\[K")


@dataclass(frozen=True)
class OnTerminal:
    """What a run with stderr on a terminal gave: its exit code, stdout (a pipe) and every byte
    the terminal received."""

    code: int
    stdout: str
    terminal: str

    @property
    def drawn(self) -> list[str]:
        """The texts the progress line showed, in order (clearings left out)."""
        return [t for t in _DRAWING.findall(self.terminal) if t]

    @property
    def after_last_drawing(self) -> str:
        """What the terminal received after the progress line was last drawn."""
        ends = [m.end() for m in _DRAWING.finditer(self.terminal) if m.group(1)]
        return self.terminal[ends[-1] :] if ends else self.terminal

    @property
    def lines(self) -> str:
        """What the terminal keeps once the progress line is gone: the lines written above it."""
        return _DRAWING.sub("", self.terminal)


def run_on_terminal(
    *args: str | os.PathLike[str],
    columns: int = 200,
    cwd: Path | None = None,
    module: str = "pipeline",
) -> OnTerminal:
    """``python -m MODULE ARGS`` (``pipeline ARGS``) with stderr on a pseudo-terminal
    ``columns`` wide (raw: a newline stays a newline) and stdout a file (a pipe nobody read
    while the terminal is read could fill)."""
    leader, follower = pty.openpty()
    tty.setraw(follower)
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    with (
        tempfile.TemporaryFile() as stdout,
        subprocess.Popen(
            [sys.executable, "-m", module, *map(str, args)],
            stdout=stdout,
            stderr=follower,
            cwd=cwd,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        ) as proc,
    ):
        os.close(follower)
        seen = b""
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # EIO: the other end closed, the process is done with the terminal
                break
            if not chunk:
                break
            seen += chunk
        os.close(leader)
        code = proc.wait(timeout=300)
        stdout.seek(0)
        out = stdout.read()
    return OnTerminal(code, out.decode(), seen.decode())
