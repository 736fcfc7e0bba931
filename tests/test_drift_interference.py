"""Drillstring interference (issue 16): soft-iron states, a BHA change, batch MSA, the goals.

Every run is the simulator's raw samples made into station readings (and rotating-stretch
circles) as the runtime makes them, scored against the simulator's truth; ratios are against
the bench calibration alone on the same readings, as in ``tests/test_drift_tracker.py``.

The azimuth goals the tracker misses are set against a bound (``_bound``): the best linear
estimator of the drift over the whole run, told what the tracker knows and then more
(``Oracle``), which says how much of what is missing the readings hold at all. A second shot
at another toolface near vertical (``SECOND_SHOT_BELOW_DEG``) gives the readings what they
lacked: with it the healthy runs meet the azimuth goals, and the bound takes the pairs too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from scipy.interpolate import CubicSpline
from scipy.stats import chi2

from estimators.core.calibration import Calibration
from estimators.core.samples import FLOW, Samples
from estimators.core.sensor_model import SIGN, FloatArray
from estimators.core.survey import compute_surveys, wrap_deg
from estimators.drift.model import (
    BIAS_SCALE,
    GL_SCALE,
    N_MEASUREMENTS,
    N_STATES,
    SF_SCALE,
    DriftModel,
    StationTerms,
    axis_noise,
    measurement_R,
    reference_vector,
)
from estimators.drift.msa import msa_runs
from estimators.drift.rotation_circle import RotationReading, rotation_reading
from estimators.drift.second_shot import N_PAIR, shot_pair
from estimators.drift.short_collar import short_collar_surveys
from estimators.drift.tracker import (
    DRIFT_RATE_TAU_S,
    REFERENCE_OFFSET_SIGMA,
    STEEL_BHA_SOFT_IRON_PPM,
    DriftTracker,
    TrackerConfig,
)
from pipeline.sim.interference import TYPICAL_STEEL_BHA, BhaSpec
from pipeline.sim.readings import drilling_samples, station_readings
from pipeline.sim.run import SimulatedRun, simulate_run
from pipeline.sim.scenario import Scenario
from tests.drift_helpers import (
    DECLINATION_DEG,
    DIP_DEG,
    FIELD_NT,
    Tracked,
    matched_scenario,
    nees_in_band,
    nis_band,
    perturbed,
    prior_draw,
    rms,
    scenario,
    track,
    truth_states,
)

Report = Callable[[str], None]

SEEDS = range(1, 9)
SOFT = TrackerConfig(soft_iron_prior_ppm=STEEL_BHA_SOFT_IRON_PPM)
# issue 16's goals, RMS error against the bench calibration alone (pooled and worst run)
LIVE_AZI, LIVE_INC = 0.3, 0.5
SMOOTH_AZI, SMOOTH_INC = 0.2, 0.4
STEEL_AZI_AFTER_DEG, SETTLE_STATIONS = 0.1, 10  # azimuth RMS after the first ten stations
CONSISTENCY_RUNS = 30
NEES_IN_BAND_MIN = 0.90
JACOBIAN_RTOL = 1e-5  # central differences of a smooth map, steps of 1 state unit
FOLD_ATOL_DEG = 1e-9  # the corrected calibration against the model: the same maths
# a second shot at another toolface at the stations below this inclination (the first 11 of 48)
SECOND_SHOT_BELOW_DEG = 15.0
# a second BHA from station 24: reversed soft iron, opposite hard iron (a trip, a new string)
BHA_CHANGE_AT = 24
SECOND_BHA = BhaSpec(BHA_CHANGE_AT, (0.0, 0.0, -300.0), -3e-3, 5e-4)


SECOND_SHOT = "healthy, second shot"
# the same runs tracked with drift rates (estimators.drift.model.DriftProcess), the smoother
# drift process the simulator's is closer to
RATES = dataclasses.replace(SOFT, drift_rate_tau_s=DRIFT_RATE_TAU_S)
HEALTHY_RATES, SECOND_SHOT_RATES = "healthy, drift rates", "healthy, second shot, drift rates"


@pytest.fixture(scope="module")
def tracked() -> dict[str, list[Tracked]]:
    """Healthy runs and runs with a typical steel BHA, tracked with soft-iron states; healthy
    runs with a second shot near vertical (``SECOND_SHOT_BELOW_DEG``); the healthy ones again
    with drift rates."""
    shot = {"second_shot_below_deg": SECOND_SHOT_BELOW_DEG}
    cases: dict[str, tuple[dict[str, Any], TrackerConfig]] = {
        "healthy": ({}, SOFT),
        "steel BHA": ({"bha": (TYPICAL_STEEL_BHA,)}, SOFT),
        SECOND_SHOT: (shot, SOFT),
        HEALTHY_RATES: ({}, RATES),
        SECOND_SHOT_RATES: (shot, RATES),
    }
    runs: dict[str, SimulatedRun] = {}
    out: dict[str, list[Tracked]] = {}
    for name, (knobs, config) in cases.items():
        made = []
        for seed in SEEDS:
            key = f"{sorted(knobs.items())!r} {seed}"  # a run made once, tracked either way
            if key not in runs:
                runs[key] = simulate_run(scenario(seed, **knobs))
            made.append(track(runs[key], config=config))
        out[name] = made
    return out


@dataclasses.dataclass(frozen=True)
class Scores:
    """Ratios to the bench-only error, pooled over runs and of the worst run."""

    live_inc: tuple[float, float]
    live_azi: tuple[float, float]
    smooth_inc: tuple[float, float]
    smooth_azi: tuple[float, float]
    azi_after_deg: tuple[tuple[float, float], tuple[float, float]]  # (live, smoothed) x 2


def _scores(runs: list[Tracked]) -> Scores:
    def errors(which: str) -> tuple[list[FloatArray], list[FloatArray]]:
        pairs = [t.errors(which) for t in runs]
        return [p[0] for p in pairs], [p[1] for p in pairs]

    (bi, ba), (fi, fa), (si, sa) = (errors(w) for w in ("bench", "filtered", "smoothed"))

    def after(est: list[FloatArray]) -> tuple[float, float]:
        late = [e[SETTLE_STATIONS:] for e in est]
        return rms(np.concatenate(late)), max(rms(e) for e in late)

    return Scores(
        _ratio(fi, bi), _ratio(fa, ba), _ratio(si, bi), _ratio(sa, ba), (after(fa), after(sa))
    )


def _ratio(est: list[FloatArray], bench: list[FloatArray]) -> tuple[float, float]:
    """RMS error against the bench-only error's: pooled over the runs, and the worst run's."""
    pooled = rms(np.concatenate(est)) / rms(np.concatenate(bench))
    return pooled, max(rms(e) / rms(b) for e, b in zip(est, bench, strict=True))


def _table(name: str, runs: list[Tracked], report: Report) -> Scores:
    report(f"{name}, {len(runs)} runs of 48 stations, soft-iron tracker, RMS error deg:")
    report("  seed  bench inc | azi   live x inc, azi   smoothed x inc, azi   azi after 10 l | s")
    for t in runs:
        (bi, ba), (fi, fa), (si, sa) = (t.errors(w) for w in ("bench", "filtered", "smoothed"))
        report(
            f"  {t.run.scenario.seed:4d}  {rms(bi):.3f} | {rms(ba):.3f}"
            f"   {rms(fi) / rms(bi):.2f}, {rms(fa) / rms(ba):.2f}"
            f"          {rms(si) / rms(bi):.2f}, {rms(sa) / rms(ba):.2f}"
            f"          {rms(fa[SETTLE_STATIONS:]):.3f} | {rms(sa[SETTLE_STATIONS:]):.3f}"
        )
    s = _scores(runs)
    (la, lw), (sa_, sw) = s.azi_after_deg
    report(
        f"  pooled (worst run): live inc x{s.live_inc[0]:.2f} ({s.live_inc[1]:.2f}), azi "
        f"x{s.live_azi[0]:.2f} ({s.live_azi[1]:.2f}); smoothed inc x{s.smooth_inc[0]:.2f} "
        f"({s.smooth_inc[1]:.2f}), azi x{s.smooth_azi[0]:.2f} ({s.smooth_azi[1]:.2f}); "
        f"azimuth after {SETTLE_STATIONS} stations live {la:.3f} ({lw:.3f}) deg, smoothed "
        f"{sa_:.3f} ({sw:.3f}) deg"
    )
    return s


def test_accuracy_against_bench_only_healthy_and_with_a_steel_bha(
    tracked: dict[str, list[Tracked]], report: Report
) -> None:
    """Issue 16's goals that the tracker meets.

    Inclination live <= 0.5x and smoothed <= 0.4x on both kinds of run, pooled and on the worst
    run; with a steel BHA the azimuth goals pooled (live <= 0.3x, smoothed <= 0.2x) and 0.1 deg
    RMS after ten stations, pooled and on the worst run. Not met: the azimuth ratios of the
    healthy runs and of the worst steel-BHA run (``test_azimuth_goals_not_met``).
    """
    scores = {name: _table(name, tracked[name], report) for name in ("healthy", "steel BHA")}
    for s in scores.values():
        assert max(s.live_inc) <= LIVE_INC
        assert max(s.smooth_inc) <= SMOOTH_INC
    steel = scores["steel BHA"]
    assert steel.live_azi[0] <= LIVE_AZI
    assert steel.smooth_azi[0] <= SMOOTH_AZI
    for pooled, worst in steel.azi_after_deg:
        assert max(pooled, worst) <= STEEL_AZI_AFTER_DEG
    for name in scores:
        assert all(r.accepted for t in tracked[name] for r in t.filtered)


@pytest.mark.xfail(
    strict=True,
    reason="not met, and on healthy runs beyond what the readings hold: the tracker reaches "
    "0.40x live (worst run 0.60x) and 0.28x smoothed (0.66x) on healthy runs, 0.17x (0.35x) "
    "and 0.12x (0.23x) with a steel BHA, what the best estimator knowing what it knows reaches; "
    "one told the simulator's drift process, the exact start and the exact noise still leaves "
    "the worst healthy run at 0.47x live: the lateral accelerometer bias walks 0.32 mG between "
    "stations, its right-side part is not seen at a station, and near vertical it moves the "
    "azimuth by cot(inc) (1.6 deg per mG at 2 deg): test_the_healthy_azimuth_goals_are_beyond_"
    "what_the_readings_hold; a second shot at another toolface near vertical meets them: "
    "test_the_azimuth_goals_are_met_with_a_second_shot_near_vertical",
)
@pytest.mark.parametrize("case", ["healthy", "steel BHA"])
def test_azimuth_goals_not_met(tracked: dict[str, list[Tracked]], case: str) -> None:
    """Issue 16: live azimuth <= 0.3x and smoothed <= 0.2x the bench-only error, pooled and
    on the worst run."""
    s = _scores(tracked[case])
    assert max(s.live_azi) <= LIVE_AZI
    assert max(s.smooth_azi) <= SMOOTH_AZI


@dataclasses.dataclass(frozen=True)
class Oracle:
    """What the bound's estimator is told beyond what the tracker is (each False: as the tracker).

    Attributes
    ----------
    drift_process : the simulator's own drift process (a cubic spline through random-walk knots
        ``drift_knot_s`` apart, its end-of-run figures) instead of the sheets' random walk
    exact_start : the sensors' deviation at the first station (zero: the bench is the tool's truth
        at the start) instead of the ISCWSA prior; a BHA's hard and soft iron stay unknown
    exact_noise : each reading's own scatter without the sheets' floor, and references without
        the station-to-station variation the simulator does not have
    accel_circles : the lateral accelerometers' centre over each rotating stretch as one more
        measurement, with its noise (drilling vibration)
    """

    drift_process: bool = False
    exact_start: bool = False
    exact_noise: bool = False
    accel_circles: bool = False


TELLS_ALL = Oracle(True, True, True, True)
# the batch estimator told what the tracker knows is the tracker (but for its linearisation,
# gating and consider states): their pooled azimuth ratios agree to this fraction
BOUND_REPRODUCES_TRACKER_RTOL = 0.05
PRIOR_KNOWN_FRACTION = 1e-3  # exact_start: the prior's 1-sigma shrunk by this


def _drift_covariance(
    run: SimulatedRun, t_s: FloatArray, walk: FloatArray, oracle: Oracle
) -> FloatArray:
    """``Cov(x_i(t_a), x_i(t_b))`` of the drift of each core state, ``(N_STATES, T, T)``, less
    the deviation at the start: the sheets' random walk from the first time (the tracker's
    model), or the simulator's spline through random-walk knots from t = 0."""
    if not oracle.drift_process:
        dt_h = (t_s - t_s.min()) / 3600.0
        return np.asarray(walk[:, None, None] ** 2 * np.minimum.outer(dt_h, dt_h))
    sc = run.scenario
    knots = np.arange(0.0, sc.duration_s + sc.drift_knot_s, sc.drift_knot_s)
    k = np.arange(knots.size)
    walk_cov = np.minimum.outer(k, k) * (sc.drift_knot_s / knots[-1])  # unit end-of-run sigma
    basis = CubicSpline(knots, np.eye(knots.size), axis=0)(t_s)  # the spline is linear in knots
    end = np.array(
        [sc.drift_accel_bias_g / BIAS_SCALE[0]] * 3
        + [sc.drift_mag_bias_nt] * 3
        + [sc.drift_accel_sf / SF_SCALE] * 3
        + [sc.drift_mag_sf / SF_SCALE] * 3
    )
    return np.asarray(end[:, None, None] ** 2 * (basis @ walk_cov @ basis.T)[None])


