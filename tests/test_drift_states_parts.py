"""The parts that carry the tracker's optional states (soft iron, reference offsets) and a BHA
change: a restart taken over a BHA change, the clearance stage's tool error, the doctor's
drift evidence.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from estimators.core.survey import wrap_deg
from estimators.doctor.drift_evidence import impact_jumps, tracked_baseline, tracked_before
from estimators.doctor.sensor_judgement import DoctorConfig
from estimators.drift.model import N_STATES, STATE_NAMES, DriftModel
from estimators.drift.tracker import (
    REFERENCE_OFFSET_SIGMA,
    STEEL_BHA_SOFT_IRON_PPM,
    DriftTracker,
    TrackedSurvey,
    TrackerConfig,
)
from estimators.uncertainty import StationAttitudes, sensor_jacobian
from pipeline.commands.doctor import find_impacts
from pipeline.runtime.stages.clearance import sensor_covariance
from pipeline.sim import FaultSpec, simulate_run
from pipeline.sim.interference import TYPICAL_STEEL_BHA, BhaSpec
from pipeline.sim.readings import station_readings
from tests.doctor_cases import short_scenario
from tests.drift_helpers import scenario
from tests.test_doctor_drift import _through_mcap

SOFT = TrackerConfig(soft_iron_prior_ppm=STEEL_BHA_SOFT_IRON_PPM)
SOFT_REF = dataclasses.replace(SOFT, reference_offset_sigma=REFERENCE_OFFSET_SIGMA)
CHANGE_AT = 24
SECOND_BHA = BhaSpec(CHANGE_AT, (0.0, 0.0, -300.0), -3e-3, 5e-4)
RESTART_AT = 20  # a restart from before the BHA change, as a verdict after a jar there gives
STEP = np.zeros(N_STATES)
STEP[STATE_NAMES.index("b_B_mg")] = 4.0
STEP_VAR = np.zeros(N_STATES)
STEP_VAR[STATE_NAMES.index("b_B_mg")] = 0.5**2
# a soft-iron term moves the survey as the scale factors of its axes do, to within the bench
# bias over the axis' earth field: within this share at a station of the simulated run
SOFT_AS_SF_RTOL = 0.02


def _same(a: list[TrackedSurvey], b: list[TrackedSurvey]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ra.x, rb.x)
        np.testing.assert_array_equal(ra.P, rb.P)
        assert ra.status == rb.status


def test_a_restart_taken_again_over_a_bha_change_keeps_it() -> None:
    """A restart from before a BHA change takes the stations since again with the change where
    it was; one told and not yet taken stays for the next station. The oracle: the same restart
    given before the change was told."""
    run = simulate_run(scenario(1, n_stations=30, bha=(TYPICAL_STEEL_BHA, SECOND_BHA)))
    readings = station_readings(run)
    bench = run.tool.calibration()
    t_restart = readings[RESTART_AT].t_start_s - 1.0

    def tracker(restart_after: int, tell_before: int | None = None) -> DriftTracker:
        """Restart once ``restart_after`` stations are in; the change told before station 24
        (``tell_before`` 24), or after station 23 and before the restart (23)."""
        t = DriftTracker(bench, run.reference, SOFT)
        for k, reading in enumerate(readings):
            if k == (tell_before or CHANGE_AT):
                t.new_bha("trip")
            if k == restart_after:
                t.restart(t_restart, STEP, STEP_VAR, "jar")
            t.update(reading)
        return t

    early = tracker(RESTART_AT + 1)  # restarted before the change came
    late = tracker(len(readings) - 1)  # restarted after it, the change among those taken again
    _same(late.history[: len(readings) - 1], early.history[: len(readings) - 1])
    assert late.bha_changes == early.bha_changes
    assert [round(t) for t, _ in late.bha_changes] == [round(readings[CHANGE_AT].t_mid_s)]
    # told, then a restart before the next station: the change stays for that station
    pending = tracker(CHANGE_AT, tell_before=CHANGE_AT)
    _same(pending.history, early.history)
    # withdrawn (zeros): the filter again exactly as it ran
    untouched = DriftTracker(bench, run.reference, SOFT)
    for k, reading in enumerate(readings):
        if k == CHANGE_AT:
            untouched.new_bha("trip")
        untouched.update(reading)
    before = untouched.history
    untouched.restart(t_restart, np.zeros(N_STATES), np.zeros(N_STATES), "withdrawn")
    _same(untouched.history, before)
    assert len(untouched.bha_changes) == 1


def test_the_clearance_tool_error_takes_soft_iron_as_the_scale_factors_it_acts_like() -> None:
    """Against the tracker's own model (finite differences of its survey in a soft-iron
    state), the change of inclination and azimuth :func:`sensor_covariance` gives a soft-iron
    term through the clearance's sensor Jacobian, within SOFT_AS_SF_RTOL."""
    run = simulate_run(scenario(3, n_stations=12, bha=(TYPICAL_STEEL_BHA,)))
    bench, ref = run.tool.calibration(), run.reference
    model = DriftModel(bench, soft_iron=True)
    reading = station_readings(run)[8]
    terms = model.terms(reading.v[None, :], np.array([reading.temp_c]))
    x = np.zeros(model.n_states)
    sv = model.surveys(terms, x)
    att = StationAttitudes.of(
        inc_deg=sv.inc_deg,
        azi_mag_deg=sv.azi_deg,
        gtf_deg=sv.gtf_deg,
        gl_g=sv.gl_g,
        hl_nt=sv.hl_nt,
        dip_deg=sv.dip_deg,
        temp_c=[reading.temp_c],
    )
    J = sensor_jacobian(att, bench, ref.gravity_g).J[0]  # (2, 12)
    for j, sigma_ppm in zip((N_STATES, N_STATES + 1), STEEL_BHA_SOFT_IRON_PPM, strict=True):
        P = np.zeros((model.n_states, model.n_states))
        P[j, j] = sigma_ppm**2
        C = sensor_covariance(P)  # rank one: the soft iron's column in the sensor terms
        k = int(np.argmax(np.diag(C)))
        col = C[:, k] / np.sqrt(C[k, k])  # the 1-sigma soft iron as sensor terms (+ sign)
        predicted = np.degrees(J @ col)
        dx = np.zeros(model.n_states)
        dx[j] = sigma_ppm
        moved = model.surveys(terms, x + dx)
        actual = np.array(
            [moved.inc_deg[0] - sv.inc_deg[0], wrap_deg(moved.azi_deg[0] - sv.azi_deg[0])]
        )
        assert np.abs(actual).max() > 1e-3  # the soft iron moves this survey
        np.testing.assert_allclose(predicted, actual, rtol=SOFT_AS_SF_RTOL, atol=1e-9)
    # the core states alone: the plain unit scaling, nothing else
    P12 = np.diag(np.arange(1.0, N_STATES + 1))
    scale = np.array([1e-3] * 3 + [1.0] * 3 + [1e-6] * 6)
    np.testing.assert_array_equal(sensor_covariance(P12), scale[:, None] * P12 * scale[None, :])


