"""A progress line on stderr for a person at a terminal: what a long command is doing, how far it
has got, for how long.

One line, redrawn in place at most every ``REFRESH_S`` (``update``) or at once (``show``), cut
to the terminal's width (a wrapped line could not be redrawn in place) and cleared when the
command is done. Only on a terminal: :func:`progress_line` gives None when stderr is a file or
a pipe, so scripts and tests see not a byte of it. While the line shows, ``sys.stderr`` (and
``sys.stdout`` where it is a terminal too) is a stream that clears the line before anything
else is written there (a survey, a warning, a CSV row) and draws it again after each whole
line, so those lines stay whole above it.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time
from collections.abc import Iterator
from typing import TextIO

REFRESH_S = 0.2  # a terminal line rewritten faster than this is flicker, not news
CLEAR = "\r\x1b[K"  # to the line's start, erase to its end
ERASE_TO_EOL = "\x1b[K"
FALLBACK_COLUMNS = 80  # a terminal that does not say how wide it is (a fresh pty says 0)


class ProgressLine:
    """The line itself (see the module docstring); ``prefix`` starts it (``pipeline replay``)."""

    def __init__(self, prefix: str, stream: TextIO) -> None:
        self.prefix = prefix
        self.stream = stream
        self._t0_s = time.monotonic()
        self._drawn_s = -float("inf")
        self._text = ""
        self._shown = False

    def due(self) -> bool:
        """Whether ``REFRESH_S`` has passed since the last draw (a look at the clock, no more)."""
        return time.monotonic() - self._drawn_s >= REFRESH_S

    def update(self, text: str) -> None:
        """``text`` drawn if the line is due for a redraw, else nothing."""
        if self.due():
            self.show(text)

    def show(self, text: str) -> None:
        """``text`` drawn now, with the time since the line was made."""
        self._text = text
        self._draw()

    def clear(self) -> None:
        """The line erased (it shows again on the next ``update`` or ``show``)."""
        if self._shown:
            self.stream.write(CLEAR)
            self.stream.flush()
            self._shown = False

    def redraw(self) -> None:
        """The last text drawn again, if there is one (after other lines were written)."""
        if self._text:
            self._draw()

    def _draw(self) -> None:
        self._drawn_s = time.monotonic()
        line = f"{self.prefix}: {self._text} ({self._drawn_s - self._t0_s:.0f} s)"
        self.stream.write(f"\r{line[: _columns(self.stream) - 1]}{ERASE_TO_EOL}")
        self.stream.flush()
        self._shown = True


def _columns(stream: TextIO) -> int:
    try:
        columns = os.get_terminal_size(stream.fileno()).columns
    except (OSError, ValueError, io.UnsupportedOperation):
        return FALLBACK_COLUMNS
    return columns or FALLBACK_COLUMNS


class _Above(io.TextIOBase):
    """A terminal's stream while a progress line shows: what is written goes above the line."""

    def __init__(self, line: ProgressLine, target: TextIO) -> None:
        self.line = line
        self.target = target

    def write(self, s: str) -> int:
        self.line.clear()
        n = self.target.write(s)
        if s.endswith("\n"):
            self.target.flush()  # a buffered stdout's line out before the line below it
            self.line.redraw()
        return n

    def flush(self) -> None:
        self.target.flush()

    def isatty(self) -> bool:
        return True

    def fileno(self) -> int:
        return self.target.fileno()


@contextlib.contextmanager
def progress_line(prefix: str, quiet: bool = False) -> Iterator[ProgressLine | None]:
    """A :class:`ProgressLine` while the block runs when stderr is a terminal (else None), with
    ``sys.stderr`` (and a terminal's ``sys.stdout``) writing above it meanwhile; cleared when
    the block ends, however it ends. ``quiet`` (a command's ``--quiet``): None, as on a pipe."""
    real = sys.stderr
    if quiet or not real.isatty():
        yield None
        return
    line = ProgressLine(prefix, real)
    try:
        with contextlib.ExitStack() as stack:
            stack.enter_context(contextlib.redirect_stderr(_Above(line, real)))
            if sys.stdout.isatty():
                stack.enter_context(contextlib.redirect_stdout(_Above(line, sys.stdout)))
            yield line
    finally:
        line.clear()


__all__ = [
    "REFRESH_S",
    "ProgressLine",
    "progress_line",
]
