"""ISCWSA weighting functions: how one unit of an error source changes a station's survey.

Each function gives, at every station, ``(dD, dI, sin(I) dA)`` per unit of the source (the azimuth
term times ``sin I``, see :mod:`estimators.uncertainty.derivatives`). The formulas are the
"Depth / Inclination / Azimuth Formula" columns of the ISCWSA MWD Rev 4 and Rev 5 example
workbooks' ``Model`` sheet (OWSG format), each with the paper it cites:

- SPE 67616 (Williamson 2000, Table 1): DREF, DSF, DST, ABZ, ASZ, MBZ, MSZ, AZ (declination),
  DBH (BH-dependent declination), SAG;
- SPE 63275 (Brooks et al.) "toolface independent" X/Y sensor terms: ABXY-TI1/2, ASXY-TI1/2/3,
  MBXY-TI1/2, MSXY-TI1/2/3;
- SPE 90408 (Torkildsen et al., Table 9, alternative 3): misalignments XYM1-4, and Rev 5's
  XYM3L/XYM4L with the course-length factor ``max(1, sqrt(10 / dD))``;
- SAGE (enhanced sag, Codling) and AMIL (axial interference, Halliburton), Rev 5 / Rev 4.

``Gfield`` is in m/s^2 and ``BField`` in nT, as the published magnitudes are.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray
from estimators.uncertainty.stations import Stations, SurveyReference

Weighting = Callable[[Stations, SurveyReference], FloatArray]
SQRT2 = math.sqrt(2.0)


def _columns(
    st: Stations, d: ArrayLike = 0.0, i: ArrayLike = 0.0, a_sin: ArrayLike = 0.0
) -> FloatArray:
    """``(n, 3)`` from the three terms, each a scalar or ``(n,)``."""
    n = len(st)
    out = np.zeros((n, 3))
    for j, c in enumerate((d, i, a_sin)):
        out[:, j] = c
    return out


def _trig(st: Stations) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``sin I, cos I, sin AzM, cos AzM``."""
    return st.trig.sin_inc, st.trig.cos_inc, st.trig.sin_azm, st.trig.cos_azm


# --- depth ------------------------------------------------------------------------------------
def dref(st: Stations, ref: SurveyReference) -> FloatArray:
    """DREF: ``dD = 1``."""
    return _columns(st, d=1.0)


def dsf(st: Stations, ref: SurveyReference) -> FloatArray:
    """DSF: ``dD = MD``."""
    return _columns(st, d=st.md_m)


def dst(st: Stations, ref: SurveyReference) -> FloatArray:
    """DST: ``dD = MD * TVD``."""
    return _columns(st, d=st.md_m * st.tvd_m)


# --- accelerometers ---------------------------------------------------------------------------
def abxy_ti1(st: Stations, ref: SurveyReference) -> FloatArray:
    """ABXY-TI1: ``dI = -cos I / G``, ``dA = tan(Dip) cos I sin AzM / G``."""
    si, ci, sa, _ = _trig(st)
    g = ref.gravity_ms2
    return _columns(st, i=-ci / g, a_sin=si * math.tan(ref.dip_rad) * ci * sa / g)


def abxy_ti2(st: Stations, ref: SurveyReference) -> FloatArray:
    """ABXY-TI2: ``dA = (tan(pi/2 - I) - tan(Dip) cos AzM) / G`` (``sin I dA`` is finite)."""
    si, ci, _, ca = _trig(st)
    return _columns(st, a_sin=(ci - si * math.tan(ref.dip_rad) * ca) / ref.gravity_ms2)


def abz(st: Stations, ref: SurveyReference) -> FloatArray:
    """ABZ: ``dI = -sin I / G``, ``dA = tan(Dip) sin I sin AzM / G``."""
    si, _, sa, _ = _trig(st)
    g = ref.gravity_ms2
    return _columns(st, i=-si / g, a_sin=si * math.tan(ref.dip_rad) * si * sa / g)


def _asxy(st: Stations, ref: SurveyReference, divisor: float) -> FloatArray:
    si, ci, sa, _ = _trig(st)
    return _columns(
        st, i=si * ci / divisor, a_sin=si * (-math.tan(ref.dip_rad) * si * ci * sa) / divisor
    )


def asxy_ti1(st: Stations, ref: SurveyReference) -> FloatArray:
    """ASXY-TI1: ``dI = sin I cos I / sqrt 2``, ``dA = -tan(Dip) sin I cos I sin AzM / sqrt 2``."""
    return _asxy(st, ref, SQRT2)


def asxy_ti2(st: Stations, ref: SurveyReference) -> FloatArray:
    """ASXY-TI2: ``dI = sin I cos I / 2``, ``dA = -tan(Dip) sin I cos I sin AzM / 2``."""
    return _asxy(st, ref, 2.0)


def asxy_ti3(st: Stations, ref: SurveyReference) -> FloatArray:
    """ASXY-TI3: ``dA = (tan(Dip) sin I cos AzM - cos I) / 2``."""
    si, ci, _, ca = _trig(st)
    return _columns(st, a_sin=si * (math.tan(ref.dip_rad) * si * ca - ci) / 2.0)


def asz(st: Stations, ref: SurveyReference) -> FloatArray:
    """ASZ: ``dI = -sin I cos I``, ``dA = tan(Dip) sin I cos I sin AzM``."""
    si, ci, sa, _ = _trig(st)
    return _columns(st, i=-si * ci, a_sin=si * math.tan(ref.dip_rad) * si * ci * sa)


# --- magnetometers ----------------------------------------------------------------------------
def mbxy_ti1(st: Stations, ref: SurveyReference) -> FloatArray:
    """MBXY-TI1: ``dA = -cos I sin AzM / (BField cos Dip)``."""
    si, ci, sa, _ = _trig(st)
    return _columns(st, a_sin=si * (-ci * sa) / ref.horizontal_field_nt)


