"""Counters that do not mislead (issue 12, item 7): a duplicated frame is a duplicate, not a
lost sample; a gap is measured by the tool clock and the receive times, not only by the 4-bit
SEQ that wraps every 16 samples; garbage lines of an ``.asc`` log are counted like those of a
``.log``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimators.core.samples import Samples
from pipeline.runtime import RunContext, Runtime
from pipeline.runtime.summary_text import count_text
from pipeline.sim.can_outputs import run_frames
from tests.test_can_decoder import EPOCH, decode_all, frames_of, small_run
from transports.can.candump import write_candump
from transports.can.encoder import encode_samples
from transports.can.logs import CanLogTransport, write_log
from transports.testing.memory import MemoryTransport

RATE_HZ = 10.0


def steady(duration_s: float) -> Samples:
    """A tool at rest sending ``RATE_HZ`` samples for ``duration_s``."""
    n = int(duration_s * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    v = np.tile([0.1, -0.2, 2.9, 1.0, 1.5, -2.0], (n, 1))
    return Samples(t, v, np.full(n, 40.0), np.zeros(n), np.zeros(n, np.uint16))


def test_every_frame_twice_is_duplicates_not_losses() -> None:
    block = frames_of(small_run())
    base, _ = decode_all(block)
    twice = block.select(np.repeat(np.arange(len(block)), 2))
    got, d = decode_all(twice, [1001, 7000])
    np.testing.assert_array_equal(got.v, base.v)
    assert d.counters["duplicate"] == len(block) - int(np.sum(block.can_id == 0x120))
    for lost in ("seq_gap", "incomplete", "orphan"):
        assert d.counters.get(lost, 0) == 0, d.counters


def test_samples_repeated_whole_are_duplicates() -> None:
    block = frames_of(small_run()).select(slice(0, 3000))
    base, _ = decode_all(block)
    aux = np.flatnonzero(block.can_id == 0x112)
    # each sample's three frames sent again right after it (a bus echo, two logs merged)
    order: list[int] = []
    start = 0
    for a in aux.tolist():
        order += [*range(start, a + 1), *range(max(start, a - 2), a + 1)]
        start = a + 1
    got, d = decode_all(block.select(np.array(order)))
    assert len(got) == len(base)
    assert d.counters.get("seq_gap", 0) == 0
    assert d.counters.get("incomplete", 0) == 0


@pytest.mark.parametrize("gap_s", [528.0, 3600.0])
def test_a_long_gap_counts_every_sample_it_lost_and_says_how_long(gap_s: float) -> None:
    samples = steady(gap_s + 200.0)
    block = encode_samples(samples, serial=4242, t0_s=EPOCH)
    t = block.t_s - EPOCH
    kept = block.select(np.flatnonzero((t < 100.0) | (t >= 100.0 + gap_s)))
    n_lost = int(np.sum((samples.t_s >= 100.0) & (samples.t_s < 100.0 + gap_s)))
    got, d = decode_all(kept, [500])
    assert len(got) == len(samples) - n_lost
    assert d.counters["seq_gap"] == n_lost
    assert d.counters["gap"] == 1
    gaps = [p for p in d.problems if p.what == "gap"]
    assert len(gaps) == 1
    assert f"no samples for {gap_s + 1 / RATE_HZ:.1f} s" in gaps[0].detail
    # the samples after the gap are on the tool's clock, the gap's length included
    np.testing.assert_allclose(got.t_s[-1] - got.t_s[0], samples.t_s[-1], atol=1e-3)


def test_a_short_pause_of_the_bus_is_not_a_gap() -> None:
    block = frames_of(small_run())
    _, d = decode_all(block)
    assert "gap" not in d.counters
    assert "duplicate" not in d.counters


def _garbage_counted(path: Path) -> int:
    t = CanLogTransport(path)
    rt = Runtime(RunContext(), stages=[])
    summary = rt.run(t)
    return summary.counter("garbage")


@pytest.mark.parametrize("suffix", [".log", ".asc", ".csv"])
def test_garbage_lines_are_counted_in_every_text_log(tmp_path: Path, suffix: str) -> None:
    block = run_frames(small_run()).select(slice(0, 600))
    clean = tmp_path / f"clean{suffix}"
    if suffix == ".log":
        write_candump(clean, block)
    else:
        write_log(clean, block)
    lines = clean.read_text().splitlines(keepends=True)
    first = next(i for i, line in enumerate(lines) if " Rx " in line or "#" in line or "," in line)
    dirty = tmp_path / f"dirty{suffix}"
    junk = ["\x00\x07 not a frame at all\n", "12.5 1 12#3 Rx d 8 00 11\n", "#@!\n"]
    at = [first + 50, first + 200, first + 400]
    out = list(lines)
    for i, j in sorted(zip(at, junk, strict=True), reverse=True):
        out.insert(i, j)
    dirty.write_text("".join(out))
    assert _garbage_counted(clean) == 0
    assert _garbage_counted(dirty) == len(junk)


def test_a_clean_asc_from_python_can_has_no_garbage(tmp_path: Path) -> None:
    path = tmp_path / "clean.asc"
    write_log(path, run_frames(small_run()))
    assert _garbage_counted(path) == 0


def test_the_summary_of_a_log_read_twice_says_duplicates() -> None:
    block = run_frames(small_run())
    twice = block.select(np.repeat(np.arange(len(block)), 2))
    summary = Runtime(RunContext(), stages=[]).run(MemoryTransport(twice.frames()))
    text = count_text(summary)
    assert f"{len(block) - int(np.sum(block.can_id == 0x120))} duplicated frames" in text
    assert "never received" not in text
    assert "dropped" not in text