def _accel_circle(samples: Samples, bench: Calibration) -> tuple[FloatArray, FloatArray]:
    """The lateral accelerometers' centre over a rotating stretch, mG, and its covariance: a
    least-squares fit of ``c + a cos(tf) + b sin(tf)`` to each lateral axis, the toolface from
    the magnetometers, the noise from the residual (drilling vibration)."""
    keep = (samples.status & FLOW) != 0
    G = GL_SCALE * bench.gravity(samples.v[keep, :3], samples.temp_c[keep])
    H = bench.field(samples.v[keep, 3:], samples.temp_c[keep])
    tf = np.arctan2(-H[:, 1], H[:, 0])
    A = np.column_stack([np.ones(tf.size), np.cos(tf), np.sin(tf)])
    fit, *_ = np.linalg.lstsq(A, G[:, :2], rcond=None)
    resid = G[:, :2] - A @ fit
    var = resid.var(axis=0, ddof=3) * np.linalg.inv(A.T @ A)[0, 0]
    return np.asarray(fit[0]), np.diag(var)


# one measurement of the bound: its time, its rows over the whole (state, time) vector, y, R
_Row = tuple[float, FloatArray, FloatArray, FloatArray]


def _prior(t: Tracked, times: FloatArray, oracle: Oracle) -> FloatArray:
    """The prior covariance of every state at every time, state-major ``(n T, n T)``: the start
    (the tracker's prior, or known) plus the drift; the soft iron constant."""
    cfg, n, T = t.tracker.config, t.tracker.model.n_states, times.size
    p0 = cfg.prior() ** 2
    if oracle.exact_start:
        p0[:N_STATES] = (PRIOR_KNOWN_FRACTION * cfg.prior()[:N_STATES]) ** 2
    drift = _drift_covariance(t.run, times, cfg.walk()[:N_STATES], oracle)
    Sigma = np.zeros((n * T, n * T))
    for i in range(n):
        block = slice(i * T, (i + 1) * T)
        Sigma[block, block] = p0[i] + (drift[i] if i < N_STATES else 0.0)
    return Sigma


