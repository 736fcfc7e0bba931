"""Bench calibration of one triad: the paper's E (eqs 16-20) minimised by damped Newton-Raphson.

The objective over N stand positions, with every residual divided by its expected noise
(:mod:`estimators.bench.stand`) so that neither the result nor E depends on units:

.. math::

    E = \\frac{1}{N} \\sum_k \\left(\\frac{e_{gk}}{\\sigma_g}\\right)^2
      + \\frac{1}{N} \\sum_k \\left(\\frac{e_{Tk}}{\\sigma_T}\\right)^2 + \\dots
      \\qquad (18)-(20)

(the paper's unweighted E_g and E_T are reported beside it). The coefficients are those of eqs
(1)-(8): 12 (SF, B, m; ``n_params=12``) or 30 (with the cubic temperature terms), solved in
tolerance-scaled coordinates from the manufacturer's values (:mod:`estimators.bench.problem`).

Before the fit (:mod:`estimators.bench.observability`) each rotation of the triad's output is tried
on the coefficients at ``x_0``; a rotation that leaves every position's squared residuals
unchanged is an exact symmetry of E (magnitude alone: all three; magnitude and tilt: the one
about the tool axis) and is fixed by convention. Then the Fisher information ``J^T J`` at
``x_0`` in tolerance units is examined: parameters in directions it puts below 1 (the data
determine them less well than the sheet) are held at their prior by adding the residual ``q_j``
(the prior value with the sheet's tolerance as its sigma). SF and B, without which no
calibration exists, are never held at a prior: when the data cannot determine them the fit
fails, saying how many positions are needed.

Standard errors come from ``s^2 (J^T J)^{-1}`` at the solution with ``s^2 = max(1, chi^2_red)``:
the expected noise sets them, and residuals larger than that noise inflate them. The condition
number is that of the tolerance-scaled ``J``.

The data are judged again at the solution, at the noise they show. Residuals ``s`` times their
expected noise (stand positions set by eye, tilts known to a degree where the weights assume
20 urad) mean the data carry ``1/s^2`` of the information their weights claim, so a coefficient
is weakly determined where ``J^T J / s^2`` puts it below 1, the sheet's own information; at the
start (a start far from the solution) or at the expected noise it may have looked determined,
and left free it takes up the references' errors (six positions with rough tilts gave
m_AB = m_BA = 0.479 rad). Such coefficients join the held ones, and every prior residual is then
weighted by ``s``: the maximum a posteriori estimate when the data's noise is ``s`` times the
expected (``E = |r_data|^2 / s^2 + |q_held|^2``, times ``s^2``). The fit is repeated from where it
stood until no coefficient joins and ``s`` settles. Where ``s = 1`` (data at their expected
noise) no coefficient joins and the fit is what it was: a prior that pulled a well determined fit
would be wrong.

Two more things no data set can decide are fixed, or refused. Tilts of 0, 90 and 180 deg alone
(no other tilt, no roll position) cannot tell G from -G: the scale factors and biases of all three
sensors may change sign together; the fit then takes the solution whose scale factors have the
sheet's sign. And a solution no calibration file may hold (a scale factor or bias of another
sign or unit: cli.md's checks) or a non-orthogonality term beyond ``PHYSICAL_M_RAD`` is no
triad's: the fit is refused, with the term (and its standard error), rather than written.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from estimators.bench import observability as obs
from estimators.bench.newton import (
    Iteration,
    NewtonResult,
    NewtonSettings,
    NormalEquations,
    damped_newton,
)
from estimators.bench.problem import (
    TriadProblem,
    core_indices,
    free_indices,
    nominal_start,
    parametrise,
    sheet_scale,
    station_residuals,
)
from estimators.bench.stand import AccelStand, Noise, Stand
from estimators.core.calibration import Calibration
from estimators.core.sensor_model import FloatArray, TriadCoefficients, TriadKind, coefficient_names
from estimators.core.sheets import SHEETS, SensorSheet
from estimators.errors import CalibrationFileError, InsufficientDataError, NotConvergedError

ModelSize = Literal[12, 30]
IntArray = NDArray[np.intp]

EQ22_FLOOR = 1e-3  # eq (22) denominators floored at this fraction of the sheet tolerance
GAUGE_PROBE_RAD = 1e-3  # the trial rotation of the output that tests for a symmetry
GAUGE_RTOL = 1e-9  # relative change of every position's E below this: an exact symmetry
DESIGN_MAX_PICKS = 48
DESIGN_TARGET = 100.0  # suggested positions should bring each weak direction to tolerance/10
EXTRA_DESIGN_TEMPS = (-5.0, 15.0, 35.0, 55.0)  # offsets from T_C offered for temperature terms
# beyond this the axes are out of square by ~3 deg: the fit took up something else (a tilt in
# another convention, a sensor wired to another column), 25x the sheet's 2 mrad tolerance
PHYSICAL_M_RAD = 0.05
NOISE_SCALE_SETTLED = 0.1  # relative change of s below which the MAP rounds stop


@dataclass(frozen=True)
class GaugeAxis:
    """How the rotation of the triad about one axis was fixed."""

    axis: str
    fixed_by: str  # "data (...)" or "convention m_XY = m_YX"
    e_change: float  # largest relative change of a position's E under a 1 mrad rotation


@dataclass(frozen=True)
class Undetermined:
    """Coefficients the data could not determine, held at their prior, and how to fix that."""

    parameters: list[str]
    eigenvalues: list[float]
    suggested_positions: list[dict[str, float]]
    resolved_by_suggestion: bool
    prior: dict[str, tuple[float, float]]  # value and sigma of each, in the coefficient's unit
    noise_scale: float  # s: the data judged at s times their expected noise (1: as expected)


@dataclass(frozen=True)
class TriadFit:
    """Everything a bench fit of one triad found, for the calibration file and the report."""

    kind: TriadKind
    n_params: int
    T_C: float
    coefficients: TriadCoefficients
    std_errors: FloatArray  # (30,), 0 where a coefficient was not fitted
    covariance: FloatArray  # (30, 30)
    fitted: list[str]
    iterations: int
    converged: bool
    reason: str
    history: list[Iteration]
    evaluations: int
    E: float  # weighted data E (eq 20 with weights), dimensionless
    E_terms: dict[str, dict[str, float | str]]
    sigma: dict[str, float]
    noise: Noise
    n_positions: int
    references: tuple[str, ...]
    rank: int  # of the data's Jacobian at the solution, gauge fixed
    n_fitted: int  # coefficients solved for once the gauge is fixed
    gauge: list[GaugeAxis]
    condition_number: float
    chi2_reduced: float
    held_at_prior: list[str]
    undetermined: Undetermined | None
    station_residuals: dict[str, FloatArray]  # weighted, per position (NaN where not used)
    station_raw: dict[str, FloatArray]  # in the block's unit, per position
    units: dict[str, str] = field(default_factory=dict)
    E_with_priors: float = 0.0
    sign_fixed_by: str | None = None  # set where the data could not tell G from -G

    @property
    def std_dict(self) -> dict[str, float]:
        names = coefficient_names(self.kind)
        return {names[i]: float(self.std_errors[i]) for i in range(30) if names[i] in self.fitted}


def minimum_positions(stand: Stand) -> int:
    """Positions below which no fit is attempted: 6 with a direction reference, else 9."""
    return 6 if len(stand.references) > 1 else 9


def _needs_text(stand: Stand, n_params: int) -> str:
    what = "accelerometer" if stand.kind == "accel" else "magnetometer"
    if len(stand.references) > 1:
        base = (
            f"a {n_params}-parameter {what} fit needs at least 6 positions with every sensor "
            "axis pointing both along and against the reference (the six-position test)"
        )
    else:
        base = (
            f"a magnitude-only {what} fit needs at least 9 still orientations spread over the "
            "sphere (12 or more recommended)"
        )
    if n_params == 30:
        base += ", at 4 or more temperatures for the temperature terms"
    return base


@dataclass(frozen=True)
class PreparedFit:
    """A triad's bench problem with its gauge fixed and its priors chosen, ready to solve."""

    problem: TriadProblem
    gauge: list[GaugeAxis]
    held: IntArray  # q indices held at the prior
    x_floor: FloatArray  # eq (22) denominators' floor, per coefficient

    @property
    def q0(self) -> FloatArray:
        return np.zeros(self.problem.param.size)

    @property
    def n_positions(self) -> int:
        return len(self.problem.stand)


