"""One triad's bench problem: its coefficients in scaled coordinates and its weighted residuals.

The coefficients are solved in coordinates scaled by the data-sheet tolerances,
``x = x_0 + Z q``: ``x_0`` is the start (the manufacturer's value, paper Table 1), ``Z`` carries
the scaling, which coefficients a 12- or 30-parameter model moves, and the gauge (pairs of
non-orthogonality terms merged into one unknown). :class:`TriadProblem` evaluates the residuals of
:mod:`estimators.bench.stand` divided by their expected noise, with the analytic Jacobian in
``q`` through :mod:`estimators.bench.triad_jacobian`, plus ``w q_j`` for every coefficient held at
its prior (the prior's sigma being the sheet tolerance, ``q_j`` is the prior in ``q``; ``w``, 1
unless the residuals show a noise ``w`` times the expected one, weighs it against data whose
weights assume the expected noise: see :mod:`estimators.bench.fit`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimators.bench import observability as obs
from estimators.bench.newton import NormalEquations, normal_equations
from estimators.bench.stand import Block, Noise, Stand
from estimators.bench.triad_jacobian import vectors, vectors_and_jacobian
from estimators.core.sensor_model import FloatArray, TriadCoefficients, TriadKind, coefficient_names
from estimators.core.sheets import SHEETS, SensorSheet
from estimators.errors import InputError

IntArray = NDArray[np.intp]
RowsFn = Callable[[int, int], None]
"""``on_rows(rows_done, rows_total)`` during a pass over the stand."""
BLOCK_ROWS = 8192  # stand positions per block of the normal equations: ~6 MB of Jacobian
TEMPCO_SPAN_C = 60.0  # a temperature power's tolerance: what the linear term does over this span


def free_indices(n_params: int) -> IntArray:
    """Canonical indices of the coefficients a 12- or 30-parameter model fits."""
    if n_params == 30:
        return np.arange(30)
    if n_params == 12:
        return np.array(
            [8 * j for j in range(3)] + [8 * j + 4 for j in range(3)] + [*range(24, 30)]
        )
    raise InputError(f"the model has 12 or 30 parameters, not {n_params}")


def core_indices() -> set[int]:
    """SF and B of each sensor: what a calibration cannot do without."""
    return {8 * j for j in range(3)} | {8 * j + 4 for j in range(3)}


def nominal_start(kind: TriadKind, sheet: SensorSheet | None = None) -> FloatArray:
    """The manufacturer's values: SF nominal, every other coefficient zero (paper, Table 1)."""
    sheet = sheet or SHEETS[kind]
    return TriadCoefficients.nominal(kind, sheet.sf_nominal).to_vector()


def sheet_scale(sheet: SensorSheet, x_start: FloatArray) -> FloatArray:
    """The data-sheet tolerance of every coefficient, in its own unit (the priors' sigma)."""
    s = np.zeros(30)
    for j in range(3):
        sf0 = abs(x_start[8 * j]) or sheet.sf_nominal
        s[8 * j] = sf0 * sheet.sf_tolerance
        s[8 * j + 4] = sheet.bias_max
        for k in (1, 2, 3):
            s[8 * j + k] = sf0 * sheet.sf_tempco_max / TEMPCO_SPAN_C ** (k - 1)
            s[8 * j + 4 + k] = sheet.bias_tempco_max / TEMPCO_SPAN_C ** (k - 1)
    s[24:] = sheet.alignment_max_rad
    return s


@dataclass(frozen=True)
class Parametrisation:
    """``x = x0 + Z q``: which coefficients move, in tolerance units, with the gauge merged."""

    kind: TriadKind
    x0: FloatArray
    Z: FloatArray  # (30, nq)
    members: list[tuple[int, ...]]  # canonical indices behind each q

    @property
    def size(self) -> int:
        return int(self.Z.shape[1])

    def x(self, q: FloatArray) -> FloatArray:
        return np.asarray(self.x0 + self.Z @ q)

    def labels(self) -> list[str]:
        names = coefficient_names(self.kind)
        return ["=".join(names[i] for i in m) for m in self.members]


def parametrise(
    kind: TriadKind, free: IntArray, scale: FloatArray, x0: FloatArray, gauge_axes: Sequence[int]
) -> Parametrisation:
    merged = {obs.gauge_pair(kind, a)[1]: obs.gauge_pair(kind, a)[0] for a in gauge_axes}
    members: list[tuple[int, ...]] = []
    for i in free:
        i = int(i)
        if i in merged:
            continue
        partners = tuple(j for j, k in merged.items() if k == i)
        members.append((i, *partners))
    Z = np.zeros((30, len(members)))
    for col, m in enumerate(members):
        for i in m:
            Z[i, col] = scale[m[0]]
    return Parametrisation(kind, x0, Z, members)


