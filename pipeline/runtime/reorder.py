"""A bounded reorder buffer: CAN frames of one stream put back in receive-time order.

Logs merged from two buses (or two loggers on one) hold frames out of order by up to a few
seconds; the decoder assembles a sample from frames in arrival order, so they would be lost as
incomplete. The buffer holds a stream's frames for ``window_s`` of source time and lets them go
sorted (stable: frames already in order keep their order, so an ordered file decodes as it did).
A frame older by more than the window than one that came before it is beyond the window: it
goes on at once, in arrival order, and is counted (``late``). Memory is bounded by the window
and by ``max_frames``.
"""

from __future__ import annotations

import numpy as np

from transports.base import FrameBlock

REORDER_WINDOW_S = 5.0  # replay's window: frames of merged logs are seconds apart, not more
MAX_HELD_FRAMES = 200_000  # a window of a busy bus (1 Mbit/s is ~8000 frames a second)


class ReorderBuffer:
    """The frames of one stream, held ``window_s`` of source time and let go in order."""

    def __init__(self, window_s: float, max_frames: int = MAX_HELD_FRAMES) -> None:
        self.window_s = window_s
        self.max_frames = max_frames
        self._held: FrameBlock | None = None
        self._max_t_s = -np.inf  # the newest frame seen
        self.late = 0

    def push(self, block: FrameBlock) -> list[FrameBlock]:
        """What can go on after ``block`` arrived: late frames first, then the sorted part."""
        out: list[FrameBlock] = []
        if len(block) == 0:
            return out
        # late: older by more than the window than a frame that came before it (wherever the
        # blocks are cut); everything else is newer than what has been let go
        seen = np.maximum.accumulate(np.concatenate([[self._max_t_s], block.t_s]))
        self._max_t_s = float(seen[-1])
        late = block.t_s < seen[:-1] - self.window_s
        if late.any():
            self.late += int(late.sum())
            out.append(block.select(late))
            block = block.select(~late)
        held = block if self._held is None else FrameBlock.concatenate([self._held, block])
        if len(held) == 0:
            return out
        order = np.argsort(held.t_s, kind="stable")
        t_sorted = held.t_s[order]
        n_go = int(np.searchsorted(t_sorted, self._max_t_s - self.window_s, side="right"))
        n_go = max(n_go, len(held) - self.max_frames)
        if n_go:
            out.append(held.select(order[:n_go]))
        self._held = held.select(order[n_go:]) if n_go < len(held) else None
        return out

    def flush(self) -> list[FrameBlock]:
        """Everything still held (the end of input)."""
        held, self._held = self._held, None
        return [] if held is None else [held]