def prepare_fit(
    stand: Stand,
    n_params: int = 30,
    T_C: float = 30.0,
    noise: Noise | None = None,
    x_start: FloatArray | None = None,
    sheet: SensorSheet | None = None,
) -> PreparedFit:
    """Steps 1-2 of a fit: the gauge and the weak directions (see the module docstring).

    Raises
    ------
    InsufficientDataError
        Too few positions, or SF/B not determined by them (the message says what is needed).
    """
    kind = stand.kind
    sheet = sheet or SHEETS[kind]
    if noise is None:
        noise = Noise(sheet.noise, SHEETS["accel"].noise if kind == "mag" else 0.0)
    x0 = nominal_start(kind, sheet) if x_start is None else np.asarray(x_start, dtype=np.float64)
    free = free_indices(n_params)
    n = len(stand)
    need = minimum_positions(stand)
    if n < need:
        raise InsufficientDataError(
            f"{n} usable stand position{'s' if n != 1 else ''}: " + _needs_text(stand, n_params)
        )
    scale = sheet_scale(sheet, x0)

    # 1. which rotations of the triad's output leave every position's residuals unchanged
    p_free = parametrise(kind, free, scale, x0, ())
    probe = TriadProblem(stand, p_free, T_C, noise)
    E0 = _position_E(probe, x0)
    gauge_axes: list[int] = []
    gauge: list[GaugeAxis] = []
    for axis in range(3):
        x_rot = obs.rotate_coefficients(kind, x0, obs.rotation_matrix(axis, GAUGE_PROBE_RAD))
        change = float(np.max(np.abs(_position_E(probe, x_rot) - E0) / (E0 + 1.0)))
        if change < GAUGE_RTOL:
            gauge_axes.append(axis)
            how = f"convention {obs.gauge_convention_text(kind, axis)}"
        else:
            how = "data (" + ", ".join(_seen_by(stand, axis)) + ")"
        gauge.append(GaugeAxis(obs.AXIS_NAMES[axis], how, change))

    # 2. weak directions after the gauge is fixed: held at the prior
    param = parametrise(kind, free, scale, x0, gauge_axes)
    labels = param.labels()
    F = TriadProblem(stand, param, T_C, noise).data_normal(np.zeros(param.size), True).JtJ
    assert F is not None
    weak = obs.weak_directions(F)
    held = weak.involved()
    core = [labels[i] for i in held if set(param.members[i]) & core_indices()]
    if core:
        raise InsufficientDataError(
            f"{', '.join(core)} cannot be determined from these {n} positions: "
            + _needs_text(stand, n_params)
        )
    problem = TriadProblem(stand, param, T_C, noise, held)
    return PreparedFit(problem, gauge, held, EQ22_FLOOR * scale)