class TriadProblem:
    """Weighted residuals of one triad's stand data, and their Jacobian in ``q``.

    The solver's normal equations are summed over ``BLOCK_ROWS`` stand positions at a time, so
    that the Jacobian, ``(rows, 3, 30)`` in the coefficients, never exists for every row at once:
    memory then stays that of the stand whatever its size.
    """

    def __init__(
        self,
        stand: Stand,
        param: Parametrisation,
        T_C: float,
        noise: Noise,
        prior_q: IntArray | None = None,
        prior_weight: float = 1.0,
    ) -> None:
        self.stand = stand
        self.param = param
        self.T_C = T_C
        self.noise = noise
        self.prior_q = np.zeros(0, dtype=np.intp) if prior_q is None else prior_q
        self.prior_weight = prior_weight
        n = len(stand)
        # views of the stand's arrays, no copies
        self._parts = [stand.select(slice(a, a + BLOCK_ROWS)) for a in range(0, n, BLOCK_ROWS)]
        # weights fixed once, from the start: the objective must not move under the solver
        self._part_sigma = [_sigma(part, param.x0, T_C, noise) for part in self._parts]
        self.n_data = sum(sig.size for sig in self._part_sigma)

    @property
    def sigma(self) -> FloatArray:
        """Every residual's expected noise, in the order of ``blocks`` over the whole stand."""
        return _sigma(self.stand, self.param.x0, self.T_C, self.noise)

    def blocks(self, x: FloatArray) -> list[Block]:
        V = vectors(self.stand.kind, x, self.stand.volts, self.stand.temp_c, self.T_C)
        return self.stand.blocks(V, self.noise)

    def residuals(self, q: FloatArray, want_jacobian: bool) -> tuple[FloatArray, FloatArray | None]:
        """Every residual and (where wanted) the Jacobian at once: for small stands only."""
        r, J = _weighted(self.stand, self.sigma, self.param, self.T_C, self.noise, q, want_jacobian)
        w = self.prior_weight
        r = np.concatenate([r, w * q[self.prior_q]])
        if J is None:
            return r, None
        return r, np.vstack([J, w * np.eye(len(q))[self.prior_q]])

    def data_normal(
        self, q: FloatArray, want_jacobian: bool, on_rows: RowsFn | None = None
    ) -> NormalEquations:
        """The data's normal equations at ``q``, a block of rows at a time; ``on_rows(done,
        total)`` after each block."""
        nq = q.size
        total = (
            NormalEquations(0.0, 0, np.zeros((nq, nq)), np.zeros(nq))
            if want_jacobian
            else NormalEquations(0.0, 0)
        )
        done = 0
        for part, sig in zip(self._parts, self._part_sigma, strict=True):
            r, J = _weighted(part, sig, self.param, self.T_C, self.noise, q, want_jacobian)
            total = total + normal_equations(r, J)
            done += len(part)
            if on_rows is not None:
                on_rows(done, len(self.stand))
        return total

    def normal_equations(
        self, q: FloatArray, want_jacobian: bool, on_rows: RowsFn | None = None
    ) -> NormalEquations:
        """What the solver minimises: the data's and the priors' (``w q_j``) normal equations."""
        w = self.prior_weight
        J_prior = w * np.eye(len(q))[self.prior_q] if want_jacobian else None
        return self.data_normal(q, want_jacobian, on_rows) + normal_equations(
            w * q[self.prior_q], J_prior
        )

    def data_factor(self, q: FloatArray) -> FloatArray:
        """``R`` of the data's Jacobian at ``q`` (``J = Q R``), a block of rows at a time: the
        singular values of ``J`` (its rank, its condition) to the precision of ``J`` itself,
        which ``J^T J`` would square away."""
        R = np.zeros((0, q.size))
        for part, sig in zip(self._parts, self._part_sigma, strict=True):
            _, J = _weighted(part, sig, self.param, self.T_C, self.noise, q, True)
            assert J is not None
            R = np.asarray(np.linalg.qr(np.vstack([R, J]), mode="r"))
        return R


def _sigma(stand: Stand, x0: FloatArray, T_C: float, noise: Noise) -> FloatArray:
    V = vectors(stand.kind, x0, stand.volts, stand.temp_c, T_C)
    return np.concatenate([b.sigma for b in stand.blocks(V, noise)])


def _weighted(
    stand: Stand,
    sigma: FloatArray,
    param: Parametrisation,
    T_C: float,
    noise: Noise,
    q: FloatArray,
    want_jacobian: bool,
) -> tuple[FloatArray, FloatArray | None]:
    """The data residuals of ``stand`` divided by their ``sigma``, and their Jacobian in ``q``."""
    x = param.x(q)
    if want_jacobian:
        V, dV = vectors_and_jacobian(stand.kind, x, stand.volts, stand.temp_c, T_C)
    else:
        V, dV = vectors(stand.kind, x, stand.volts, stand.temp_c, T_C), None
    blocks = stand.blocks(V, noise)
    r = np.concatenate([b.e for b in blocks]) / sigma
    if dV is None:
        return r, None
    Jx = np.concatenate([np.einsum("mi,mix->mx", b.de_dv, dV[b.station]) for b in blocks])
    Jq = np.einsum("mx,xq->mq", Jx, param.Z)  # einsum: see estimators.bench.newton
    return r, Jq / sigma[:, None]


def station_residuals(
    blocks: Sequence[Block], sigma: FloatArray, n: int
) -> tuple[dict[str, FloatArray], dict[str, FloatArray]]:
    """Per position and residual kind: signed value (a vertical tilt's two rows: their norm)."""
    weighted: dict[str, FloatArray] = {}
    raw: dict[str, FloatArray] = {}
    start = 0
    for b in blocks:
        sig = sigma[start : start + b.e.size]
        start += b.e.size
        for store, e in ((raw, b.e), (weighted, b.e / sig)):
            count = np.bincount(b.station, minlength=n)
            total = np.bincount(b.station, weights=e, minlength=n)
            sq = np.bincount(b.station, weights=e**2, minlength=n)
            out = np.where(count == 1, total, np.sqrt(sq))
            store[b.name] = np.where(count == 0, np.nan, out)
    return weighted, raw
