"""The monitor's live loop starts with its start-up's objects out of the collector's passes."""

from __future__ import annotations

import gc

from pipeline.commands.monitor import freeze_start_up


def test_the_start_ups_objects_leave_the_collectors_full_passes() -> None:
    """A full pass of the collector over a live run's heap (modules, rerun, the chain) took
    310 ms on one frame: after ``freeze_start_up`` the passes see only what the run makes."""
    held = [[k] for k in range(20_000)]  # what a start-up leaves behind, tracked
    before = len(gc.get_objects())
    try:
        freeze_start_up()
        assert gc.get_freeze_count() >= len(held)
        made = [[k] for k in range(100)]  # what the run makes is still tracked, and collected
        assert len(gc.get_objects()) < before / 10
        assert all(gc.is_tracked(m) for m in made)
    finally:
        gc.unfreeze()  # the other tests' heap as it was
    assert len(gc.get_objects()) >= len(held)
