"""The survey an error model is evaluated on, and the reference values its weighting functions use.

ISCWSA's weighting functions (SPE 67616, Williamson 2000; the ISCWSA MWD Rev 4 and Rev 5 example
workbooks) take at each station the measured depth ``MD``, the inclination ``Inc``, the true and
magnetic azimuths ``AzT`` and ``AzM = AzT - declination``, the ``TVD``, and the references
``Gfield`` (m/s^2), ``BField`` (nT) and ``Dip``. Some sources also need the previous station
(course length ``MD - MDPrev``, ``IncPrev``, ``AzPrev``): every array here carries them, so one
station alone (the live, station-by-station case) is evaluated by the same functions as a whole
well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray

STANDARD_GRAVITY_MS2 = 9.80665  # 1 g (conventions.md)


@dataclass(frozen=True)
class SurveyReference:
    """What the weighting functions need of the site.

    Attributes
    ----------
    gravity_ms2 : ``Gfield``, m/s^2 (the accelerometer magnitudes are in m/s^2)
    field_nt : ``BField``, total field, nT
    dip_deg : dip, degrees, down positive
    declination_deg : east positive: ``AzM = AzT - declination``
    """

    gravity_ms2: float = STANDARD_GRAVITY_MS2
    field_nt: float = 50000.0
    dip_deg: float = 70.0
    declination_deg: float = 0.0

    @property
    def dip_rad(self) -> float:
        return math.radians(self.dip_deg)

    @property
    def horizontal_field_nt(self) -> float:
        """``BField cos(Dip)``, the denominator of every magnetic weighting function."""
        return self.field_nt * math.cos(self.dip_rad)


@dataclass(frozen=True)
class Trig:
    """Sines and cosines every weighting function shares, computed once per set of stations."""

    sin_inc: FloatArray
    cos_inc: FloatArray
    sin_azt: FloatArray
    cos_azt: FloatArray
    sin_azm: FloatArray
    cos_azm: FloatArray


@dataclass(frozen=True)
class Stations:
    """Survey stations, radians inside; arrays of one length ``n`` (station 0 is the tie-on).

    ``dmd_m``, ``inc_prev_rad`` and ``azi_prev_rad`` are the course length from the previous
    station and that station's angles (0 and the station itself for the first of a batch).
    """

    md_m: FloatArray
    inc_rad: FloatArray
    azi_true_rad: FloatArray
    azi_mag_rad: FloatArray
    tvd_m: FloatArray
    dmd_m: FloatArray
    inc_prev_rad: FloatArray
    azi_prev_rad: FloatArray

    def __len__(self) -> int:
        return int(self.md_m.size)

    @cached_property
    def trig(self) -> Trig:
        i, t, m = self.inc_rad, self.azi_true_rad, self.azi_mag_rad
        return Trig(np.sin(i), np.cos(i), np.sin(t), np.cos(t), np.sin(m), np.cos(m))

    @classmethod
    def build(
        cls,
        md_m: ArrayLike,
        inc_deg: ArrayLike,
        azi_true_deg: ArrayLike,
        tvd_m: ArrayLike,
        reference: SurveyReference,
    ) -> Stations:
        """Stations from degrees; the first station is its own predecessor."""
        md = np.atleast_1d(np.asarray(md_m, dtype=np.float64))
        inc = np.radians(np.atleast_1d(np.asarray(inc_deg, dtype=np.float64)))
        azi = np.radians(np.atleast_1d(np.asarray(azi_true_deg, dtype=np.float64)))
        tvd = np.atleast_1d(np.asarray(tvd_m, dtype=np.float64))
        if not (md.shape == inc.shape == azi.shape == tvd.shape) or md.ndim != 1:
            raise ValueError("md, inc, azi and tvd must be 1-D arrays of one length")
        return cls(
            md_m=md,
            inc_rad=inc,
            azi_true_rad=azi,
            azi_mag_rad=azi - math.radians(reference.declination_deg),
            tvd_m=tvd,
            dmd_m=np.concatenate([[0.0], np.diff(md)]),
            inc_prev_rad=np.concatenate([inc[:1], inc[:-1]]),
            azi_prev_rad=np.concatenate([azi[:1], azi[:-1]]),
        )
