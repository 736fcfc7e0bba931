"""Attitude to sensor-frame vectors: the forward half of the survey maths.

Attitude is the tool-to-NED rotation ``R = Rz(azimuth) Ry(inclination) Rz(toolface)``
(conventions.md). In the tool frame, gravity is ``G = R^T [0, 0, g]`` and the Earth's field is
``H = R^T [F cos(dip), 0, F sin(dip)]`` with azimuth measured from magnetic north, which gives

.. math::

    G = g\\,[-\\sin I \\cos t,\\; \\sin I \\sin t,\\; \\cos I]
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray


def rotation_matrices(inc_rad: ArrayLike, azi_rad: ArrayLike, tf_rad: ArrayLike) -> FloatArray:
    """Tool-to-NED rotations, ``(N, 3, 3)``."""
    inc, azi, tf = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in (inc_rad, azi_rad, tf_rad))
    )
    return _rz(azi) @ _ry(inc) @ _rz(tf)


def _rz(a: FloatArray) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = 1.0
    return out


def _ry(a: FloatArray) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    out[..., 0, 0], out[..., 0, 2], out[..., 2, 0], out[..., 2, 2] = c, s, -s, c
    out[..., 1, 1] = 1.0
    return out


def earth_field_ned(field_nt: float, dip_deg: float) -> FloatArray:
    """The Earth's field in the magnetic-north NED frame, nT."""
    dip = np.radians(dip_deg)
    return field_nt * np.array([np.cos(dip), 0.0, np.sin(dip)])


def tool_vectors(
    inc_rad: ArrayLike,
    azi_rad: ArrayLike,
    tf_rad: ArrayLike,
    gravity_g: float,
    field_ned_nt: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """G (g) and H (nT) in the tool frame, each ``(N, 3)``.

    ``field_ned_nt`` is ``(3,)`` or ``(N, 3)`` (an interfering field varies per sample).
    """
    R = rotation_matrices(inc_rad, azi_rad, tf_rad)
    G = gravity_g * R[:, 2, :]  # R^T e_down is the third row of R
    h = np.broadcast_to(np.asarray(field_ned_nt, dtype=np.float64), (R.shape[0], 3))
    H = np.einsum("nji,nj->ni", R, h)
    return G, H
