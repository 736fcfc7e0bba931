"""What the simulated tool computes from its own samples: vectors and toolface, downhole.

The tool's firmware reads its voltages back through its calibration as the paper prints it
(eqs 1-8, see :mod:`pipeline.sim.forward_model` for the equations) and reports toolface in its
mud-pulse frames. Written from the paper and conventions.md, like the forward model, so that
the simulator shares no code with the estimators it tests.

With the attitude ``Rz(azimuth) Ry(inclination) Rz(toolface)`` (conventions.md), gravity in the
tool frame is ``G = g [-sin I cos t, sin I sin t, cos I]`` and, for a vertical tool, the field is
``H = [F_h cos(azi + t), -F_h sin(azi + t), F_v]``: inclination, gravity toolface and magnetic
toolface (the A axis from magnetic north) follow from them by atan2.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray, TriadCoefficients
from pipeline.sim.forward_model import MOUNTING_SIGN, full_bias, full_scale_factor


def triad_vectors(
    coeffs: TriadCoefficients, volts: ArrayLike, temp_c: ArrayLike, T_C: float
) -> FloatArray:
    """Eqs (1)-(8) as printed: G (g) or H (nT), ``(N, 3)``, from one triad's volts ``(N, 3)``.

    ``u_i = V_i / SF_i^* - B_i^*`` (eqs 1, 2), then ``G = D (I - m) u`` (eqs 3-8).
    """
    u = np.asarray(volts, dtype=np.float64) / full_scale_factor(coeffs, temp_c, T_C)
    u = u - full_bias(coeffs, temp_c, T_C)
    return (u @ (np.eye(3) - coeffs.m).T) * MOUNTING_SIGN[coeffs.kind]


def inclination_deg(G: FloatArray) -> FloatArray:
    """Eq (11), ``atan(sqrt(G_A^2 + G_B^2) / G_C)``, by atan2 so that 0..180 deg comes whole."""
    return np.degrees(np.arctan2(np.hypot(G[:, 0], G[:, 1]), G[:, 2]))


def gravity_toolface_deg(G: FloatArray) -> FloatArray:
    """High-side toolface 0..360 deg: ``t = atan2(G_B, -G_A)``."""
    return np.mod(np.degrees(np.arctan2(G[:, 1], -G[:, 0])), 360.0)


def magnetic_toolface_deg(H: FloatArray) -> FloatArray:
    """The A axis from magnetic north about the tool axis, 0..360 deg: ``atan2(-H_Y, H_X)``."""
    return np.mod(np.degrees(np.arctan2(-H[:, 1], H[:, 0])), 360.0)
