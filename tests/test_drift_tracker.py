"""Drift tracking on simulated runs: issue 5's acceptance points, each with its numbers.

Every run is the simulator's raw samples made into station readings (and rotating-stretch
circles) exactly as the runtime will, scored against the simulator's truth.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, cast

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix
from scipy.stats import chi2

from estimators.core.reference import Reference, Tolerances, qc_flags
from estimators.core.samples import OVERFLOW_BITS
from estimators.core.sensor_model import FloatArray
from estimators.core.survey import compute_surveys
from estimators.drift.model import (
    N_STATES,
    DriftModel,
    axis_noise,
    process_noise,
    reference_vector,
)
from estimators.drift.rotation_circle import RotationReading
from estimators.drift.tracker import (
    STATE_NAMES,
    TRACKED_COLUMNS,
    DriftTracker,
    TrackedSurvey,
    TrackerConfig,
    observed_mask,
)
from estimators.errors import ReferenceValueError
from pipeline.sim.readings import station_readings
from pipeline.sim.run import SimulatedRun, simulate_run
from pipeline.sim.scenario import FaultSpec, ImpactSpec, InterferenceSpec
from tests.drift_helpers import (
    Tracked,
    matched_scenario,
    perturbed,
    prior_draw,
    rms,
    scenario,
    track,
    truth_states,
)

Report = Callable[[str], None]

ACCURACY_SEEDS = range(1, 9)
CONSISTENCY_RUNS = 50
MAX_AZI_RATIO = 0.5  # filtered / bench-only azimuth error RMS (issue 5)
MAX_INC_RATIO = 0.75
NEES_IN_BAND_MIN = 0.90
BATCH_SIGMAS = 2.0


@pytest.fixture(scope="module")
def default_runs() -> dict[int, SimulatedRun]:
    """The simulator's default run (48 stations, 2-60 deg, 5 h of drift) for several seeds."""
    return {seed: simulate_run(scenario(seed)) for seed in ACCURACY_SEEDS}


def _pooled(runs: list[Tracked], which: str) -> tuple[float, float]:
    inc = np.concatenate([t.errors(which)[0] for t in runs])
    azi = np.concatenate([t.errors(which)[1] for t in runs])
    return rms(inc), rms(azi)


@pytest.mark.parametrize("bench_kind", ["exact", "perturbed"])
def test_filtered_and_smoothed_errors_against_bench_only(
    default_runs: dict[int, SimulatedRun], bench_kind: str, report: Report
) -> None:
    """Acceptance 1: azimuth <= 0.5x, inclination <= 0.75x bench-only; RTS lower still.

    'exact': the bench solution is the tool's truth at the start, only in-run drift is wrong.
    'perturbed': the bench solution is also off by a draw from the tracker's prior.
    Pooled over the seeds' 8 x 48 stations (one run's ratio is shown beside it).
    """
    runs: list[Tracked] = []
    for seed, run in default_runs.items():
        bench = run.tool.calibration()
        if bench_kind == "perturbed":
            bench = perturbed(bench, prior_draw(seed))
        runs.append(track(run, bench))
    report(f"drift accuracy, {bench_kind} bench, RMS error deg (inc | azi):")
    report("  seed  bench-only      filtered        smoothed        ratio f (inc, azi)")
    for seed, t in zip(default_runs, runs, strict=True):
        (bi, ba), (fi, fa), (si, sa) = (
            (rms(a), rms(b)) for a, b in (t.errors(w) for w in ("bench", "filtered", "smoothed"))
        )
        report(
            f"  {seed:4d}  {bi:.3f} | {ba:.3f}   {fi:.3f} | {fa:.3f}   {si:.3f} | {sa:.3f}"
            f"   {fi / bi:.2f}, {fa / ba:.2f}"
        )
    (bi, ba), (fi, fa), (si, sa) = (_pooled(runs, w) for w in ("bench", "filtered", "smoothed"))
    report(
        f"  pooled bench {bi:.3f} | {ba:.3f}; filtered {fi:.3f} | {fa:.3f} "
        f"(x{fi / bi:.2f} | x{fa / ba:.2f}); smoothed {si:.3f} | {sa:.3f} "
        f"(x{si / bi:.2f} | x{sa / ba:.2f})"
    )
    assert fa <= MAX_AZI_RATIO * ba
    assert fi <= MAX_INC_RATIO * bi
    assert sa < fa
    assert si < fi
    for t in runs:
        assert all(r.status == "accepted" for r in t.filtered)


