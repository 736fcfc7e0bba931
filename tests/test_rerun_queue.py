"""The rerun sink queues batches and logs them every ``flush_s`` (issue 15: the frame that
completes a station never carries rerun's cost): the recording holds the same rows as one
logged batch by batch as it came."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pyarrow as pa
from rerun.chunk import RrdReader

from pipeline.commands.monitor import build_pipeline
from pipeline.runtime import MonitorTerminal, RunContext, StreamBatch, WellDepth
from pipeline.runtime.records import Survey
from pipeline.runtime.sinks.rerun_log import RerunSink, RerunTarget
from pipeline.runtime.tool_chains import CalibrationBook
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.live import SimulatedSource
from pipeline.sim.run import scenario_reference

SCENARIO = Scenario(n_stations=3, station_s=30.0, drill_s=60.0)
WHEN_LOGGED = ("RowId", "row_id", "log_time")


def _rows(path: Path) -> Counter[tuple[str, str]]:
    """Every row of every entity, its times and values, as a multiset: without what says when
    it was logged (row ids, ``log_time``, the recording's start time)."""
    rows: Counter[tuple[str, str]] = Counter()
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path == "/__properties":
            continue
        batch = chunk.to_record_batch()
        keep = [n for n in batch.schema.names if not any(w in n for w in WHEN_LOGGED)]
        for row in batch.select(keep).to_pylist():
            rows[(chunk.entity_path, repr(sorted(row.items())))] += 1
    return rows


def _run(folder: Path, flush_s: float) -> tuple[Counter[tuple[str, str]], int]:
    sim = simulate_run(SCENARIO)
    cal = sim.tool.calibration()
    ctx = RunContext(
        calibration=cal,
        reference=scenario_reference(sim.scenario),
        depth=WellDepth(md_start_m=500.0, course_m=30.0),
        live=True,
    )
    pipe = build_pipeline(
        ctx,
        CalibrationBook([("cal", cal)]),
        True,
        record=folder / "run.mcap",
        surveys=None,
        rerun=RerunTarget(rrd=lambda s: folder / "run.rrd", run_id="same"),
        wall_clock_stamps=False,
        terminal=MonitorTerminal(quiet=True),
    )
    assert pipe.rerun is not None
    k = pipe.runtime.sinks.index(pipe.rerun)
    pipe.runtime.sinks[k] = RerunSink(pipe.rerun.target, flush_s=flush_s)
    with SimulatedSource(sim, 0.0) as source:
        summary = pipe.runtime.run(source, max_frames=64)
    return _rows(folder / "run.rrd"), len(summary.surveys)


def test_queued_batches_make_the_same_recording(tmp_path: Path) -> None:
    """Logged as each batch came (``flush_s`` 0: a survey's batch with the next one) and all at
    the end (``flush_s`` far longer than the run): row for row the same recording."""
    (tmp_path / "now").mkdir()
    (tmp_path / "end").mkdir()
    now, n_now = _run(tmp_path / "now", 0.0)
    end, n_end = _run(tmp_path / "end", 1e9)
    assert n_now == n_end == SCENARIO.n_stations
    assert sum(now.values()) > 1000
    assert now == end


def test_a_batch_completing_a_survey_is_not_logged_at_once(tmp_path: Path) -> None:
    """The survey's batch waits in the queue (its frame carries no rerun call); the next batch
    logs both."""
    sim = simulate_run(SCENARIO)
    ctx = RunContext(calibration=sim.tool.calibration(), reference=scenario_reference(SCENARIO))
    sink = RerunSink(RerunTarget(rrd=lambda s: tmp_path / "q.rrd"), flush_s=0.0)
    sink.open(ctx)
    survey = Survey.__new__(Survey)  # never read: the queue is emptied before it is logged
    sink.write(StreamBatch("", surveys=[survey]))
    view = sink.tools[""]
    assert len(view.queue) == 1
    assert view.queue[0].surveys == [survey]
    view.queue.clear()
    sink.write(StreamBatch("", events=[]))
    assert not view.queue


def test_the_views_arrow_arrays_come_from_the_system_allocator(tmp_path: Path) -> None:
    """pyarrow's mimalloc pool kept what the view's arrays freed (28 MB of a 400-station run,
    the monitor's memory row); malloc hands it to the next ones."""
    pa.set_memory_pool(pa.mimalloc_memory_pool())
    sink = RerunSink(RerunTarget(rrd=lambda s: tmp_path / "pool.rrd"))
    sink.open(RunContext())
    assert pa.default_memory_pool().backend_name == "system"
