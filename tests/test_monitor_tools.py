"""Many tools in one monitor, in process: calibrations by serial, isolation, alerts shown.

Three simulated tools share one source (CAN streams can0, can1, can2; frames interleaved in
small blocks, so a tool's first frames come before its TOOL_ID): each of the two calibrated
ones gets its own calibration and gives exactly the surveys it gives alone; the third, whose
serial has no calibration, is recorded and its stations found, with a warning; a tool whose
processing fails stops alone. An alert (``Event`` kind ``"alert"``, what the impact-alert stage
raises) reaches the events log, a marker and the status in rerun, and the terminal.
"""

from __future__ import annotations

import io
import time
from collections.abc import Iterable
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from rerun.chunk import RrdReader

from estimators.errors import CalibrationFileError
from pipeline.commands.monitor import monitor_stages
from pipeline.files.calibration_file import save_calibration
from pipeline.runtime import CollectSink, RunContext, Runtime, Stage, StreamBatch
from pipeline.runtime.sinks import rerun_blueprint as bp
from pipeline.runtime.sinks.rerun_log import RerunSink, RerunTarget
from pipeline.runtime.sinks.status import MonitorTerminal
from pipeline.runtime.stages.base import StageFactory, insert_after
from pipeline.runtime.tool_chains import CalibrationBook, ToolChains
from pipeline.sim import Scenario, SimulatedRun, simulate_run
from pipeline.sim.can_outputs import run_frames
from pipeline.sim.live import SimulatedSource, parse_sim_spec
from pipeline.sim.run import scenario_reference
from transports.base import FrameBlock, Item, open_transport
from transports.decode import Event, EventKind

SHORT = {"n_stations": 3, "station_s": 30.0, "drill_s": 40.0}


@pytest.fixture(scope="module")
def runs() -> list[SimulatedRun]:
    return [simulate_run(Scenario(seed=s, serial=7000 + s, **SHORT)) for s in (1, 2, 3)]  # type: ignore[arg-type]


def _ctx(run: SimulatedRun) -> RunContext:
    return RunContext(calibration=None, reference=scenario_reference(run.scenario))


def _interleaved(runs: list[SimulatedRun], block: int) -> list[list[Item]]:
    """The tools' frames in blocks of ``block`` frames, taken in turn from each tool."""
    frames = [run_frames(r, f"can{k}") for k, r in enumerate(runs)]
    batches: list[list[Item]] = []
    for i in range(0, max(len(f) for f in frames), block):
        batches.append([f.select(slice(i, i + block)) for f in frames if i < len(f)])
    return batches


def _run(
    runs: list[SimulatedRun],
    book: CalibrationBook,
    batches: Iterable[list[Item]],
    stages: list[StageFactory] | None = None,
    sinks: tuple[object, ...] = (),
) -> CollectSink:
    collect = CollectSink()
    rt = Runtime(
        _ctx(runs[0]),
        stages=[ToolChains(book, stages or monitor_stages(True))],
        sinks=[collect, *sinks],  # type: ignore[list-item]
    )
    for b in batches:
        rt.feed(b)
    rt.finish()
    return collect


def _rows(sink: CollectSink, stream: str) -> list[dict[str, object]]:
    out = []
    for s in sink.survey_list(stream):
        row = s.row()
        out.append({k: v for k, v in row.items() if k not in ("stream", "time_s")})
    return out


def _same(a: list[dict[str, object]], b: list[dict[str, object]]) -> None:
    """The same surveys: strings equal, numbers to 1e-12 (the bench survey is vectorised
    over the stations of a batch, and other batch sizes change the last bit of a few)."""
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for k in x:
            if isinstance(x[k], float):
                assert x[k] == pytest.approx(y[k], rel=1e-12, abs=1e-12, nan_ok=True), k
            else:
                assert x[k] == y[k], k


def test_each_tool_gets_the_calibration_of_its_serial(
    runs: list[SimulatedRun], tmp_path: Path
) -> None:
    for r in runs[:2]:
        save_calibration(r.tool.calibration(), tmp_path / f"{r.tool.serial}.json")
    book = CalibrationBook.load([tmp_path])
    assert sorted(book.by_serial) == ["7001", "7002"]
    together = _run(runs, book, _interleaved(runs, 3))  # 3 frames: TOOL_ID comes later
    for k, r in enumerate(runs[:2]):
        alone = _run(
            [r], CalibrationBook([("alone", r.tool.calibration())]), _interleaved([r], 4096)
        )
        assert len(together.survey_list(f"can{k}")) == 3
        _same(_rows(together, f"can{k}"), _rows(alone, "can0"))
    # the third tool: no calibration for serial 7003: stations found and recorded, no survey
    assert together.survey_list("can2") == []
    assert len(together.stations["can2"]) == 3
    warned = [e for e in together.events if e.kind == "warning" and e.stream == "can2"]
    assert len(warned) == 1
    assert "serial 7003: no calibration" in warned[0].text
    assert together.summary is not None
    assert together.summary.streams["can0"].calibration_source == str(tmp_path / "7001.json")


def test_a_book_of_several_calibrations_needs_their_serials(tmp_path: Path) -> None:
    run = simulate_run(Scenario(**SHORT))  # type: ignore[arg-type]
    cal = run.tool.calibration()
    save_calibration(cal, tmp_path / "a.json")
    save_calibration(cal, tmp_path / "b.json")
    with pytest.raises(CalibrationFileError, match="has a calibration already"):
        CalibrationBook.load([tmp_path])


