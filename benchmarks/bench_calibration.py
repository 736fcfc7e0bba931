"""The bench fit's solver against scipy.optimize.least_squares on the same problem and start.

The problem is the acceptance stand (tilts 0/45/90/135 x 12 rolls x six temperatures, 20 ug and
3 nT noise): the weighted residuals and analytic Jacobian of :class:`TriadProblem`, gauge and
priors already fixed, from the manufacturer's values. Both solvers get the same callables; the
rows time the solve alone and compare the final E it reaches. E(q) itself is only defined to
about 1e-12 relative (perturbing q by 1e-12 moves it by +-2e-12: the residuals carry rounding
of that size), so "equal" means equal to that precision.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Literal

from scipy.optimize import least_squares

from benchmarks.harness import Row, best_of
from estimators.bench.fit import PreparedFit, fit_triad, prepare_fit
from estimators.bench.newton import damped_newton, dense
from estimators.bench.stand import AccelStand, MagStand, Stand
from estimators.core.sensor_model import FloatArray
from pipeline.sim import Scenario, draw_tool, simulate_stand, stand_grid
from pipeline.sim.run import scenario_reference

Method = Literal["lm", "trf"]


def _stands() -> tuple[AccelStand, MagStand]:
    tool = draw_tool(1)
    ref = scenario_reference(Scenario(seed=1))
    assert ref.field_nt is not None
    rows = simulate_stand(tool, stand_grid(), ref, 20e-6, 3.0, seed=1)
    accel = AccelStand(rows.v[:, :3], rows.temp_c, rows.g_ref, rows.tilt_deg, rows.toolface_deg)
    G = fit_triad(accel, 30).coefficients.to_vector_frame(rows.v[:, :3], rows.temp_c)
    mag = MagStand(
        rows.v[:, 3:], rows.temp_c, G, ref.field_nt, ref.dip_deg, rows.azimuth_deg, rows.tilt_deg
    )
    return accel, mag


def _solvers(
    prep: PreparedFit,
) -> tuple[Callable[[], float], Callable[[Method], Callable[[], float]]]:
    p = prep.problem
    n = prep.n_positions

    def ours() -> float:
        return damped_newton(dense(p.residuals), prep.q0, n, p.param.x, prep.x_floor).E

    def fun(q: FloatArray) -> FloatArray:
        return p.residuals(q, False)[0]

    def jac(q: FloatArray) -> FloatArray:
        J = p.residuals(q, True)[1]
        assert J is not None
        return J

    def peer(method: Method) -> Callable[[], float]:
        def solve() -> float:
            return 2.0 * float(least_squares(fun, prep.q0, jac=jac, method=method).cost) / n

        return solve

    return ours, peer


def _rows(label: str, stand: Stand) -> Iterable[Row]:
    prep = prepare_fit(stand, 30)
    ours, peer = _solvers(prep)
    E_ours = ours()
    runs: tuple[tuple[Method, int], ...] = (("lm", 10), ("trf", 5))
    for method, repeat in runs:
        name = f"least_squares {method}"
        yield Row(
            f"{label} 30-parameter fit, {len(stand)} positions: solve time",
            best_of(ours, repeat),
            name,
            best_of(peer(method), repeat),
            goal="< 1",
        )
        # E agrees to its own rounding (~1e-12), below what a 3-digit ratio shows
        E_peer = peer(method)()
        yield Row(
            f"{label} 30-parameter fit: final E (ours/peer - 1 = {E_ours / E_peer - 1:+.1e})",
            E_ours,
            name,
            E_peer,
            unit="",
            goal="<= 1 (to 1e-12)",
        )


def rows() -> Iterable[Row]:
    accel, mag = _stands()
    yield from _rows("accelerometer", accel)
    yield from _rows("magnetometer", mag)
