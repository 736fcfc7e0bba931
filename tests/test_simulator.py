"""The simulated tool: seeded, within its sheets, and its truth agrees with its raw data."""

from __future__ import annotations

import argparse
import dataclasses
import re

import numpy as np
import pytest

from estimators.core.calibration import Calibration
from estimators.core.samples import FLOW, OVERFLOW_BITS
from estimators.core.sensor_model import TriadCoefficients
from estimators.core.sheets import SHEETS
from estimators.core.survey import compute_surveys, wrap_deg
from pipeline.cli import build_parser
from pipeline.sim import (
    FaultSpec,
    ImpactSpec,
    InterferenceSpec,
    Scenario,
    simulate_run,
    simulate_stand,
    stand_grid,
)
from pipeline.sim.args import add_scenario_args, scenario_from_args
from pipeline.sim.run import SimulatedRun, scenario_reference
from pipeline.sim.tool import draw_tool

SMALL = Scenario(n_stations=6, drill_s=120.0, station_s=40.0)


def _station_cal(run: SimulatedRun, k: int) -> Calibration:
    c = run.stations[k].coefficients
    return Calibration(
        TriadCoefficients.from_vector("accel", c[:30]),
        TriadCoefficients.from_vector("mag", c[30:]),
        run.tool.T_C,
    )


def _survey_with_truth(run: SimulatedRun) -> tuple[np.ndarray, np.ndarray]:
    v, temp = run.station_means()
    inc_err, azi_err = [], []
    for k, st in enumerate(run.stations):
        cal = _station_cal(run, k)
        sv = compute_surveys(
            cal.gravity(v[k : k + 1, :3], temp[k : k + 1]),
            cal.field(v[k : k + 1, 3:], temp[k : k + 1]),
        )
        inc_err.append(sv.inc_deg[0] - st.inc_deg)
        azi_err.append(wrap_deg(sv.azi_deg[0] - st.azi_deg))
    return np.array(inc_err), np.array(azi_err)


def test_seeded_and_deterministic() -> None:
    a, b = simulate_run(SMALL), simulate_run(SMALL)
    assert np.array_equal(a.samples.v, b.samples.v)
    assert np.array_equal(a.samples.t_s, b.samples.t_s)
    c = simulate_run(dataclasses.replace(SMALL, seed=2))
    assert not np.array_equal(a.samples.v[:100], c.samples.v[:100])


@pytest.mark.parametrize("seed", range(20))
def test_tool_drawn_within_its_sheets(seed: int) -> None:
    tool = draw_tool(seed)
    for coeffs in (tool.accel, tool.mag):
        sheet = SHEETS[coeffs.kind]
        sf = coeffs.sf[:, 0]
        assert np.all(np.abs(sf / sheet.sf_nominal - 1) <= sheet.sf_tolerance)
        assert np.all(np.abs(coeffs.bias[:, 0]) <= sheet.bias_max)
        assert np.all(np.abs(coeffs.m) <= sheet.alignment_max_rad)
        assert np.all(np.abs(coeffs.sf[:, 1] / sf) <= sheet.sf_tempco_max)
        assert np.all(np.abs(coeffs.bias[:, 1]) <= sheet.bias_tempco_max)


def test_stations_are_still_and_pumps_off_drilling_is_not() -> None:
    run = simulate_run(SMALL)
    s = run.samples
    for k in range(len(run.stations)):
        m = run.station_mask(k)
        assert not np.any(s.status[m] & FLOW)
        assert s.v[m, :3].std(axis=0).max() < 0.01  # volts: still, only sensor noise
    drilling = (s.status & FLOW) != 0
    assert drilling.sum() > 0.5 * len(s)
    assert s.v[drilling, :3].std(axis=0).min() > 0.1  # vibration and rotation
    assert np.all(np.diff(s.t_s) > 0)


def test_temperature_rises_with_depth() -> None:
    run = simulate_run(Scenario())
    temps = [st.temp_c for st in run.stations]
    assert temps[-1] - temps[0] > 15.0
    assert min(temps) > 20.0
    assert max(temps) < 90.0


def test_truth_coefficients_explain_the_raw_data_with_drift() -> None:
    run = simulate_run(Scenario())
    inc_err, azi_err = _survey_with_truth(run)
    assert np.abs(inc_err).max() < 0.002
    assert np.abs(azi_err).max() < 0.02
    c = np.array([st.coefficients for st in run.stations])
    bias_a = c[:, 4]  # B_A
    assert 1e-4 < np.ptp(bias_a) < 1e-2  # a few mG of drift over the run
    still = simulate_run(Scenario().without_drift())
    c0 = np.array([st.coefficients for st in still.stations])
    assert np.array_equal(c0.min(axis=0), c0.max(axis=0))


