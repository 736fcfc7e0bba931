"""One station's survey in plain floats: the maths of :mod:`estimators.core.survey` for a
single row, to the bit, without numpy's per-call cost.

A live station is one row. Each numpy call on a 1-row array costs a microsecond or more of
wrapper for a few nanoseconds of arithmetic, and a survey is some forty of them, three times a
station (the bench solution, the tracked one, the doctor's). Here the same operations come in
the same order on Python floats, so every number is the vectorised path's:

- products and sums as numpy does them element by element, sums of three in column order
  (``(a + b) + c``, as ``np.add.reduce`` over three columns);
- ``math.sqrt`` (IEEE, correctly rounded, as ``np.sqrt``), ``math.atan2`` (the C library's, as
  ``np.arctan2``), ``math.degrees`` (the same constant as ``np.degrees``) and ``%`` (``fmod``
  with the divisor's sign, as ``np.mod``);
- ``G . H`` (the dip's) in the order of ``np.einsum("ij,ij->i")``: its SIMD loop puts the
  three products in the lanes of one register and sums them lanes 0 and 2 first, then lane 1
  (x86 with SSE2, AVX2 or AVX-512 alike; where its multiply-add is fused, it adds each
  product to zero: the product rounded once, as here);
- ``hypot`` stays numpy's, the C library's: Python's ``math.hypot`` rounds its own way and
  differs in the last bit about once in a thousand.

:func:`estimators.core.survey.compute_surveys` calls :func:`one_station` for a single row (the
drift tracker's measurement, :func:`totals_and_dip`); the vectorised path stays for batches
(``tests/test_survey_one.py`` holds them equal).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

_TWO_PI = 2 * math.pi  # the same double as numpy's ``2 * np.pi``


@lru_cache(maxsize=8)
def sin_limit(min_inc_deg: float) -> float:
    """``sin(min_inc_deg)``, by numpy (its ``sin`` may be its own SIMD code, not the C
    library's): what the vectorised path compares with."""
    return float(np.sin(np.radians(min_inc_deg)))


def totals_and_dip(g: Sequence[float], h: Sequence[float]) -> tuple[float, float, float]:
    """G_L (g), H_L (nT) and the dip (rad) of one station: ``total`` twice and ``dip_rad``."""
    g0, g1, g2 = g
    h0, h1, h2 = h
    c0 = g1 * h2 - g2 * h1
    c1 = g2 * h0 - g0 * h2
    c2 = g0 * h1 - g1 * h0
    along = (g0 * h0 + g2 * h2) + g1 * h1  # einsum's order: see the module docstring
    return (
        math.sqrt(g0 * g0 + g1 * g1 + g2 * g2),
        math.sqrt(h0 * h0 + h1 * h1 + h2 * h2),
        math.atan2(along, math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)),
    )


def one_station(
    g: Sequence[float], h: Sequence[float], min_inc_deg: float
) -> tuple[float, float, float, float, float, float, float]:
    """Inclination, azimuth, gravity toolface, magnetic toolface (deg), G_L (g), H_L (nT) and
    dip (deg) of one station from its tool-frame ``g`` (g) and ``h`` (nT), NaN where undefined
    (:mod:`estimators.core.survey`'s formulas and rules).

    Returns
    -------
    ``(inc_deg, azi_deg, gtf_deg, mtf_deg, gl_g, hl_nt, dip_deg)``
    """
    g0, g1, g2 = g
    h0, h1, h2 = h
    gl, hl, dip = totals_and_dip(g, h)
    across_g = float(np.hypot(g0, g1))
    inc = math.atan2(across_g, g2)
    s = across_g / gl if gl != 0.0 else math.nan  # numpy's 0 / 0
    vertical = s <= sin_limit(min_inc_deg) or s == 0.0
    num = (g0 * h1 - g1 * h0) * gl
    den = h2 * (g0 * g0 + g1 * g1) - g2 * (g0 * h0 + g1 * h1)
    azi = math.nan if vertical or (num == 0.0 and den == 0.0) else math.atan2(num, den) % _TWO_PI
    gtf = math.nan if vertical else math.atan2(g1, -g0) % _TWO_PI
    mtf = math.nan if h0 == 0.0 and h1 == 0.0 else math.atan2(-h1, h0) % _TWO_PI
    return (
        math.degrees(inc),
        math.degrees(azi),
        math.degrees(gtf),
        math.degrees(mtf),
        gl,
        hl,
        math.degrees(dip),
    )
