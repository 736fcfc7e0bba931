"""The doctor live: the ``ImpactAlerts`` stage in the runtime (replay), its alerts, and how it
steers the stream's drift tracker (hold when a sensor is judged failed or changed, resume)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from estimators.core.stations import StationReading
from estimators.doctor.live_watch import ImpactWatch
from estimators.drift.tracker import DriftTracker
from pipeline.cli import main
from pipeline.runtime import CollectSink, RunContext, RunSummary, StreamState
from pipeline.runtime.replay import replay
from pipeline.runtime.stages.alerts import ImpactAlerts
from pipeline.runtime.stages.chains import tracking_stages, with_alerts
from pipeline.sim import FaultSpec, simulate_run
from pipeline.sim.outputs import write_outputs
from pipeline.sim.run import SimulatedRun
from tests.doctor_cases import short_scenario
from transports.base import open_transport
from transports.decode import Event

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")


def _replay(run: SimulatedRun, folder: Path) -> tuple[CollectSink, RunSummary]:
    write_outputs(run, folder, ("cal", "mcap"))
    ctx = RunContext(calibration=run.tool.calibration(), reference=run.reference)
    sink = CollectSink()
    stages = with_alerts(tracking_stages(True))
    assert [getattr(s, "name", "") for s in stages][:2] == ["stations", "alerts"]
    summary = replay(open_transport(str(folder / "run.mcap")), ctx, stages=stages, sinks=[sink])
    return sink, summary


def _alerts(sink: CollectSink) -> list[Event]:
    return [e for e in sink.events if e.kind == "alert"]


def _tracker(summary: RunSummary) -> DriftTracker:
    tracker = summary.streams["can0"].drift
    assert isinstance(tracker, DriftTracker)
    return tracker


def test_a_dead_sensor_raises_the_impact_then_judgements_and_holds_the_tracker(
    tmp_path: Path,
) -> None:
    run = simulate_run(short_scenario(8201, FaultSpec("Y", "dead")))
    sink, summary = _replay(run, tmp_path)
    alerts = _alerts(sink)
    assert [a.data["alert"] for a in alerts] == ["impact"] + ["judgement"] * 6
    truth = run.impacts[0].time_s
    impact = alerts[0]
    assert abs(impact.data["impact"]["time_s"] - truth) < 0.01
    assert impact.stream == "can0"
    assert "jar" in impact.text
    judged = alerts[1:]
    assert [a.data["stations_after"] for a in judged] == [1, 2, 3, 4, 5, 6]
    for a in judged:
        d = a.data["diagnosis"]
        assert d["verdict"] == "degraded"
        assert d["sensors"]["Y"] == d["sensors"]["Y"] | {"status": "failed", "fault": "dead"}
        json.dumps(a.data, allow_nan=False)  # JSON-able, as the MCAP events channel needs
    assert "held: the doctor judged Y failed" in judged[0].data["drift"]
    assert all(a.data["drift"] is None for a in judged[1:])  # held once, and it stays
    # the tracker learnt nothing from the first station after the impact on
    tracker = _tracker(summary)
    after = [r for r in tracker.history if r.station.t_start_s > truth]
    assert len(after) == 6
    assert all(r.status == "frozen" for r in after)
    assert "shock of" in after[0].reason  # the tracker's own freeze comes first
    assert all("the doctor judged Y failed" in r.reason for r in after[1:])
    np.testing.assert_array_equal(after[-1].x, after[0].x)


def test_a_compensable_change_holds_the_tracker_until_it_is_known(tmp_path: Path) -> None:
    run = simulate_run(short_scenario(8202, FaultSpec("X", "bias_jump", 1200.0)))
    sink, summary = _replay(run, tmp_path)
    judged = [a for a in _alerts(sink) if a.data["alert"] == "judgement"]
    final = judged[-1].data["diagnosis"]["sensors"]["X"]
    assert (final["status"], final["fault"]) == ("degraded", "bias_jump")
    steering = [a.data["drift"] for a in judged if a.data["drift"]]
    assert steering[0].startswith("held: the doctor judged X changed")
    assert steering[-1].startswith("resumed (the change is known")
    assert "Drift tracking resumed" in judged[-1].text
    tracker = _tracker(summary)
    assert tracker._hold_reason is None  # learning again, following the shifted sensor


def test_a_quiet_run_raises_no_alert(tmp_path: Path) -> None:
    run = simulate_run(short_scenario(8203, impact=False))
    sink, summary = _replay(run, tmp_path)
    assert _alerts(sink) == []
    assert not any("held" in r.reason for r in _tracker(summary).history)


def test_station_readings_alone_raise_the_impact_from_their_shock_peak() -> None:
    """A mud-pulse stream has survey averages and the largest shock since the previous one."""
    run = simulate_run(short_scenario(8204, FaultSpec("B", "stuck")))
    watch = ImpactWatch(run.tool.calibration(), run.reference, max_after=2)
    alerts = []
    v, temp = run.station_means()
    t = run.samples.t_s
    for k, st in enumerate(run.stations):
        prev = run.stations[k - 1].t_end_s if k else -1.0
        shock = float(run.samples.shock_g[(t > prev) & (t <= st.t_end_s)].max())
        reading = StationReading(
            "rig/tool", st.t_start_s + 2, st.t_end_s - 2, v[k], temp[k], 0, None, 0, shock,
            "mudpulse", k,
        )  # fmt: skip
        alerts += watch.push(None, [reading])
    assert [a.kind for a in alerts] == ["impact", "judgement", "judgement"]
    assert run.stations[3].t_end_s < alerts[0].impact.time_s < run.stations[4].t_start_s
    last = alerts[-1].diagnosis
    assert last is not None
    assert last.flagged == ["B"]


def test_replay_shows_the_alerts_and_records_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = simulate_run(short_scenario(8205, FaultSpec("C", "stuck")))
    write_outputs(run, tmp_path, ("cal", "mcap"))
    rec = tmp_path / "replayed.mcap"
    args = [str(tmp_path / "run.mcap"), "--cal", str(tmp_path / "cal_true.json"), *SITE]
    assert main(["replay", *args, "--quiet", "--record", str(rec)]) == 0
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if "ALERT: " in x]
    assert len(lines) == 7
    assert "jar at" in lines[0]
    assert "C failed (stuck" in lines[1]
    with rec.open("rb") as f:
        events = [
            json.loads(m.data)
            for _, ch, m in make_reader(f).iter_messages(topics=["/events"])
            if ch.topic == "/events"
        ]
    recorded = [e for e in events if e["kind"] == "alert"]
    assert len(recorded) == 7
    assert recorded[1]["data"]["diagnosis"]["sensors"]["C"]["fault"] == "stuck"
    assert main(["replay", *args, "--quiet", "--no-alerts"]) == 0
    assert "ALERT" not in capsys.readouterr().err


def test_the_stage_is_made_like_every_stage() -> None:
    run = simulate_run(short_scenario(8206, impact=False))
    ctx = RunContext(calibration=run.tool.calibration(), reference=run.reference)
    stage = ImpactAlerts(ctx, StreamState("can0"))
    assert stage.name == "alerts"
    assert stage.tracker is None  # no drift stage in this stream: alerts without steering
    no_mag = RunContext(calibration=dataclasses.replace(run.tool.calibration(), mag=None))
    assert ImpactAlerts(no_mag, StreamState("can0")).disabled