def mbxy_ti2(st: Stations, ref: SurveyReference) -> FloatArray:
    """MBXY-TI2: ``dA = cos AzM / (BField cos Dip)``."""
    si, _, _, ca = _trig(st)
    return _columns(st, a_sin=si * ca / ref.horizontal_field_nt)


def mbz(st: Stations, ref: SurveyReference) -> FloatArray:
    """MBZ: ``dA = -sin I sin AzM / (BField cos Dip)``."""
    si, _, sa, _ = _trig(st)
    return _columns(st, a_sin=si * (-si * sa) / ref.horizontal_field_nt)


def msxy_ti1(st: Stations, ref: SurveyReference) -> FloatArray:
    """MSXY-TI1: ``dA = sin I sin AzM (tan(Dip) cos I + sin I cos AzM) / sqrt 2``."""
    si, ci, sa, ca = _trig(st)
    return _columns(st, a_sin=si * si * sa * (math.tan(ref.dip_rad) * ci + si * ca) / SQRT2)


def msxy_ti2(st: Stations, ref: SurveyReference) -> FloatArray:
    """MSXY-TI2: ``dA = sin AzM (tan(Dip) sin I cos I - cos^2 I cos AzM - cos AzM) / 2``."""
    si, ci, sa, ca = _trig(st)
    t = math.tan(ref.dip_rad)
    return _columns(st, a_sin=si * sa * (t * si * ci - ci * ci * ca - ca) / 2.0)


def msxy_ti3(st: Stations, ref: SurveyReference) -> FloatArray:
    """MSXY-TI3: ``dA = (cos I cos^2 AzM - cos I sin^2 AzM - tan(Dip) sin I cos AzM) / 2``."""
    si, ci, sa, ca = _trig(st)
    t = math.tan(ref.dip_rad)
    return _columns(st, a_sin=si * (ci * ca * ca - ci * sa * sa - t * si * ca) / 2.0)


def msz(st: Stations, ref: SurveyReference) -> FloatArray:
    """MSZ: ``dA = -(sin I cos AzM + tan(Dip) cos I) sin I sin AzM``."""
    si, ci, sa, ca = _trig(st)
    return _columns(st, a_sin=si * (-(si * ca + math.tan(ref.dip_rad) * ci) * si * sa))


# --- magnetic reference and environment -------------------------------------------------------
def az(st: Stations, ref: SurveyReference) -> FloatArray:
    """AZ (declination): ``dA = 1``."""
    return _columns(st, a_sin=st.trig.sin_inc)


def dbh(st: Stations, ref: SurveyReference) -> FloatArray:
    """DBH (BH-dependent declination): ``dA = 1 / (BField cos Dip)``."""
    return _columns(st, a_sin=st.trig.sin_inc / ref.horizontal_field_nt)


def amil(st: Stations, ref: SurveyReference) -> FloatArray:
    """AMIL (axial interference): ``dA = sin I sin AzM / (BField cos Dip)``."""
    si, _, sa, _ = _trig(st)
    return _columns(st, a_sin=si * si * sa / ref.horizontal_field_nt)


# --- alignment --------------------------------------------------------------------------------
def sag(st: Stations, ref: SurveyReference) -> FloatArray:
    """SAG (Rev 4): ``dI = sin I``."""
    return _columns(st, i=st.trig.sin_inc)


def sage(st: Stations, ref: SurveyReference) -> FloatArray:
    """SAGE (Rev 5, enhanced sag): ``dI = sin(I)^0.25``."""
    return _columns(st, i=np.abs(st.trig.sin_inc) ** 0.25)


def xym1(st: Stations, ref: SurveyReference) -> FloatArray:
    """XYM1: ``dI = |sin I|``."""
    return _columns(st, i=np.abs(st.trig.sin_inc))


def xym2(st: Stations, ref: SurveyReference) -> FloatArray:
    """XYM2: ``dA = -1``."""
    return _columns(st, a_sin=-st.trig.sin_inc)


def _course_factor(st: Stations) -> FloatArray:
    """Rev 5's ``max(1, sqrt(10 / (MD - MDPrev)))`` of XYM3L / XYM4L (1 at the tie-on)."""
    dmd = np.where(st.dmd_m > 0.0, st.dmd_m, np.inf)
    return np.maximum(1.0, np.sqrt(10.0 / dmd))


def xym3(st: Stations, ref: SurveyReference) -> FloatArray:
    """XYM3: ``dI = |cos I| cos AzT``, ``dA = -|cos I| sin AzT / sin I``."""
    c = np.abs(st.trig.cos_inc)
    return _columns(st, i=c * st.trig.cos_azt, a_sin=-c * st.trig.sin_azt)


def xym4(st: Stations, ref: SurveyReference) -> FloatArray:
    """XYM4: ``dI = |cos I| sin AzT``, ``dA = |cos I| cos AzT / sin I``."""
    c = np.abs(st.trig.cos_inc)
    return _columns(st, i=c * st.trig.sin_azt, a_sin=c * st.trig.cos_azt)


def xym3l(st: Stations, ref: SurveyReference) -> FloatArray:
    """XYM3L: XYM3 times ``max(1, sqrt(10 / (MD - MDPrev)))``."""
    return xym3(st, ref) * _course_factor(st)[:, None]


def xym4l(st: Stations, ref: SurveyReference) -> FloatArray:
    """XYM4L: XYM4 times ``max(1, sqrt(10 / (MD - MDPrev)))``."""
    return xym4(st, ref) * _course_factor(st)[:, None]