def _station_rows(
    t: Tracked, times: FloatArray, truth: FloatArray, terms: StationTerms, oracle: Oracle
) -> list[_Row]:
    """G_L, H_L and dip of every station, linearised at the truth, with the tracker's ``R`` (or
    the reading's own scatter and exact references)."""
    model, cfg, n, T = t.tracker.model, t.tracker.config, t.tracker.model.n_states, times.size
    h, Hx, J_u = model.linearise(terms, truth)
    z_ref = reference_vector(t.run.reference)
    R_ref = np.zeros((3, 3)) if oracle.exact_noise else cfg.reference_sigma.R()
    rows: list[_Row] = []
    for k in range(len(t.filtered)):
        A = np.zeros((3, n * T))
        A[:, k + T * np.arange(n)] = Hx[k]
        y = z_ref - h[k] + Hx[k] @ truth[k]
        R = measurement_R(J_u[k], _sigma_u(t, terms, k, oracle), R_ref)
        rows.append((times[k], A, y, R))
    return rows


def _sigma_u(t: Tracked, terms: StationTerms, k: int, oracle: Oracle) -> FloatArray:
    """Station ``k``'s axis noise: the tracker's, or with ``exact_noise`` its own scatter."""
    s = t.filtered[k].station
    if oracle.exact_noise:
        return np.asarray(np.asarray(s.v_std) / np.abs(terms.sf_star[k]) / np.sqrt(s.n_samples))
    return np.asarray(axis_noise(terms, np.asarray(s.v_std)[None, :], s.n_samples)[k])


