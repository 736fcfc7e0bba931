"""Fault hypotheses: corrections against the forward model, the fit against scipy, the
rotation circle, and the drift-filter hook (coefficient jumps as evidence)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.reference import Reference
from estimators.core.sensor_model import ALL_SENSORS, triad_of
from estimators.core.stations import StationReading, detect_stations
from estimators.doctor.diagnosis import STATION_CRITERIA, diagnose
from estimators.doctor.fault_fit import CoefficientJumps, StationBlock, fit_hypothesis
from estimators.doctor.faults import (
    Correction,
    FittableFault,
    corrected_calibration,
    corrected_vectors,
    vectors_without_axis,
)
from estimators.doctor.rotation_conic import conic_statistics
from pipeline.sim import FaultSpec, simulate_run
from pipeline.sim.tool import draw_tool
from tests.doctor_cases import short_scenario

FIELD_NT, DIP_DEG = 46639.0, 49.0
CHANGES: dict[FittableFault, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "bias_jump": ((0.012,), (850.0,)),
    "scale_change": ((-0.007,), (0.011,)),
    "misalignment": ((0.004, -0.003), (-0.005, 0.002)),
}


def _attitudes(n: int = 50) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(11)
    inc, azi, tf = rng.uniform(5, 85, n), rng.uniform(0, 360, n), rng.uniform(0, 360, n)
    G, H = tool_vectors(
        np.radians(inc), np.radians(azi), np.radians(tf), 1.0, earth_field_ned(FIELD_NT, DIP_DEG)
    )
    return G, H, np.full(n, 47.0)


@pytest.mark.parametrize("sensor", ALL_SENSORS)
@pytest.mark.parametrize("fault", list(CHANGES))
def test_a_correction_undoes_exactly_the_coefficient_change_it_names(
    sensor: str, fault: FittableFault
) -> None:
    """Oracle: volts made by the forward model with the *changed* coefficients, read with the
    old calibration and the correction, give back the true vectors."""
    cal = draw_tool(3).calibration()
    kind = triad_of(sensor)
    params = CHANGES[fault][0 if kind == "accel" else 1]
    corr = Correction(sensor, fault, params, t_s=10.0)
    changed = corrected_calibration(cal, [corr])
    G, H, temp = _attitudes()
    truth = G if kind == "accel" else H
    volts = changed.require(kind).to_volts(truth, temp, cal.T_C)
    t = np.arange(len(temp), dtype=float)  # rows before t = 10 s are read without the change
    got = corrected_vectors(cal, kind, volts, temp, t, [corr])
    late = t >= 10.0
    np.testing.assert_allclose(got[late], truth[late], rtol=0, atol=1e-9 * abs(truth).max())
    plain = cal.require(kind).to_vector_frame(volts, temp, cal.T_C)
    np.testing.assert_array_equal(got[t < 10.0], plain[t < 10.0])
    assert np.abs(plain - truth).max() > 1e-4 * abs(truth).max()  # the change is visible


def test_vectors_are_linear_in_one_axis_reading() -> None:
    cal = draw_tool(4).calibration()
    G, _, temp = _attitudes()
    volts = cal.require("accel").to_volts(G, temp, cal.T_C)
    t = np.zeros(len(temp))
    u = cal.require("accel").sf_star(temp, cal.T_C)
    for axis in range(3):
        V0, c = vectors_without_axis(cal, "accel", volts, temp, t, [], axis)
        bias = cal.require("accel").bias_star(temp, cal.T_C)
        reading = volts[:, axis] / u[:, axis] - bias[:, axis]
        np.testing.assert_allclose(V0 + reading[:, None] * c, G, atol=1e-12)
        assert np.abs(c[:, [j for j in range(3) if j != axis]]).max() > 0  # non-orthogonality


def _block(seed: int, fault: FaultSpec) -> tuple[StationBlock, float]:
    run = simulate_run(short_scenario(seed, fault))
    v, temp = run.station_means()
    t = np.array([s.t_mid_s for s in run.stations])
    sigma = np.tile([0.3e-3, 40.0, 0.04], (len(t), 1))
    block = StationBlock(
        run.tool.calibration(), run.reference, v, temp, t, sigma, np.array([0.5e-3, 300, 0.3]),
        np.ones(3, dtype=bool), (2e-3, 200.0),
    )  # fmt: skip
    return block, run.impacts[0].time_s


@pytest.mark.parametrize(
    ("sensor", "fault", "size"),
    [("A", "bias_jump", 0.009), ("Y", "scale_change", -0.02), ("C", "misalignment", 0.0)],
)
def test_gauss_newton_agrees_with_scipy_least_squares(
    sensor: str, fault: FittableFault, size: float
) -> None:
    simulated = "bias_jump" if fault == "misalignment" else fault
    block, t0 = _block(21, FaultSpec(sensor, simulated, size or 0.006))
    ours = fit_hypothesis([block], sensor, fault, t0)
    n = len(ours.params)

    def residuals(x: np.ndarray) -> np.ndarray:
        return block.residuals([Correction(sensor, fault, tuple(float(v) for v in x), t0)])

    ref = least_squares(
        residuals,
        np.zeros(n),
        x_scale=np.full(n, 1e-3 if fault != "bias_jump" or sensor in "ABC" else 100.0),
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
    )
    np.testing.assert_allclose(ours.params, ref.x, atol=1e-3 * float(np.max(ours.sigma)))
    assert ours.chi2 == pytest.approx(2 * ref.cost, rel=1e-6)


@pytest.mark.parametrize("sensor", ALL_SENSORS)
def test_the_fitted_change_is_the_simulated_one(sensor: str) -> None:
    size = 0.009 if triad_of(sensor) == "accel" else 900.0
    seed = 40 + ALL_SENSORS.index(sensor)
    run = simulate_run(short_scenario(seed, FaultSpec(sensor, "bias_jump", size)))
    d = diagnose(
        run.samples,
        detect_stations(run.samples, STATION_CRITERIA),
        run.tool.calibration(),
        run.reference,
    )
    corr = d.sensors[sensor].correction
    assert corr is not None
    assert corr.fault == "bias_jump"
    assert corr.params[0] == pytest.approx(size, rel=0.1)
    assert corr.t_s == pytest.approx(run.impacts[0].time_s, abs=0.01)


def test_coefficient_jumps_from_a_drift_filter_settle_what_stations_cannot() -> None:
    """The hook for issue 5: at near-constant inclination an axial bias and an axial scale
    change look alike at the stations; the filter's state jump tells them apart."""
    run = simulate_run(short_scenario(7044, FaultSpec("Z", "scale_change", -0.008362)))
    stations = detect_stations(run.samples, STATION_CRITERIA)
    cal, ref = run.tool.calibration(), run.reference
    plain = diagnose(run.samples, stations, cal, ref)
    t0 = run.impacts[0].time_s
    jump = CoefficientJumps(
        ("SF_Z", "B_Z"), np.array([-0.0082, 5.0]), np.array([0.0008, 30.0]), t_s=t0
    )
    helped = diagnose(run.samples, stations, cal, ref, evidence=[jump])
    # a block measured across another time joins no judgement here
    elsewhere = CoefficientJumps(jump.names, jump.jump, jump.sigma, t_s=t0 + 1e5)
    assert diagnose(run.samples, stations, cal, ref, evidence=[elsewhere]).sensors["Z"].fault == (
        plain.sensors["Z"].fault
    )
    assert plain.sensors["Z"].status != "ok"
    assert plain.sensors["Z"].fault == "bias_jump"  # the stations alone get it wrong
    assert helped.sensors["Z"].fault == "scale_change"
    assert helped.flagged == ["Z"]
    # the other way round: a jump that says "bias" moves the verdict to bias
    other = CoefficientJumps(("SF_Z", "B_Z"), np.array([0.0, -330.0]), np.array([0.0008, 30.0]))
    swayed = diagnose(run.samples, stations, cal, ref, evidence=[other])
    assert swayed.sensors["Z"].fault == "bias_jump"
    assert t0 > 0