def test_rotating_stretch_statistics_help(
    default_runs: dict[int, SimulatedRun], report: Report
) -> None:
    """The optional measurement, shown by numbers: stations only against stations + circles."""
    with_rot = [track(run) for run in default_runs.values()]
    without = [track(run, rotation=False) for run in default_runs.values()]
    (bi, ba), (wi, wa), (oi, oa) = (
        _pooled(with_rot, "bench"),
        _pooled(with_rot, "filtered"),
        _pooled(without, "filtered"),
    )
    _, wsa = _pooled(with_rot, "smoothed")
    _, osa = _pooled(without, "smoothed")
    n_rot = sum(len(t.rotations) for t in with_rot)
    report(
        f"rotating-stretch circles ({n_rot} over {len(with_rot)} runs): filtered azimuth "
        f"x{oa / ba:.2f} of bench-only from stations alone, x{wa / ba:.2f} with the circles "
        f"(smoothed x{osa / ba:.2f} -> x{wsa / ba:.2f}); inclination x{oi / bi:.2f} -> "
        f"x{wi / bi:.2f}"
    )
    assert wa < 0.9 * oa
    assert wsa < 0.9 * osa
    assert all(r.status == "accepted" for t in with_rot for r in t.rotations)


def test_consistency_over_50_seeded_runs(report: Report) -> None:
    """Acceptance 2: NEES of the observed states in its 95 % band >= 90 %, mean NIS in band.

    Short runs (20 s stations, 30 s stretches) whose truth is the filter's model: the sheets'
    random walk, the sheets' reading noise, references varying by the tracker's R, and a bench
    solution off by a draw from the prior.
    """
    nis: list[float] = []
    in_band: list[bool] = []
    in_band_all: list[bool] = []
    dofs: list[int] = []
    for seed in range(CONSISTENCY_RUNS):
        run = simulate_run(matched_scenario(seed))
        bench = perturbed(run.tool.calibration(), prior_draw(seed))
        t = track(run, bench, circle_floor_nt=0.0, smooth=False)  # the simulator has no whirl
        truth = truth_states(run, bench)
        for rec, x_true in zip(t.filtered, truth, strict=True):
            nis.append(rec.nis)
            err = rec.x - x_true
            mask = observed_mask(rec)
            dof = int(mask.sum())
            if dof:
                q = float(err[mask] @ np.linalg.solve(rec.P[np.ix_(mask, mask)], err[mask]))
                lo, hi = np.asarray(chi2.ppf([0.025, 0.975], dof))
                in_band.append(bool(lo <= q <= hi))
                dofs.append(dof)
            q_all = float(err @ np.linalg.solve(rec.P, err))
            lo, hi = np.asarray(chi2.ppf([0.025, 0.975], N_STATES))
            in_band_all.append(bool(lo <= q_all <= hi))
    n = len(nis)
    nis_lo, nis_hi = np.asarray(chi2.ppf([0.025, 0.975], 3 * n)) / n
    frac, frac_all, mean_nis = np.mean(in_band), np.mean(in_band_all), float(np.mean(nis))
    report(
        f"consistency over {CONSISTENCY_RUNS} runs, {n} stations: NEES of the observed states "
        f"(mean {np.mean(dofs):.1f} of 12) in its 95 % band {100 * frac:.1f} % of stations "
        f"(all 12 states: {100 * frac_all:.1f} %); mean NIS {mean_nis:.3f} in "
        f"[{nis_lo:.3f}, {nis_hi:.3f}]"
    )
    assert frac >= NEES_IN_BAND_MIN
    assert nis_lo <= mean_nis <= nis_hi


INTERFERENCE = InterferenceSpec((20, 21, 22), (2000.0, 1500.0, 2000.0))


