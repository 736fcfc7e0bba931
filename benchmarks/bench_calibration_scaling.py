"""How the bench fit's time and memory grow with the stand rows, against scipy's least_squares.

The problem is one accelerometer triad, 30 coefficients, on 1e4 and 1e5 random stand positions
(uniform attitudes, 0-120 degC, 20 ug noise): the gauge and priors fixed once
(:func:`prepare_fit`), then both solvers from the manufacturer's values. Ours is the damped
Newton-Raphson on normal equations summed a block of rows at a time
(:meth:`TriadProblem.normal_equations`); the peer, ``least_squares`` (``lm``), gets the whole
weighted residual vector and its Jacobian, as any dense solver must. Peak memory is traced
(``tracemalloc``: numpy's buffers included) over the solve, and over the whole ``fit_triad``
(statistics, per-position residuals) for the goal: within twice the stand's own arrays plus
the constant working set of one block of rows (``BLOCK_WORKSPACE_MB``). 1e6 rows are left out:
the peer alone needs its 0.7 GB Jacobian several times over, minutes per run on the shared
machine.
"""

from __future__ import annotations

import time
import tracemalloc
from collections.abc import Callable, Iterable

from scipy.optimize import least_squares

from benchmarks.harness import Row
from estimators.bench.fit import fit_triad, prepare_fit
from estimators.bench.newton import damped_newton
from estimators.bench.stand import AccelStand
from estimators.core.sensor_model import FloatArray
from pipeline.sim import Scenario, draw_tool, random_attitudes, simulate_stand
from pipeline.sim.run import scenario_reference

SIZES = (10_000, 100_000)
MB = 2.0**20
# one block of 8192 rows: its (rows, 3, 30) Jacobian and the einsum intermediates, a few times
BLOCK_WORKSPACE_MB = 64.0


def _stand(n: int) -> AccelStand:
    rows = simulate_stand(
        draw_tool(1), random_attitudes(n, 1, (0.0, 120.0)), scenario_reference(Scenario(seed=1))
    )
    return AccelStand(rows.v[:, :3], rows.temp_c, rows.g_ref, rows.tilt_deg, rows.toolface_deg)


def _inputs_mb(stand: AccelStand) -> float:
    arrays = (stand.volts, stand.temp_c, stand.gravity_g, stand.tilt_deg, stand.toolface_deg)
    return sum(a.nbytes for a in arrays if a is not None) / MB


def _seconds(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _peak_mb(fn: Callable[[], object]) -> float:
    """Traced peak of one run (a separate run from the timed one: tracing slows it)."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / MB
    finally:
        tracemalloc.stop()


def _solvers(stand: AccelStand) -> tuple[Callable[[], float], Callable[[], float]]:
    prep = prepare_fit(stand, 30)
    p, n = prep.problem, prep.n_positions

    def ours() -> float:
        return damped_newton(p.normal_equations, prep.q0, n, p.param.x, prep.x_floor).E

    def fun(q: FloatArray) -> FloatArray:
        return p.residuals(q, False)[0]

    def jac(q: FloatArray) -> FloatArray:
        J = p.residuals(q, True)[1]
        assert J is not None
        return J

    def peer() -> float:
        return 2.0 * float(least_squares(fun, prep.q0, jac=jac, method="lm").cost) / n

    return ours, peer


def rows() -> Iterable[Row]:
    peer_name = "least_squares lm"
    grown: dict[str, list[float]] = {"ours": [], "peer": []}
    for n in SIZES:
        stand = _stand(n)
        ours, peer = _solvers(stand)
        t_ours, m_ours = _seconds(ours), _peak_mb(ours)
        t_peer, m_peer = _seconds(peer), _peak_mb(peer)
        grown["ours"].append(m_ours)
        grown["peer"].append(m_peer)
        label = f"accelerometer 30-parameter fit, {n:.0e} rows"
        yield Row(f"{label}: solve time", t_ours, peer_name, t_peer, goal="< 1")
        yield Row(f"{label}: solve peak memory", m_ours, peer_name, m_peer, unit="MB", goal="< 1")
        inputs = _inputs_mb(stand)
        m_fit = _peak_mb(lambda: fit_triad(stand, 30))  # noqa: B023  (called at once)
        limit = 2.0 * inputs + BLOCK_WORKSPACE_MB
        yield Row(
            f"{label}: whole fit_triad peak (inputs {inputs:.1f} MB)",
            m_fit,
            f"{peer_name} solve",
            m_peer,
            unit="MB",
            goal=f"<= {limit:.1f} MB",
        )
    rows_added = SIZES[-1] - SIZES[0]
    per_row = {k: (v[-1] - v[0]) * MB / rows_added for k, v in grown.items()}
    yield Row(
        f"solve peak memory growth, {SIZES[0]:.0e} to {SIZES[-1]:.0e} rows, per row",
        per_row["ours"],
        peer_name,
        per_row["peer"],
        unit="B",
        goal="< 0.1",
    )
