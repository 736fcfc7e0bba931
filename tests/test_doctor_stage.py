"""The doctor live: the ``ImpactAlerts`` stage in the runtime (replay), its alerts, and how it
steers the stream's drift tracker (hold when a sensor is judged failed or changed, resume)."""

from __future__ import annotations

import dataclasses
import datetime as dt
import itertools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from estimators.core.reference import Reference
from estimators.core.stations import StationReading
from estimators.doctor.live_watch import ImpactWatch
from estimators.drift.tracker import DriftTracker
from pipeline.cli import main
from pipeline.files.calibration_file import load_calibration
from pipeline.geomag import igrf_field
from pipeline.runtime import CollectSink, RunContext, RunSummary, StreamState
from pipeline.runtime.context import AlertSettings
from pipeline.runtime.replay import replay
from pipeline.runtime.stages.alerts import ImpactAlerts
from pipeline.runtime.stages.chains import tracking_stages, with_alerts
from pipeline.sim import FaultSpec, simulate_run
from pipeline.sim.outputs import write_outputs
from pipeline.sim.run import SimulatedRun
from tests.conftest import ROOT, run_cli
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
    # from the first station after the impact on the tracker learnt nothing through the
    # magnetometers: after its own shock freeze, G_L alone taught the accelerometer states
    tracker = _tracker(summary)
    after = [r for r in tracker.history if r.station.t_start_s > truth]
    assert len(after) == 6
    assert after[0].status == "frozen"
    assert "shock of" in after[0].reason  # the tracker's own freeze comes first
    assert all(r.status == "accepted" for r in after[1:])
    assert all(r.reason.startswith("gl_mg alone: the doctor judged Y failed") for r in after[1:])
    mag = [3, 4, 5, 9, 10, 11]  # b_X_nt .. b_Z_nt, sf_X_ppm .. sf_Z_ppm
    np.testing.assert_array_equal(after[-1].x[mag], after[0].x[mag])
    assert not np.array_equal(after[-1].x[:3], after[0].x[:3])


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


# --- what a driller is told: only escalate until final (issue 12, item 5) ----------------------
SEVERITY = {"healthy": 0, "ok": 0, "degraded": 1, "failed": 2}
JAR = ROOT / "recordings" / "jar-damaged"
SITE_REFERENCE = Reference(1.0, *igrf_field(31.32, 48.68, 0.0, dt.date(2026, 12, 1)))


def _recorded_alerts(path: Path) -> list[dict[str, Any]]:
    with path.open("rb") as f:
        events = [
            json.loads(m.data)
            for _, ch, m in make_reader(f).iter_messages(topics=["/events"])
            if ch.topic == "/events"
        ]
    return [e["data"] for e in events if e["kind"] == "alert" and e["data"]["alert"] == "judgement"]


def _check_only_escalates(
    judged: Sequence[Mapping[str, Any]], texts: list[str], n_final: int
) -> None:
    """Provisional judgements never tell better than an earlier one; a better final one says
    what changed."""
    assert [j["stations_after"] for j in judged] == list(range(1, len(judged) + 1))
    for j, text in zip(judged, texts, strict=True):
        k = j["stations_after"]
        stage = "FINAL" if k == n_final else "PROVISIONAL"
        assert j["final"] is (k == n_final)
        assert f"{stage} ({k} of {n_final} stations after the jar)" in text
        assert f": {j['verdict'].upper()}: " in text
    for earlier, later in itertools.pairwise(judged):
        worse_or_same = SEVERITY[later["verdict"]] >= SEVERITY[earlier["verdict"]] and all(
            SEVERITY[later["sensors"][s]] >= SEVERITY[st] for s, st in earlier["sensors"].items()
        )
        assert worse_or_same or later["final"], (earlier, later)


def test_the_jar_replay_never_tells_pull_the_tool_then_continue_without_saying_why(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Stations 4, 5, 6 after the jar said "DEGRADED: B failed", "FAILED ... pull the tool",
    "DEGRADED ... continue" before, with nothing telling them apart."""
    rec = tmp_path / "replayed.mcap"
    args = [str(JAR / "run.mcap"), "--cal", str(JAR / "cal_true.json"), *SITE, "--quiet"]
    assert main(["replay", *args, "--record", str(rec)]) == 0
    texts = [x for x in capsys.readouterr().err.splitlines() if "ALERT: " in x][1:]
    judged = _recorded_alerts(rec)
    _check_only_escalates(judged, texts, 6)
    told = [(j["verdict"], j["sensors"]["B"]) for j in judged]
    assert told[3:] == [("degraded", "failed"), ("failed", "failed"), ("degraded", "degraded")]
    # the final judgement is better than the provisional one at 5 stations, and says why
    final = texts[-1]
    assert "Better than the provisional judgement: B failed at 5 stations (bias shift" in final
    assert "degraded at 6 stations (bias shift" in final
    assert "FAILED at 5 stations (pull the tool" in final
    assert judged[-1]["diagnosis"]["sensors"]["B"]["status"] == "degraded"


def test_a_provisional_judgement_keeps_the_worse_one_before_it(tmp_path: Path) -> None:
    """With 7 stations to a final judgement the 6th is provisional: where the fresh diagnosis
    reads better (DEGRADED, B degraded) than the 5th (FAILED), the alert keeps FAILED."""
    ctx = RunContext(
        calibration=load_calibration(JAR / "cal_true.json"),
        reference=SITE_REFERENCE,
        alerts=AlertSettings(stations=7),
    )
    sink = CollectSink()
    stages = with_alerts(tracking_stages(True))
    replay(open_transport(str(JAR / "run.mcap")), ctx, stages=stages, sinks=[sink])
    judged = [a for a in _alerts(sink) if a.data["alert"] == "judgement"]
    _check_only_escalates([a.data for a in judged], [a.text for a in judged], 7)
    sixth = judged[5]
    assert sixth.data["final"] is False
    assert (sixth.data["verdict"], sixth.data["sensors"]["B"]) == ("failed", "failed")
    assert sixth.data["kept_from"] == 5
    assert sixth.data["diagnosis"]["verdict"] == "degraded"  # what the fresh judgement reads
    assert "Kept from 5 stations: a provisional judgement only escalates" in sixth.text
    assert "the latest reads DEGRADED: B degraded" in sixth.text


def test_the_monitor_on_the_simulated_jar_only_escalates(tmp_path: Path) -> None:
    """``pipeline monitor`` on the simulated tool with the jar of ``recordings/jar-damaged``."""
    out = tmp_path / "run"
    r = run_cli(
        "monitor", "--stations", "12", "--impact-after", "5", "--fault", "B:bias_jump:0.005",
        "--speed", "0", "--out", out, "--rrd", tmp_path / "run.rrd",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    texts = [x for x in r.stderr.splitlines() if "ALERT: " in x and "stations after" in x]
    judged = _recorded_alerts(out / "run.mcap")
    _check_only_escalates(judged, texts, 6)
    assert judged[-1]["verdict"] == "degraded"
    assert judged[-1]["sensors"]["B"] == "degraded"
