"""The paper's damped Newton-Raphson (eq 21) with a line search and the eq (22) stopping rule.

For an objective ``E(q) = (1/N) sum_k r_k(q)^2`` with residuals ``r`` and their Jacobian ``J``,
the solver sees only the normal equations (:class:`NormalEquations`: ``J^T J``, ``J^T r`` and
``r^T r``), which a problem may sum over blocks of its rows so that ``J`` is never whole:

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
class NormalEquations:
    """``r^T r`` of residuals ``r`` and, where the Jacobian was asked for, ``J^T J`` and ``J^T r``.

    Sums over blocks of rows (``+``) give those of the rows together.
    """

    rtr: float
    size: int  # residuals behind the sums
    JtJ: FloatArray | None = None
    Jtr: FloatArray | None = None

    def __add__(self, other: NormalEquations) -> NormalEquations:
        if self.JtJ is None or other.JtJ is None or self.Jtr is None or other.Jtr is None:
            return NormalEquations(self.rtr + other.rtr, self.size + other.size)
        return NormalEquations(
            self.rtr + other.rtr, self.size + other.size, self.JtJ + other.JtJ, self.Jtr + other.Jtr
        )


NormalFn = Callable[[FloatArray, bool], NormalEquations]
"""``fun(q, want_jacobian) -> NormalEquations`` (``JtJ``, ``Jtr`` None unless wanted)."""
IterationFn = Callable[[int, float], None]
"""``on_iteration(iterations_done, E)``, after every accepted step."""


def normal_equations(r: FloatArray, J: FloatArray | None) -> NormalEquations:
    """The normal equations of residuals ``r`` and their Jacobian ``J`` (None: ``r^T r`` alone)."""
    rtr = float(r @ r)
    if J is None:
        return NormalEquations(rtr, r.size)
    # einsum, not BLAS: products this small gain nothing from BLAS threads, and on a loaded
    # machine those threads' contention made the solve 10-20x slower
    return NormalEquations(rtr, r.size, np.einsum("ki,kj->ij", J, J), np.einsum("ki,k->i", J, r))


def dense(fun: ResidualFn) -> NormalFn:
    """A residual function as the solver takes it: its residuals' normal equations."""

    def normal(q: FloatArray, want_jacobian: bool) -> NormalEquations:
        return normal_equations(*fun(q, want_jacobian))

    return normal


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
    normal: NormalEquations  # at q, with J^T J and J^T r
    history: list[Iteration] = field(default_factory=list)
    evaluations: int = 0


def relative_change(x_new: FloatArray, x_old: FloatArray, x_floor: FloatArray) -> float:
    """Eq (22): the largest relative change over the parameters, with floored denominators."""
    mean = np.maximum(np.abs(0.5 * (x_new + x_old)), x_floor)
    return float(np.max(np.abs(x_new - x_old) / mean)) if x_new.size else 0.0


def _newton_step(normal: NormalEquations, n: int) -> tuple[FloatArray, FloatArray]:
    assert normal.JtJ is not None
    assert normal.Jtr is not None
    grad = (2.0 / n) * normal.Jtr
    H = (2.0 / n) * normal.JtJ
    step: FloatArray
    try:
        step = -scipy.linalg.cho_solve(scipy.linalg.cho_factor(H), grad)
    except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
        # singular H: the least-norm Gauss-Newton step instead
        step = -np.linalg.lstsq(H, grad, rcond=None)[0]
    return step, grad


def damped_newton(
    fun: NormalFn,
    q0: FloatArray,
    n_terms: int,
    to_x: Callable[[FloatArray], FloatArray],
    x_floor: FloatArray,
    settings: NewtonSettings = NewtonSettings(),
    on_iteration: IterationFn | None = None,
) -> NewtonResult:
    """Minimise ``E = |r|^2 / n_terms`` from ``q0``; see the module docstring for the method.

    Parameters
    ----------
    fun : ``fun(q, want_jacobian) -> NormalEquations`` (:func:`dense` makes one of ``(r, J)``)
    q0 : starting point in the solver's (scaled) coordinates
    n_terms : N of eqs (18)-(19), the number of stand positions
    to_x : maps ``q`` to the physical parameters the eq (22) rule is measured on
    x_floor : floor of the eq (22) denominators, same shape as ``to_x(q)``
    settings : the stopping rule and the line search's constants
    on_iteration : told the iterations done and E after each accepted step (progress)
    """
    eps, max_iter = settings.eps, settings.max_iter
    armijo, min_alpha = settings.armijo, settings.min_alpha
    q = np.array(q0, dtype=np.float64)
    normal = fun(q, True)
    E = normal.rtr / n_terms
    history: list[Iteration] = []
    evaluations = 1
    for it in range(1, max_iter + 1):
        step, grad = _newton_step(normal, n_terms)
        x_old = to_x(q)
        slope = float(grad @ step)
        alpha = 1.0
        change_full = relative_change(to_x(q + step), x_old, x_floor)
        while True:
            q_try = q + alpha * step
            # the full step is nearly always taken: evaluate its Jacobian with it, once
            with np.errstate(all="ignore"):  # a trial step may overflow: E is then not finite
                trial = fun(q_try, alpha == 1.0)
                E_try = trial.rtr / n_terms
            evaluations += 1
            if np.isfinite(E_try) and E_try <= E + armijo * alpha * slope:
                break
            if alpha == 1.0 and change_full < eps and E_try <= E * (1.0 + E_ROUNDING):
                # A step already below eq (22) moves E by rounding only: nothing to search.
                # Converged; of the two points, the one with the lower E is returned.
                history.append(Iteration(min(E, E_try), 1.0, change_full))
                reason = f"eq (22) met: max relative change {change_full:.2e} < {eps:g}"
                if E_try < E:
                    q, normal, E = q_try, trial, E_try
                if on_iteration is not None:
                    on_iteration(it, E)
                return NewtonResult(q, E, it, True, reason, normal, history, evaluations)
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
            return NewtonResult(q, E, it - 1, converged, reason, normal, history, evaluations)
        q, E = q_try, E_try
        if trial.JtJ is None:
            trial = fun(q, True)
            evaluations += 1
        normal = trial
        change = relative_change(to_x(q), x_old, x_floor)
        history.append(Iteration(E, alpha, change))
        if on_iteration is not None:
            on_iteration(it, E)
        if change < eps:
            reason = f"eq (22) met: max relative change {change:.2e} < {eps:g}"
            return NewtonResult(q, E, it, True, reason, normal, history, evaluations)
    return NewtonResult(
        q,
        E,
        max_iter,
        False,
        f"eq (22) not met after {max_iter} iterations (last change "
        f"{history[-1].max_relative_change:.2e})"
        if history
        else "no iterations",
        normal,
        history,
        evaluations,
    )
