"""One survey record from the stage that computes it to every sink, computed once per station:
the bench solution by the bench stage, the corrected one by the drift tracker, QC once."""

from __future__ import annotations

import functools
import json
import sys
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from estimators.core import survey as survey_maths
from estimators.core.calibration import Calibration
from estimators.core.reference import qc_flags
from estimators.drift.model import DriftModel
from estimators.drift.tracker import TRACKED_COLUMNS
from pipeline.files.bench_csv import SURVEY_COLUMNS
from pipeline.runtime import (
    ROW_COLUMNS,
    CollectSink,
    DriftSettings,
    McapSink,
    RunContext,
    Runtime,
    Survey,
    WellDepth,
    tracking_stages,
)
from pipeline.runtime.records import PAIR_COLUMNS
from pipeline.runtime.sinks.mcap_record import DRIFT_SCHEMA, SURVEY_SCHEMA
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.can_outputs import run_frames
from pipeline.sim.run import SimulatedRun
from transports.testing.memory import MemoryTransport

N_STATIONS = 4


@functools.cache
def _run() -> SimulatedRun:
    return simulate_run(Scenario(seed=5, n_stations=N_STATIONS, station_s=30.0, drill_s=30.0))


def _replay(*sinks: Any, smooth: bool = True) -> CollectSink:
    run = _run()
    got = CollectSink()
    ctx = RunContext(
        calibration=run.tool.calibration(),
        reference=run.reference,
        drift=DriftSettings(smooth=smooth),
    )
    frames = run_frames(run, "can0").frames()
    Runtime(ctx, stages=tracking_stages(True), sinks=[got, *sinks]).run(MemoryTransport(frames))
    return got


def _counting(calls: list[int], f: Callable[..., Any]) -> Callable[..., Any]:
    """``f``, noting the number of stations (rows) of each call."""

    def counted(first: Any, *args: Any, **kw: Any) -> Any:
        calls.append(len(np.atleast_2d(np.asarray(first, dtype=np.float64))))
        return f(first, *args, **kw)

    return counted