def _pair_rows(
    t: Tracked,
    times: FloatArray,
    truth: FloatArray,
    terms: StationTerms,
    oracle: Oracle,
    stations: list[_Row],
) -> list[_Row]:
    """Each second shot the tracker took with its first: its difference from the first
    (``estimators.drift.second_shot``: G_L, H_L, dip, inclination and azimuth), each shot's
    states at its own time (no drift between them to allow for), linearised at the truth, in
    place of its own station row (``stations``, one per station); made independent of the
    first shot's station row, which the first shot's readings enter too (their part the
    station row explains taken out)."""
    model, n, T = t.tracker.model, t.tracker.model.n_states, times.size
    rows: list[_Row] = []
    for k2 in sorted(p.second for p in t.tracker.second_shots if p.status == "accepted"):
        k1 = k2 - 1
        sigma = (_sigma_u(t, terms, k1, oracle), _sigma_u(t, terms, k2, oracle))
        one = [
            StationTerms(terms.v[[k]], terms.sf_star[[k]], terms.bias_star[[k]]) for k in (k1, k2)
        ]
        pair = shot_pair(model, one[0], one[1], (truth[k1], truth[k2]), sigma)
        A = np.zeros((N_PAIR, n * T))
        A[:, k2 + T * np.arange(n)] = pair.J2
        A[:, k1 + T * np.arange(n)] = -pair.J1
        y = -pair.h + pair.J2 @ truth[k2] - pair.J1 @ truth[k1]
        _, A1, y1, R1 = stations[k1]
        # the station row's noise is -(J_u n_1 + ref), the pair's -(J_u,2 n_2 - J_u,1 n_1)
        M = np.linalg.solve(
            R1, -(pair.J_u1 @ np.diag(sigma[0] ** 2) @ pair.J_u1[:N_MEASUREMENTS].T).T
        ).T
        rows.append((times[k2], A - M @ A1, y - M @ y1, pair.R - M @ R1 @ M.T))
    return rows


def _circle_rows(
    t: Tracked, times: FloatArray, rots: list[RotationReading], oracle: Oracle
) -> list[_Row]:
    """The magnetometer circle of every rotating stretch, and with ``accel_circles`` the
    accelerometers' centre over the same stretch."""
    n, T, K = t.tracker.model.n_states, times.size, len(t.filtered)
    M_a = SIGN["accel"][:, None] * (np.eye(3) - t.bench.require("accel").m)
    H_a = np.zeros((2, n))
    H_a[:, :3] = -M_a[:2]  # a bias deviation moves the bench's G by -D (I - m) b
    stretches = drilling_samples(t.run)
    rows: list[_Row] = []
    for j, rot in enumerate(rots):
        k = K + j
        measured = [(rot.jacobian(t.tracker.model.mag.m, n), rot.centre_nt, rot.centre_cov)]
        if oracle.accel_circles:
            stretch = next(s for s in stretches if s.t_s[0] <= rot.t_mid_s <= s.t_s[-1])
            measured.append((H_a, *_accel_circle(stretch, t.bench)))
        for H, y, R in measured:
            A = np.zeros((2, n * T))
            A[:, k + T * np.arange(n)] = H
            rows.append((times[k], A, y, R))
    return rows


def _bound(t: Tracked, oracle: Oracle) -> tuple[FloatArray, FloatArray]:
    """Azimuth errors (deg) per station of the best linear estimator of the drift from every
    reading of the run, causal (each station from the readings up to it) and over the whole
    run: the Gaussian posterior mean of all states at all measurement times at once,
    linearised at the truth, its prior the start and the drift process (``_prior``), its
    measurements the stations' G_L, H_L and dip and the circles."""
    model, run = t.tracker.model, t.run
    n, K = model.n_states, len(t.filtered)
    truth = truth_states(run, t.bench)
    if run.scenario.bha:
        truth = _bha_truth(run, truth)
    truth = np.pad(truth, ((0, 0), (0, n - truth.shape[1])))
    rots = [r.reading for r in t.rotations if r.status == "accepted"]
    times = np.array([r.time_s for r in t.filtered] + [r.t_mid_s for r in rots])
    stations = [r.station for r in t.filtered]
    terms = model.terms(np.array([s.v for s in stations]), np.array([s.temp_c for s in stations]))
    stations_rows = _station_rows(t, times, truth, terms, oracle)
    pairs = _pair_rows(t, times, truth, terms, oracle, stations_rows)
    paired = {p.second for p in t.tracker.second_shots if p.status == "accepted"}
    rows = [r for k, r in enumerate(stations_rows) if k not in paired]
    rows += _circle_rows(t, times, rots, oracle) + pairs
    rows.sort(key=lambda r: r[0])
    t_row = np.concatenate([np.full(r[2].size, r[0]) for r in rows])
    A = np.concatenate([r[1] for r in rows])
    y = np.concatenate([r[2] for r in rows])
    SA = _prior(t, times, oracle) @ A.T
    S = A @ SA + scipy.linalg.block_diag(*[r[3] for r in rows])
    # in time order the Cholesky factor of the first m rows is the first m rows of the whole
    # one's: x_k = SA_k S_m^-1 y_m = (L^-1 SA_k^T)[:m]^T (L^-1 y)[:m] for every prefix m at once
    L = np.linalg.cholesky(S)
    w = scipy.linalg.solve_triangular(L, y, lower=True)
    at = np.array([k + times.size * np.arange(n) for k in range(K)])  # each station's states
    Z = scipy.linalg.solve_triangular(L, SA[at.ravel()].T, lower=True).reshape(-1, K, n)
    used = np.searchsorted(t_row, times[:K], side="right")  # the rows up to each station
    X_live = np.array([Z[: used[k], k].T @ w[: used[k]] for k in range(K)])
    X_smoothed = np.einsum("mkn,m->kn", Z, w)
    azi_t = np.array([st.azi_deg for st in run.stations])
    errors = [wrap_deg(model.surveys(terms, X).azi_deg - azi_t) for X in (X_live, X_smoothed)]
    return errors[0][t.last_shots], errors[1][t.last_shots]


BoundRatios = tuple[tuple[float, float], tuple[float, float]]
BOUND_ORACLES: dict[str, Oracle] = {
    "told what the tracker knows": Oracle(),
    "+ the simulator's drift process": Oracle(drift_process=True),
    "+ the exact start": Oracle(drift_process=True, exact_start=True),
    "+ the exact noise": Oracle(drift_process=True, exact_start=True, exact_noise=True),
    "+ accelerometer circles": TELLS_ALL,
}
ACCEL_CIRCLES_RTOL = 0.02  # what the accelerometers' circles may change the bound by
EARLY_STATIONS = 5  # the first stations, 2 to 7 deg inclination


BoundErrors = list[tuple[FloatArray, FloatArray]]