def test_jar_impact_saturates_and_is_sampled_fast() -> None:
    sc = dataclasses.replace(SMALL, impacts=(ImpactSpec(2, peak_g=1500.0),))
    run = simulate_run(sc)
    s = run.samples
    ti = run.impacts[0].time_s
    k = int(np.argmax(s.shock_g))
    assert abs(s.t_s[k] - ti) < 0.002
    assert s.shock_g[k] == pytest.approx(1500.0, rel=0.01)
    near = np.abs(s.t_s - ti) < 0.9
    assert np.median(np.diff(s.t_s[near])) == pytest.approx(1e-3)
    overflow = np.zeros(len(s), dtype=bool)
    for sensor in "ABC":
        overflow |= (s.status & OVERFLOW_BITS[sensor]) != 0
    assert overflow[near].any()
    assert not overflow[~near].any()
    assert np.abs(s.v[near, :3]).max() == pytest.approx(
        np.abs(run.tool.accel.sf[:, 0]).max() * SHEETS["accel"].range, rel=0.05
    )


@pytest.mark.parametrize(
    ("kind", "size"),
    [("bias_jump", 0.01), ("scale_change", 0.02), ("stuck", 0.0), ("dead", 0.0), ("noisy", 30.0)],
)
def test_faults_take_effect_at_the_impact(kind: str, size: float) -> None:
    sc = dataclasses.replace(SMALL, impacts=(ImpactSpec(2),), fault=FaultSpec("B", kind, size))  # type: ignore[arg-type]
    run = simulate_run(sc)
    healthy = simulate_run(dataclasses.replace(SMALL, impacts=(ImpactSpec(2),)))
    s, h = run.samples, healthy.samples
    assert run.fault_time_s == run.impacts[0].time_s
    before = s.t_s < run.impacts[0].time_s
    assert np.array_equal(s.v[before], h.v[before])
    late = run.station_mask(len(run.stations) - 1)
    b = s.v[late, 1]
    if kind == "dead":
        assert np.all(b == 0.0)
    elif kind == "stuck":
        assert np.ptp(b) == 0.0
        assert b[0] != 0.0
    elif kind == "noisy":
        assert b.std() > 10 * h.v[late, 1].std()
    else:
        inc_err, _ = _survey_with_truth(run)
        assert np.abs(inc_err).max() < 0.002  # the truth records the fault as coefficients
        jumped = run.stations[-1].coefficients - healthy.stations[-1].coefficients
        index = 8 + 4 if kind == "bias_jump" else 8
        assert jumped[index] == pytest.approx(
            size if kind == "bias_jump" else healthy.stations[-1].coefficients[8] * size, rel=1e-6
        )


def test_interference_shows_in_total_field_at_its_stations_only() -> None:
    sc = dataclasses.replace(SMALL, interference=(InterferenceSpec((3,), (0.0, 2500.0, 1000.0)),))
    run = simulate_run(sc)
    v, temp = run.station_means()
    cal = run.tool.calibration()
    hl = compute_surveys(cal.gravity(v[:, :3], temp), cal.field(v[:, 3:], temp)).hl_nt
    assert run.reference.field_nt is not None
    dev = np.abs(hl - run.reference.field_nt)
    assert dev[3] > 500
    assert np.delete(dev, 3).max() < 300
    assert run.stations[3].interference


def test_stand_rows_reproduce_gravity_and_tilt() -> None:
    tool = draw_tool(5)
    ref = scenario_reference(Scenario())
    rows = simulate_stand(tool, stand_grid(), ref, noise_g=0.0, noise_nt=0.0)
    assert len(rows) == 4 * 12 * 6
    cal = tool.calibration()
    sv = compute_surveys(
        cal.gravity(rows.v[:, :3], rows.temp_c), cal.field(rows.v[:, 3:], rows.temp_c)
    )
    np.testing.assert_allclose(sv.inc_deg, rows.tilt_deg, atol=1e-9)
    np.testing.assert_allclose(sv.gl_g, 1.0, atol=1e-12)
    assert ref.field_nt is not None
    np.testing.assert_allclose(sv.hl_nt, ref.field_nt, rtol=1e-12)


@pytest.mark.parametrize(
    "flags",
    [
        [],
        ["--seed", "7", "--serial", "5101", "--stations", "9", "--no-drift"],
        ["--station-s", "45", "--drill-s", "120", "--impact-after", "2", "--impact-after", "5"],
        ["--impact-after", "3", "--impact-peak", "600", "--fault", "b:bias_jump:0.004"],
    ],
)
def test_simulate_and_monitor_read_the_same_scenario_from_the_same_flags(flags: list[str]) -> None:
    """One set of flag definitions (``add_scenario_args``): the same defaults, the same parse."""
    simulate = build_parser(["simulate"]).parse_args(["simulate", "-o", "out", *flags])
    monitor = build_parser(["monitor"]).parse_args(["monitor", *flags])
    assert scenario_from_args(simulate) == scenario_from_args(monitor)
    if not flags:
        assert scenario_from_args(simulate) == Scenario()


def test_every_scenario_flag_says_its_unit_or_kind() -> None:
    parser = argparse.ArgumentParser()
    add_scenario_args(parser)
    helps = {a.option_strings[0]: a.help or "" for a in parser._actions if a.option_strings}
    del helps["-h"]
    assert helps["--station-s"].count(", s ") == 1
    assert helps["--drill-s"].count(", s ") == 1
    assert ", g " in helps["--impact-peak"]
    assert "g or nT" in helps["--fault"]
    for flag in ("--seed", "--serial", "--stations", "--impact-after", "--no-drift"):
        assert re.search(r"\((integer|count|station index|no drift)", helps[flag]), flag
