"""Minimum-curvature well path from measured-depth stations.

Between stations 1 and 2 the dogleg angle is

.. math::

    \\beta = 2 \\arcsin \\sqrt{\\sin^2\\tfrac{I_2 - I_1}{2}
             + \\sin I_1 \\sin I_2 \\sin^2\\tfrac{A_2 - A_1}{2}}

(the haversine form, exact and well conditioned for small doglegs), the ratio factor is
``RF = (2/beta) tan(beta/2)`` (-> 1 as beta -> 0), and

.. math::

    \\Delta N = \\tfrac{\\Delta MD}{2}(\\sin I_1 \\cos A_1 + \\sin I_2 \\cos A_2) RF,\\quad
    \\Delta E = \\tfrac{\\Delta MD}{2}(\\sin I_1 \\sin A_1 + \\sin I_2 \\sin A_2) RF,\\quad
    \\Delta V = \\tfrac{\\Delta MD}{2}(\\cos I_1 + \\cos I_2) RF
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray

DLS_COURSE_M = 30.0


@dataclass(frozen=True)
class WellPath:
    """Positions relative to the first station (m) and dogleg severity (deg per 30 m)."""

    md_m: FloatArray
    north_m: FloatArray
    east_m: FloatArray
    tvd_m: FloatArray
    dls_deg_per_30m: FloatArray


def minimum_curvature(
    md_m: ArrayLike, inc_deg: ArrayLike, azi_deg: ArrayLike, tvd0_m: float = 0.0
) -> WellPath:
    """Minimum-curvature positions at every station; the first station is the origin.

    An undefined azimuth (NaN, at a vertical station) is taken as that of the next station
    with a defined one, which changes nothing at inclination zero and keeps the path finite.
    """
    md = np.asarray(md_m, dtype=np.float64)
    inc = np.radians(np.asarray(inc_deg, dtype=np.float64))
    azi = np.radians(_fill_undefined(np.asarray(azi_deg, dtype=np.float64)))
    if not (md.shape == inc.shape == azi.shape) or md.ndim != 1:
        raise ValueError("md, inc and azi must be 1-D arrays of one length")
    dmd = np.diff(md)
    dn, de, dv, beta = course_steps(dmd, inc[:-1], inc[1:], azi[:-1], azi[1:])
    with np.errstate(divide="ignore", invalid="ignore"):
        dls = np.where(dmd > 0, np.degrees(beta) * DLS_COURSE_M / dmd, 0.0)
    zero = np.zeros(1)
    return WellPath(
        md_m=md,
        north_m=np.concatenate([zero, np.cumsum(dn)]),
        east_m=np.concatenate([zero, np.cumsum(de)]),
        tvd_m=tvd0_m + np.concatenate([zero, np.cumsum(dv)]),
        dls_deg_per_30m=np.concatenate([zero, dls]),
    )


def course_steps(
    dmd: FloatArray, i1: FloatArray, i2: FloatArray, a1: FloatArray, a2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """North, east and down steps and the dogleg (rad) of courses of length ``dmd`` between
    inclinations ``i1`` -> ``i2`` and azimuths ``a1`` -> ``a2`` (rad), each course alone."""
    h = np.sin((i2 - i1) / 2) ** 2 + np.sin(i1) * np.sin(i2) * np.sin((a2 - a1) / 2) ** 2
    beta = 2 * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))
    small = beta < 1e-6
    safe = np.where(small, 1.0, beta)
    rf = np.where(small, 1.0 + beta**2 / 12.0, 2.0 / safe * np.tan(safe / 2))
    half = dmd / 2 * rf
    dn = half * (np.sin(i1) * np.cos(a1) + np.sin(i2) * np.cos(a2))
    de = half * (np.sin(i1) * np.sin(a1) + np.sin(i2) * np.sin(a2))
    dv = half * (np.cos(i1) + np.cos(i2))
    return dn, de, dv, beta


def _fill_undefined(azi: FloatArray) -> FloatArray:
    out = azi.copy()
    nan = np.isnan(out)
    if nan.all():
        return np.zeros_like(out)
    idx = np.where(~nan, np.arange(out.size), out.size)
    # next defined index for each position (backward fill), then forward fill the tail
    nxt = np.minimum.accumulate(idx[::-1])[::-1]
    tail = nxt >= out.size
    last_defined = np.flatnonzero(~nan)[-1]
    nxt = np.where(tail, last_defined, nxt)
    return out[nxt]