class _Breaks(Stage):
    """A stage that fails on one tool's second batch (a bug, data no stage expected)."""

    name = "breaks"
    seen: ClassVar[dict[str, int]] = {}

    def process(self, batch: StreamBatch) -> None:
        n = self.seen[self.state.stream] = self.seen.get(self.state.stream, 0) + 1
        if self.state.stream == "can1" and n == 2:
            raise ZeroDivisionError("a bug")


def test_a_failing_tool_stops_alone(
    runs: list[SimulatedRun], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    book = CalibrationBook([(f"cal{k}", r.tool.calibration()) for k, r in enumerate(runs)])
    stages = insert_after(monitor_stages(True), "stations", _Breaks)
    together = _run(runs, book, _interleaved(runs, 500), stages)
    assert "can1: processing stopped after an error" in capsys.readouterr().err
    assert together.survey_list("can1") == []
    for k in (0, 2):
        alone = _run(
            [runs[k]],
            CalibrationBook([("alone", runs[k].tool.calibration())]),
            _interleaved([runs[k]], 4096),
        )
        _same(_rows(together, f"can{k}"), _rows(alone, "can0"))


class _Alerts(Stage):
    """Stands in for the impact-alert stage (another branch): one alert at the second station."""

    name = "alerts"

    def process(self, batch: StreamBatch) -> None:
        for s in batch.surveys:
            if s.station == 1:
                batch.events.append(
                    Event(
                        s.time_s,
                        EventKind.ALERT,
                        "jar impact 1000 g: sensor B failed, continue with the degraded solution",
                        self.state.stream,
                        {"diagnosis": {"verdict": "degraded"}},
                    )
                )


def test_alerts_reach_the_events_log_markers_status_and_terminal(
    runs: list[SimulatedRun], tmp_path: Path
) -> None:
    rrd = tmp_path / "alerts.rrd"
    terminal_out = io.StringIO()
    sinks = (
        RerunSink(RerunTarget(rrd=lambda stream: rrd)),
        MonitorTerminal(terminal_out, tty=False),
    )
    run = runs[0]
    book = CalibrationBook([("cal", run.tool.calibration())])
    stages = insert_after(monitor_stages(True), "qc", _Alerts)
    _run([run], book, _interleaved([run], 4096), stages, sinks)
    assert "pipeline monitor: ALERT: [can0] jar impact 1000 g: sensor B failed" in (
        terminal_out.getvalue()
    )
    rows: dict[str, list[dict[str, object]]] = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        table = chunk.to_record_batch().to_pydict()
        rows.setdefault(chunk.entity_path, []).extend(
            {k: v[i] for k, v in table.items()} for i in range(chunk.num_rows)
        )
    alerts = [r for r in rows[bp.EVENTS_LOG] if r["TextLog:level"] == ["CRITICAL"]]
    assert len(alerts) == 1
    assert "sensor B failed" in str(alerts[0]["TextLog:text"])
    marks = [r for r in rows[f"{bp.MARKS}/alert"] if r.get(bp.TIMELINE) is not None]
    assert [m["Scalars:scalars"] for m in marks] == [[float(bp.MARK_KINDS.index("alert"))]]
    docs = [str(r["TextDocument:text"]) for r in rows[bp.STATUS]]
    assert any("ALERT: jar impact" in d for d in docs)


def test_the_simulated_tool_releases_frames_no_sooner_than_due() -> None:
    run = simulate_run(Scenario(n_stations=2, station_s=20.0, drill_s=20.0))
    speed = 200.0  # 60 s of tool time in 0.3 s
    src = SimulatedSource(run, speed)
    t_first = float(src.frames.t_s[0])
    early, n, wall0 = [], 0, time.monotonic()
    while not src.at_end:
        for item in src.receive_batch(4096, 0.05):
            assert isinstance(item, FrameBlock)
            now = time.monotonic()
            early.append((float(item.t_s[-1]) - t_first) / speed - (now - wall0))
            n += len(item)
    assert n == len(run_frames(run))
    assert max(early) < 0.005  # never ahead of the tool's clock (5 ms: the wall clock's grain)
    assert time.monotonic() - wall0 >= (float(src.frames.t_s[-1]) - t_first) / speed


def test_the_sim_scheme_opens_a_simulated_tool() -> None:
    sc, speed = parse_sim_spec("stations=2&seed=4&speed=50&station_s=20&drill_s=20&no_drift=1")
    assert (sc.n_stations, sc.seed, speed, sc.drift_accel_bias_g) == (2, 4, 50.0, 0.0)
    with open_transport("sim:stations=2&station_s=20&drill_s=20") as src:
        assert isinstance(src, SimulatedSource)
        got = sum(len(i) for i in src.receive_batch(10**6, 0.1) if isinstance(i, FrameBlock))
    assert got == src.n_frames
    assert np.all(np.diff(src.frames.t_s) >= 0)


def test_the_tool_body_quaternions_against_scipy() -> None:
    """The 3D tool's attitude ``Rz(azi) Ry(inc) Rz(tf)`` (conventions.md) as quaternions, against
    scipy's conversion of the rotation matrices (estimators.core.attitude)."""
    from scipy.spatial.transform import Rotation

    from estimators.core.attitude import rotation_matrices
    from pipeline.runtime.sinks.rerun_log import attitude_quaternions

    rng = np.random.default_rng(6)
    inc, azi, tf = rng.uniform([0, 0, 0], [np.pi, 2 * np.pi, 2 * np.pi], (500, 3)).T
    q = attitude_quaternions(inc, azi, tf)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    got = Rotation.from_quat(q).as_matrix()
    np.testing.assert_allclose(got, rotation_matrices(inc, azi, tf), atol=1e-12)
