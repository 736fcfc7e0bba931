"""What a set of stand positions can and cannot determine: gauge, rank, weak directions, design.

Gauge. A rotation ``R`` of the triad's output leaves ``|G|`` unchanged, and a rotation about the
tool axis also leaves the tilt unchanged. In the model ``G = D (I - m) u`` such a rotation is
absorbed by the coefficients: ``R D (I - m) = D (I - m') diag(d)``, so with ``K`` the rotation's
generator, ``K' = D K D``, ``A = K' (I - m)`` and ``delta_j = A_jj``, the tangent of that family is

.. math::

    \\delta m_{ij} = -(A_{ij} + m_{ij} \\delta_j), \\quad
    \\delta SF_{jk} = -SF_{jk} \\delta_j, \\quad \\delta B_{jk} = B_{jk} \\delta_j .

:func:`rotate_coefficients` applies a finite rotation exactly. Where it leaves every position's
squared residuals unchanged, the data cannot see that rotation (the test is on E, not on the
Jacobian: a vertical position's two-component tilt residual turns under a roll without changing
its length) and the gauge is fixed by convention: ``m_ij = m_ji`` for the pair of axes across the
rotation axis (the triad's frame is then the one in which its non-orthogonality is symmetric,
i.e. has no net rotation).

Weak directions. In coordinates scaled by the data-sheet tolerance, ``F = J^T J`` is the Fisher
information of the weighted data; an eigenvalue ``lambda < 1`` means the data determine that
combination of coefficients less well than the sheet already does. Parameters that take part in
such directions are held at their prior (the manufacturer's value with the sheet's tolerance).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimators.core.sensor_model import SIGN, FloatArray, TriadCoefficients, TriadKind, m_names

AXIS_NAMES = ("tool x (A/X axis)", "tool y (B/Y axis)", "tool axis (C/Z)")
# the pair of sensors whose m terms a rotation about each axis moves
_PAIRS = {0: (1, 2), 1: (0, 2), 2: (0, 1)}
WEAK_LAMBDA = 1.0
PARTICIPATION_MIN = 0.1


def _generator(axis: int) -> FloatArray:
    K = np.zeros((3, 3))
    i, j = _PAIRS[axis]
    K[i, j], K[j, i] = -1.0, 1.0
    if axis == 1:  # right-handed rotation about y: z -> x
        K = -K
    return K


def rotation_tangent(kind: TriadKind, x: FloatArray, axis: int) -> FloatArray:
    """The direction in the 30 coefficients that rotates the triad's output about ``axis``."""
    c = TriadCoefficients.from_vector(kind, x)
    D = SIGN[kind]
    Kp = D[:, None] * _generator(axis) * D[None, :]
    A = Kp @ (np.eye(3) - c.m)
    delta = np.diag(A).copy()
    dm = -(A + c.m * delta[None, :])
    t = np.zeros(30)
    for j in range(3):
        t[8 * j : 8 * j + 4] = -c.sf[j] * delta[j]
        t[8 * j + 4 : 8 * j + 8] = c.bias[j] * delta[j]
    for k, (_, i, j) in enumerate(m_names(kind)):
        t[24 + k] = dm[i, j]
    return t


def rotation_matrix(axis: int, angle_rad: float) -> FloatArray:
    """Right-handed rotation by ``angle_rad`` about tool axis ``axis`` (exp of the generator)."""
    K = _generator(axis)
    return np.asarray(np.eye(3) + np.sin(angle_rad) * K + (1.0 - np.cos(angle_rad)) * (K @ K))


def rotate_coefficients(kind: TriadKind, x: FloatArray, R: FloatArray) -> FloatArray:
    """Coefficients whose output is exactly ``R`` times the output of ``x``.

    ``R D (I - m) = D N`` with ``N = D R D (I - m)``; writing ``N = (I - m') diag(d)`` with
    ``d_j = N_jj`` gives ``m'_ij = -N_ij / d_j``, ``SF'_j = SF_j / d_j``, ``B'_j = d_j B_j``
    (every temperature power alike).
    """
    c = TriadCoefficients.from_vector(kind, x)
    D = SIGN[kind]
    N = (D[:, None] * R * D[None, :]) @ (np.eye(3) - c.m)
    d = np.diag(N).copy()
    m = -N / d[None, :]
    np.fill_diagonal(m, 0.0)
    return TriadCoefficients(kind, c.sf / d[:, None], c.bias * d[:, None], m).to_vector()


def gauge_pair(kind: TriadKind, axis: int) -> tuple[int, int]:
    """Canonical indices of ``(m_ij, m_ji)`` set equal to fix the rotation about ``axis``."""
    i, j = _PAIRS[axis]
    names = [(a, b) for _, a, b in m_names(kind)]
    return 24 + names.index((i, j)), 24 + names.index((j, i))


def gauge_convention_text(kind: TriadKind, axis: int) -> str:
    names = [n for n, _, _ in m_names(kind)]
    a, b = gauge_pair(kind, axis)
    return f"{names[a - 24]} = {names[b - 24]}"


def numerical_rank(J: FloatArray, rtol: float = 1e-9) -> tuple[int, FloatArray]:
    """Rank of ``J`` and its singular values (descending)."""
    if J.size == 0:
        return 0, np.zeros(0)
    s = np.linalg.svd(J, compute_uv=False)
    return int(np.sum(s > rtol * s[0])), s


def condition_number(J: FloatArray) -> float:
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


@dataclass(frozen=True)
class WeakDirections:
    """Eigen-directions of ``F = J^T J`` below ``threshold``, and who takes part in them."""

    eigenvalues: FloatArray  # (k,)
    vectors: FloatArray  # (n, k), orthonormal columns
    participation: FloatArray  # (n,), sum over the weak directions of the squared components

    @property
    def count(self) -> int:
        return int(self.eigenvalues.size)

    def involved(self, minimum: float = PARTICIPATION_MIN) -> NDArray[np.intp]:
        return np.flatnonzero(self.participation > minimum)


def weak_directions(F: FloatArray, threshold: float = WEAK_LAMBDA) -> WeakDirections:
    lam, V = np.linalg.eigh(F)
    weak = lam < threshold
    W = V[:, weak]
    return WeakDirections(lam[weak], W, np.sum(W**2, axis=1))


def greedy_design(
    F: FloatArray,
    W: FloatArray,
    candidate_rows: Sequence[FloatArray],
    target: float = 100.0,
    max_picks: int = 12,
) -> tuple[list[int], FloatArray]:
    """Pick stand positions, one at a time, that best determine the weak directions ``W``.

    Each step adds the candidate that most increases ``log det(W^T F W)`` (D-optimal), until
    every eigenvalue of ``W^T F W`` reaches ``target`` (the data then determine each weak
    combination to a tenth of the sheet's tolerance) or ``max_picks`` positions are chosen.
    Returns the picks and the final eigenvalues of ``W^T F W``.
    """
    A = W.T @ F @ W
    B = [(rows @ W).T @ (rows @ W) for rows in candidate_rows]
    picks: list[int] = []
    ridge = 1e-9 * np.eye(A.shape[0])
    for _ in range(max_picks):
        if A.size == 0 or np.linalg.eigvalsh(A).min() >= target:
            break
        base = np.linalg.slogdet(A + ridge)[1]
        gains = np.array([np.linalg.slogdet(A + b + ridge)[1] - base for b in B])
        best = int(np.argmax(gains))
        if gains[best] < 1e-6:
            break
        picks.append(best)
        A = A + B[best]
    return picks, np.linalg.eigvalsh(A) if A.size else np.zeros(0)
