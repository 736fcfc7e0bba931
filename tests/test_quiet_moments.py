"""Periodic sink work at a live source's quiet moments, not on a frame (issue 15).

A live run's MCAP file is flushed at the quiet moment before the flush is due, and on a frame
only where no quiet moment came in time: either way at most ``flush_interval_s`` apart, the
bound of what a crash loses (``test_mcap.py::test_a_crash_loses_at_most_the_last_flush_interval``
holds it for the recorder; these hold it for the sink as a live run drives it). The clock is
the test's, so the schedule is exact.
"""

from __future__ import annotations

import io
import itertools
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.runtime import McapSink, MonitorTerminal, RunContext, RunSummary, StreamBatch
from pipeline.runtime.live_source import CAN_BATCH_S, CAN_GAP_S, QUIET_S, open_live
from pipeline.runtime.records import Survey
from pipeline.runtime.sinks.quiet import Periodic
from pipeline.runtime.sinks.rerun_log import RerunSink, RerunTarget, ToolRecording
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.can_outputs import run_frames
from transports.base import FrameBlock
from transports.can.bus import CanBusTransport
from transports.decode import Event, EventKind
from transports.mcap.recorder import McapRecorder
from transports.mcap.source import McapTransport

FRAME_S = 0.01  # a sample's frames every 10 ms (100 Hz)
FLUSH_S = 2.0


class Clock:
    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> Clock:
    c = Clock()
    monkeypatch.setattr(time, "monotonic", c)
    return c


def test_periodic_work_waits_for_the_last_quiet_moment_before_it_is_due(clock: Clock) -> None:
    p = Periodic(2.0)
    assert p.overdue()  # due from the start
    p.done()
    seen = []
    for _ in range(7):  # quiet moments 0.4 s apart
        clock.now_s += 0.4
        seen.append(p.at_quiet())
    # at 1.6 s the next (2.0 s) would be just in time, so not yet; due at 2.0 s itself
    assert seen == [False, False, False, False, True, True, True]
    p.done()
    clock.now_s += 0.3  # the next comes sooner than the last did: it waits for the one after
    assert not p.at_quiet()
    clock.now_s += 1.5
    assert not p.overdue()
    assert p.at_quiet()  # 1.8 s: the next, 1.5 s off, would be late
    assert not p.at_quiet(since_s=0.0)  # where something else has just done it


def _blocks() -> list[FrameBlock]:
    run = simulate_run(Scenario(n_stations=2, station_s=10.0, drill_s=5.0, rate_hz=100.0))
    frames = run_frames(run, "")
    starts = np.flatnonzero(frames.can_id == frames.can_id[0])  # ACC_RAW starts a sample
    edges = [*starts.tolist(), len(frames)][:1501]  # 15 s at 100 Hz
    return [frames.select(slice(a, b)) for a, b in itertools.pairwise(edges)]


def _live_run(
    sink: McapSink, clock: Clock, blocks: list[FrameBlock], quiet: bool
) -> Iterator[tuple[float, str]]:
    """Drive ``sink`` as the runtime does on a live source: each sample's frames recorded and
    written every 10 ms; with ``quiet``, a quiet moment after a sample every ``QUIET_S``.
    Yields (time, where) for every flush of the file."""
    rec = sink.recorder
    where = ["frame"]
    flushed: list[tuple[float, str]] = []
    real_flush = rec.flush

    def flush() -> None:
        flushed.append((clock.now_s, where[0]))
        real_flush()

    rec.flush = flush  # type: ignore[method-assign]
    sink.open(RunContext(live=True))
    t_quiet = clock.now_s
    for block in blocks:
        clock.now_s += FRAME_S
        where[0] = "frame"
        sink.record([block])
        sink.write(StreamBatch(block.stream))
        if quiet and clock.now_s - t_quiet >= QUIET_S:
            t_quiet = clock.now_s
            where[0] = "quiet"
            sink.tick()
    yield from flushed


def test_a_live_recording_is_flushed_at_quiet_moments_within_its_interval(
    tmp_path: Path, clock: Clock
) -> None:
    sink = McapSink(tmp_path / "live.mcap", flush_interval_s=FLUSH_S)
    t_open = clock.now_s
    flushes = list(_live_run(sink, clock, _blocks(), quiet=True))
    assert [w for _, w in flushes] == ["quiet"] * len(flushes)  # none on a frame
    times = np.array([t_open] + [t for t, _ in flushes])
    # never further apart than the interval: what a crash loses is bounded as before
    assert np.diff(times).max() <= FLUSH_S + 1e-9
    # and not much more often: a quiet moment early at most
    assert np.diff(times).min() >= FLUSH_S - QUIET_S - 2 * FRAME_S
    sink.close(RunSummary())
    assert _frames_in(tmp_path / "live.mcap") == sum(len(b) for b in _blocks())


