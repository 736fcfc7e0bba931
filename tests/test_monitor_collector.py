"""A live run's garbage collection: start-up left out of the collector's passes, and the older
passes (generations 1 and 2) made at quiet moments, not on a frame (issue 15;
:mod:`pipeline.runtime.quiet_gc`)."""

from __future__ import annotations

import gc
from collections import deque
from collections.abc import Iterator
from typing import Any

import pytest

from pipeline.runtime import RunContext, Runtime
from pipeline.runtime.quiet_gc import OVERDUE, QuietCollections
from transports.base import Item, RawFrame, Transport

where = ["start-up"]  # what the process is doing: for the older passes' record


@pytest.fixture
def older_passes() -> Iterator[list[tuple[int, str]]]:
    """Each generation-1 and full pass: its generation, and ``where[0]`` as the test sets it."""
    passes: list[tuple[int, str]] = []
    where[0] = "start-up"

    def seen(phase: str, info: dict[str, Any]) -> None:
        if phase == "start" and info["generation"] >= 1:
            passes.append((info["generation"], where[0]))

    gc.callbacks.append(seen)
    try:
        yield passes
    finally:
        gc.callbacks.remove(seen)
        where[0] = "start-up"


def _at(passes: list[tuple[int, str]], place: str, generation: int | None = None) -> int:
    return sum(w == place and generation in (None, g) for g, w in passes)


def _cycles(n: int) -> None:
    """Garbage that only the collector frees: ``n`` reference cycles."""
    for _ in range(n):
        a: list[Any] = []
        a.append(a)


def test_the_start_ups_objects_leave_the_collectors_full_passes() -> None:
    """A full pass of the collector over a live run's heap (modules, rerun, the chain) took
    310 ms on one frame: in a live run the passes see only what the run makes."""
    held = [[k] for k in range(20_000)]  # what a start-up leaves behind, tracked
    before = len(gc.get_objects())
    threshold = gc.get_threshold()
    with QuietCollections():
        assert gc.get_freeze_count() >= len(held)
        made = [[k] for k in range(100)]  # what the run makes is still tracked, and collected
        assert len(gc.get_objects()) < before / 10
        assert all(gc.is_tracked(m) for m in made)
        assert gc.get_threshold()[0] == threshold[0]  # the young passes as ever
    # the other tests' heap and collector as they were
    assert gc.get_freeze_count() == 0
    assert gc.get_threshold() == threshold
    assert len(gc.get_objects()) >= len(held)


def test_older_passes_wait_for_a_quiet_moment(older_passes: list[tuple[int, str]]) -> None:
    with QuietCollections() as collections:
        for _ in range(12):
            where[0] = "frame"
            for _ in range(20):  # frames making garbage: some 57 young passes, 5 older owed
                _cycles(2000)
                collections.after_frames()
            where[0] = "quiet"
            collections.at_quiet()
        assert _at(older_passes, "frame") == 0
        assert _at(older_passes, "quiet") == 12 == collections.quiet_passes
        assert _at(older_passes, "quiet", 2) >= 1  # a full pass every tenth, as Python's
        collections.at_quiet()  # nothing owed since
        assert collections.quiet_passes == 12
    assert collections.frame_passes == 0


def test_without_quiet_moments_a_frame_makes_the_pass_once_overdue(
    older_passes: list[tuple[int, str]],
) -> None:
    """Memory stays bounded however the source behaves: the garbage in cycles is freed, on a
    frame, once ``OVERDUE`` passes are owed."""
    made = 0
    with QuietCollections() as collections:
        where[0] = "frame"
        window: deque[list[Any]] = deque(maxlen=20)  # alive long enough to leave generation 0
        for _ in range(1200):
            batch: list[Any] = []
            for _ in range(2000):
                a: list[Any] = [batch]
                a.append(a)
                batch.append(a)
            window.append(batch)
            made += len(batch)
            collections.after_frames()
        assert _at(older_passes, "frame", 2) >= 2
        assert _at(older_passes, "frame") == collections.frame_passes
        # what is left is what the last pass could not free yet, not the whole run's
        left = len(gc.get_objects())
    assert left < made / 2
    assert OVERDUE > 1  # a frame pays only for a source that never pauses


def test_a_replay_keeps_pythons_own_schedule() -> None:
    threshold = gc.get_threshold()
    with QuietCollections(live=False) as collections:
        assert gc.get_threshold() == threshold
        assert gc.get_freeze_count() == 0
        _cycles(50_000)
        collections.at_quiet()
    assert collections.quiet_passes == collections.frame_passes == 0


class _Bursts(Transport):
    """Live bursts of frames, ``quiet_every`` of them to a quiet moment, ``n`` in all."""

    scheme = "bursts"

    def __init__(self, n: int, quiet_every: int) -> None:
        self.n, self.quiet_every, self.k = n, quiet_every, 0

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        raise NotImplementedError

    @property
    def at_end(self) -> bool:
        return self.k >= self.n

    def receive_batch(self, max_frames: int = 4096, timeout_s: float | None = None) -> list[Item]:
        self.k += 1
        if self.k % self.quiet_every == 0:
            where[0] = "quiet"
            return []
        where[0] = "frame"
        _cycles(1000)  # what a feed leaves for the collector
        return [RawFrame(float(self.k), "?unknown", b"", -1, "")]


def test_a_live_runs_older_passes_come_at_its_quiet_moments(
    older_passes: list[tuple[int, str]],
) -> None:
    summary = Runtime(RunContext(live=True), stages=[]).run(_Bursts(600, 40))
    assert summary.frames > 500
    assert _at(older_passes, "quiet", 2) >= 3
    assert _at(older_passes, "quiet", 1) >= 3
    assert _at(older_passes, "frame") == 0
