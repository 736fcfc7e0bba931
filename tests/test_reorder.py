"""Frames out of order by a few seconds (logs merged from two buses) are put back in order by a
bounded reorder buffer before decoding (issue 12, item 6); those beyond its window are counted
and reported."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from pipeline.files.calibration_file import save_calibration
from pipeline.runtime import REORDER_WINDOW_S, RunContext, RunSummary, Runtime, SurveyCsvSink
from pipeline.runtime.reorder import ReorderBuffer
from pipeline.sim.can_outputs import run_frames
from tests.conftest import run_cli
from tests.test_can_decoder import small_run
from transports.base import FrameBlock
from transports.can.candump import write_candump
from transports.testing.memory import MemoryTransport

SHUFFLE_S = 2.0  # how far back a frame of the merged log may be: within the window


def _merged(block: FrameBlock, spread_s: float, seed: int = 3) -> FrameBlock:
    """The frames as two loggers' files merged badly: each up to ``spread_s`` late."""
    rng = np.random.default_rng(seed)
    return block.select(np.argsort(block.t_s + rng.uniform(0.0, spread_s, len(block))))


def _surveys(block: FrameBlock, csv: Path, reorder_s: float) -> RunSummary:
    run = small_run()
    ctx = RunContext(calibration=run.tool.calibration(), reference=run.reference)
    ctx = dataclasses.replace(ctx, reorder_s=reorder_s)
    return Runtime(ctx, sinks=[SurveyCsvSink(csv)]).run(MemoryTransport(block.frames()))


def test_frames_a_few_seconds_out_of_order_give_the_ordered_surveys(tmp_path: Path) -> None:
    block = run_frames(small_run())
    merged = _merged(block, SHUFFLE_S)
    assert np.sum(np.diff(merged.t_s) < 0) > len(block) / 10  # really out of order
    ordered = _surveys(block, tmp_path / "ordered.csv", 0.0)
    fixed = _surveys(merged, tmp_path / "fixed.csv", REORDER_WINDOW_S)
    raw = _surveys(merged, tmp_path / "raw.csv", 0.0)
    assert raw.counter("incomplete") > 100  # what the buffer saves
    assert fixed.counter("samples") == ordered.counter("samples")
    assert fixed.counter("late") == 0
    assert (tmp_path / "fixed.csv").read_bytes() == (tmp_path / "ordered.csv").read_bytes()


def test_frames_beyond_the_window_are_counted_and_reported(tmp_path: Path) -> None:
    block = run_frames(small_run())
    order = np.arange(len(block))
    # 40 frames of the first minute turn up a minute later than they should
    moved = np.arange(600, 640)
    rest = np.setdiff1d(order, moved)
    at = int(np.searchsorted(block.t_s[rest], block.t_s[639] + 60.0))
    order = np.concatenate([rest[:at], moved, rest[at:]])
    summary = _surveys(block.select(order), tmp_path / "s.csv", REORDER_WINDOW_S)
    assert summary.counter("late") == len(moved)
    late = [p for _, p in summary.problems if p.what == "late"]
    assert late
    assert "40 frames more than 5 s out of order" in late[0].detail


def test_the_buffer_is_bounded_in_time_and_frames() -> None:
    block = run_frames(small_run())
    buf = ReorderBuffer(window_s=1.0, max_frames=50)
    out: list[FrameBlock] = []
    for start in range(0, len(block), 64):
        out += buf.push(block.select(slice(start, start + 64)))
        held = sum(len(b) for b in out)
        assert min(start + 64, len(block)) - held <= 50
    out += buf.flush()
    again = FrameBlock.concatenate(out)
    np.testing.assert_array_equal(again.t_s, block.t_s)  # in order already: untouched


def test_replay_puts_a_merged_log_back_in_order(tmp_path: Path) -> None:
    run = small_run()
    cal = tmp_path / "cal.json"
    save_calibration(run.tool.calibration(), cal)
    block = run_frames(run)
    ref = run.reference
    refs = ("--ref-field", str(ref.field_nt), "--ref-dip", str(ref.dip_deg))
    out = {}
    for name, frames in (("ordered", block), ("merged", _merged(block, SHUFFLE_S))):
        log = tmp_path / f"{name}.log"
        write_candump(log, frames)
        csv = tmp_path / f"{name}.csv"
        r = run_cli("replay", log, "--cal", cal, "--surveys", csv, "--quiet", *refs)
        assert r.returncode == 0, r.stderr
        assert "dropped" not in r.stderr
        out[name] = csv.read_bytes()
    assert out["merged"] == out["ordered"]
