"""The simulated tool's physics, forward: volts from attitude, the Earth's field and temperature.

Written from the paper (Seyed Moosavi et al., eqs 1-8) and
``docs/conventions.md``, not from :mod:`estimators`: the simulator is the oracle the
estimators are tested against, so it must not share their code.

Attitude is the tool-to-NED rotation ``R = Rz(azimuth) Ry(inclination) Rz(toolface)``
(conventions.md), i.e. intrinsic z-y'-z'' Euler angles, built by
:class:`scipy.spatial.transform.Rotation`. The tool frame sees gravity and the Earth's field as
``G = R^T [0, 0, g]`` (g) and ``H = R^T H_NED`` (nT).

The paper gives each triad's vector from its voltages; with ``dT = T_s - T_C``, for the
accelerometers (the magnetometers X, Y, Z alike, without the sign of eq 5):

.. math::

    SF_i^* = SF_i + SFT1_i\\,dT + SFT2_i\\,dT^2 + SFT3_i\\,dT^3 \\qquad (1)

    B_i^* = B_i + BT1_i\\,dT + BT2_i\\,dT^2 + BT3_i\\,dT^3 \\qquad (2)

    u_i = V_i / SF_i^* - B_i^*

    G_A = u_A - m_{AB} u_B - m_{AC} u_C \\qquad (3)

    G_B = u_B - m_{BA} u_A - m_{BC} u_C \\qquad (4)

    G_C = -u_C + m_{CA} u_A + m_{CB} u_B \\qquad (5)

that is ``G = D (I - m) u`` with ``D = diag(1, 1, -1)`` (the C sensor is mounted reversed,
conventions.md) and ``D = I`` for eqs (6)-(8). The tool works the other way: the field it sits
in makes each axis read ``u = (I - m)^{-1} D G``, and each sensor puts out
``V_i = SF_i^* (u_i + B_i^*)``.

Arrays are vectorised over samples: vectors ``(N, 3)``, temperatures ``(N,)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from estimators.core.sensor_model import FloatArray, TriadCoefficients, TriadKind

# eq (5) reverses the C accelerometer; eqs (6)-(8) keep every magnetometer's sign
MOUNTING_SIGN: dict[TriadKind, FloatArray] = {
    "accel": np.array([1.0, 1.0, -1.0]),
    "mag": np.array([1.0, 1.0, 1.0]),
}


def tool_to_ned(inc_rad: ArrayLike, azi_rad: ArrayLike, tf_rad: ArrayLike) -> Rotation:
    """The attitude ``Rz(azimuth) Ry(inclination) Rz(toolface)``, one rotation per sample.

    Parameters
    ----------
    inc_rad, azi_rad, tf_rad : inclination, azimuth (from the north of the NED frame) and
        gravity toolface, radians; broadcast against each other.
    """
    azi, inc, tf = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in (azi_rad, inc_rad, tf_rad))
    )
    # upper-case axes are intrinsic: R = Rz(azi) Ry'(inc) Rz''(tf), applied right to left
    return Rotation.from_euler("ZYZ", np.column_stack([azi, inc, tf]))


def earth_field_ned_nt(field_nt: float, dip_deg: float) -> FloatArray:
    """The Earth's field in the magnetic-north NED frame, nT: ``F [cos dip, 0, sin dip]``.

    Dip is positive down (conventions.md).
    """
    dip = np.radians(dip_deg)
    return np.array([field_nt * np.cos(dip), 0.0, field_nt * np.sin(dip)])


def earth_vectors_in_tool(
    attitude: Rotation, gravity_g: float, field_ned_nt: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Gravity G (g) and the Earth's field H (nT) in the tool frame, ``(N, 3)`` each.

    ``G = R^T [0, 0, g]`` (gravity points down, conventions.md: a vertical tool reads
    ``G_C = +g``) and ``H = R^T H_NED``; ``field_ned_nt`` is ``(3,)`` or ``(N, 3)`` (an
    interfering field varies per sample).
    """
    # apply(inverse=True) rotates by R^T: NED to tool
    G = attitude.apply([0.0, 0.0, gravity_g], inverse=True)
    H = attitude.apply(np.asarray(field_ned_nt, dtype=np.float64), inverse=True)
    return np.asarray(G, dtype=np.float64), np.asarray(H, dtype=np.float64)


def _polynomial(terms: FloatArray, temp_c: ArrayLike, T_C: float) -> FloatArray:
    """``c0 + c1 dT + c2 dT^2 + c3 dT^3`` per sample and sensor, ``(N, 3)``, from ``(3, 4)``."""
    dT = np.atleast_1d(np.asarray(temp_c, dtype=np.float64))[:, None] - T_C
    return terms[:, 0] + terms[:, 1] * dT + terms[:, 2] * dT**2 + terms[:, 3] * dT**3


def full_scale_factor(coeffs: TriadCoefficients, temp_c: ArrayLike, T_C: float) -> FloatArray:
    """Eq (1): ``SF*`` per sample and sensor, ``(N, 3)``, V/g or V/nT."""
    return _polynomial(coeffs.sf, temp_c, T_C)


def full_bias(coeffs: TriadCoefficients, temp_c: ArrayLike, T_C: float) -> FloatArray:
    """Eq (2): ``B*`` per sample and sensor, ``(N, 3)``, g or nT."""
    return _polynomial(coeffs.bias, temp_c, T_C)


def axis_readings(vectors: ArrayLike, coeffs: TriadCoefficients) -> FloatArray:
    """What each sensor axis reads, ``u = (I - m)^{-1} D G``: eqs (3)-(8) solved for ``u``.

    ``vectors`` is G (g) or H (nT) in the tool frame, ``(N, 3)``; ``u`` is in the same unit.
    """
    rhs = np.asarray(vectors, dtype=np.float64) * MOUNTING_SIGN[coeffs.kind]
    if rhs.shape[0] == 1:
        # LAPACK solves one right-hand side by another path, which rounds differently: as two
        # columns a sample reads the same alone as among others (the run made in chunks)
        return np.linalg.solve(np.eye(3) - coeffs.m, np.repeat(rhs.T, 2, axis=1)).T[:1]
    return np.linalg.solve(np.eye(3) - coeffs.m, rhs.T).T


def tilted(coeffs: TriadCoefficients, axis: int, tilt_rad: float) -> TriadCoefficients:
    """The triad with sensor ``axis`` tilted by ``tilt_rad`` towards the next sensor of the
    triad (A towards B, B towards C, C towards A): ``m[axis, (axis + 1) % 3]`` gains the tilt,
    eqs (3)-(8) with ``m + dm``."""
    m = coeffs.m.copy()
    m[axis, (axis + 1) % 3] += tilt_rad
    return TriadCoefficients(coeffs.kind, coeffs.sf, coeffs.bias, m)


def sensor_volts(u: ArrayLike, sf_star: FloatArray, bias_star: FloatArray) -> FloatArray:
    """Each sensor's output ``V_i = SF_i^* (u_i + B_i^*)``, the definition of ``u_i`` in eqs
    (3)-(8) turned round."""
    return sf_star * (np.asarray(u, dtype=np.float64) + bias_star)


def triad_volts(
    coeffs: TriadCoefficients, vectors: ArrayLike, temp_c: ArrayLike, T_C: float
) -> FloatArray:
    """Volts ``(N, 3)`` of one triad sitting in ``vectors`` (G in g or H in nT) at ``temp_c``."""
    return sensor_volts(
        axis_readings(vectors, coeffs),
        full_scale_factor(coeffs, temp_c, T_C),
        full_bias(coeffs, temp_c, T_C),
    )