@pytest.mark.parametrize("config", [SOFT, SOFT_REF], ids=["soft iron", "soft iron, references"])
def test_the_doctor_takes_a_tracker_with_the_optional_states(
    config: TrackerConfig, tmp_path: Path
) -> None:
    """A jar breaks B (+9 mg) on a run with a steel BHA: the doctor's jump across the impact,
    from a tracker with the optional states, is the simulated change; the tracked calibration
    folds the soft iron in; the baseline is what that tracker accounts for."""
    size = 0.009
    sc = dataclasses.replace(
        short_scenario(8301, FaultSpec("B", "bias_jump", size)), bha=(TYPICAL_STEEL_BHA,)
    )
    run = simulate_run(sc)
    stream = _through_mcap(run, tmp_path)
    cal, ref = run.tool.calibration(), run.reference
    impacts = find_impacts(stream, cal, DoctorConfig())
    tracker = DriftTracker(cal, ref, config)
    for st in sorted(stream.stations, key=lambda s: s.t_start_s):
        tracker.update(st)
    history = tracker.history
    assert history[0].x.size == config.n_states
    (jump,) = impact_jumps(history, cal, ref, stream.stations, impacts)
    k = jump.names.index("B_B")
    assert abs(jump.jump[k] - size) < 3 * jump.sigma[k]
    assert abs(jump.jump[k]) > 3 * jump.sigma[k]
    state = tracked_before(history, cal, impacts[0].time_s)
    assert state is not None
    rec = next(r for r in reversed(history) if r.station.t_end_s < impacts[0].time_s)
    model = DriftModel(cal, soft_iron=True, reference_offsets=config is SOFT_REF)
    assert state.calibration.mag is not None
    np.testing.assert_array_equal(
        state.calibration.mag.sf, model.corrected(rec.x).require("mag").sf
    )
    base = tracked_baseline(history, cal, ref, stream.stations, impacts)
    assert base.shape == (len(stream.stations), 3)
    assert np.all(np.isfinite(base))