def test_rotation_circle_shows_bias_scale_and_tilt_of_x_and_y() -> None:
    phi = np.linspace(0, 40 * np.pi, 4000)
    R, z = 30000.0, 20000.0
    F = float(np.hypot(R, z))
    base = np.column_stack([R * np.cos(phi), -R * np.sin(phi), np.full_like(phi, z)])
    np.testing.assert_allclose(conic_statistics(base, F), 0.0, atol=1e-12)
    biased = base + np.array([250.0, 0.0, 0.0])
    assert conic_statistics(biased, F)[0] == pytest.approx(250.0 / F, rel=1e-9)
    scaled = base * [1.0, 1.012, 1.0]
    assert conic_statistics(scaled, F)[2] == pytest.approx(1 / 1.012**2 - 1, rel=1e-9)
    m = 0.003
    tilted = base.copy()
    tilted[:, 0] -= m * base[:, 1]
    stats = conic_statistics(tilted, F)
    assert stats[3] == pytest.approx(2 * m, rel=1e-9)
    assert stats[2] == pytest.approx(m**2, rel=1e-6)
    # the radius may change as the tool builds angle: the z^2 term follows it
    building = base.copy()
    building[:, 2] = np.linspace(18000, 22000, len(phi))
    building[:, :2] *= (np.sqrt(F**2 - building[:, 2] ** 2) / R)[:, None]
    np.testing.assert_allclose(conic_statistics(building, F), 0.0, atol=1e-9)


