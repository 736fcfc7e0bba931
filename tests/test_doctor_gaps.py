"""The doctor after a data gap (issue 12, item 4): a stretch with no samples, from a dropped
MCAP chunk or a log with lines cut out, is reported as a gap and weakens the evidence; it never
makes a healthy tool degraded or failed."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from estimators.core.reference import Reference
from estimators.core.samples import Samples
from estimators.core.sensor_model import ALL_SENSORS
from estimators.core.stations import detect_stations
from estimators.doctor.diagnosis import STATION_CRITERIA, diagnose
from estimators.doctor.gaps import Gap, find_gaps, station_cadence_s, station_slots
from pipeline.cli import main
from pipeline.files.calibration_file import load_calibration
from pipeline.runtime.recording import load_recording
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.outputs import write_outputs
from tests.conftest import ROOT
from tests.doctor_cases import drop_chunk, short_scenario

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
SHIPPED = ROOT / "recordings"
CHUNK_TOL_S = 0.2  # a gap runs from the last sample before the lost chunk to the first after


def _doctor(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    code = main(["doctor", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _flagged(d: dict[str, object]) -> dict[str, tuple[object, object]]:
    sensors = d["sensors"]
    assert isinstance(sensors, dict)
    return {s: (v["status"], v["fault"]) for s, v in sensors.items() if v["status"] != "ok"}


def test_gaps_are_found_from_the_sample_times() -> None:
    t = np.arange(10000) * 0.1
    keep = np.ones(t.size, dtype=bool)
    keep[1001:4001] = False  # 300 s lost after the sample at 100.0 s
    keep[7001:7021] = False  # 2 s lost after 700.0 s
    gaps = find_gaps(t[keep])
    assert [g.to_mapping() for g in gaps] == [
        {"start_s": 100.0, "length_s": 300.1},
        {"start_s": 700.0, "length_s": 2.1},
    ]
    # jitter of the bus and of log timestamps is no gap
    rng = np.random.default_rng(3)
    assert find_gaps(np.sort(t + rng.uniform(-0.04, 0.04, t.size))) == ()


def test_a_piece_too_short_to_tell_its_step_takes_the_recordings() -> None:
    """The live watch finds the gaps of the samples it lets go piece by piece: two samples
    tell no typical step of their own, the recording's (given) does."""
    t = np.array([100.0, 130.0])
    assert find_gaps(t) == ()
    assert [g.to_mapping() for g in find_gaps(t, typical_step_s=0.1)] == [
        {"start_s": 100.0, "length_s": 30.0}
    ]
    assert find_gaps(np.array([100.0, 100.1]), typical_step_s=0.1) == ()


def test_a_gap_takes_the_station_slots_of_the_stations_it_hid() -> None:
    starts = np.array([0.0, 360.0, 1080.0, 1440.0, 1800.0])  # the one at 720 s is lost
    gap = Gap(570.0, 360.0)
    cadence = station_cadence_s(starts, [gap])
    assert cadence == 360.0
    slots = station_slots(starts, -np.inf, [gap], cadence)
    np.testing.assert_array_equal(slots, [0, 1, 3, 4, 5])
    # nearest first, on the other side of an origin
    ends = np.array([1860.0, 1500.0, 1140.0])
    np.testing.assert_array_equal(
        station_slots(ends, 2000.0, [Gap(1150.0, 300.0)], 360.0), [0, 1, 3]
    )