@pytest.fixture(scope="module")
def bounds(tracked: dict[str, list[Tracked]]) -> Callable[[str, Oracle], BoundErrors]:
    """``bounds(case, oracle)``: the bound's live and smoothed azimuth errors on each tracked
    run, each computed once."""
    done: dict[tuple[str, Oracle], BoundErrors] = {}

    def get(case: str, oracle: Oracle) -> BoundErrors:
        if (case, oracle) not in done:
            done[case, oracle] = [_bound(t, oracle) for t in tracked[case]]
        return done[case, oracle]

    return get


def _bound_ratios(runs: list[Tracked], errors: BoundErrors) -> BoundRatios:
    """The bound's azimuth ratios to the bench-only error (pooled, worst run): live, smoothed."""
    bench = [t.errors("bench")[1] for t in runs]
    return _ratio([e[0] for e in errors], bench), _ratio([e[1] for e in errors], bench)


def test_the_oracles_drift_process_is_the_simulators(tracked: dict[str, list[Tracked]]) -> None:
    """The bound's ``drift_process`` covariance holds the simulator's true drift: each state's
    path over the stations lies in its span (the spline's knots), and whitened by it the path is
    chi-square distributed with as many degrees of freedom as the span has dimensions."""
    q, dof, off_span = 0.0, 0, 0.0
    for t in tracked["healthy"]:
        run = t.run
        x = truth_states(run, t.bench)
        t_s = np.array([st.t_mid_s for st in run.stations])
        cov = _drift_covariance(run, t_s, SOFT.walk()[:N_STATES], Oracle(drift_process=True))
        for i in range(N_STATES):
            w, V = np.linalg.eigh(cov[i])
            span = w > 1e-9 * w.max()
            q += float(np.sum((V[:, span].T @ x[:, i]) ** 2 / w[span]))
            dof += int(span.sum())
            off_span = max(off_span, float(np.linalg.norm(V[:, ~span].T @ x[:, i])))
    lo, hi = np.asarray(chi2.ppf([0.025, 0.975], dof))
    assert lo <= q <= hi
    assert off_span <= 1e-9 * dof


@pytest.mark.parametrize("case", ["healthy", "steel BHA", SECOND_SHOT])
def test_the_bound_told_what_the_tracker_knows_is_the_tracker(
    tracked: dict[str, list[Tracked]],
    bounds: Callable[[str, Oracle], BoundErrors],
    case: str,
    report: Report,
) -> None:
    """The batch estimator with the tracker's own model (the sheets' walk, the ISCWSA start,
    its R) reaches the tracker's azimuth ratios: the tracker loses nothing to its being a
    filter, and the bound's machinery is right."""
    s = _scores(tracked[case])
    live, smoothed = _bound_ratios(tracked[case], bounds(case, Oracle()))
    report(
        f"{case}: the bound told what the tracker knows, azimuth x{live[0]:.3f} ({live[1]:.3f}) "
        f"live, x{smoothed[0]:.3f} ({smoothed[1]:.3f}) smoothed; the tracker x"
        f"{s.live_azi[0]:.3f} ({s.live_azi[1]:.3f}), x{s.smooth_azi[0]:.3f} ({s.smooth_azi[1]:.3f})"
    )
    for ours, best in ((s.live_azi, live), (s.smooth_azi, smoothed)):
        np.testing.assert_allclose(ours, best, rtol=BOUND_REPRODUCES_TRACKER_RTOL)


def test_the_healthy_azimuth_goals_are_beyond_what_the_readings_hold(
    tracked: dict[str, list[Tracked]],
    bounds: Callable[[str, Oracle], BoundErrors],
    report: Report,
) -> None:
    """Issue 16's azimuth goals against the best linear estimator told more and more: on
    healthy runs even one told the simulator's drift process, the exact start and the exact
    noise, with the accelerometers' circles besides, misses the worst run's live goal.

    Why: the first stations are near vertical, where a lateral accelerometer bias moves the
    azimuth by about cot(inc) mrad per mG. The bias walks 0.32 mG between stations (the
    sheets' 1 mG/sqrt(h) over six minutes); at a station G_L sees its high-side part and dip
    the part toward magnetic north, beside the magnetometers' errors, never its right-side
    part, which only a station at another toolface shows; and the circles of the
    accelerometers are drowned in drilling vibration (5.5 mG a stretch against that walk).
    """
    runs = tracked["healthy"]
    rows = {
        name: _bound_ratios(runs, bounds("healthy", oracle))
        for name, oracle in BOUND_ORACLES.items()
    }
    report("healthy runs, the best linear estimator's azimuth x bench-only, pooled (worst run):")
    for name, (live, smoothed) in rows.items():
        report(
            f"  {name:34s} live x{live[0]:.3f} ({live[1]:.3f}), smoothed x{smoothed[0]:.3f} "
            f"({smoothed[1]:.3f})"
        )
    model = runs[0].tracker.model
    first = runs[0].filtered[0].station
    terms = model.terms(first.v[None, :], np.array([first.temp_c]))
    per_mg = np.hypot(
        *(
            model.surveys(terms, np.eye(model.n_states)[i]).azi_deg[0]
            - model.surveys(terms, np.zeros(model.n_states)).azi_deg[0]
            for i in (0, 1)
        )
    )
    early = [live for live, _ in bounds("healthy", TELLS_ALL)]
    share = sum(float(np.sum(e[:EARLY_STATIONS] ** 2)) for e in early) / sum(
        float(np.sum(e**2)) for e in early
    )
    walk_mg = SOFT.walk()[0] * np.sqrt(
        (runs[0].filtered[1].time_s - runs[0].filtered[0].time_s) / 3600.0
    )
    report(
        f"  at the first station ({runs[0].run.stations[0].inc_deg:.0f} deg) a lateral "
        f"accelerometer bias moves the azimuth {per_mg:.2f} deg per mG, one station's walk "
        f"({walk_mg:.2f} mG) {per_mg * walk_mg:.2f} deg; the first {EARLY_STATIONS} stations "
        f"hold {100 * share:.0f} % of the told-all estimator's live squared azimuth error"
    )
    told_all_live = rows["+ accelerometer circles"][0]
    assert told_all_live[1] > LIVE_AZI
    without, with_circles = rows["+ the exact noise"], rows["+ accelerometer circles"]
    np.testing.assert_allclose(with_circles, without, rtol=ACCEL_CIRCLES_RTOL)