def fit_triad(  # noqa: PLR0913  (the data, the model, the solver's settings, an observer)
    stand: Stand,
    n_params: int = 30,
    T_C: float = 30.0,
    noise: Noise | None = None,
    x_start: FloatArray | None = None,
    sheet: SensorSheet | None = None,
    newton: NewtonSettings | None = None,
    design: bool = True,
    progress: ProgressFn | None = None,
) -> TriadFit:
    """Fit one triad's 12 or 30 coefficients to stand data (see the module docstring).

    ``progress``, where given, is told of every accepted Newton step and of every block of rows
    each pass over the stand has done (:class:`FitProgress`): the fit itself prints nothing.

    Raises
    ------
    InsufficientDataError
        Too few positions, SF/B not determined by them (the message says what is needed), or a
        solution no triad has (a non-orthogonality beyond ``PHYSICAL_M_RAD``): refused.
    NotConvergedError
        Eq (22) not met within ``newton.max_iter`` iterations.
    """
    prep = prepare_fit(stand, n_params, T_C, noise, x_start, sheet)
    problem, result, w = _solve_map(prep, newton or NewtonSettings(), progress)
    result, sign = _sheet_sign(problem, result)
    param, held = problem.param, problem.prior_q
    kind, n, noise = stand.kind, len(stand), problem.noise
    labels = param.labels()

    # 4. statistics at the solution
    chi2_red = _chi2_reduced(problem, result)
    assert result.normal.JtJ is not None
    JtJ_inv = np.linalg.pinv(result.normal.JtJ)
    # expected noise sets the errors; residuals larger than it (model error, a noisier bench)
    # inflate them, smaller ones never shrink them below what the noise allows
    cov_q = max(1.0, chi2_red) * JtJ_inv
    T = param.Z
    cov_x = T @ cov_q @ T.T
    x_hat = param.x(result.q)
    std_errors = np.sqrt(np.clip(np.diag(cov_x), 0.0, None))
    _refuse_unphysical(kind, x_hat, std_errors)
    blocks = problem.blocks(x_hat)
    sigma = problem.sigma
    weighted, raw = station_residuals(blocks, sigma, n)
    E_terms: dict[str, dict[str, float | str]] = {}
    sigma_summary: dict[str, float] = {}
    units: dict[str, str] = {}
    start = 0
    for b in blocks:
        sig = sigma[start : start + b.e.size]
        start += b.e.size
        E_terms[b.name] = {
            "weighted": float(np.sum((b.e / sig) ** 2) / n),
            "raw": float(np.sum(b.e**2) / n),
            "raw_unit": f"({b.unit})^2",
        }
        sigma_summary[b.name] = float(np.median(sig))
        units[b.name] = b.unit
    R_data = problem.data_factor(result.q)
    R_prior = problem.prior_weight * np.eye(param.size)[held]
    names = coefficient_names(kind)
    held_names = [labels[i] for i in held]
    undetermined = None
    if held.size:
        undetermined = _undetermined(stand, problem, result.q, n_params, design, w)
    return TriadFit(
        kind=kind,
        n_params=n_params,
        T_C=T_C,
        coefficients=TriadCoefficients.from_vector(kind, x_hat),
        std_errors=std_errors,
        covariance=cov_x,
        fitted=[names[i] for i in free_indices(n_params)],
        iterations=result.iterations,
        converged=result.converged,
        reason=result.reason,
        history=result.history,
        evaluations=result.evaluations,
        E=problem.data_normal(result.q, False).rtr / n,
        E_terms=E_terms,
        sigma=sigma_summary,
        noise=noise,
        n_positions=n,
        references=stand.references,
        rank=obs.numerical_rank(R_data)[0],
        n_fitted=param.size,
        gauge=prep.gauge,
        condition_number=obs.condition_number(np.vstack([R_data, R_prior])),
        chi2_reduced=chi2_red,
        held_at_prior=held_names,
        undetermined=undetermined,
        station_residuals=weighted,
        station_raw=raw,
        units=units,
        E_with_priors=result.E,
        sign_fixed_by=sign,
    )


