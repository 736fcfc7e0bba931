"""The damped Newton-Raphson solver on its own: line search, eq (22), failure to converge."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from estimators.bench.fit import fit_triad
from estimators.bench.newton import NewtonSettings, damped_newton, dense, relative_change
from estimators.bench.stand import AccelStand
from estimators.errors import NotConvergedError
from pipeline.sim import Scenario, draw_tool, simulate_stand, stand_grid
from pipeline.sim.run import scenario_reference

T = np.linspace(0.0, 4.0, 40)
Y = 2.5 * np.exp(-1.3 * T) + 0.01 * np.sin(7 * T)  # not exactly the model: nonzero residuals


def _fun(q: np.ndarray, want: bool) -> tuple[np.ndarray, np.ndarray | None]:
    a, b = q
    e = np.exp(b * T)
    r = a * e - Y
    return r, (np.column_stack([e, a * T * e]) if want else None)


def test_far_start_needs_the_line_search_and_reaches_scipys_minimum() -> None:
    q0 = np.array([1.0, -5.0])  # far too steep a decay: the first full steps overshoot
    res = damped_newton(dense(_fun), q0, len(T), lambda q: q, np.full(2, 1e-9))
    assert res.converged
    assert any(h.alpha < 1.0 for h in res.history)
    assert all(h1.E <= h0.E for h0, h1 in zip(res.history, res.history[1:], strict=False))

    def fun(q: np.ndarray) -> np.ndarray:
        return _fun(q, False)[0]

    peer = least_squares(fun, q0, method="lm", xtol=1e-15, ftol=1e-15)
    np.testing.assert_allclose(res.q, peer.x, rtol=1e-6)
    assert res.history[-1].max_relative_change < 1.5e-6


def test_eq22_floor_keeps_a_zero_parameter_from_stalling_it() -> None:
    x_old, x_new = np.array([1.0, 0.0]), np.array([1.0, 1e-12])
    assert relative_change(x_new, x_old, np.zeros(2)) == pytest.approx(2.0)  # 1e-12 / 5e-13
    assert relative_change(x_new, x_old, np.array([1e-3, 1e-3])) == pytest.approx(1e-9)


def test_not_converging_is_a_clear_error() -> None:
    tool = draw_tool(1)
    ref = scenario_reference(Scenario(seed=1))
    rows = simulate_stand(tool, stand_grid(temps_c=(30.0,)), ref)
    stand = AccelStand(rows.v[:, :3], rows.temp_c, rows.g_ref, rows.tilt_deg, rows.toolface_deg)
    with pytest.raises(NotConvergedError, match=r"accel fit did not converge: eq \(22\) not met"):
        fit_triad(stand, 12, newton=NewtonSettings(max_iter=2))