@pytest.mark.parametrize("sensor", ["A", "Y"])
def test_an_axis_tilt_is_named_misalignment(sensor: str) -> None:
    """Readings from the forward model with one sensor's row of m changed after the impact."""
    cal = draw_tool(6).calibration()
    ref = Reference(1.0, FIELD_NT, DIP_DEG, 0.0)
    n = 12
    rng = np.random.default_rng(17)
    inc = np.linspace(20, 60, n)
    G, H = tool_vectors(
        np.radians(inc), np.radians(np.full(n, 40.0)), np.radians(rng.uniform(0, 360, n)), 1.0,
        earth_field_ned(FIELD_NT, DIP_DEG),
    )  # fmt: skip
    temp = np.full(n, 45.0)
    kind = triad_of(sensor)
    tilt = (0.006, -0.004) if kind == "accel" else (0.012, -0.008)
    changed = corrected_calibration(cal, [Correction(sensor, "misalignment", tilt)])
    va = cal.require("accel").to_volts(G, temp, cal.T_C)
    vm = cal.require("mag").to_volts(H, temp, cal.T_C)
    after = np.arange(n) >= 5
    new = changed.require(kind).to_volts(G if kind == "accel" else H, temp, cal.T_C)
    if kind == "accel":
        va[after] = new[after]
    else:
        vm[after] = new[after]
    std = np.array([3e-4] * 3 + [1.6e-3] * 3)
    readings = [
        StationReading(
            stream="",
            t_start_s=360.0 * k,
            t_end_s=360.0 * k + 60.0,
            v=np.concatenate([va[k], vm[k]]),
            temp_c=45.0,
            n_samples=600,
            v_std=std,
            shock_max_g=900.0 if k == 5 else 2.0,
        )
        for k in range(n)
    ]
    d = diagnose(None, readings, cal, ref)
    assert d.flagged == [sensor]
    assert d.sensors[sensor].fault == "misalignment"
    corr = d.sensors[sensor].correction
    assert corr is not None
    np.testing.assert_allclose(corr.params, tilt, atol=0.1 * max(abs(t) for t in tilt))
