"""The simulator's knobs added for drift tracking: additive, and doing what they say."""

from __future__ import annotations

import dataclasses

import numpy as np

from estimators.core.survey import total
from pipeline.sim.readings import drilling_samples, station_readings
from pipeline.sim.run import simulate_run
from pipeline.sim.scenario import ImpactSpec, Scenario

SMALL = Scenario(n_stations=24, drill_s=60.0, station_s=30.0, field_nt=46639.0, dip_deg=49.0)


def test_defaults_leave_the_run_as_it_was() -> None:
    a = simulate_run(SMALL)
    b = simulate_run(dataclasses.replace(SMALL, drift_knot_s=600.0, ref_noise_field_nt=0.0))
    assert np.array_equal(a.samples.v, b.samples.v)


def test_reference_noise_moves_the_stations_only() -> None:
    quiet = simulate_run(SMALL)
    noisy = simulate_run(
        dataclasses.replace(SMALL, ref_noise_field_nt=20.0, ref_noise_dip_deg=0.02)
    )
    dF = np.array([total(s.H)[0] for s in noisy.stations]) - 46639.0
    assert 10.0 < dF.std() < 30.0
    moving = quiet.samples.flow
    assert np.array_equal(quiet.samples.v[moving], noisy.samples.v[moving])


def test_drift_knots_set_how_smooth_the_walk_is() -> None:
    coarse = simulate_run(dataclasses.replace(SMALL, drift_knot_s=600.0))
    fine = simulate_run(dataclasses.replace(SMALL, drift_knot_s=10.0))
    steps = [np.diff(np.array([s.coefficients[4] for s in run.stations])) for run in (coarse, fine)]
    # the same variance over the run; between stations a fine walk is rougher
    assert np.abs(np.diff(steps[1])).mean() > np.abs(np.diff(steps[0])).mean()


def test_station_readings_carry_the_shock_since_the_previous_station() -> None:
    run = simulate_run(dataclasses.replace(SMALL, impacts=(ImpactSpec(5, 900.0),)))
    readings = station_readings(run)
    assert len(readings) == SMALL.n_stations
    assert readings[6].shock_max_g > 500.0
    assert max(r.shock_max_g for k, r in enumerate(readings) if k != 6) < 10.0
    assert readings[3].n_samples == 300
    assert readings[3].seq == 3
    stretches = drilling_samples(run)
    assert len(stretches) == SMALL.n_stations - 1
    assert np.all(stretches[0].flow)
