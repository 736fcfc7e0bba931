"""The garbage collector's full passes at a live run's quiet moments, not on a frame.

A full (generation 2) pass walks every tracked object the process holds. Left to itself Python
starts one after every tenth generation-1 pass, on whatever frame allocates then: a full pass
over a live run's start-up (modules, rerun, the chain) took 310 ms on one frame, and over what
the run itself makes up to 5.9 ms, some 9 a run (issue 15), more than half the 10 ms between a
100 Hz tool's samples. For a live run (:meth:`Runtime.run`) the collector therefore

- leaves what start-up made out of its passes (:func:`freeze_start_up`);
- makes no full pass of its own accord; the runtime makes one at a quiet moment once as many
  generation-1 passes have gone by as Python would have waited for (:meth:`at_quiet`), so that
  garbage in reference cycles is freed at Python's own pace and memory stays as flat as it was;
- and on a frame only when ``OVERDUE`` times that went by with no quiet moment (a source that
  never pauses), so that memory is bounded however the source behaves (:meth:`after_frames`).

When the run ends the collector is as it was (its thresholds, nothing frozen).
"""

from __future__ import annotations

import gc
from types import TracebackType

OVERDUE = 10  # full passes owed before one is made on a frame
_NEVER = 2**31 - 1  # a generation-2 threshold no run reaches: no full pass of Python's own


def freeze_start_up() -> None:
    """Everything made so far (modules, the chain, rerun's and the simulated run's objects) left
    out of the garbage collector's passes from now on; what the run itself makes is still
    collected."""
    gc.collect()
    gc.freeze()


class QuietCollections:
    """A live run's full collections, at its quiet moments (see the module docstring); a
    context manager around the run. Does nothing for a run that is not ``live`` (a replay has
    no quiet moments: Python's own schedule) or where the collector is disabled."""

    def __init__(self, live: bool = True) -> None:
        self.live = live
        self._threshold = gc.get_threshold()
        self._on = False
        self.quiet_passes = 0  # full passes made at a quiet moment
        self.frame_passes = 0  # and on a frame, overdue

    def __enter__(self) -> QuietCollections:
        if self.live and gc.isenabled():
            self._on = True
            self._threshold = gc.get_threshold()
            freeze_start_up()
            gen0, gen1, _ = self._threshold
            gc.set_threshold(gen0, gen1, _NEVER)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._on:
            self._on = False
            gc.set_threshold(*self._threshold)
            gc.unfreeze()

    def _owed(self) -> int:
        """Full passes Python would have made by now (generation-1 passes since the last)."""
        due = max(self._threshold[2], 1)
        return gc.get_count()[2] // due

    def at_quiet(self) -> None:
        """A quiet moment: the full pass Python would have made since the last, if any."""
        if self._on and self._owed() >= 1:
            gc.collect(2)
            self.quiet_passes += 1

    def after_frames(self) -> None:
        """After a feed: a full pass only if ``OVERDUE`` are owed (no quiet moment for long)."""
        if self._on and self._owed() >= OVERDUE:
            gc.collect(2)
            self.frame_passes += 1