def test_interference_zone_is_rejected_and_the_filter_recovers(
    default_runs: dict[int, SimulatedRun], report: Report
) -> None:
    """Acceptance 3a: a few thousand nT for three stations: gated out, recorded, recovered."""
    seed = 3
    clean = track(default_runs[seed])
    run = simulate_run(scenario(seed, interference=(INTERFERENCE,)))
    t = track(run)
    zone = list(INTERFERENCE.stations)
    for k in zone:
        rec = t.filtered[k]
        assert rec.status == "rejected"
        assert rec.reason.startswith("NIS ")
        c = rec.corrected  # the survey is still there, and QC flags it
        assert qc_flags(c.gl_g, c.hl_nt, c.dip_deg, run.reference, Tolerances())["hl"][0]
        assert np.isfinite(c.azi_deg[0])
    # nothing learnt from the zone's stations (the circles between them are clean and count)
    for k in zone:
        np.testing.assert_array_equal(t.filtered[k].x, _state_before(t, t.filtered[k].time_s))
    after = range(zone[-1] + 1, 48)
    assert all(t.filtered[k].accepted for k in after)
    _, azi = t.errors("filtered")
    _, azi_clean = clean.errors("filtered")
    after_rms, clean_rms = rms(azi[list(after)]), rms(azi_clean[list(after)])
    report(
        "interference (2000, 1500, 2000) nT N/E/D at stations 20-22: NIS "
        + ", ".join(f"{t.filtered[k].nis:.0f}" for k in zone)
        + f" (gate {chi2.ppf(0.99, 3):.2f}); azimuth error RMS after the zone {after_rms:.3f} deg"
        f" against {clean_rms:.3f} deg without interference"
    )
    assert after_rms <= clean_rms + 0.02
    # the smoother does not pull the zone back in
    for k in zone:
        assert t.smoothed[k].status == "rejected"


def _state_before(t: Tracked, time_s: float) -> FloatArray:
    """The filter's state after its last measurement before ``time_s``."""
    steps = [(r.time_s, r.x) for r in t.filtered] + [(r.time_s, r.x) for r in t.rotations]
    return max((s for s in steps if s[0] < time_s), key=lambda s: s[0])[1]


def test_jar_impact_freezes_learning_across_it(report: Report) -> None:
    """Acceptance 3b: the station after a 1000 g jar learns nothing; learning resumes after."""
    t = track(simulate_run(scenario(2, impacts=(ImpactSpec(20, 1000.0),))))
    frozen = t.filtered[21]
    assert frozen.station.shock_max_g > 500.0
    assert frozen.status == "frozen"
    assert "shock of 1000 g" in frozen.reason
    before = t.filtered[20]
    # the stretch with the impact is a slide in the simulator; no circle may sneak in either
    assert not [r for r in t.rotations if before.time_s < r.time_s < frozen.time_s]
    np.testing.assert_array_equal(frozen.x, before.x)
    dt = frozen.time_s - before.time_s
    np.testing.assert_allclose(frozen.P - before.P, process_noise(dt), rtol=1e-9, atol=1e-12)
    assert all(r.accepted for r in t.filtered[22:])
    assert all(r.accepted for r in t.filtered[:21])
    _, azi = t.errors("filtered")
    report(
        f"jar impact of 1000 g after station 20: station 21 {frozen.status} "
        f"('{frozen.reason}'), state held; azimuth error RMS after it {rms(azi[22:]):.3f} deg"
    )


def test_a_shock_that_damaged_a_sensor_is_not_learnt_as_drift() -> None:
    """With a 5 mG bias jump at the impact: frozen, then gated until the gate reopens."""
    sc = scenario(2, impacts=(ImpactSpec(20, 1000.0),), fault=FaultSpec("B", "bias_jump", 0.005))
    t = track(simulate_run(sc))
    assert t.filtered[21].status == "frozen"
    np.testing.assert_array_equal(t.filtered[21].x, t.filtered[20].x)
    rejected = [r for r in t.filtered[22:] if r.status == "rejected"]
    assert len(rejected) >= 3
    assert all(r.reason.startswith("NIS ") for r in rejected)


