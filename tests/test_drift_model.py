"""The drift model: the sensor model with deviations, its Jacobian, its noise and process models."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sheets import SHEETS
from estimators.core.survey import compute_surveys
from estimators.drift.model import (
    N_STATES,
    STATE_NAMES,
    DriftModel,
    axis_noise,
    process_noise,
    reference_vector,
    walk_sigma_per_sqrt_h,
)
from pipeline.sim.tool import draw_tool
from tests.drift_helpers import perturbed

JACOBIAN_RTOL = 1e-5  # central differences against the analytic chain rule
ROUND_TRIP_ATOL = {"gl_mg": 1e-9, "hl_nt": 1e-7, "dip_deg": 1e-9}
SCALES = np.array([1.0] * 3 + [100.0] * 3 + [300.0] * 6)  # typical state sizes, state units


def _station(
    cal: Calibration, inc: float, azi: float, tf: float, temp: float
) -> tuple[np.ndarray, np.ndarray]:
    G, H = tool_vectors(
        np.radians([inc]), np.radians([azi]), np.radians([tf]), 1.0, earth_field_ned(46639, 49.0)
    )
    v = np.concatenate(
        [
            cal.require("accel").to_volts(G, [temp], cal.T_C),
            cal.require("mag").to_volts(H, [temp], cal.T_C),
        ],
        axis=1,
    )
    return v, np.array([temp])


def test_state_names_and_units() -> None:
    assert len(STATE_NAMES) == N_STATES
    assert STATE_NAMES[:3] == ("b_A_mg", "b_B_mg", "b_C_mg")
    assert STATE_NAMES[3:6] == ("b_X_nt", "b_Y_nt", "b_Z_nt")
    assert STATE_NAMES[6:] == tuple(f"sf_{s}_ppm" for s in "ABCXYZ")


@given(
    seed=st.integers(0, 10_000),
    inc=st.floats(0.5, 120.0),
    azi=st.floats(0.0, 360.0),
    tf=st.floats(0.0, 360.0),
    temp=st.floats(20.0, 120.0),
    x_seed=st.integers(0, 10_000),
)
def test_jacobian_matches_central_differences(
    seed: int, inc: float, azi: float, tf: float, temp: float, x_seed: int
) -> None:
    cal = draw_tool(seed).calibration()
    model = DriftModel(cal)
    terms = model.terms(*_station(cal, inc, azi, tf, temp))
    x = np.random.default_rng(x_seed).standard_normal(N_STATES) * SCALES
    J = model.jacobian(terms, x)[0]
    J_fd = np.zeros_like(J)
    for i in range(N_STATES):
        h = 1e-3 * SCALES[i]
        d = np.zeros(N_STATES)
        d[i] = h
        J_fd[:, i] = (model.measure(terms, x + d)[0] - model.measure(terms, x - d)[0]) / (2 * h)
    scale = np.abs(J_fd).max(axis=1, keepdims=True)
    np.testing.assert_allclose(J / scale, J_fd / scale, rtol=0, atol=JACOBIAN_RTOL)


def test_true_deviation_gives_the_references_exactly() -> None:
    """Volts of a drifted tool, read with bench + the true deviation, are a perfect tool's."""
    tool = draw_tool(3).calibration()
    e = np.array([1.5, -2.0, 0.7, 120.0, -80.0, 40.0, 300.0, -200.0, 150.0, 400.0, -300.0, 90.0])
    bench = perturbed(tool, e)
    model = DriftModel(bench)
    ref = reference_vector(Reference(1.0, 46639.0, 49.0))
    for inc, azi, tf in ((3.0, 40.0, 10.0), (45.0, 200.0, 250.0), (89.0, 300.0, 90.0)):
        terms = model.terms(*_station(tool, inc, azi, tf, 85.0))
        z = model.measure(terms, e)[0]
        for j, name in enumerate(("gl_mg", "hl_nt", "dip_deg")):
            assert abs(z[j] - ref[j]) < ROUND_TRIP_ATOL[name], name
        sv = model.surveys(terms, e)
        assert abs(sv.inc_deg[0] - inc) < 1e-9
        assert abs(sv.azi_deg[0] - azi) < 1e-8
        # and the deviation folded into a calibration reads the same
        cal = model.corrected(e)
        G = cal.gravity(terms.v[:, :3], [85.0])
        H = cal.field(terms.v[:, 3:], [85.0])
        assert abs(compute_surveys(G, H).azi_deg[0] - azi) < 1e-8


def test_zero_deviation_is_the_bench_survey() -> None:
    cal = draw_tool(5).calibration()
    model = DriftModel(cal)
    v, temp = _station(cal, 30.0, 120.0, 45.0, 60.0)
    sv = model.surveys(model.terms(v, temp), np.zeros(N_STATES))
    ref = compute_surveys(cal.gravity(v[:, :3], temp), cal.field(v[:, 3:], temp))
    assert sv.azi_deg[0] == pytest.approx(ref.azi_deg[0], abs=1e-12)
    assert sv.inc_deg[0] == pytest.approx(ref.inc_deg[0], abs=1e-12)


def test_vectorised_over_stations_with_a_state_each() -> None:
    cal = draw_tool(7).calibration()
    model = DriftModel(cal)
    stations = [_station(cal, inc, 60.0, 10.0 * inc, 50.0) for inc in (5.0, 30.0, 70.0)]
    v = np.concatenate([s[0] for s in stations])
    temp = np.concatenate([s[1] for s in stations])
    X = np.random.default_rng(0).standard_normal((3, N_STATES)) * SCALES
    both = model.measure(model.terms(v, temp), X)
    for k in range(3):
        one = model.measure(model.terms(v[k : k + 1], temp[k : k + 1]), X[k])
        np.testing.assert_allclose(both[k], one[0], rtol=1e-14)


def test_process_noise_comes_from_the_sheets() -> None:
    walk = walk_sigma_per_sqrt_h()
    assert walk[0] == pytest.approx(SHEETS["accel"].bias_walk_per_sqrt_h * 1e3)  # mG/sqrt(h)
    assert walk[3] == pytest.approx(SHEETS["mag"].bias_walk_per_sqrt_h)
    assert walk[6] == pytest.approx(SHEETS["accel"].sf_walk_per_sqrt_h * 1e6)  # ppm/sqrt(h)
    Q = process_noise(7200.0)
    np.testing.assert_allclose(np.diag(Q), walk**2 * 2.0)
    assert np.count_nonzero(Q - np.diag(np.diag(Q))) == 0
    assert np.all(process_noise(-5.0) == 0.0)


def test_axis_noise_floor_and_measured_scatter() -> None:
    cal = draw_tool(1).calibration()
    model = DriftModel(cal)
    terms = model.terms(*_station(cal, 20.0, 0.0, 0.0, 40.0))
    sheet = np.array([SHEETS["accel"].noise] * 3 + [SHEETS["mag"].noise] * 3)
    np.testing.assert_allclose(axis_noise(terms, np.full(6, np.nan), 0)[0], sheet)
    quiet = axis_noise(terms, np.full((1, 6), 1e-9), 600)[0]
    np.testing.assert_allclose(quiet, sheet)
    loud_v = np.abs(terms.sf_star[0]) * 10 * sheet * np.sqrt(600)
    np.testing.assert_allclose(axis_noise(terms, loud_v[None], 600)[0], 10 * sheet)


def test_no_field_reference_is_refused() -> None:
    with pytest.raises(ValueError, match="field reference"):
        reference_vector(Reference(1.0))
