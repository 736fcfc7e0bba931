"""A tool's source and the rig's depth feed as one source.

The tool's items come first in every batch (the run's clock starts at the tool's first frame),
then the depth feed's lines: for a live feed whatever has arrived; for a recording the lines up
to the tool batch's last time plus ``LOOKAHEAD_S``, so that a replay brings each station's depth
with it, as the live run had it. The merged source ends when the tool's does (a recording's
remaining lines come with the last batch, a live feed's until it pauses for ``DRAIN_S``).
"""

from __future__ import annotations

import math

from transports.base import FrameBlock, Item, RawFrame, Transport

LOOKAHEAD_S = 60.0
DRAIN_S = 0.5  # at the tool's end, a live feed's lines still on their way: waited for this long


class WithDepth(Transport):
    """``main``'s items, and ``depth``'s lines beside them (see the module docstring)."""

    def __init__(self, main: Transport, depth: Transport) -> None:
        self.main = main
        self.depth = depth
        self._peek: RawFrame | None = None
        self._drained = False
        self._pending: list[RawFrame] = []

    def open(self) -> None:
        self.main.open()
        self.depth.open()

    def close(self) -> None:
        self.main.close()
        self.depth.close()

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        """One frame at a time, for callers that iterate (the runtime takes batches)."""
        if not self._pending:
            for item in self.receive_batch(256, timeout_s):
                self._pending += item.frames() if isinstance(item, FrameBlock) else [item]
        return self._pending.pop(0) if self._pending else None

    def receive_batch(self, max_frames: int = 4096, timeout_s: float | None = None) -> list[Item]:
        items = self.main.receive_batch(max_frames, timeout_s)
        if getattr(self.depth, "finite", False):
            t_hi = math.inf if self.main.at_end else _last_time(items)
            items += self._depth_until(t_hi + LOOKAHEAD_S)
        else:
            items += self._depth_until(math.inf)
            if self.main.at_end and not self._drained:
                items += self._drain()
        return items

    def _drain(self) -> list[Item]:
        """What a live feed still sends after the tool's source ended, until it pauses."""
        self._drained = True
        out: list[Item] = []
        while (frame := self.depth.receive(DRAIN_S)) is not None:
            out.append(frame)
        return out

    def _depth_until(self, t_s: float) -> list[Item]:
        out: list[Item] = []
        while True:
            if self._peek is None:
                self._peek = self.depth.receive(0.0)
                if self._peek is None:
                    return out
            if self._peek.t_s > t_s:
                return out
            out.append(self._peek)
            self._peek = None

    @property
    def at_end(self) -> bool:
        return self.main.at_end and not self._pending


def _last_time(items: list[Item]) -> float:
    if not items:
        return -math.inf
    last = items[-1]
    return float(last.t_s[-1]) if isinstance(last, FrameBlock) else last.t_s