def test_saturated_unreadable_and_out_of_order_stations_are_recorded_not_learnt(
    default_runs: dict[int, SimulatedRun],
) -> None:
    readings = station_readings(default_runs[1])[:6]
    tracker = DriftTracker(default_runs[1].tool.calibration(), default_runs[1].reference)
    for r in readings[:3]:
        tracker.update(r)
    x = tracker.x.copy()
    clipped = dataclasses.replace(readings[3], status=readings[3].status | OVERFLOW_BITS["A"])
    rec = tracker.update(clipped)
    assert rec.status == "rejected"
    assert rec.reason == "saturated (A overflow)"
    np.testing.assert_array_equal(tracker.x, x)
    dead = dataclasses.replace(readings[4], v=np.where(np.arange(6) == 4, np.nan, readings[4].v))
    rec = tracker.update(dead)
    assert rec.status == "rejected"
    assert rec.reason == "no usable reading from Y"
    late = tracker.update(readings[1])
    assert late.status == "rejected"
    assert late.reason.startswith("out of order")
    other = tracker.update(dataclasses.replace(readings[5], stream="tool-2"))
    assert other.reason == "stream 'tool-2' is not this tracker's ''"
    assert tracker.update(readings[5]).accepted
    np.testing.assert_array_equal(tracker.x, tracker.history[-1].x)
    smoothed = tracker.smooth()
    assert [r.status for r in smoothed] == [r.status for r in tracker.history]
    assert smoothed[3].smoothed  # rejected, but on the filter's time line
    for k in (4, 5, 6):
        assert smoothed[k] is tracker.history[k]  # never entered the filter: as it was
    assert smoothed[7].smoothed


def test_states_the_geometry_does_not_observe_are_held(report: Report) -> None:
    """Near vertical the lateral accelerometers carry no gravity: their SFs are held exactly.

    A held state is a Schmidt consider state: not moved, its variance the prior plus the
    process noise exactly, never reduced by a measurement it does not see.
    """
    sc = scenario(1, n_stations=24, inc_start_deg=0.0, inc_end_deg=2.0)
    run = simulate_run(sc)
    held = track(run)
    loose = track(run, config=TrackerConfig(consider_fraction=0.0))
    lateral_sf = [STATE_NAMES.index("sf_A_ppm"), STATE_NAMES.index("sf_B_ppm")]
    p0 = np.asarray(TrackerConfig().prior_sigma)[lateral_sf] ** 2
    t0 = held.filtered[0].time_s
    for rec in held.filtered:
        assert {"sf_A_ppm", "sf_B_ppm"} <= set(rec.inhibited)
        assert np.all(rec.x[lateral_sf] == 0.0)
        open_loop = p0 + process_noise(rec.time_s - t0).diagonal()[lateral_sf]
        np.testing.assert_allclose(rec.sigma[lateral_sf] ** 2, open_loop, rtol=1e-9)
    wander = np.abs(np.array([r.x[lateral_sf] for r in loose.filtered])).max()
    report(
        f"near vertical (0-2 deg, 24 stations): lateral accelerometer SFs held at 0 ppm; "
        f"left free they move up to {wander:.1f} ppm on correlations alone"
    )
    assert wander > 1.0
    # and they are learnt once the hole builds
    built = track(simulate_run(scenario(1)))
    late = built.filtered[32:]
    assert np.mean([("sf_A_ppm" in r.inhibited) for r in late]) < 0.2


def test_covariance_stays_symmetric_positive_definite() -> None:
    sc = scenario(4, impacts=(ImpactSpec(10, 800.0),), interference=(INTERFERENCE,))
    t = track(simulate_run(sc))
    for rec in t.filtered + t.smoothed:
        assert np.array_equal(rec.P, rec.P.T)
        np.linalg.cholesky(rec.P)
    assert t.tracker.repairs == 0


def test_gate_reopens_after_a_lock_out(
    default_runs: dict[int, SimulatedRun], report: Report
) -> None:
    """A bench solution far outside its prior: rejected, then taken with P scaled, converged."""
    run = default_runs[5]
    e = np.zeros(N_STATES)
    e[STATE_NAMES.index("b_C_mg")] = 6.0  # 15 sigma of the prior
    bench = perturbed(run.tool.calibration(), e)
    t = track(run, bench)
    statuses = [r.status for r in t.filtered]
    limit = TrackerConfig().reopen_after_rejections
    assert statuses[:limit] == ["rejected"] * limit
    reopened = t.filtered[limit]
    assert reopened.accepted
    assert reopened.reason.startswith(f"gate reopened after {limit} consecutive rejections")
    truth = truth_states(run, bench)
    k = STATE_NAMES.index("b_C_mg")
    err = abs(t.filtered[-1].x[k] - truth[-1, k])
    report(
        f"lock-out: bench C bias off by 6 mG, stations 0-{limit - 1} rejected, "
        f"'{reopened.reason}'; final C bias error {err:.2f} mG (sigma "
        f"{t.filtered[-1].sigma[k]:.2f})"
    )
    assert err < 3 * t.filtered[-1].sigma[k]
    assert np.mean([s == "accepted" for s in statuses[limit:]]) > 0.9


