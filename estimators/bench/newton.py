"""The paper's damped Newton-Raphson (eq 21) with a line search and the eq (22) stopping rule.

For an objective ``E(q) = (1/N) sum_k r_k(q)^2`` with residuals ``r`` and their Jacobian ``J``:

.. math::

    \\nabla E = \\tfrac{2}{N} J^T r, \\qquad
    H = \\tfrac{2}{N} J^T J, \\qquad
    q^{t+1} = q^t - \\alpha\\, H^{-1} \\nabla E \\qquad (21)

The Hessian is Gauss-Newton: the exact one adds ``(2/N) sum_k r_k \\nabla^2 r_k``, which at a
calibration's solution is a sum of noise-sized residuals times bounded curvatures and so small
beside ``J^T J``; leaving it out keeps ``H`` positive definite everywhere, which makes every step
a descent direction (what the line search needs) even from a start far from the solution.

``alpha <= 1`` is found by backtracking from 1 until the Armijo condition
``E(q + alpha d) <= E(q) + c alpha \\nabla E . d`` holds. The iteration stops on eq (22): the
relative change of every parameter below ``eps`` (1.5e-6),

.. math::

    \\max_k \\left| \\frac{x_k^n - x_k^{n-1}}{(x_k^n + x_k^{n-1})/2} \\right| < \\varepsilon
    \\qquad (22)

measured on the physical parameters ``x(q)``. A parameter whose value is near zero would make
the ratio meaningless (0/0), so its denominator is floored at ``x_floor`` (a small fraction of
its data-sheet tolerance), which the caller supplies.

Near the end E can only be resolved to about 1e-12 relative (the residuals carry rounding of
that size), so the Armijo test is meaningless for a Newton step that is itself below eq (22):
such a step ends the iteration without a line search, and of the two points the one with the
lower E is returned.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from estimators.core.sensor_model import FloatArray

EPS_PAPER = 1.5e-6
E_ROUNDING = 1e-12  # relative: how finely E(q) can be resolved (residuals carry ~1e-12 noise)

ResidualFn = Callable[[FloatArray, bool], tuple[FloatArray, FloatArray | None]]
"""``fun(q, want_jacobian) -> (r, J or None)``."""


@dataclass(frozen=True)
class NewtonSettings:
    """When the iteration stops and how its line search backs off.

    Attributes
    ----------
    eps : the eq (22) threshold on the largest relative change
    max_iter : iterations before giving up
    armijo : ``c`` of the Armijo condition
    min_alpha : the smallest damping tried before the line search gives up
    """

    eps: float = EPS_PAPER
    max_iter: int = 50
    armijo: float = 1e-4
    min_alpha: float = 2.0**-30


@dataclass(frozen=True)
class Iteration:
    E: float
    alpha: float
    max_relative_change: float


@dataclass(frozen=True)
class NewtonResult:
    q: FloatArray
    E: float
    iterations: int
    converged: bool
    reason: str
    r: FloatArray
    J: FloatArray
    history: list[Iteration] = field(default_factory=list)
    evaluations: int = 0


def relative_change(x_new: FloatArray, x_old: FloatArray, x_floor: FloatArray) -> float:
    """Eq (22): the largest relative change over the parameters, with floored denominators."""
    mean = np.maximum(np.abs(0.5 * (x_new + x_old)), x_floor)
    return float(np.max(np.abs(x_new - x_old) / mean)) if x_new.size else 0.0


def _newton_step(J: FloatArray, r: FloatArray, n: int) -> tuple[FloatArray, FloatArray]:
    # einsum, not BLAS: products this small gain nothing from BLAS threads, and on a loaded
    # machine those threads' contention made the solve 10-20x slower
    grad = (2.0 / n) * np.einsum("ki,k->i", J, r)
    H = (2.0 / n) * np.einsum("ki,kj->ij", J, J)
    step: FloatArray
    try:
        step = -scipy.linalg.cho_solve(scipy.linalg.cho_factor(H), grad)
    except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
        # singular H: the least-norm Gauss-Newton step instead
        step = -np.linalg.lstsq(J, r, rcond=None)[0]
    return step, grad


def damped_newton(
    fun: ResidualFn,
    q0: FloatArray,
    n_terms: int,
    to_x: Callable[[FloatArray], FloatArray],
    x_floor: FloatArray,
    settings: NewtonSettings = NewtonSettings(),
) -> NewtonResult:
    """Minimise ``E = |r|^2 / n_terms`` from ``q0``; see the module docstring for the method.

    Parameters
    ----------
    fun : ``fun(q, want_jacobian) -> (r, J)``
    q0 : starting point in the solver's (scaled) coordinates
    n_terms : N of eqs (18)-(19), the number of stand positions
    to_x : maps ``q`` to the physical parameters the eq (22) rule is measured on
    x_floor : floor of the eq (22) denominators, same shape as ``to_x(q)``
    settings : the stopping rule and the line search's constants
    """
    eps, max_iter = settings.eps, settings.max_iter
    armijo, min_alpha = settings.armijo, settings.min_alpha
    q = np.array(q0, dtype=np.float64)
    r, J = fun(q, True)
    assert J is not None
    E = float(r @ r) / n_terms
    history: list[Iteration] = []
    evaluations = 1
    for it in range(1, max_iter + 1):
        step, grad = _newton_step(J, r, n_terms)
        x_old = to_x(q)
        slope = float(grad @ step)
        alpha = 1.0
        J_try: FloatArray | None = None
        change_full = relative_change(to_x(q + step), x_old, x_floor)
        while True:
            q_try = q + alpha * step
            # the full step is nearly always taken: evaluate its Jacobian with it, once
            with np.errstate(all="ignore"):  # a trial step may overflow: E is then not finite
                r_try, J_try = fun(q_try, alpha == 1.0)
                E_try = float(r_try @ r_try) / n_terms
            evaluations += 1
            if np.isfinite(E_try) and E_try <= E + armijo * alpha * slope:
                break
            if alpha == 1.0 and change_full < eps and E_try <= E * (1.0 + E_ROUNDING):
                # A step already below eq (22) moves E by rounding only: nothing to search.
                # Converged; of the two points, the one with the lower E is returned.
                history.append(Iteration(min(E, E_try), 1.0, change_full))
                reason = f"eq (22) met: max relative change {change_full:.2e} < {eps:g}"
                if E_try < E:
                    assert J_try is not None
                    q, r, J, E = q_try, r_try, J_try, E_try
                return NewtonResult(q, E, it, True, reason, r, J, history, evaluations)
            alpha *= 0.5
            if alpha < min_alpha:
                break
        if alpha < min_alpha:
            # No decrease along the Newton direction: either E is at its floor in rounding
            # (the full step changes nothing that matters) or the problem is not smooth here.
            converged = change_full < eps
            reason = (
                "eq (22) met; E at its rounding floor"
                if converged
                else "line search found no decrease of E along the Newton direction"
            )
            return NewtonResult(q, E, it - 1, converged, reason, r, J, history, evaluations)
        q, r, E = q_try, r_try, E_try
        if J_try is None:
            r, J_try = fun(q, True)
            evaluations += 1
        assert J_try is not None
        J = J_try
        change = relative_change(to_x(q), x_old, x_floor)
        history.append(Iteration(E, alpha, change))
        if change < eps:
            return NewtonResult(
                q,
                E,
                it,
                True,
                f"eq (22) met: max relative change {change:.2e} < {eps:g}",
                r,
                J,
                history,
                evaluations,
            )
    return NewtonResult(
        q,
        E,
        max_iter,
        False,
        f"eq (22) not met after {max_iter} iterations (last change "
        f"{history[-1].max_relative_change:.2e})"
        if history
        else "no iterations",
        r,
        J,
        history,
        evaluations,
    )