@dataclass(frozen=True)
class FitProgress:
    """Where a fit stands, for a progress line."""

    kind: TriadKind
    iteration: int  # Newton steps accepted in the solve under way
    E: float  # at the last accepted point (NaN before the first pass is done)
    rows_done: int  # of the pass over the stand under way
    rows_total: int


ProgressFn = Callable[[FitProgress], None]


class _Reporter:
    """Combines the solver's steps and the problem's blocks of rows into :class:`FitProgress`."""

    def __init__(self, kind: TriadKind, progress: ProgressFn) -> None:
        self.kind = kind
        self.progress = progress
        self.iteration = 0
        self.E = math.nan
        self.rows_total = 0

    def rows(self, done: int, total: int) -> None:
        self.rows_total = total
        self.progress(FitProgress(self.kind, self.iteration, self.E, done, total))

    def step(self, iteration: int, E: float) -> None:
        self.iteration, self.E = iteration, E
        self.progress(FitProgress(self.kind, iteration, E, self.rows_total, self.rows_total))


def _solve(
    problem: TriadProblem,
    q0: FloatArray,
    prep: PreparedFit,
    settings: NewtonSettings,
    progress: ProgressFn | None,
) -> NewtonResult:
    reporter = None if progress is None else _Reporter(problem.stand.kind, progress)

    def normal(q: FloatArray, want_jacobian: bool) -> NormalEquations:
        on_rows = None if reporter is None else reporter.rows
        return problem.normal_equations(q, want_jacobian, on_rows)

    on_step = None if reporter is None else reporter.step
    result = damped_newton(
        normal, q0, prep.n_positions, problem.param.x, prep.x_floor, settings, on_step
    )
    if not result.converged:
        raise NotConvergedError(f"{problem.stand.kind} fit did not converge: {result.reason}")
    return result