def _station_whitening(tr: DriftTracker, recs: list[TrackedSurvey]) -> FloatArray:
    """Per accepted station, the inverse Cholesky factor of its measurement covariance: the
    readings' own scatter through the model, plus the references'."""
    model, cfg = tr.model, tr.config
    v = np.array([r.station.v for r in recs])
    temp = np.array([r.station.temp_c for r in recs])
    J_u = model.axes_jacobian(model.terms(v, temp), np.zeros(N_STATES))
    W_st = []
    for j, r in enumerate(recs):
        assert r.station.v_std is not None
        one = model.terms(v[j : j + 1], temp[j : j + 1])
        su = axis_noise(one, r.station.v_std[None], r.station.n_samples)
        R = J_u[j] @ np.diag(su[0] ** 2) @ J_u[j].T + cfg.reference_sigma.R()
        W_st.append(np.linalg.inv(np.linalg.cholesky(R)))
    return np.array(W_st)


def _circle_rows(
    tr: DriftTracker, rots: list[RotationReading]
) -> tuple[list[FloatArray], list[FloatArray]]:
    """Per accepted rotating stretch, the circle centre's Jacobian in the state and its
    whitening."""
    M = np.eye(3) - tr.model.mag.m
    H_rot: list[FloatArray] = []
    W_rot: list[FloatArray] = []
    for rd in rots:
        H = np.zeros((2, N_STATES))
        H[:, 3:6] = M[:2]
        H[:, 9:12] = M[:2] * rd.lever_nt * 1e-6
        H_rot.append(H)
        W_rot.append(np.linalg.inv(np.linalg.cholesky(rd.centre_cov)))
    return H_rot, W_rot


def _batch_fit(t: Tracked) -> tuple[FloatArray, FloatArray, list[int]]:
    """The whole run as one nonlinear least-squares problem (scipy), independent of the filter.

    Unknowns: the state at every measurement time. Residuals, each whitened: the prior on the
    first, the random-walk increments, every accepted station's [G_L, H_L, dip] against the
    references, every accepted circle's centre. Returns the states, their 1-sigma from
    ``(J^T J)^-1`` and the indices of the stations among the times.
    """
    tr = t.tracker
    model, cfg = tr.model, tr.config
    items: list[tuple[float, str, int]] = [
        (r.time_s, "station", i) for i, r in enumerate(t.filtered)
    ]
    items += [(r.time_s, "rotation", i) for i, r in enumerate(t.rotations)]
    items.sort()
    n = len(items)
    st_k = [k for k, it in enumerate(items) if it[1] == "station"]
    acc_k = [k for k in st_k if t.filtered[items[k][2]].accepted]
    rot_k = [k for k, it in enumerate(items) if it[1] == "rotation"]
    rot_k = [k for k in rot_k if t.rotations[items[k][2]].status == "accepted"]
    recs = [t.filtered[items[k][2]] for k in acc_k]
    v = np.array([r.station.v for r in recs])
    temp = np.array([r.station.temp_c for r in recs])
    terms = model.terms(v, temp)
    W = _station_whitening(tr, recs)
    rots = [t.rotations[items[k][2]].reading for k in rot_k]
    H_rot, W_rot = _circle_rows(tr, rots)
    times = np.array([it[0] for it in items])
    q = np.array([np.diag(process_noise(dt, cfg.walk())) for dt in np.diff(times)])
    W0 = np.diag(1.0 / np.asarray(cfg.prior_sigma))
    z_ref = reference_vector(tr.reference)

    def residuals(p: FloatArray) -> FloatArray:
        X = p.reshape(n, N_STATES)
        y = z_ref - model.measure(terms, X[acc_k])
        parts = [W0 @ X[0], ((X[1:] - X[:-1]) / np.sqrt(q)).ravel()]
        parts.append(np.einsum("kij,kj->ki", W, y).ravel())
        parts += [
            w @ (rd.centre_nt - H @ X[k])
            for H, w, rd, k in zip(H_rot, W_rot, rots, rot_k, strict=True)
        ]
        return np.concatenate(parts)

    m = residuals(np.zeros(n * N_STATES)).size
    sparsity = lil_matrix((m, n * N_STATES), dtype=np.int8)
    sparsity[:N_STATES, :N_STATES] = 1
    row = N_STATES
    for k in range(n - 1):
        for i in range(N_STATES):
            sparsity[row, k * N_STATES + i] = sparsity[row, (k + 1) * N_STATES + i] = 1
            row += 1
    for rows, ks in ((3, acc_k), (2, rot_k)):
        for k in ks:
            sparsity[row : row + rows, k * N_STATES : (k + 1) * N_STATES] = 1
            row += rows
    sol = least_squares(
        residuals, np.zeros(n * N_STATES), jac_sparsity=sparsity, x_scale="jac", xtol=1e-10
    )
    J = np.asarray(cast(Any, sol.jac).toarray())
    sigma = np.sqrt(np.diag(np.linalg.inv(J.T @ J))).reshape(n, N_STATES)
    return sol.x.reshape(n, N_STATES), sigma, st_k


