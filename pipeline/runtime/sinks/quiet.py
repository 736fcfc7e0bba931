"""A sink's periodic work at a live source's quiet moments, not on a frame.

A live source hands the runtime a quiet moment now and then (nothing waiting, ``Sink.tick``).
Work a sink does every so often (a recording's flush, a status line redrawn) is done there
rather than in ``write``, where the frame being written would wait for it. A :class:`Periodic`
says when: at the last quiet moment before the work is due (the next one, as far off as the
last two were apart, would come after it), and on a frame only once it is overdue (no quiet
moment came in time: a loaded machine, a source that never pauses). So the work is never done
later than it was when it was done on frames, and a bound it keeps (what a crash loses) holds.
"""

from __future__ import annotations

import math
import time


class Periodic:
    """Work due every ``every_s`` of wall time (``time.monotonic``); see the module docstring.

    It is due from the start (``done`` not yet called): a status is shown at the first frame.
    ``first_gap_s``: how far off the next quiet moment is taken to be until two have been seen
    (0: the first waits for it to be due; ``every_s``: work cheap to do early is done at it).
    """

    def __init__(self, every_s: float, first_gap_s: float = 0.0) -> None:
        self.every_s = every_s
        self._done_s = -math.inf
        self._quiet_s: float | None = None
        self._gap_s = first_gap_s  # between the last two quiet moments

    def at_quiet(self, since_s: float | None = None) -> bool:
        """A quiet moment now: whether to do the work at it. ``since_s``: how long ago the
        work was last done, where something else does it too (a recording flushed when its
        chunk is full); else since ``done``."""
        now = time.monotonic()
        if self._quiet_s is not None:
            self._gap_s = now - self._quiet_s
        self._quiet_s = now
        since = now - self._done_s if since_s is None else since_s
        return since + self._gap_s >= self.every_s

    def overdue(self) -> bool:
        """On a frame: whether the work cannot wait for a quiet moment any longer."""
        return time.monotonic() - self._done_s >= self.every_s

    def done(self) -> None:
        self._done_s = time.monotonic()
