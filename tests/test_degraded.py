"""Surveying with one failed sensor: exact on exact data, honest errors, stated breakdowns."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.reference import Reference
from estimators.core.sensor_model import ALL_SENSORS, SENSORS, triad_of
from estimators.core.survey import wrap_deg
from estimators.doctor.degraded_survey import DegradedLimits, ErrorBudget, degraded_surveys
from estimators.doctor.faults import vectors_without_axis
from pipeline.sim.tool import draw_tool

REF = Reference(1.0, 46639.0, 49.0, 0.0)


def _vectors(inc: np.ndarray, azi: np.ndarray, tf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    assert REF.field_nt is not None
    assert REF.dip_deg is not None
    return tool_vectors(
        np.radians(inc), np.radians(azi), np.radians(tf), 1.0,
        earth_field_ned(REF.field_nt, REF.dip_deg),
    )  # fmt: skip


def _grid(n: int, seed: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(0.5, 100, n), rng.uniform(0, 360, n), rng.uniform(0, 360, n)


@pytest.mark.parametrize("sensor", ALL_SENSORS)
def test_exact_data_give_the_exact_survey_where_it_holds(sensor: str) -> None:
    inc, azi, tf = _grid(500)
    G, H = _vectors(inc, azi, tf)
    d = degraded_surveys(G, H, sensor, REF)
    h = d.holds
    assert h.mean() > 0.5
    np.testing.assert_allclose(d.inc_deg[h], inc[h], atol=1e-7)
    np.testing.assert_allclose(wrap_deg(d.azi_deg[h] - azi[h]), 0.0, atol=1e-6)
    np.testing.assert_allclose(wrap_deg(d.gtf_deg[d.gtf_holds] - tf[d.gtf_holds]), 0.0, atol=1e-6)


@pytest.mark.parametrize("sensor", ALL_SENSORS)
def test_non_orthogonal_axes_solve_for_the_axis_reading(sensor: str) -> None:
    """A failed axis leaks into the others through m; solving V = V0 + u c removes it."""
    cal = draw_tool(9).calibration()
    kind = triad_of(sensor)
    inc, azi, tf = _grid(300, seed=5)
    G, H = _vectors(inc, azi, tf)
    temp = np.full(len(inc), 50.0)
    V = G if kind == "accel" else H
    volts = cal.require(kind).to_volts(V, temp, cal.T_C)
    volts[:, SENSORS[kind].index(sensor)] = 0.0  # dead
    V0, c = vectors_without_axis(
        cal, kind, volts, temp, np.zeros(len(inc)), [], SENSORS[kind].index(sensor)
    )
    Gin, Hin = (V0, H) if kind == "accel" else (G, V0)
    d = degraded_surveys(Gin, Hin, sensor, REF, column=c)
    h = d.holds
    np.testing.assert_allclose(d.inc_deg[h], inc[h], atol=1e-7)
    np.testing.assert_allclose(wrap_deg(d.azi_deg[h] - azi[h]), 0.0, atol=1e-6)


@pytest.mark.parametrize("sensor", ALL_SENSORS)
def test_errors_are_honest_and_within_the_limits_where_it_holds(sensor: str) -> None:
    budget = ErrorBudget()
    inc, azi, tf = _grid(3000, seed=7)
    G, H = _vectors(inc, azi, tf)
    rng = np.random.default_rng(8)
    G = G + rng.normal(0, budget.accel_g, G.shape)
    H = H + rng.normal(0, budget.mag_nt, H.shape)
    d = degraded_surveys(G, H, sensor, REF, budget)
    h = d.holds
    e_inc = np.abs(d.inc_deg - inc)
    e_azi = np.abs(wrap_deg(d.azi_deg - azi))
    assert h.mean() > 0.5  # over 0.5..100 deg of inclination, C fails near horizontal
    # within the limits where it holds (3 sigma: a chance excess is rare, not impossible)
    assert np.mean((e_inc[h] <= 0.2) & (e_azi[h] <= 1.0)) >= 0.999
    # the stated 1-sigma errors are honest: 2.5 sigma covers 98.8 % of a Gaussian
    assert np.mean(e_inc[h] <= 2.5 * d.inc_err_deg[h]) >= 0.975
    assert np.mean(e_azi[h] <= 2.5 * d.azi_err_deg[h]) >= 0.975
    assert all(r for r, ok in zip(d.reasons, h, strict=True) if not ok)


@pytest.mark.parametrize(
    ("sensor", "inc", "azi", "tf", "words"),
    [
        ("A", 1.0, 40.0, 30.0, "near vertical"),
        ("B", 1.0, 40.0, 120.0, "near vertical"),
        ("C", 89.5, 40.0, 30.0, "near horizontal"),
        ("Z", 86.0, 90.0, 30.0, "near east-west"),
        ("Z", 86.0, 270.0, 200.0, "near east-west"),
    ],
)
def test_it_says_where_its_geometry_breaks_down(
    sensor: str, inc: float, azi: float, tf: float, words: str
) -> None:
    G, H = _vectors(np.array([inc]), np.array([azi]), np.array([tf]))
    d = degraded_surveys(G, H, sensor, REF)
    assert not d.holds[0]
    assert words in d.reasons[0]
    # the same sensor at a benign attitude holds
    G, H = _vectors(np.array([35.0]), np.array([10.0]), np.array([tf]))
    assert degraded_surveys(G, H, sensor, REF).holds[0]


def test_sign_ambiguity_is_stated_and_spares_inclination() -> None:
    """Failed A with H_X near 0: the dip cannot tell the sign of G_A, so toolface and azimuth
    are ambiguous while inclination (from G_C) is not."""
    inc, azi, tf = _grid(4000, seed=3)
    G, H = _vectors(inc, azi, tf)
    d = degraded_surveys(G, H, "A", REF, limits=DegradedLimits())
    amb = np.array(["ambiguous" in r for r in d.reasons])
    assert amb.any()
    assert not d.holds[amb].any()
    assert d.inc_holds[amb].mean() > 0.5
    np.testing.assert_allclose(d.inc_deg[amb & d.inc_holds], inc[amb & d.inc_holds], atol=1e-7)


def test_needs_the_field_reference() -> None:
    G, H = _vectors(np.array([30.0]), np.array([10.0]), np.array([0.0]))
    with pytest.raises(ValueError, match="field reference"):
        degraded_surveys(G, H, "X", Reference(1.0))


def test_drift_of_the_other_sensors_is_not_mistaken_for_a_geometry_that_breaks_down() -> None:
    G, H = _vectors(np.array([40.0, 40.0]), np.array([10.0, 10.0]), np.array([30.0, 30.0]))
    drifted = ErrorBudget(accel_g=np.array([0.5e-3, 3e-3]), mag_nt=50.0)
    d = degraded_surveys(G, H, "B", REF, drifted)
    assert d.holds.tolist() == [True, True]
    assert d.within_limits.tolist() == [True, False]
    assert d.reasons[0] == ""
    assert "drift" in d.reasons[1]
    assert d.inc_err_deg[1] > 4 * d.inc_err_deg[0]