def test_smoothed_state_agrees_with_a_batch_least_squares_fit(
    default_runs: dict[int, SimulatedRun], report: Report
) -> None:
    """Acceptance 4: the RTS final state within 2 sigma of the batch multi-station solution."""
    t = track(default_runs[1])
    X_batch, sigma_batch, st_k = _batch_fit(t)
    x_s = np.array([r.x for r in t.smoothed])
    z = (x_s - X_batch[st_k]) / sigma_batch[st_k]
    report(
        f"batch least squares (scipy, {X_batch.size} unknowns) against RTS: final state "
        f"within {np.abs(z[-1]).max():.3f} sigma of the batch (all stations: "
        f"{np.abs(z).max():.3f} sigma at worst)"
    )
    assert np.all(np.abs(z[-1]) <= BATCH_SIGMAS)
    # and the 1-sigma agree: both are the posterior of the same problem
    np.testing.assert_allclose(t.smoothed[-1].sigma, sigma_batch[st_k[-1]], rtol=0.1)


def test_state_rows_carry_the_tracked_columns_and_the_solution_its_vectors(
    default_runs: dict[int, SimulatedRun],
) -> None:
    run = default_runs[2]
    t = track(run)
    rec = t.smoothed[30]
    row = rec.state_row()
    assert tuple(row) == TRACKED_COLUMNS
    assert row["drift"] == "accepted"
    assert row["b_X_nt_sigma"] == rec.sigma[3]
    assert row["sf_Z_ppm"] == rec.x[11]
    # the corrected solution is that of its own vectors, which are the corrected calibration's
    c = rec.corrected
    assert len(c) == 1
    again = compute_surveys(c.G, c.H)
    assert again.inc_deg[0] == c.inc_deg[0]
    assert again.dip_deg[0] == c.dip_deg[0]
    cal = DriftModel(run.tool.calibration()).corrected(rec.x)
    st = rec.station
    rounding_g, rounding_nt = 1e-14, 1e-9  # two paths through one sensor model: rounding only
    G, H = cal.gravity(st.v[None, :3], [st.temp_c]), cal.field(st.v[None, 3:], [st.temp_c])
    np.testing.assert_allclose(c.G, G, rtol=0, atol=rounding_g)
    np.testing.assert_allclose(c.H, H, rtol=0, atol=rounding_nt)


def test_hold_and_resume() -> None:
    run = simulate_run(scenario(1, n_stations=6))
    readings = station_readings(run)
    tracker = DriftTracker(run.tool.calibration(), run.reference)
    tracker.update(readings[0])
    tracker.hold("doctor: sensor B under review")
    rec = tracker.update(readings[1])
    assert rec.status == "frozen"
    assert rec.reason == "learning held: doctor: sensor B under review"
    tracker.resume()
    assert tracker.update(readings[2]).accepted
    cal = tracker.calibration()
    assert cal.extra["source"] == "bench calibration + tracked drift"


def test_no_field_reference_and_a_bad_prior_are_clear_errors() -> None:
    bench = simulate_run(scenario(1, n_stations=2)).tool.calibration()
    with pytest.raises(ReferenceValueError, match="field reference"):
        DriftTracker(bench, Reference())
    ref = Reference(1.0, 46639.0, 49.0)
    with pytest.raises(ValueError, match="positive definite"):
        DriftTracker(bench, ref, P0=-np.eye(N_STATES))
    tracker = DriftTracker(bench, ref, P0=np.eye(N_STATES) * 4.0)
    np.testing.assert_array_equal(tracker.P, np.eye(N_STATES) * 4.0)
