"""The inverse sensor model of one triad with its analytic Jacobian in the 30 coefficients.

With ``P = [1, dT, dT^2, dT^3]`` (``dT = T_s - T_C``), eqs (1)-(8) read

.. math::

    SF_j^* = \\sum_k SF_{jk} P_k, \\quad B_j^* = \\sum_k B_{jk} P_k, \\quad
    u_j = V_j / SF_j^* - B_j^*, \\quad \\mathbf{G} = M \\mathbf{u},\\; M = D (I - m)

so that, for sensor ``j`` and power ``k``,

.. math::

    \\frac{\\partial G_i}{\\partial SF_{jk}} = -M_{ij} \\frac{V_j}{SF_j^{*2}} P_k, \\qquad
    \\frac{\\partial G_i}{\\partial B_{jk}} = -M_{ij} P_k, \\qquad
    \\frac{\\partial G_i}{\\partial m_{pl}} = -D_i\\, \\delta_{ip}\\, u_l .

Columns are in the canonical order of :func:`estimators.core.sensor_model.coefficient_names`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import (
    SIGN,
    FloatArray,
    TriadCoefficients,
    TriadKind,
    m_names,
    temperature_powers,
)


def vectors_and_jacobian(
    kind: TriadKind, x: ArrayLike, volts: ArrayLike, temp_c: ArrayLike, T_C: float
) -> tuple[FloatArray, FloatArray]:
    """G (or H) ``(N, 3)`` from voltages, and ``dG/dx`` ``(N, 3, 30)``.

    Parameters
    ----------
    kind : "accel" or "mag"
    x : (30,) coefficients in canonical order
    volts : (N, 3) sensor outputs, V
    temp_c : (N,) tool temperature, degC
    T_C : nominal temperature of the polynomials, degC
    """
    coeffs = TriadCoefficients.from_vector(kind, x)
    V = np.asarray(volts, dtype=np.float64)
    P = temperature_powers(temp_c, T_C)  # (N, 4)
    sf_star = P @ coeffs.sf.T
    bias_star = P @ coeffs.bias.T
    u = V / sf_star - bias_star
    D = SIGN[kind]
    M = D[:, None] * (np.eye(3) - coeffs.m)
    G = u @ M.T
    n = V.shape[0]
    J = np.zeros((n, 3, 30))
    du_dsf = -(V / sf_star**2)[:, :, None] * P[:, None, :]  # (N, 3 sensors, 4)
    for j in range(3):
        J[:, :, 8 * j : 8 * j + 4] = M[None, :, j, None] * du_dsf[:, None, j, :]
        J[:, :, 8 * j + 4 : 8 * j + 8] = -M[None, :, j, None] * P[:, None, :]
    for k, (_, p, col) in enumerate(m_names(kind)):
        J[:, p, 24 + k] = -D[p] * u[:, col]
    return G, J


def vectors(
    kind: TriadKind, x: ArrayLike, volts: ArrayLike, temp_c: ArrayLike, T_C: float
) -> FloatArray:
    """G (or H) ``(N, 3)`` alone: what a line search needs."""
    return TriadCoefficients.from_vector(kind, x).to_vector_frame(volts, temp_c, T_C)
