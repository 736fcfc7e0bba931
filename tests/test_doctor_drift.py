"""What the drift tracker gives the doctor (estimators.doctor.drift_evidence): the jump across an
impact, the baseline the residual fit judges against, and the tracked calibration the degraded
survey starts from, on recordings through the runtime."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import ALL_SENSORS
from estimators.core.stations import StationReading
from estimators.core.survey import compute_surveys, wrap_deg
from estimators.doctor.drift_evidence import drift_inputs, impact_jumps, tracked_baseline
from estimators.doctor.fault_fit import CoefficientJumps
from estimators.doctor.sensor_judgement import DoctorConfig
from estimators.drift.model import DriftModel
from pipeline.commands.doctor import find_impacts, judge
from pipeline.runtime.recording import StreamRecording, load_recording
from pipeline.sim import FaultSpec, ImpactSpec, Scenario, simulate_run
from pipeline.sim.can_outputs import write_mcap
from pipeline.sim.run import SimulatedRun
from tests.doctor_cases import short_scenario


def _through_mcap(run: SimulatedRun, folder: Path) -> StreamRecording:
    path = write_mcap(run, folder)[0]
    rec = load_recording(path, run.tool.calibration(), run.reference)
    return rec.streams["can0"]


@pytest.mark.parametrize(("sensor", "size"), [("B", 0.009), ("X", -1500.0)])
def test_the_jump_across_the_impact_is_the_simulated_change(
    sensor: str, size: float, tmp_path: Path
) -> None:
    run = simulate_run(short_scenario(8301, FaultSpec(sensor, "bias_jump", size)))
    stream = _through_mcap(run, tmp_path)
    assert stream.tracker is not None
    cal = run.tool.calibration()
    impacts = find_impacts(stream, cal, DoctorConfig())
    (jump,) = impact_jumps(stream.tracker.history, cal, run.reference, stream.stations, impacts)
    assert jump.t_s == pytest.approx(run.impacts[0].time_s, abs=0.01)
    k = jump.names.index(f"B_{sensor}")
    assert abs(jump.jump[k] - size) < 3 * jump.sigma[k]
    assert abs(jump.jump[k]) > 3 * jump.sigma[k]  # a change the jump alone sees
    # the other biases did not jump
    others = [jump.names.index(f"B_{s}") for s in ALL_SENSORS if s != sensor]
    assert np.all(np.abs(jump.jump[others]) < 4 * jump.sigma[others])
    # a sensor found broken leaves the block
    assert f"B_{sensor}" not in jump.without({sensor}).names
    assert len(jump.without({sensor}).names) == len(jump.names) - 2


def test_the_baseline_is_what_the_tracker_accounts_for(tmp_path: Path) -> None:
    run = simulate_run(short_scenario(8302, FaultSpec("A", "bias_jump", 0.009)))
    stream = _through_mcap(run, tmp_path)
    assert stream.tracker is not None
    cal, ref = run.tool.calibration(), run.reference
    history = stream.tracker.history
    impacts = find_impacts(stream, cal, DoctorConfig())
    base = tracked_baseline(history, cal, ref, stream.stations, impacts)
    assert base.shape == (len(stream.stations), 3)
    t0 = impacts[0].time_s

    def residuals(c: Calibration, st: StationReading) -> np.ndarray:
        sv = compute_surveys(
            c.gravity(st.v[None, :3], [st.temp_c]), c.field(st.v[None, 3:], [st.temp_c])
        )
        return np.array([sv.gl_g[0] - 1.0, sv.hl_nt[0] - ref.field_nt, sv.dip_deg[0] - ref.dip_deg])

    model = DriftModel(cal)
    by_start = {r.station.t_start_s: r for r in history}
    before = [r for r in history if r.station.t_end_s < t0]
    for k, st in enumerate(stream.stations):
        # before the impact: the tracker's state at that very station; after it: the state
        # at the last station before the impact, so the baseline does not absorb the change
        rec = by_start[st.t_start_s] if st.t_end_s < t0 else before[-1]
        want = residuals(cal, st) - residuals(model.corrected(rec.x), st)
        np.testing.assert_allclose(base[k], want, atol=1e-9)
    after = np.array([s.t_start_s > t0 for s in stream.stations])
    assert after.sum() == 6
    assert np.abs(base[after, 0]).max() < 2e-3  # the tracked drift, far below the 9 mg change
    # nothing to offer: zeros, and no inputs without a field reference
    np.testing.assert_array_equal(tracked_baseline([], cal, ref, stream.stations, impacts), 0.0)
    no_field = Reference(1.0)
    assert drift_inputs(history, cal, no_field, stream.stations, impacts).evidence == ()


def test_the_degraded_survey_starts_from_the_tracked_calibration_on_a_long_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A 5-hour run, Y dead after station 36 of 48: from the bench calibration the drift of
    the other sensors since the start is only bounded (few stations are within the limits);
    tracked, it is known, and the survey without Y meets the limits at every station."""
    sc = dataclasses.replace(
        Scenario(), seed=517, impacts=(ImpactSpec(36),), fault=FaultSpec("Y", "dead")
    )
    run = simulate_run(sc)
    stream = _through_mcap(run, tmp_path)
    cal, ref = run.tool.calibration(), run.reference
    rows = {}
    for drift in (False, True):
        d = judge(stream, cal, ref, drift=drift)
        g = d.degraded
        assert g is not None
        assert g.sensor == "Y"
        truth_t = np.array([s.t_mid_s for s in run.stations])
        k = [int(np.argmin(np.abs(truth_t - d.station_t_s[i]))) for i in d.degraded_stations]
        inc_err = np.abs(g.inc_deg - [run.stations[i].inc_deg for i in k])
        azi_err = np.abs(wrap_deg(g.azi_deg - np.array([run.stations[i].azi_deg for i in k])))
        w = g.within_limits
        # where it says the limits are met (drift since included), they are
        assert np.all(inc_err[w] <= 0.2)
        assert np.all(azi_err[w] <= 1.0)
        assert all(r for r, ok in zip(g.reasons, w, strict=True) if not ok)
        rows[drift] = (int(w.sum()), len(w), float(azi_err.max()), float(inc_err.max()))
    with capsys.disabled():
        for drift, (n_w, n, azi, inc) in rows.items():
            print(
                f"\nlong run, Y dead, survey without Y from the "
                f"{'tracked' if drift else 'bench'} calibration: within the limits at {n_w}/{n}"
                f" stations, max |azi err| {azi:.3f} deg, max |inc err| {inc:.3f} deg"
            )
    assert rows[True][0] == rows[True][1]
    assert rows[False][0] <= rows[True][0] // 2
    assert rows[True][2] < rows[False][2]


def test_coefficient_jumps_left_out_for_a_broken_sensor_keep_their_order() -> None:
    j = CoefficientJumps(("B_A", "SF_A", "B_X", "m_XY"), np.arange(4.0), np.ones(4), 5.0)
    kept = j.without({"X"})
    assert kept.names == ("B_A", "SF_A")
    np.testing.assert_array_equal(kept.jump, [0.0, 1.0])
    assert kept.t_s == 5.0
