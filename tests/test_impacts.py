"""Impact detection on the shock channel and overflow flags; the doctor's stations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from estimators.core.samples import FLOW, OVERFLOW_BITS, POWER_GOOD, Samples
from estimators.core.stations import StationReading, detect_stations
from estimators.doctor.diagnosis import STATION_CRITERIA, diagnose
from estimators.doctor.impacts import detect_impacts, impacts_from_readings, pinned_channels
from pipeline.sim import FaultSpec, ImpactSpec, simulate_run
from tests.doctor_cases import short_scenario


def _synthetic(n: int = 20000, rate_hz: float = 100.0) -> Samples:
    t = np.arange(n) / rate_hz
    v = np.tile([0.1, 0.2, -3.0, 2.0, 1.0, 1.5], (n, 1))
    shock = np.abs(np.random.default_rng(1).normal(0, 0.5, n))
    status = np.full(n, POWER_GOOD | FLOW, dtype=np.uint16)
    return Samples(t, v, np.full(n, 40.0), shock, status)


def test_jar_impact_in_a_simulated_run_time_peak_duration_saturation() -> None:
    sc = dataclasses.replace(short_scenario(3), impacts=(ImpactSpec(3, peak_g=800.0),))
    run = simulate_run(sc)
    found = detect_impacts(run.samples)
    assert len(found) == 1
    imp, truth = found[0], run.impacts[0]
    assert abs(imp.time_s - truth.time_s) < 0.002
    assert imp.peak_g == pytest.approx(800.0, rel=0.01)
    assert imp.duration_s == pytest.approx(truth.duration_s, abs=0.005)  # three decay times
    assert imp.kind == "jar"
    assert set(imp.saturated) <= {"A", "B", "C"}
    assert imp.saturated
    assert 0.0 < imp.saturated_s < 0.5


def test_drilling_vibration_alone_is_no_impact() -> None:
    run = simulate_run(short_scenario(4, impact=False))
    assert run.samples.shock_g.max() > 1.0  # vibration is there
    assert detect_impacts(run.samples) == []


def test_shocks_close_together_merge_and_small_ones_are_shocks_not_jars() -> None:
    s = _synthetic()
    s.shock_g[5000] = 400.0
    s.shock_g[5020] = 300.0  # 0.2 s later: the same event
    s.shock_g[12000] = 45.0  # a drilling shock
    found = detect_impacts(s)
    assert [(round(i.time_s, 2), i.kind) for i in found] == [(50.0, "jar"), (120.0, "shock")]
    assert found[0].peak_g == 400.0
    assert found[0].t_end_s == pytest.approx(50.2)


def test_overflow_without_a_shock_reading_is_reported_but_a_rail_held_for_long_is_not() -> None:
    s = _synthetic()
    s.status[3000:3010] |= OVERFLOW_BITS["C"]  # 0.1 s: a shock the shock sensor missed
    s.status[8000:9000] |= OVERFLOW_BITS["A"]  # 10 s at the rail: a channel fault
    found = detect_impacts(s)
    assert len(found) == 1
    assert found[0].kind == "saturation"
    assert found[0].saturated == ("C",)
    assert found[0].time_s == pytest.approx(30.0)


def test_a_channel_held_at_its_rail_raises_no_event_when_it_clips_again() -> None:
    """A pinned channel coming off its rail and back (the tool moving) is the same fault, not
    a new saturation event; another channel's short overflow still is one. Live, the channels
    seen pinned before a scan's samples are passed in (``pinned``)."""
    s = _synthetic()
    s.status[3000:3010] |= OVERFLOW_BITS["C"]  # before B is pinned: an event
    s.status[5000:6000] |= OVERFLOW_BITS["B"]  # 10 s at the rail
    for lo in (7000, 9000, 11000):
        s.status[lo : lo + 200] |= OVERFLOW_BITS["B"]  # 2 s each: B back on its rail
    s.status[15000:15010] |= OVERFLOW_BITS["A"]
    found = detect_impacts(s)
    assert [(round(i.time_s, 2), i.saturated) for i in found] == [(30.0, ("C",)), (150.0, ("A",))]
    assert pinned_channels(s) == {"B"}
    later = s.select(s.t_s >= 65.0)
    assert len(detect_impacts(later)) == 4  # alone, B's short clips look like events
    assert [i.saturated for i in detect_impacts(later, pinned=frozenset("B"))] == [("A",)]


def test_rail_voltage_counts_as_saturation_without_status_bits() -> None:
    s = _synthetic()
    s.v[4000:4005, 1] = 12.0
    s.shock_g[4000] = 500.0
    found = detect_impacts(s, rail_v=np.array([12.0, 12.0, 12.0]))
    assert found[0].saturated == ("B",)


def test_impacts_from_station_readings_sit_between_the_stations() -> None:
    readings = [
        StationReading("", 0.0, 60.0, np.ones(6), 40.0, shock_max_g=3.0),
        StationReading("", 360.0, 420.0, np.ones(6), 40.0, shock_max_g=900.0),
    ]
    found = impacts_from_readings(readings)
    assert len(found) == 1
    assert found[0].time_s == pytest.approx(210.0)
    assert found[0].kind == "jar"


def test_the_doctors_stations_match_the_simulators_static_windows() -> None:
    run = simulate_run(short_scenario(5))
    found = detect_stations(run.samples, STATION_CRITERIA)
    assert len(found) == len(run.stations)
    means, _ = run.station_means()
    for st, truth, mean in zip(found, run.stations, means, strict=True):
        assert truth.t_start_s <= st.t_start_s < st.t_end_s <= truth.t_end_s
        assert st.t_end_s - st.t_start_s > 0.8 * (truth.t_end_s - truth.t_start_s - 4.0)
        np.testing.assert_allclose(st.v, mean, atol=2e-4)
        assert st.n_samples > 200
        assert st.v_std is not None
        assert np.all(st.v_std > 0)


def test_a_noisy_channel_does_not_hide_the_stations() -> None:
    run = simulate_run(short_scenario(6, FaultSpec("A", "noisy", 300.0)))
    assert len(detect_stations(run.samples, STATION_CRITERIA)) == len(run.stations)
    assert detect_stations(Samples.empty(), STATION_CRITERIA) == []


def test_a_channel_pinned_at_its_rail_after_the_impact_is_saturated_not_a_longer_impact() -> None:
    run = simulate_run(short_scenario(12))
    s = run.samples
    ti = run.impacts[0].time_s
    after = s.t_s > ti + 0.5
    rail = abs(run.tool.accel.sf[0, 0]) * 4.0
    s.v[after, 0] = rail
    s.status[after] |= OVERFLOW_BITS["A"]
    found = detect_impacts(s)
    assert len(found) == 1
    assert found[0].t_end_s < ti + 1.0
    d = diagnose(s, detect_stations(s, STATION_CRITERIA), run.tool.calibration(), run.reference)
    assert d.flagged == ["A"]
    assert d.sensors["A"].fault == "saturated"
    assert d.sensors["A"].status == "failed"
    assert d.degraded is not None
    assert d.verdict == "degraded"