def test_without_soft_iron_states_a_steel_bha_is_gated_and_worse(
    tracked: dict[str, list[Tracked]], report: Report
) -> None:
    """The 12-state tracker on the same steel-BHA runs: stations rejected, azimuth worse."""
    steel = tracked["steel BHA"]
    plain = [track(t.run) for t in steel]
    rejected = sum(not r.accepted for t in plain for r in t.filtered)
    with_si, without = _scores(steel), _scores(plain)
    report(
        f"steel BHA without soft-iron states: {rejected} stations rejected over {len(plain)} "
        f"runs; live azimuth x{without.live_azi[0]:.2f} against x{with_si.live_azi[0]:.2f} "
        f"with them, smoothed x{without.smooth_azi[0]:.2f} against x{with_si.smooth_azi[0]:.2f}"
    )
    assert rejected > 0
    assert with_si.live_azi[0] < without.live_azi[0]
    assert with_si.smooth_azi[0] < without.smooth_azi[0]


def _bha_truth(run: SimulatedRun, bench_truth: FloatArray) -> FloatArray:
    """The true 14 states: the sensors' deviation, the hard iron in the magnetometer biases
    (mapped into axis readings: ``b = (I - m)^-1 h``), the soft iron in ppm."""
    bha = run.scenario.bha[0]
    m = run.tool.mag.m
    out = bench_truth.copy()
    out[:, 3:6] += np.linalg.solve(np.eye(3) - m, np.asarray(bha.hard_nt))
    soft = np.array([bha.soft_axial, bha.soft_cross]) / SF_SCALE
    return np.column_stack([out, np.broadcast_to(soft, (len(out), 2))])


def test_soft_iron_states_are_consistent(report: Report) -> None:
    """NEES of the observed states in its 95 % band, mean NIS in band, with a BHA drawn from
    the tracker's prior (hard iron and soft iron) on runs whose truth is the filter's model."""
    nis: list[float] = []
    in_band: list[bool] = []
    prior = SOFT.prior()
    for seed in range(CONSISTENCY_RUNS):
        draw = np.random.default_rng([seed, 16]).standard_normal(3)
        bha = BhaSpec(
            0,
            (0.0, 0.0, float(draw[0] * SOFT.bha_hard_iron_sigma_nt[2])),
            float(draw[1] * prior[N_STATES] * SF_SCALE),
            float(draw[2] * prior[N_STATES + 1] * SF_SCALE),
        )
        run = simulate_run(dataclasses.replace(matched_scenario(seed), bha=(bha,)))
        bench = perturbed(run.tool.calibration(), prior_draw(seed))
        t = track(run, bench, SOFT, circle_floor_nt=0.0, smooth=False)
        truth = _bha_truth(run, truth_states(run, bench))
        for rec, x_true in zip(t.filtered, truth, strict=True):
            nis.append(rec.nis)
            if (ok := nees_in_band(rec, x_true)) is not None:
                in_band.append(ok)
    n = len(nis)
    mean_nis, nis_lo, nis_hi = nis_band(nis)
    frac = float(np.mean(in_band))
    report(
        f"soft-iron consistency over {CONSISTENCY_RUNS} runs, {n} stations: NEES of the "
        f"observed states in its 95 % band {100 * frac:.1f} % of stations; mean NIS "
        f"{mean_nis:.3f} in [{nis_lo:.3f}, {nis_hi:.3f}]"
    )
    assert frac >= NEES_IN_BAND_MIN
    assert nis_lo <= mean_nis <= nis_hi


def _track_bha_change(run: SimulatedRun, reset: bool) -> Tracked:
    """The tracker over a run with a BHA change, told of it (``new_bha``) or not."""
    bench = run.tool.calibration()
    tracker = DriftTracker(bench, run.reference, SOFT)
    stretches = drilling_samples(run)
    filtered = []
    for k, reading in enumerate(station_readings(run)):
        if reset and k == BHA_CHANGE_AT:
            tracker.new_bha("trip for a new BHA")
        filtered.append(tracker.update(reading))
        # the stretch before the new BHA's first station is the trip: no circle
        if k < len(stretches) and k != BHA_CHANGE_AT - 1:
            rot = rotation_reading(stretches[k], bench)
            if rot is not None:
                tracker.update_rotation(rot)
    return Tracked(run, bench, tracker, filtered, tracker.smooth(), [])


def test_a_bha_change_resets_the_soft_iron(report: Report) -> None:
    """After a BHA change the tracker told of it follows the new BHA within ten stations; the
    smoother keeps each BHA's soft iron to its own stations."""
    after = slice(BHA_CHANGE_AT + SETTLE_STATIONS, None)
    told, untold = [], []
    for seed in SEEDS:
        run = simulate_run(scenario(seed, bha=(TYPICAL_STEEL_BHA, SECOND_BHA)))
        told.append(_track_bha_change(run, reset=True))
        untold.append(_track_bha_change(run, reset=False))
    for t in told:
        assert all(r.accepted for r in t.filtered)
        assert [reason for _, reason in t.tracker.bha_changes] == ["trip for a new BHA"]
        before, last = t.smoothed[BHA_CHANGE_AT - 1], t.smoothed[-1]
        # the smoothed soft iron of each BHA sits within 3 sigma of that BHA's own truth
        for rec, bha in ((before, TYPICAL_STEEL_BHA), (last, SECOND_BHA)):
            z = (rec.x[N_STATES] - bha.soft_axial / SF_SCALE) / rec.sigma[N_STATES]
            assert abs(z) <= 3.0
    live = [np.concatenate([t.errors("filtered")[1][after] for t in r]) for r in (told, untold)]
    smooth = np.concatenate([t.errors("smoothed")[1][after] for t in told])
    rejected = sum(not r.accepted for t in untold for r in t.filtered)
    report(
        f"BHA change before station {BHA_CHANGE_AT} (soft iron 0.5 % -> -0.3 %, hard iron "
        f"450 -> -300 nT): azimuth RMS from 10 stations after it, live {rms(live[0]):.3f} deg "
        f"told (new_bha), {rms(live[1]):.3f} deg not told ({rejected} stations rejected); "
        f"smoothed {rms(smooth):.3f} deg"
    )
    assert rms(live[0]) <= STEEL_AZI_AFTER_DEG
    assert rms(smooth) <= STEEL_AZI_AFTER_DEG
    assert rms(live[0]) < rms(live[1])