def test_without_quiet_moments_a_frame_flushes_once_the_interval_has_passed(
    tmp_path: Path, clock: Clock
) -> None:
    sink = McapSink(tmp_path / "busy.mcap", flush_interval_s=FLUSH_S)
    t_open = clock.now_s
    flushes = list(_live_run(sink, clock, _blocks(), quiet=False))
    assert {w for _, w in flushes} == {"frame"}
    times = np.array([t_open] + [t for t, _ in flushes])
    assert np.diff(times).max() <= FLUSH_S + FRAME_S + 1e-9
    assert np.diff(times).min() >= FLUSH_S - 1e-9
    sink.close(RunSummary())


def test_a_replay_recording_is_not_flushed_at_quiet_moments(tmp_path: Path, clock: Clock) -> None:
    sink = McapSink(tmp_path / "replay.mcap", live=False)
    assert list(_live_run(sink, clock, _blocks()[:500], quiet=True)) == []
    sink.close(RunSummary())
    assert _frames_in(tmp_path / "replay.mcap") == sum(len(b) for b in _blocks()[:500])


def test_the_status_line_is_logged_at_a_quiet_moment_and_first_at_once(clock: Clock) -> None:
    out = io.StringIO()
    term = MonitorTerminal(out, log_every_s=30.0, tty=False)
    term.open(RunContext(live=True))

    def logged() -> int:
        return out.getvalue().count("status:")

    term.write(StreamBatch("can0"))
    assert logged() == 1  # the first frame shows it
    for _ in range(59):  # quiet moments 0.5 s apart, a frame before each
        clock.now_s += 0.5
        term.write(StreamBatch("can0"))
        term.tick()
    assert logged() == 2  # at 29.5 s, the quiet moment before it was due
    for _ in range(60):  # no quiet moment: a frame logs it once overdue, at 30 s
        clock.now_s += 0.5
        term.write(StreamBatch("can0"))
    assert logged() == 3
    clock.now_s += 0.5
    term.write(StreamBatch("can0"))
    assert logged() == 3


def _frames_in(path: Path) -> int:
    t = McapTransport(path)
    n = 0
    while not t.at_end:
        n += sum(len(i) for i in t.receive_batch() if isinstance(i, FrameBlock))
    assert t.status.complete
    return n


def test_the_sample_means_do_not_depend_on_how_the_samples_came(tmp_path: Path) -> None:
    """A live run's sample a batch is appended to the open period, not joined to it each time:
    the ``/samples`` messages are those of the whole run in one batch, byte for byte."""
    run = simulate_run(Scenario(n_stations=2, station_s=10.0, drill_s=5.0, rate_hz=100.0))
    s = run.samples

    def messages(step: int) -> list[tuple[str, float, bytes]]:
        sink = McapSink(tmp_path / f"{step}.mcap", live=False)
        got: list[tuple[str, float, bytes]] = []
        sink.recorder.write_json = (  # type: ignore[method-assign]
            lambda topic, schema, t_s, message, metadata=None: got.append(
                (topic, t_s, bytes(message))  # type: ignore[arg-type]
            )
        )
        sink.open(RunContext())
        for a in range(0, len(s), step):
            sink.write(StreamBatch("can0", s.select(slice(a, a + step))))
        sink.close(RunSummary())
        return got

    whole = messages(len(s))
    assert len(whole) == int(np.ceil(s.t_s[-1] / 10.0))
    assert messages(1) == whole
    assert messages(777) == whole


RERUN_FLUSH_S = 0.5  # the rerun sink's default: how stale the viewer may be


def _rerun_run(
    tmp_path: Path, clock: Clock, monkeypatch: pytest.MonkeyPatch, quiet_s: float | None
) -> tuple[list[tuple[float, str, list[float]]], list[float]]:
    """A rerun sink driven as a live run drives it, 30 s: a batch every 10 ms (one completing
    a survey every 0.25 s, so that some fall due), a quiet moment every ``quiet_s`` (none if
    None). Returns each flush (when, where, when each batch it logged was queued) and when the
    survey batches were queued."""
    flushes: list[tuple[float, str, list[float]]] = []
    where = ["frame"]
    queued_at: dict[int, float] = {}

    def flush(view: ToolRecording) -> None:  # the schedule is under test, not what is logged
        flushes.append((clock.now_s, where[0], [queued_at[id(b)] for b in view.queue]))
        view.queue.clear()

    monkeypatch.setattr(ToolRecording, "flush", flush)
    sink = RerunSink(RerunTarget(rrd=lambda s: tmp_path / "q.rrd"), flush_s=RERUN_FLUSH_S)
    sink.open(RunContext(live=True))
    survey = Survey.__new__(Survey)  # never read: the flush above does not log
    surveys: list[float] = []
    t_quiet = clock.now_s
    for k in range(3000):
        clock.now_s += FRAME_S
        where[0] = "frame"
        event = Event(k * FRAME_S, EventKind.RATE, "frame")
        batch = StreamBatch("", surveys=[survey] if k % 25 == 24 else [], events=[event])
        queued_at[id(batch)] = clock.now_s
        if batch.surveys:
            surveys.append(clock.now_s)
        sink.write(batch)
        if quiet_s is not None and clock.now_s - t_quiet >= quiet_s - 1e-9:
            t_quiet = clock.now_s
            where[0] = "quiet"
            sink.tick()
    return flushes, surveys