def _chi2_reduced(problem: TriadProblem, result: NewtonResult) -> float:
    normal = result.normal
    return normal.rtr / max(normal.size - problem.param.size, 1)


def _solve_map(
    prep: PreparedFit, settings: NewtonSettings, progress: ProgressFn | None
) -> tuple[TriadProblem, NewtonResult, float]:
    """Step 3: the fit, repeated while the data, judged at the noise they show, hold more
    coefficients at their prior (see the module docstring). Returns the last problem, its
    solution and the prior weight ``s`` it used (1 where one fit sufficed)."""
    problem = prep.problem
    result = _solve(problem, prep.q0, prep, settings, progress)
    w = 1.0
    for _ in range(problem.param.size + 1):  # each round holds one more, or settles s
        s = math.sqrt(max(1.0, _chi2_reduced(problem, result)))
        F = problem.data_normal(result.q, True).JtJ
        assert F is not None
        weaker = _weak_at_noise(problem, F, s)
        settled = w == 1.0 or abs(s - w) <= NOISE_SCALE_SETTLED * w
        if weaker.size == 0 and settled:
            break
        w = s
        held = np.union1d(problem.prior_q, weaker).astype(np.intp)
        problem = TriadProblem(problem.stand, problem.param, problem.T_C, problem.noise, held, w)
        q_start = result.q.copy()
        q_start[held] = 0.0  # from where the fit stood, the held ones at their prior
        result = _solve(problem, q_start, prep, settings, progress)
    return problem, result, w


def _weak_at_noise(problem: TriadProblem, F: FloatArray, s: float) -> IntArray:
    """Coefficients (q indices), neither held already nor SF/B, that data ``s`` times noisier
    than expected determine less well than the sheet: below 1 in ``F / s^2`` (``F = J^T J`` of
    the data)."""
    weak = obs.weak_directions(F / s**2)
    core = core_indices()
    return np.array(
        [
            i
            for i in weak.involved()
            if i not in problem.prior_q and not set(problem.param.members[i]) & core
        ],
        dtype=np.intp,
    )


def _mirrored(kind: TriadKind, x: FloatArray) -> FloatArray:
    """The coefficients that read -G where ``x`` reads G: every SF and B power negated."""
    c = TriadCoefficients.from_vector(kind, x)
    return TriadCoefficients(kind, -c.sf, -c.bias, c.m).to_vector()


def _sheet_sign(problem: TriadProblem, result: NewtonResult) -> tuple[NewtonResult, str | None]:
    """The mirror of a solution whose scale factors are all negative, where the data cannot
    tell the two apart (every position's E the same): the one with the sheet's sign."""
    param, kind = problem.param, problem.stand.kind
    x = param.x(result.q)
    if not np.all(TriadCoefficients.from_vector(kind, x).sf[:, 0] < 0):
        return result, None
    x_m = _mirrored(kind, x)
    E, E_m = _position_E(problem, x), _position_E(problem, x_m)
    if float(np.max(np.abs(E_m - E) / (E + 1.0))) >= GAUGE_RTOL:
        return result, None  # not a symmetry of these data: a solution to refuse, not to flip
    q_m = np.linalg.lstsq(param.Z, x_m - param.x0, rcond=None)[0]
    normal = problem.normal_equations(q_m, True)
    how = (
        "convention SF > 0 (the sheet's sign): tilts of 0, 90 and 180 deg alone cannot tell G "
        "from -G"
    )
    return replace(result, q=q_m, normal=normal, E=normal.rtr / len(problem.stand)), how