def test_batch_msa_and_the_short_collar_correction_against_the_tracker(
    tracked: dict[str, list[Tracked]], report: Report
) -> None:
    """Side by side on the steel-BHA runs: bench only, short collar, classic MSA (constant
    terms, Gauss-Newton), the tracker live and smoothed. mwdstd's MSA on the same runs is in
    ``python -m benchmarks.run --only drift`` (a separate, optional install)."""
    rows: dict[str, list[FloatArray]] = {
        k: [] for k in ("bench only", "short collar", "classic MSA", "tracker live", "smoothed")
    }
    for t in tracked["steel BHA"]:
        run, azi_t = t.run, np.array([s.azi_deg for s in t.run.stations])
        stations = [r.station for r in t.filtered]
        v = np.array([s.v for s in stations])
        temp = np.array([s.temp_c for s in stations])
        G, H = t.bench.gravity(v[:, :3], temp), t.bench.field(v[:, 3:], temp)
        msa = msa_runs(t.bench, run.reference, stations, config=SOFT)[0]
        for name, azi in (
            ("bench only", compute_surveys(G, H).azi_deg),
            ("short collar", short_collar_surveys(G, H, run.reference).azi_deg),
            ("classic MSA", msa.surveys.azi_deg),
        ):
            rows[name].append(wrap_deg(azi - azi_t)[SETTLE_STATIONS:])
        rows["tracker live"].append(t.errors("filtered")[1][SETTLE_STATIONS:])
        rows["smoothed"].append(t.errors("smoothed")[1][SETTLE_STATIONS:])
    pooled = {k: rms(np.concatenate(v)) for k, v in rows.items()}
    report(
        f"steel BHA, azimuth RMS after {SETTLE_STATIONS} stations over {len(SEEDS)} runs: "
        + ", ".join(f"{k} {v:.3f} deg" for k, v in pooled.items())
    )
    assert pooled["short collar"] < pooled["bench only"]
    assert pooled["classic MSA"] < pooled["bench only"]
    assert pooled["smoothed"] < min(pooled["short collar"], pooled["classic MSA"])
    assert pooled["tracker live"] < min(pooled["short collar"], pooled["classic MSA"])


def test_classic_msa_recovers_a_bha_without_drift(report: Report) -> None:
    """Where its model holds (constant terms: no drift) the batch solution finds the BHA."""
    run = simulate_run(scenario(3, bha=(TYPICAL_STEEL_BHA,)).without_drift())
    stations = station_readings(run)
    msa = msa_runs(run.tool.calibration(), run.reference, stations, config=SOFT)[0]
    azi_t = np.array([s.azi_deg for s in run.stations])
    err = wrap_deg(msa.surveys.azi_deg - azi_t)[SETTLE_STATIONS:]
    total_axial = msa.x[11] + msa.x[N_STATES]  # Z scale factor and axial soft iron act alike
    report(
        f"classic MSA, no drift, typical steel BHA: {msa.iterations} Gauss-Newton steps, "
        f"axial scale + soft iron {total_axial:.0f} ppm (truth 5000 +- the hard iron's share), "
        f"azimuth RMS after {SETTLE_STATIONS} stations {rms(err):.4f} deg"
    )
    assert msa.iterations < 20
    assert rms(err) <= 0.05


def test_soft_iron_jacobian_and_the_folded_calibration() -> None:
    """The analytic Jacobian with soft iron and reference offsets (all 17 states) against
    central differences; ``corrected(x)`` gives the model's own surveys."""
    run = simulate_run(scenario(2, n_stations=8, bha=(TYPICAL_STEEL_BHA,)))
    model = DriftModel(run.tool.calibration(), soft_iron=True, reference_offsets=True)
    v, temp = run.station_means()
    terms = model.terms(v, temp)
    prior = dataclasses.replace(SOFT, reference_offset_sigma=REFERENCE_OFFSET_SIGMA).prior()
    assert prior.size == model.n_states == 17
    x = np.random.default_rng(4).standard_normal(model.n_states) * prior
    _, J, _ = model.linearise(terms, x)
    numeric = np.empty_like(J)
    for i in range(model.n_states):
        dx = np.zeros(model.n_states)
        dx[i] = 1.0
        numeric[:, :, i] = (model.measure(terms, x + dx) - model.measure(terms, x - dx)) / 2.0
    np.testing.assert_allclose(J, numeric, rtol=JACOBIAN_RTOL, atol=1e-9 * np.abs(J).max())
    cal = model.corrected(x)
    folded = compute_surveys(cal.gravity(v[:, :3], temp), cal.field(v[:, 3:], temp))
    direct = model.surveys(terms, x)
    np.testing.assert_allclose(folded.azi_deg, direct.azi_deg, atol=FOLD_ATOL_DEG)
    np.testing.assert_allclose(folded.inc_deg, direct.inc_deg, atol=FOLD_ATOL_DEG)


# the offset of a field model at a site, about a 1-sigma draw of REFERENCE_OFFSET_SIGMA
FIELD_OFFSET_NT, DIP_OFFSET_DEG = 100.0, 0.1
REFERENCE_SEEDS = range(1, 7)


