"""How a survey error at a station moves the well: the derivatives of the interval displacements.

Williamson, *Accuracy Prediction for Directional MWD*, SPE 67616 (2000), eqs (A.4)-(A.6), as the
ISCWSA example workbooks evaluate them (sheet ``drdp``): the displacement of interval ``k``
(stations ``k-1`` to ``k``, course length ``dD_k``) by the balanced tangential method,

.. math::

    \\Delta r_k = \\tfrac{dD_k}{2}(t_{k-1} + t_k),\\qquad
    t = (\\sin I \\cos A,\\ \\sin I \\sin A,\\ \\cos I),

so that the survey parameters ``p_k = (D, I, A)`` of station ``k`` enter interval ``k`` ("own")
and interval ``k+1`` ("next"):

.. math::

    \\frac{\\partial \\Delta r_k}{\\partial D_k} = \\tfrac12 (t_{k-1} + t_k),\\quad
    \\frac{\\partial \\Delta r_{k+1}}{\\partial D_k} = -\\tfrac12 (t_k + t_{k+1}),

    \\frac{\\partial \\Delta r_k}{\\partial I_k} =
        \\tfrac{dD_k}{2} (\\cos I_k \\cos A_k,\\ \\cos I_k \\sin A_k,\\ -\\sin I_k),\\quad
    \\frac{\\partial \\Delta r_k}{\\partial A_k} =
        \\tfrac{dD_k}{2} \\sin I_k (-\\sin A_k,\\ \\cos A_k,\\ 0)

(and the same with ``dD_{k+1}`` for interval ``k+1``). Here the azimuth column is taken per unit
of ``sin I * dA``: every weighting function gives its azimuth term multiplied by ``sin I``, which
is finite at a vertical station where the azimuth term itself is not (``1 / sin I`` in ABXY-TI2,
XYM3, XYM4). That product is exactly the limit the workbooks' "singularity" formulas write out
(``(MD_{k+1} - MD_{k-1}) / 2 * (-sin A, cos A, 0)`` per unit), so no station is special.

Rev 5 (workbook revision 5.02, "surface tie-on change") takes the tie-on station's attitude as the
first survey's: the first interval's inclination and azimuth derivatives count twice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.uncertainty.stations import Stations


@dataclass(frozen=True)
class IntervalDerivatives:
    """``own[k]`` = d(interval k)/d(p_k) and ``nxt[k]`` = d(interval k+1)/d(p_k), each
    ``(n, 3, 3)``: rows north, east, vertical; columns D, I, sin(I) A. Both are zero at the
    tie-on (station 0), ``nxt`` at the last station."""

    own: FloatArray
    nxt: FloatArray


def _tangents(st: Stations) -> FloatArray:
    si, ci = np.sin(st.inc_rad), np.cos(st.inc_rad)
    return np.stack([si * np.cos(st.azi_true_rad), si * np.sin(st.azi_true_rad), ci], axis=-1)


def _angle_columns(st: Stations) -> tuple[FloatArray, FloatArray]:
    """Per unit course length: d/dI and d/(sin I dA) of ``dD/2 t`` at each station's attitude."""
    si, ci = np.sin(st.inc_rad), np.cos(st.inc_rad)
    sa, ca = np.sin(st.azi_true_rad), np.cos(st.azi_true_rad)
    d_inc = 0.5 * np.stack([ci * ca, ci * sa, -si], axis=-1)
    d_azi = 0.5 * np.stack([-sa, ca, np.zeros_like(sa)], axis=-1)
    return d_inc, d_azi


def interval_derivatives(
    st: Stations, tie_on_doubling: bool, from_tie_on: bool = True
) -> IntervalDerivatives:
    """The derivatives at every station of ``st``.

    Parameters
    ----------
    st : the stations, in order of measured depth
    tie_on_doubling : Rev 5's surface tie-on: the first interval's I and A derivatives x 2
    from_tie_on : ``st[0]`` is the tie-on (a whole well); False for a later stretch of one
        (the live case), where station 0 is a survey like the others
    """
    n = len(st)
    t = _tangents(st)
    d_inc, d_azi = _angle_columns(st)
    own = np.zeros((n, 3, 3))
    nxt = np.zeros((n, 3, 3))
    if n < 2:
        return IntervalDerivatives(own, nxt)
    dmd = st.dmd_m[1:, None]  # interval k = 1..n-1
    half_sum = 0.5 * (t[:-1] + t[1:])
    own[1:, :, 0] = half_sum
    own[1:, :, 1] = dmd * d_inc[1:]
    own[1:, :, 2] = dmd * d_azi[1:]
    if tie_on_doubling and from_tie_on:
        own[1, :, 1:] *= 2.0
    nxt[:-1, :, 0] = -half_sum
    nxt[:-1, :, 1] = dmd * d_inc[:-1]
    nxt[:-1, :, 2] = dmd * d_azi[:-1]
    if from_tie_on:
        nxt[0] = 0.0  # the tie-on's survey carries no error (the workbooks' first row)
    return IntervalDerivatives(own, nxt)