def test_each_station_is_surveyed_once_by_the_bench_stage_and_once_by_the_tracker(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A stage that surveyed a station again (the tracker beside the bench stage, the drift
    stage through a corrected calibration, QC twice) changes these counts."""
    surveys: dict[str, list[int]] = defaultdict(list)  # rows of each compute_surveys call
    compute = survey_maths.compute_surveys
    for name, module in list(sys.modules.items()):
        if getattr(module, "compute_surveys", None) is compute:
            monkeypatch.setattr(module, "compute_surveys", _counting(surveys[name], compute))
    gravity: list[int] = []
    monkeypatch.setattr(Calibration, "gravity", _counting_method(gravity, Calibration.gravity))
    folded: list[int] = []
    monkeypatch.setattr(DriftModel, "corrected", _counting_method(folded, DriftModel.corrected))
    qc: list[int] = []  # surveys QC'd per call
    monkeypatch.setattr("pipeline.runtime.stages.qc.qc_flags", _counting_qc(qc))

    got = _replay()

    n = N_STATIONS
    records = got.survey_list()
    assert len(records) == n
    assert all(s.revision == 1 and s.drift is not None and s.drift.smoothed for s in records)
    # bench: one station a call, once each; the tracker: once a station, once more smoothed
    assert surveys["pipeline.runtime.stages.survey"] == [1] * n
    assert surveys["estimators.drift.model"] == [1] * (2 * n)
    assert sum(sum(rows) for rows in surveys.values()) == 3 * n
    # the stations' vectors: the bench calibration once a station; no corrected calibration
    # is folded to compute them again (the tracker's solution carries its vectors)
    assert gravity == [1] * n
    assert folded == []
    # QC: every record once (the first estimate, then its revision)
    assert sum(qc) == 2 * n


def _counting_method(calls: list[int], f: Callable[..., Any]) -> Callable[..., Any]:
    """The method ``f``, noting the rows of its first argument at each call."""

    def counted(self: Any, first: Any, *args: Any, **kw: Any) -> Any:
        calls.append(len(np.atleast_2d(np.asarray(first, dtype=np.float64))))
        return f(self, first, *args, **kw)

    return counted


def _counting_qc(calls: list[int]) -> Callable[..., Any]:
    def counted(gl_g: Any, *args: Any) -> Any:
        calls.append(len(np.atleast_1d(gl_g)))
        return qc_flags(gl_g, *args)

    return counted


def test_the_record_carries_the_solutions_it_was_given() -> None:
    """The best estimate is the tracker's own solution object, its vectors those the survey
    was computed from; the bench solution is the bench stage's, a one-station view."""
    for s in _replay(smooth=False).survey_list():
        assert s.drift is not None
        assert s.best is s.drift.corrected
        assert len(s.best) == len(s.bench) == 1
        again = survey_maths.compute_surveys(s.G[None, :], s.H[None, :])
        assert (again.inc_deg[0], again.azi_deg[0], again.gl_g[0]) == (s.inc_deg, s.azi_deg, s.gl_g)
        assert s.inc_bench_deg == s.bench.inc_deg[0]
        assert s.row()["inc_deg"] == s.inc_deg


def test_the_survey_csv_columns_and_the_mcap_schema_are_the_record_s(tmp_path: Path) -> None:
    """The CSV starts with bench-csv.md's columns; the MCAP surveys channel holds the record's
    fields, each in its schema (a field added to the record and not to the schema fails here)."""
    assert ROW_COLUMNS[: len(SURVEY_COLUMNS)] == SURVEY_COLUMNS
    path = tmp_path / "r.mcap"
    mcap = McapSink(path, live=False)
    got = _replay(mcap)
    record: Survey = got.survey_list()[0]
    assert list(record.row()) == [*ROW_COLUMNS, *TRACKED_COLUMNS]
    docs: dict[str, list[dict[str, Any]]] = defaultdict(list)
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if not channel.topic.startswith("/raw"):
                docs[channel.topic].append(json.loads(message.data))
    survey_keys = set(SURVEY_SCHEMA["properties"]) - set(PAIR_COLUMNS)  # no second shots here
    for doc in docs["/surveys/can0"]:
        assert set(doc) - set(TRACKED_COLUMNS) == survey_keys
    drift_keys = set(DRIFT_SCHEMA["properties"])
    for doc in docs["/drift/can0"]:
        assert drift_keys <= set(doc)
        assert set(doc) - drift_keys <= set(TRACKED_COLUMNS)
    assert len(docs["/surveys/can0"]) == 2 * N_STATIONS  # every survey and its revision


def test_without_a_depth_source_every_survey_has_the_course_length_estimate_labelled() -> None:
    """md_m = md_start + k * course on every survey and revision, ``estimated``, in the CSV
    row, the MCAP JSON and the terminal line."""
    run = _run()
    got = CollectSink()
    ctx = RunContext(
        calibration=run.tool.calibration(),
        reference=run.reference,
        drift=DriftSettings(smooth=True),
        depth=WellDepth(md_start_m=500.0, course_m=28.5),
    )
    frames = run_frames(run, "can0").frames()
    Runtime(ctx, stages=tracking_stages(True), sinks=[got]).run(MemoryTransport(frames))
    assert len(got.surveys) == N_STATIONS
    for (_, k), s in got.surveys.items():
        assert s.revision == 1  # the RTS pass's revision kept the depth
        assert s.md_m == pytest.approx(500.0 + 28.5 * k, abs=1e-9)
        assert s.row()["md_source"] == "estimated"
        assert s.to_json()["md_m"] == pytest.approx(500.0 + 28.5 * k, abs=1e-9)
    lines = [e.text for e in got.events if e.kind == "survey" and e.data["revision"] == 0]
    assert [line.split(": ", 1)[1].split(" inc")[0] for line in lines] == [
        f"md {500.0 + 28.5 * k:.2f} m (estimated)" for k in range(N_STATIONS)
    ]