def _refuse_unphysical(kind: TriadKind, x: FloatArray, std_errors: FloatArray) -> None:
    """Axes out of square, or a solution no calibration file may hold (cli.md: a scale factor
    of another sign or unit, a bias of another unit): refused, with the reason."""
    names = coefficient_names(kind)
    worst = 24 + int(np.argmax(np.abs(x[24:])))
    m = float(x[worst])
    if abs(m) > PHYSICAL_M_RAD:
        raise InsufficientDataError(
            f"{kind} fit refused: {names[worst]} = {m:.3g} rad puts two axes "
            f"{math.degrees(abs(m)):.1f} deg out of square, beyond any real triad (|m| <= "
            f"{PHYSICAL_M_RAD:g} rad), and the data determine it (standard error "
            f"{std_errors[worst]:.2g} rad): check that each sensor column is the axis it names "
            "and that the stand references are in this project's conventions (conventions.md)"
        )
    coeffs = TriadCoefficients.from_vector(kind, x)
    try:
        Calibration.from_mapping(Calibration().with_triad(kind, coeffs).to_mapping())
    except CalibrationFileError as exc:
        raise InsufficientDataError(f"{kind} fit refused: {exc.message}") from None


def _position_E(problem: TriadProblem, x: FloatArray) -> FloatArray:
    """Sum of squared weighted residuals per stand position at coefficients ``x``."""
    blocks = problem.blocks(x)
    e = np.concatenate([b.e for b in blocks])
    station = np.concatenate([b.station for b in blocks])
    w = (e / problem.sigma) ** 2
    return np.asarray(np.bincount(station, weights=w, minlength=len(problem.stand)), dtype=float)


def _seen_by(stand: Stand, axis: int) -> list[str]:
    if isinstance(stand, AccelStand):
        return ["toolface_deg"] if axis == 2 else ["tilt_deg"]
    return [r for r in stand.references if r != "field"] or ["field"]


def _undetermined(
    stand: Stand,
    problem: TriadProblem,
    q_hat: FloatArray,
    n_params: int,
    design: bool,
    noise_scale: float,
) -> Undetermined:
    """Which coefficients were held at the prior (with its value and sigma), and stand
    positions that would free them, judged at the noise the data show."""
    param = problem.param
    labels = param.labels()
    held_names = [labels[i] for i in problem.prior_q]
    prior = {
        labels[i]: (float(param.x0[param.members[i][0]]), float(param.Z[param.members[i][0], i]))
        for i in problem.prior_q
    }
    F_data = problem.data_normal(q_hat, True).JtJ
    assert F_data is not None
    F = F_data / noise_scale**2
    weak = obs.weak_directions(F)
    if not design or weak.count == 0:
        return Undetermined(held_names, weak.eigenvalues.tolist(), [], False, prior, noise_scale)
    coeffs = TriadCoefficients.from_vector(stand.kind, param.x(q_hat))
    temps = sorted({float(round(float(t))) for t in stand.temp_c})
    if n_params == 30:
        temps = sorted(set(temps) | {problem.T_C + d for d in EXTRA_DESIGN_TEMPS})
    cand, cand_labels = stand.candidates(coeffs, problem.T_C, temps)
    cp = TriadProblem(cand, param, problem.T_C, problem.noise)
    _, Jc = cp.residuals(q_hat, True)
    assert Jc is not None
    Jc = Jc / noise_scale
    station = np.concatenate([b.station for b in cp.blocks(param.x(q_hat))])
    rows = [Jc[station == c] for c in range(len(cand))]
    picks, final = obs.greedy_design(F, weak.vectors, rows, DESIGN_TARGET, DESIGN_MAX_PICKS)
    suggested: list[dict[str, float]] = []
    for i in picks:  # the same position may be worth repeating: count it instead of listing it
        for s in suggested:
            if all(s[k] == v for k, v in cand_labels[i].items()):
                s["count"] += 1
                break
        else:
            suggested.append({**cand_labels[i], "count": 1})
    return Undetermined(
        held_names,
        weak.eigenvalues.tolist(),
        suggested,
        bool(final.size and final.min() >= DESIGN_TARGET),
        prior,
        noise_scale,
    )
