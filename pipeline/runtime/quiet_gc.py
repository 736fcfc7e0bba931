"""The garbage collector's older passes at a live run's quiet moments, not on a frame.

Python's collector passes over its youngest objects (generation 0) every 700 allocations, a
few hundredths of a millisecond; every tenth of those it passes over generation 1 as well, and
every tenth of those over everything it tracks (a full pass, generation 2). Left to itself it
makes them on whatever frame allocates then: a full pass over a live run's start-up (modules,
rerun, the chain) took 310 ms on one frame; over what the run itself makes up to 5.9 ms (issue
15), and a generation-1 pass 2 to 4.7 ms, some 8 a run, at load 3 to 4: more than a 100 Hz
tool's 10 ms between samples leaves once the frames are processed. For a live run
(:meth:`Runtime.run`) the collector therefore

- leaves what start-up made out of its passes (:func:`freeze_start_up`);
- makes no generation-1 or full pass of its own accord; the runtime makes them at a quiet
  moment once as many younger passes have gone by as Python would have waited for
  (:meth:`at_quiet`), so that garbage in reference cycles is freed at Python's own pace and
  memory stays as flat as it was;
- and on a frame only when ``OVERDUE`` times that went by with no quiet moment (a source that
  never pauses), so that memory is bounded however the source behaves (:meth:`after_frames`).

When the run ends the collector is as it was (its thresholds, nothing frozen).
"""

from __future__ import annotations

import gc
from types import TracebackType

OVERDUE = 10  # passes owed before one is made on a frame
_NEVER = 2**31 - 1  # a threshold no run reaches: no pass of Python's own


def freeze_start_up() -> None:
    """Everything made so far (modules, the chain, rerun's and the simulated run's objects) left
    out of the garbage collector's passes from now on; what the run itself makes is still
    collected."""
    gc.collect()
    gc.freeze()


class QuietCollections:
    """A live run's older collections, at its quiet moments (see the module docstring); a
    context manager around the run. Does nothing for a run that is not ``live`` (a replay has
    no quiet moments: Python's own schedule) or where the collector is disabled."""

    def __init__(self, live: bool = True) -> None:
        self.live = live
        self._threshold = gc.get_threshold()
        self._on = False
        self._stood_for = 0  # generation-1 passes owed that a late one made at once
        self.quiet_passes = 0  # generation-1 and full passes made at a quiet moment
        self.frame_passes = 0  # and on a frame, overdue

    def __enter__(self) -> QuietCollections:
        if self.live and gc.isenabled():
            self._on = True
            self._threshold = gc.get_threshold()
            freeze_start_up()
            gc.set_threshold(self._threshold[0], _NEVER, _NEVER)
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

    def _owed(self, generation: int) -> int:
        """Passes of ``generation`` (1, 2) Python would have made by now: the younger
        generation's passes since its last (those it owes, and those one late pass stood for),
        over its threshold."""
        _, gen1_s, gen2_s = (max(t, 1) for t in self._threshold)
        _, gen0_passes, gen1_passes = gc.get_count()
        gen1 = gen0_passes // gen1_s
        return gen1 if generation == 1 else (gen1_passes + self._stood_for + gen1) // gen2_s

    def _collect(self, owed: int) -> bool:
        """The oldest generation owed at least ``owed`` passes, collected; whether one was."""
        if self._owed(2) >= owed:
            gc.collect(2)
            self._stood_for = 0
            return True
        late = self._owed(1)
        if late >= owed:
            gc.collect(1)
            self._stood_for += late - 1  # Python would have counted each towards a full pass
            return True
        return False

    def at_quiet(self) -> None:
        """A quiet moment: the oldest pass Python would have made since the last, if any."""
        if self._on and self._collect(1):
            self.quiet_passes += 1

    def after_frames(self) -> None:
        """After a feed: a pass only if ``OVERDUE`` are owed (no quiet moment for long)."""
        if self._on and self._collect(OVERDUE):
            self.frame_passes += 1
