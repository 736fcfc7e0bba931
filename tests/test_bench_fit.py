"""The bench fit on simulated stands, scored against the simulated tool's truth and scipy.

The acceptance stand: tilts 0/45/90/135 x 12 rolls x six temperatures 25-80 degC, noise 20 ug
and 3 nT per axis. Validation: 1000 random attitudes at 24-81 degC with their own noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import least_squares

from estimators.bench.fit import TriadFit, fit_triad, prepare_fit
from estimators.bench.newton import damped_newton, dense
from estimators.bench.outliers import find_outliers
from estimators.bench.stand import AccelStand, MagStand
from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.survey import compute_surveys, wrap_deg
from estimators.errors import InputError, InsufficientDataError
from pipeline.sim import Scenario, SimulatedTool, draw_tool, random_attitudes, simulate_stand
from pipeline.sim.run import scenario_reference
from pipeline.sim.stand import StandPositions, StandRows, stand_grid

SEED = 1
NOISE_G, NOISE_NT = 20e-6, 3.0
FLOOR_RATIO_MAX = 1.3  # acceptance: within 1.3x of the true coefficients' errors
WORSE_RATIO_MIN = 3.0  # "visibly worse": the 12-parameter model across temperature
MAX_ITERATIONS = 10
Z_MAX = 3.0


@dataclass
class Bench:
    tool: SimulatedTool
    ref: Reference
    rows: StandRows
    accel: TriadFit
    mag: TriadFit

    @property
    def calibration(self) -> Calibration:
        return Calibration(self.accel.coefficients, self.mag.coefficients, 30.0)


def _stands(
    rows: StandRows, ref: Reference, accel: TriadFit | None = None
) -> tuple[AccelStand, MagStand | None]:
    a = AccelStand(rows.v[:, :3], rows.temp_c, rows.g_ref, rows.tilt_deg, rows.toolface_deg)
    if accel is None:
        return a, None
    assert ref.field_nt is not None
    G = accel.coefficients.to_vector_frame(rows.v[:, :3], rows.temp_c, 30.0)
    m = MagStand(
        rows.v[:, 3:], rows.temp_c, G, ref.field_nt, ref.dip_deg, rows.azimuth_deg, rows.tilt_deg
    )
    return a, m


def _bench(n_params: int, temps: tuple[float, ...], noise_seed: int) -> Bench:
    tool = draw_tool(SEED)
    ref = scenario_reference(Scenario(seed=SEED))
    positions = stand_grid((0, 45, 90, 135), 12, temps)
    rows = simulate_stand(tool, positions, ref, NOISE_G, NOISE_NT, noise_seed)
    a, _ = _stands(rows, ref)
    accel = fit_triad(a, n_params)
    _, m = _stands(rows, ref, accel)
    assert m is not None
    return Bench(tool, ref, rows, accel, fit_triad(m, n_params))


@pytest.fixture(scope="module")
def bench30() -> Bench:
    return _bench(30, (25, 36, 47, 58, 69, 80), SEED)


@pytest.fixture(scope="module")
def bench12() -> Bench:
    return _bench(12, (30.0,), SEED + 1)


def _validation_errors(
    tool: SimulatedTool, ref: Reference, cal: Calibration, temp_range: tuple[float, float]
) -> dict[str, float]:
    """RMS errors of inclination, azimuth, G_L, H_L and dip over random attitudes."""
    assert ref.field_nt is not None
    assert ref.dip_deg is not None
    positions = random_attitudes(1000, 77, temp_range)
    val = simulate_stand(tool, positions, ref, NOISE_G, NOISE_NT, seed=12345)
    inc, azi, temp = positions.tilt_deg, positions.azimuth_deg, positions.temp_c
    sv = compute_surveys(cal.gravity(val.v[:, :3], temp), cal.field(val.v[:, 3:], temp))
    # azimuth is undefined at vertical and ill-conditioned near it: judged away from it
    away = np.abs(np.sin(np.radians(inc))) > np.sin(np.radians(5.0))
    return {
        "inc_deg": float(np.sqrt(np.mean((sv.inc_deg - inc) ** 2))),
        "azi_deg": float(np.sqrt(np.mean(wrap_deg(sv.azi_deg - azi)[away] ** 2))),
        "gl_g": float(np.sqrt(np.mean((sv.gl_g - ref.gravity_g) ** 2))),
        "hl_nt": float(np.sqrt(np.mean((sv.hl_nt - ref.field_nt) ** 2))),
        "dip_deg": float(np.sqrt(np.mean(wrap_deg(sv.dip_deg - ref.dip_deg) ** 2))),
    }


def _ratios(b: Bench, temp_range: tuple[float, float]) -> dict[str, float]:
    floor = _validation_errors(b.tool, b.ref, b.tool.calibration(), temp_range)
    ours = _validation_errors(b.tool, b.ref, b.calibration, temp_range)
    print(
        f"\n{temp_range} degC  "
        + "  ".join(
            f"{k}: {ours[k]:.3g} vs floor {floor[k]:.3g} (x{ours[k] / floor[k]:.3f})" for k in floor
        )
    )
    return {k: ours[k] / floor[k] for k in floor}


def test_30_parameter_fit_converges_within_ten_iterations(bench30: Bench) -> None:
    for fit in (bench30.accel, bench30.mag):
        print(f"\n{fit.kind}: {fit.iterations} iterations, {fit.reason}, E {fit.E:.4g}")
        assert fit.converged
        assert fit.iterations <= MAX_ITERATIONS
        assert fit.history[-1].max_relative_change < 1.5e-6
        assert fit.held_at_prior == []
        assert fit.rank == fit.n_fitted == 30
        # noise-weighted E per position: one unit per residual kind when the model is right
        assert 0.7 * len(fit.E_terms) < fit.E < 1.3 * len(fit.E_terms)


def test_30_parameter_fit_reaches_the_noise_floor_on_independent_data(bench30: Bench) -> None:
    ratios = _ratios(bench30, (24.0, 81.0))
    assert max(ratios.values()) <= FLOOR_RATIO_MAX


def test_12_parameter_fit_is_at_the_floor_only_at_its_temperature(bench12: Bench) -> None:
    at_nominal = _ratios(bench12, (30.0, 30.0))
    across = _ratios(bench12, (24.0, 81.0))
    assert max(at_nominal.values()) <= FLOOR_RATIO_MAX
    for key in ("inc_deg", "gl_g", "hl_nt", "dip_deg", "azi_deg"):
        assert across[key] > WORSE_RATIO_MIN, key


def test_recovered_coefficients_within_three_reported_sigma_of_truth(bench30: Bench) -> None:
    z_all = []
    for fit, truth in ((bench30.accel, bench30.tool.accel), (bench30.mag, bench30.tool.mag)):
        z = (fit.coefficients.to_vector() - truth.to_vector()) / fit.std_errors
        worst = int(np.argmax(np.abs(z)))
        print(f"\n{fit.kind}: max |z| {np.abs(z).max():.2f} ({fit.fitted[worst]})")
        assert np.all(np.abs(z) < Z_MAX)
        z_all.append(z)
    z_rms = float(np.sqrt(np.mean(np.concatenate(z_all) ** 2)))
    print(f"z RMS over 60 coefficients: {z_rms:.2f}")
    # standard errors that are honest, neither inflated nor optimistic
    assert 0.6 < z_rms < 1.4


@pytest.mark.parametrize("kind", ["accel", "mag"])
def test_same_minimum_as_scipy_least_squares(bench30: Bench, kind: str) -> None:
    a, m = _stands(bench30.rows, bench30.ref, bench30.accel)
    stand = a if kind == "accel" else m
    assert stand is not None
    prep = prepare_fit(stand, 30)
    p = prep.problem
    ours = damped_newton(dense(p.residuals), prep.q0, len(stand), p.param.x, prep.x_floor)

    def jac(q: np.ndarray) -> np.ndarray:
        J = p.residuals(q, True)[1]
        assert J is not None
        return J

    def fun(q: np.ndarray) -> np.ndarray:
        return p.residuals(q, False)[0]

    peer = least_squares(fun, prep.q0, jac=jac, method="lm")
    E_peer = 2.0 * float(peer.cost) / len(stand)
    fit = bench30.accel if kind == "accel" else bench30.mag
    dx = np.abs(p.param.x(ours.q) - p.param.x(peer.x))
    print(
        f"\n{kind}: E ours {ours.E!r}, least_squares {E_peer!r}; max |dx|/sigma "
        f"{np.max(dx / fit.std_errors):.2e}"
    )
    assert E_peer * (1 + 1e-9) >= ours.E  # E is evaluated to ~1e-12 relative
    assert np.all(dx < 1e-3 * fit.std_errors)


def test_without_toolface_the_roll_gauge_is_fixed_by_convention(bench30: Bench) -> None:
    r = bench30.rows
    stand = AccelStand(r.v[:, :3], r.temp_c, r.g_ref, r.tilt_deg, None)
    fit = fit_triad(stand, 30)
    axes = {g.axis: g.fixed_by for g in fit.gauge}
    assert axes["tool axis (C/Z)"] == "convention m_AB = m_BA"
    assert fit.coefficients.m[0, 1] == fit.coefficients.m[1, 0]
    assert "data" in axes["tool x (A/X axis)"]
    assert fit.n_fitted == 29
    assert fit.rank == 29
    assert fit.held_at_prior == []
    # the gauge changes no tilt or G_L: same E as the fit that knew the roll positions
    assert fit.E_terms["g"]["weighted"] == pytest.approx(
        bench30.accel.E_terms["g"]["weighted"], rel=0.05
    )


def test_magnitude_only_fixes_all_three_rotations(bench30: Bench) -> None:
    r = bench30.rows
    fit = fit_triad(AccelStand(r.v[:, :3], r.temp_c, r.g_ref), 12)
    assert [g.fixed_by.split()[0] for g in fit.gauge] == ["convention"] * 3
    assert fit.n_fitted == 9


def _six_positions(
    tool: SimulatedTool, ref: Reference, extra: tuple[tuple[float, float], ...] = ()
) -> StandRows:
    six = ((0.0, 0.0), (180.0, 0.0), (90.0, 0.0), (90.0, 90.0), (90.0, 180.0), (90.0, 270.0))
    att: tuple[tuple[float, float], ...] = six + extra
    tilt = np.array([a[0] for a in att])
    roll = np.array([a[1] for a in att])
    positions = StandPositions(tilt, roll, 30.0, 30.0)
    return simulate_stand(tool, positions, ref, NOISE_G, NOISE_NT, seed=9)


def test_cross_axis_term_undetermined_by_six_positions_is_held_at_prior(bench30: Bench) -> None:
    rows = _six_positions(bench30.tool, bench30.ref)
    stand = AccelStand(rows.v[:, :3], rows.temp_c, rows.g_ref, rows.tilt_deg, None)
    fit = fit_triad(stand, 12)
    assert fit.held_at_prior == ["m_AB=m_BA"]
    u = fit.undetermined
    assert u is not None
    assert u.resolved_by_suggestion
    # held near the manufacturer's 0 within the sheet's 2 mrad, not an arbitrary number
    assert abs(fit.coefficients.m[0, 1]) < 2e-3
    assert fit.std_dict["m_AB"] == pytest.approx(2e-3, rel=0.05)
    # the suggested positions put gravity between the A and B axes, and they do the job
    sug = u.suggested_positions
    print(f"\nsuggested: {sug}")
    assert all(p["tilt_deg"] == 90.0 and p["toolface_deg"] % 90 == 45 for p in sug)
    more = _six_positions(
        bench30.tool, bench30.ref, tuple((p["tilt_deg"], p["toolface_deg"]) for p in sug)
    )
    fit2 = fit_triad(AccelStand(more.v[:, :3], more.temp_c, more.g_ref, more.tilt_deg, None), 12)
    assert fit2.held_at_prior == []
    truth = bench30.tool.accel.m
    assert fit2.coefficients.m[0, 1] == pytest.approx((truth[0, 1] + truth[1, 0]) / 2, abs=1e-4)


def test_temperature_terms_from_one_temperature_are_undetermined(bench12: Bench) -> None:
    r = bench12.rows
    fit = fit_triad(AccelStand(r.v[:, :3], r.temp_c, r.g_ref, r.tilt_deg, r.toolface_deg), 30)
    assert len(fit.held_at_prior) == 18
    assert all("T" in n for n in fit.held_at_prior)
    u = fit.undetermined
    assert u is not None
    temps = {p["temp_c"] for p in u.suggested_positions}
    assert len(temps) >= 3  # the cubic needs other temperatures
    # SF and B themselves are still found, and the held terms stay at the prior (zero)
    np.testing.assert_allclose(fit.coefficients.sf[:, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(
        fit.coefficients.sf[:, 0], bench12.accel.coefficients.sf[:, 0], rtol=1e-5
    )


def test_too_few_positions_fail_saying_how_many_are_needed(bench30: Bench) -> None:
    rows = _six_positions(bench30.tool, bench30.ref)
    four = AccelStand(rows.v[:4, :3], rows.temp_c[:4], rows.g_ref[:4], rows.tilt_deg[:4])
    with pytest.raises(InsufficientDataError, match="at least 6 positions"):
        fit_triad(four, 12)
    # six positions all with the C axis vertical cannot give SF_A
    flat_positions = StandPositions(np.array([0.0, 180.0] * 3), np.zeros(6), 30.0, 30.0)
    flat = simulate_stand(bench30.tool, flat_positions, bench30.ref, seed=3)
    with pytest.raises(InsufficientDataError, match=r"SF_A.*cannot be determined.*6 positions"):
        fit_triad(AccelStand(flat.v[:, :3], flat.temp_c, flat.g_ref, flat.tilt_deg), 12)


def test_nan_input_is_a_clear_error(bench30: Bench) -> None:
    r = bench30.rows
    v = r.v[:, :3].copy()
    v[7, 1] = np.nan
    with pytest.raises(InputError, match="stand position 8: volts is not a finite number"):
        AccelStand(v, r.temp_c, r.g_ref, r.tilt_deg)


def test_misread_tilt_is_found_by_its_residual(bench30: Bench) -> None:
    r = bench30.rows
    tilt = r.tilt_deg.copy()
    tilt[100] += 10.0
    stand = AccelStand(r.v[:, :3], r.temp_c, r.g_ref, tilt, r.toolface_deg)
    found, keep, clean = find_outliers(stand, n_params=30)
    assert [(o.position, o.residual) for o in found] == [(100, "tilt")]
    assert np.degrees(found[0].value) == pytest.approx(-10.0, abs=0.01)
    assert clean is not None
    assert int(keep.sum()) == len(stand) - 1
    z = (clean.coefficients.to_vector() - bench30.tool.accel.to_vector()) / clean.std_errors
    assert np.all(np.abs(z) < Z_MAX)


def test_clean_stands_have_no_outliers(bench30: Bench) -> None:
    a, m = _stands(bench30.rows, bench30.ref, bench30.accel)
    assert m is not None
    for stand, n in ((a, 30), (m, 30), (a, 12)):  # 12 across temperature: model error, no outlier
        assert find_outliers(stand, n_params=n)[0] == []