def test_the_rerun_queue_is_logged_at_quiet_moments_within_flush_s(
    tmp_path: Path, clock: Clock, monkeypatch: pytest.MonkeyPatch
) -> None:
    flushes, surveys = _rerun_run(tmp_path, clock, monkeypatch, QUIET_S)
    assert flushes[0][1] == "frame"  # the first batch at once: the viewer shows the tool
    assert {w for _, w, _ in flushes[1:]} == {"quiet"}  # after it, none on a frame
    stale = [t - q for t, _, queued in flushes for q in queued]
    assert max(stale) <= RERUN_FLUSH_S + 1e-9  # the viewer never further behind than flush_s
    logged = [q for _, _, queued in flushes for q in queued]
    assert logged == sorted(logged)  # in the order they came, each once
    assert len(logged) == len(set(logged)) == 3000  # the run ends on a quiet moment
    assert set(surveys) <= set(logged)


def test_without_quiet_moments_the_rerun_queue_waits_for_a_frame_completing_no_survey(
    tmp_path: Path, clock: Clock, monkeypatch: pytest.MonkeyPatch
) -> None:
    flushes, surveys = _rerun_run(tmp_path, clock, monkeypatch, None)
    assert {w for _, w, _ in flushes} == {"frame"}
    times = np.array([t for t, _, _ in flushes])
    assert np.diff(times).min() >= RERUN_FLUSH_S - 1e-9  # once due, not more often
    stale = [t - q for t, _, queued in flushes for q in queued]
    assert max(stale) <= RERUN_FLUSH_S + 2 * FRAME_S + 1e-9  # one frame late at most
    assert not set(times) & set(surveys)  # never on the frame that completes a survey


def test_a_live_source_hands_over_quiet_moments_and_the_monitor_its_gather() -> None:
    with (
        open_live("can:virtual:quiet-gather") as monitor,
        open_live("can:virtual:quiet-gather", gather=False) as record,
    ):
        assert isinstance(monitor, CanBusTransport)
        assert isinstance(record, CanBusTransport)
        assert monitor.quiet_s == record.quiet_s == QUIET_S
        assert (monitor.batch_s, monitor.gap_s) == (CAN_BATCH_S, CAN_GAP_S)
        bare = CanBusTransport("virtual:quiet-gather")
        assert (record.batch_s, record.gap_s) == (bare.batch_s, bare.gap_s)
        bare.close()


def test_pipeline_record_flushes_its_file_at_quiet_moments(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A tool at 100 Hz on a virtual bus, recorded for 3 s with a 1 s flush: every flush of the
    file comes at a quiet moment, none on a frame (issue 15; it used to be every one)."""
    where: list[str] = []
    real_flush, real_tick = McapRecorder.flush, McapSink.tick
    in_tick = [False]

    def flush(self: McapRecorder) -> None:
        where.append("quiet" if in_tick[0] else "frame")
        real_flush(self)

    def tick(self: McapSink) -> None:
        in_tick[0] = True
        try:
            real_tick(self)
        finally:
            in_tick[0] = False

    monkeypatch.setattr(McapRecorder, "flush", flush)
    monkeypatch.setattr(McapSink, "tick", tick)
    blocks = _blocks()[:400]
    sender = CanBusTransport("virtual:record-quiet")
    stop = threading.Event()

    def send() -> None:
        for block in blocks:
            if stop.wait(FRAME_S):
                return
            for frame in block.frames():
                sender.send(frame)

    thread = threading.Thread(target=send)
    out = tmp_path / "live.mcap"
    argv = ["record", "can:virtual:record-quiet", "-o", str(out), "--flush-s", "1"]
    thread.start()
    try:
        assert main([*argv, "--duration", "3", "--quiet"]) == 0
    finally:
        stop.set()
        thread.join()
        sender.close()
    assert len(where) >= 2
    assert set(where) == {"quiet"}
    assert _frames_in(out) > 0