@pytest.mark.parametrize("chunk", [1, 2, 3, 4, 5, 6])
def test_a_dropped_chunk_of_the_healthy_recording_is_a_gap_not_a_fault(
    chunk: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The shipped healthy recording with one of its MCAP chunks lost (528 s, a station or two):
    chunk 1 made "C FAILED misalignment 1.6x tol" before."""
    healthy = SHIPPED / "healthy"
    rec = tmp_path / "dropped.mcap"
    lost_from, lost_to = drop_chunk(healthy / "run.mcap", rec, chunk)
    code, out, err = _doctor(capsys, rec, "--cal", healthy / "cal_true.json", "--json", *SITE)
    assert code == 0, err
    d = json.loads(out)
    assert d["verdict"] == "healthy"
    assert _flagged(d) == {}
    [gap] = d["gaps"]
    assert abs(gap["start_s"] - lost_from) < CHUNK_TOL_S
    assert abs(gap["start_s"] + gap["length_s"] - lost_to) < CHUNK_TOL_S
    code, out, _ = _doctor(capsys, rec, "--cal", healthy / "cal_true.json", *SITE)
    assert f"gap: no samples for {gap['length_s']:.1f} s from {gap['start_s']:.1f} s" in out


@pytest.fixture(scope="module")
def healthy_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The healthy recording's scenario as a candump log."""
    folder = tmp_path_factory.mktemp("cut_log")
    run = simulate_run(dataclasses.replace(Scenario(), n_stations=12))
    write_outputs(run, folder, ("cal", "can-log"))
    return folder


@pytest.mark.parametrize("station", [2, 7])
def test_a_station_cut_out_of_a_log_is_a_gap_not_a_fault(
    station: int, healthy_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Lines cut out of a candump log, from the middle of the drilling before a station to the
    middle of the one after it: station 2 made C FAILED (misalignment), station 7 A FAILED
    (scale change) before."""
    lines = (healthy_log / "run.log").read_text().splitlines(keepends=True)
    stamp = np.array([float(line[1 : line.index(")")]) for line in lines])
    t = stamp - stamp[0]
    start = station * 360.0  # stations of 60 s every 360 s (Scenario)
    cut = (t > start - 150.0) & (t < start + 210.0)
    log = tmp_path / "cut.log"
    log.write_text("".join(line for line, c in zip(lines, cut, strict=True) if not c))
    code, out, err = _doctor(capsys, log, "--cal", healthy_log / "cal_true.json", "--json", *SITE)
    assert code == 0, err
    d = json.loads(out)
    assert (d["verdict"], _flagged(d)) == ("healthy", {})
    [gap] = d["gaps"]
    assert abs(gap["start_s"] - (start - 150.0)) < CHUNK_TOL_S
    assert abs(gap["length_s"] - 360.0) < CHUNK_TOL_S


@pytest.mark.parametrize("chunk", [1, 2, 4, 5, 6])
def test_the_jar_damaged_recording_with_a_chunk_lost_is_judged_as_whole(
    chunk: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A gap away from the impact (chunk 3 holds it) changes nothing: B degraded, bias_jump."""
    damaged = SHIPPED / "jar-damaged"
    rec = tmp_path / "dropped.mcap"
    drop_chunk(damaged / "run.mcap", rec, chunk)
    code, out, err = _doctor(capsys, rec, "--cal", damaged / "cal_true.json", "--json", *SITE)
    assert code == 1, err
    d = json.loads(out)
    assert _flagged(d) == {"B": ("degraded", "bias_jump")}
    assert len(d["gaps"]) == 1


def test_the_shipped_recordings_have_no_gap() -> None:
    """What the golden outputs hold: a whole recording has no gap (the JSON has no ``gaps``)."""
    for name in ("healthy", "jar-damaged"):
        cal = load_calibration(SHIPPED / name / "cal_true.json")
        rec = load_recording(SHIPPED / name / "run.mcap", cal, Reference(), track=False)
        assert [s.gaps for s in rec.streams.values()] == [()]


def test_a_rotating_stretch_does_not_run_across_a_gap() -> None:
    """The circle of the cross-axis magnetometers is fitted per stretch of continuous rotation:
    a gap in the middle of drilling splits the stretch, never joins its two sides."""
    run = simulate_run(short_scenario(9401, impact=False))
    stations = detect_stations(run.samples, STATION_CRITERIA)
    mid = 0.5 * (stations[4].t_end_s + stations[5].t_start_s)
    t = run.samples.t_s
    kept = run.samples.select((t < mid - 5.0) | (t > mid + 5.0))
    whole = diagnose(run.samples, stations, run.tool.calibration(), run.reference)
    spans = [(s.t_start_s, s.t_end_s) for s in whole.swings]
    assert any(a < mid < b for a, b in spans)  # the stretch the gap falls in
    gapped = diagnose(kept, stations, run.tool.calibration(), run.reference)
    [gap] = gapped.gaps
    assert all(s.t_end_s <= gap.start_s or s.t_start_s >= gap.end_s for s in gapped.swings)
    assert len(gapped.swings) == len(whole.swings) + 1
    assert gapped.flagged == whole.flagged == []


def test_the_live_buffer_knows_its_gaps_too() -> None:
    """``diagnose`` finds the gaps in the samples it is given (the live watch's buffer)."""
    run = simulate_run(short_scenario(9402))
    t = run.samples.t_s
    kept: Samples = run.samples.select((t < 100.0) | (t > 130.0))
    stations = detect_stations(kept, STATION_CRITERIA)
    d = diagnose(kept, stations, run.tool.calibration(), run.reference)
    [gap] = d.gaps
    assert gap.start_s == pytest.approx(99.9, abs=0.11)  # the last sample before the cut
    assert gap.end_s == pytest.approx(130.0, abs=0.11)  # the first after
    assert d.to_mapping()["gaps"] == [g.to_mapping() for g in d.gaps]
    assert set(d.sensors) == set(ALL_SENSORS)
