"""The residuals a calibration stand gives, with analytic gradients in the measured vector.

Each function takes tool-frame vectors ``(N, 3)`` and returns the residual ``e`` per row and its
gradient ``de/dv`` ``(N, 3)`` in the vector being calibrated (G for the accelerometers, H for the
magnetometers). The chain rule through :mod:`estimators.bench.triad_jacobian` then gives the
derivative in the coefficients.

Accelerometers (the paper's eqs 16, 17, plus the stand's roll position where it is reported):

.. math::

    e_g = G_A^2 + G_B^2 + G_C^2 - g^2 \\qquad (16)

    e_T = \\operatorname{atan2}(\\sqrt{G_A^2 + G_B^2},\\, G_C) - T_{actual} \\qquad (17)

    e_{tf} = \\operatorname{wrap}(\\operatorname{atan2}(G_B, -G_A) - tf_{actual}) \\sin T_{actual}

The toolface term is scaled by ``sin T`` so that it is the angle across the tilt plane and has
the same noise as ``e_T``. At ``T_actual`` = 0 or 180 deg eq (17) has a cone point (it is
``|(G_A, G_B)| / g``, not differentiable at zero), so there it is replaced by the two components
``(G_A, G_B) / |G|``, whose squared norm is ``sin^2 e_T``: the same contribution to E to third
order in the tilt error, and smooth.

Magnetometers, against the reference field F and dip, with G from the calibrated accelerometers:

.. math::

    e_H = H_X^2 + H_Y^2 + H_Z^2 - F^2

    e_{dip} = \\operatorname{atan2}(G \\cdot H,\\, |G \\times H|) - dip_{ref}

    e_{azi} = \\operatorname{wrap}(Azi(G, H) - azi_{stand})

with ``Azi`` the corrected eq (12) of conventions.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators.core.sensor_model import FloatArray

VERTICAL_SIN = 1e-8  # |sin T_actual| below this is a vertical (0 or 180 deg) stand position


def _wrap_rad(a: FloatArray) -> FloatArray:
    return np.asarray((a + np.pi) % (2 * np.pi) - np.pi)


def magnitude_sq(v: FloatArray, reference: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Eq (16) form: ``|v|^2 - ref^2`` and its gradient ``2 v``."""
    ref = np.asarray(reference, dtype=np.float64)
    return np.einsum("ij,ij->i", v, v) - ref**2, 2.0 * v


def is_vertical(tilt_rad: FloatArray) -> NDArray[np.bool_]:
    return np.asarray(np.abs(np.sin(tilt_rad)) < VERTICAL_SIN)


def tilt(G: FloatArray, tilt_rad: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq (17) for non-vertical rows: ``atan2(h, G_C) - T`` and its gradient."""
    h = np.hypot(G[:, 0], G[:, 1])
    g2 = np.einsum("ij,ij->i", G, G)
    e = np.arctan2(h, G[:, 2]) - tilt_rad
    with np.errstate(invalid="ignore", divide="ignore"):
        grad = np.column_stack([G[:, 0] * G[:, 2] / h, G[:, 1] * G[:, 2] / h, -h]) / g2[:, None]
    return e, np.nan_to_num(grad)


def tilt_vertical(G: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The two horizontal components ``(G_A, G_B) / |G|`` for a vertical stand position.

    Returns ``e`` ``(N, 2)`` and the gradient ``(N, 2, 3)``.
    """
    gl = np.linalg.norm(G, axis=1)
    e = G[:, :2] / gl[:, None]
    eye = np.eye(3)[:2]
    grad = eye[None, :, :] / gl[:, None, None] - (
        G[:, :2, None] * G[:, None, :] / gl[:, None, None] ** 3
    )
    return e, grad


def toolface(
    G: FloatArray, toolface_rad: FloatArray, tilt_rad: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Gravity toolface against the stand's roll position, as an angle across the tilt plane."""
    h2 = G[:, 0] ** 2 + G[:, 1] ** 2
    s = np.sin(tilt_rad)
    e = _wrap_rad(np.arctan2(G[:, 1], -G[:, 0]) - toolface_rad) * s
    grad = np.column_stack([G[:, 1], -G[:, 0], np.zeros(len(G))]) * (s / h2)[:, None]
    return e, grad


def dip(G: FloatArray, H: FloatArray, dip_rad: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Dip residual and its gradients in H and in G.

    With ``a = G.H``, ``c = G x H``, ``b = |c|``: ``d dip = (b da - a db) / (a^2 + b^2)``,
    ``da/dH = G``, ``db/dH = (c x G) / b``; symmetric in G and H.
    """
    a = np.einsum("ij,ij->i", G, H)
    c = np.cross(G, H)
    b = np.linalg.norm(c, axis=1)
    e = np.arctan2(a, b) - dip_rad
    den = (a**2 + b**2)[:, None]
    dH = (b[:, None] * G - a[:, None] * np.cross(c, G) / b[:, None]) / den
    dG = (b[:, None] * H - a[:, None] * np.cross(H, c) / b[:, None]) / den
    return e, dH, dG


def azimuth(
    G: FloatArray, H: FloatArray, azimuth_rad: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Azimuth residual (corrected eq 12) and its gradients in H and in G.

    ``Azi = atan2(n, d)``, ``n = (G_A H_B - G_B H_A) G_L``,
    ``d = H_C (G_A^2 + G_B^2) - G_C (G_A H_A + G_B H_B)``;
    ``dAzi = (d dn - n dd) / (n^2 + d^2)``.
    """
    GA, GB, GC = G[:, 0], G[:, 1], G[:, 2]
    HA, HB, HC = H[:, 0], H[:, 1], H[:, 2]
    gl = np.linalg.norm(G, axis=1)
    cross = GA * HB - GB * HA
    n = cross * gl
    d = HC * (GA**2 + GB**2) - GC * (GA * HA + GB * HB)
    e = _wrap_rad(np.arctan2(n, d) - azimuth_rad)
    zero = np.zeros_like(GA)
    dn_dH = np.column_stack([-GB, GA, zero]) * gl[:, None]
    dd_dH = np.column_stack([-GC * GA, -GC * GB, GA**2 + GB**2])
    dn_dG = np.column_stack([HB, -HA, zero]) * gl[:, None] + (cross / gl)[:, None] * G
    dd_dG = np.column_stack([2 * GA * HC - GC * HA, 2 * GB * HC - GC * HB, -(GA * HA + GB * HB)])
    den = (n**2 + d**2)[:, None]
    dH = (d[:, None] * dn_dH - n[:, None] * dd_dH) / den
    dG = (d[:, None] * dn_dG - n[:, None] * dd_dG) / den
    return e, dH, dG