def test_reference_offsets_are_what_took_the_inclination(report: Report) -> None:
    """Issue 16's "inclination gains little": a field reference off by 100 nT and 0.1 deg dip
    over the whole run is learnt as sensor drift by the 12 states, through the dip into the
    accelerometers (inclination about 0.5x live, the smoother worse than the filter); three
    reference-offset states take it, and the inclination is back to the exact reference's."""
    exact = [simulate_run(scenario(seed)) for seed in REFERENCE_SEEDS]
    nominal = exact[0].reference
    # the earth the tool sits in is off the reference the tracker is given
    off = [
        dataclasses.replace(
            simulate_run(
                Scenario(
                    seed=seed,
                    field_nt=FIELD_NT + FIELD_OFFSET_NT,
                    dip_deg=DIP_DEG + DIP_OFFSET_DEG,
                    declination_deg=DECLINATION_DEG,
                )
            ),
            reference=nominal,
        )
        for seed in REFERENCE_SEEDS
    ]
    with_offsets = TrackerConfig(reference_offset_sigma=REFERENCE_OFFSET_SIGMA)
    fixed = [track(r, config=with_offsets) for r in off]
    scores = {
        "12 states, exact reference": _scores([track(r) for r in exact]),
        "12 states, reference off": _scores([track(r) for r in off]),
        "15 states, reference off": _scores(fixed),
    }
    d = np.array([t.smoothed[-1].x[N_STATES:] for t in fixed])
    z = (d - [0.0, FIELD_OFFSET_NT, DIP_OFFSET_DEG]) / np.array(
        [t.smoothed[-1].sigma[N_STATES:] for t in fixed]
    )
    report(
        f"field reference off by {FIELD_OFFSET_NT:g} nT and {DIP_OFFSET_DEG:g} deg dip, "
        f"{len(REFERENCE_SEEDS)} runs, x bench-only (inc live, smoothed | azi live, smoothed):"
    )
    for name, sc in scores.items():
        report(
            f"  {name:28s} {sc.live_inc[0]:.2f}, {sc.smooth_inc[0]:.2f} | "
            f"{sc.live_azi[0]:.2f}, {sc.smooth_azi[0]:.2f}"
        )
    report(f"  offsets found within {np.abs(z).max():.2f} sigma of the truth (smoothed, last)")
    exact_s, off_s, fixed_s = scores.values()
    assert off_s.live_inc[0] > 1.5 * exact_s.live_inc[0]  # the offset costs the inclination
    assert off_s.smooth_inc[0] > off_s.live_inc[0]  # and the smoother spreads it
    assert max(fixed_s.live_inc) <= LIVE_INC
    assert max(fixed_s.smooth_inc) <= SMOOTH_INC
    assert fixed_s.live_inc[0] < 0.6 * off_s.live_inc[0]
    assert fixed_s.smooth_inc[0] <= 1.1 * exact_s.smooth_inc[0]
    assert np.all(np.abs(z) <= 3.0)


def test_the_azimuth_goals_are_met_with_a_second_shot_near_vertical(
    tracked: dict[str, list[Tracked]],
    bounds: Callable[[str, Oracle], BoundErrors],
    report: Report,
) -> None:
    """Issue 16's azimuth goals on healthy runs with a second shot at another toolface below
    ``SECOND_SHOT_BELOW_DEG`` (the tool turned on bottom about 180 deg): live <= 0.3x and
    smoothed <= 0.2x the bench-only error, pooled and on the worst run, each depth scored by
    its second shot; the inclination goals pooled. Beside them, the bound with the pairs, told
    more and more (the one told what the tracker knows is the tracker:
    ``test_the_bound_told_what_the_tracker_knows_is_the_tracker``)."""
    runs = tracked[SECOND_SHOT]
    s = _table(f"{SECOND_SHOT} below {SECOND_SHOT_BELOW_DEG:g} deg", runs, report)
    pairs = [p for t in runs for p in t.tracker.second_shots]
    report(
        f"  {len(pairs)} pairs, {sum(p.status == 'accepted' for p in pairs)} accepted, mean "
        f"NIS {np.mean([p.nis for p in pairs]):.2f} ({N_PAIR} degrees of freedom)"
    )
    report("  the best linear estimator with the pairs, azimuth x bench-only, pooled (worst run):")
    for name, oracle in BOUND_ORACLES.items():
        live, smoothed = _bound_ratios(runs, bounds(SECOND_SHOT, oracle))
        report(
            f"    {name:34s} live x{live[0]:.3f} ({live[1]:.3f}), smoothed x{smoothed[0]:.3f} "
            f"({smoothed[1]:.3f})"
        )
    assert all(p.status == "accepted" for p in pairs)
    assert max(s.live_azi) <= LIVE_AZI
    assert max(s.smooth_azi) <= SMOOTH_AZI
    assert s.live_inc[0] <= LIVE_INC
    assert s.smooth_inc[0] <= SMOOTH_INC


def test_drift_rates_meet_the_inclination_goals_on_the_worst_run(
    tracked: dict[str, list[Tracked]], report: Report
) -> None:
    """Issue 16's inclination goals on the worst healthy run, live <= 0.5x and smoothed <= 0.4x
    the bench-only error, met with drift rates where the random walk missed them (the runs
    with a second shot below ``SECOND_SHOT_BELOW_DEG``, the longer runs: 0.51x live), the
    worst run's live inclination better than the random walk's; the azimuth goals of the
    second shot kept (pooled and worst run). Without a second shot the healthy azimuth is as
    the random walk's, short of its goals (``test_azimuth_goals_not_met``): the tables say."""
    scores = {
        name: _table(name, tracked[name], report)
        for name in ("healthy", HEALTHY_RATES, SECOND_SHOT, SECOND_SHOT_RATES)
    }
    for name in (HEALTHY_RATES, SECOND_SHOT_RATES):
        assert max(scores[name].live_inc) <= LIVE_INC
        assert max(scores[name].smooth_inc) <= SMOOTH_INC
    with_rates = scores[SECOND_SHOT_RATES]
    assert with_rates.live_inc[1] < scores[SECOND_SHOT].live_inc[1]
    assert max(with_rates.live_azi) <= LIVE_AZI
    assert max(with_rates.smooth_azi) <= SMOOTH_AZI
