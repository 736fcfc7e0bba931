"""Rev 5's long-course-length terms XCLA and XCLH: the path between two stations is not the arc.

Codling, SPE 187249, as the ISCWSA MWD Rev 5.11 example workbook evaluates them (sheets XCLA,
XCLH): these act on the position directly, per interval ``k`` (course length ``dD_k``), with a
floor of ``tortuosity * dD_k`` on the angle change, where the workbooks' default tortuosity is
1 deg per 100 ft:

.. math::

    e_{XCLA,k} = dD_k \\max\\big(|\\sin I_k \\sin|\\Delta A_k||,\\ \\tau\\, dD_k\\big)
                 (-\\sin A_k,\\ \\cos A_k,\\ 0),

    e_{XCLH,k} = dD_k \\max\\big(|I_k - I_{k-1}|,\\ \\tau\\, dD_k\\big)
                 (\\cos I_k \\cos A_k,\\ \\cos I_k \\sin A_k,\\ -\\sin I_k)

with ``Delta A`` wrapped to +-180 deg and taken as 0 when leaving a vertical station (inclination
below 1e-6 rad). Both are random: the error of interval ``k`` stays in interval ``k``.
"""

from __future__ import annotations

import math

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.uncertainty.stations import Stations, SurveyReference

TORTUOSITY_RAD_PER_M = math.radians(1.0) / (100 * 0.3048)
VERTICAL_FROM_RAD = 1e-6


def _wrapped(a: FloatArray) -> FloatArray:
    wrapped: FloatArray = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return wrapped


def xcla(st: Stations, ref: SurveyReference) -> FloatArray:
    """XCLA: the lateral (azimuth) part, a north-east-vertical vector per unit magnitude."""
    turn = np.abs(np.sin(st.inc_rad) * np.sin(np.abs(_wrapped(st.azi_true_rad - st.azi_prev_rad))))
    turn = np.where(st.inc_prev_rad < VERTICAL_FROM_RAD, 0.0, turn)
    size = st.dmd_m * np.maximum(turn, TORTUOSITY_RAD_PER_M * st.dmd_m)
    a = st.azi_true_rad
    return np.stack([-size * np.sin(a), size * np.cos(a), np.zeros_like(a)], axis=-1)


def xclh(st: Stations, ref: SurveyReference) -> FloatArray:
    """XCLH: the highside (inclination) part, a north-east-vertical vector per unit magnitude."""
    size = st.dmd_m * np.maximum(
        np.abs(st.inc_rad - st.inc_prev_rad), TORTUOSITY_RAD_PER_M * st.dmd_m
    )
    i, a = st.inc_rad, st.azi_true_rad
    return np.stack(
        [size * np.cos(i) * np.cos(a), size * np.cos(i) * np.sin(a), -size * np.sin(i)], axis=-1
    )
