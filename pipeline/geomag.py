"""Geomagnetic reference from IGRF (via ppigrf, which carries the IGRF-14 coefficients)."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np

from estimators.core.reference import Reference
from estimators.errors import ReferenceValueError


def igrf_field(
    lat_deg: float, lon_deg: float, alt_m: float, date: dt.date
) -> tuple[float, float, float]:
    """Total field (nT), dip (deg, down +) and declination (deg, east +) at a geodetic site."""
    if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 360.0):
        raise ReferenceValueError(f"site {lat_deg}, {lon_deg} is not a latitude, longitude")
    if not 1900 <= date.year <= 2030:
        raise ReferenceValueError(f"IGRF-14 covers 1900-2030, not {date.isoformat()}")
    when = dt.datetime(date.year, date.month, date.day)
    import ppigrf  # noqa: PLC0415 - it imports pandas: 0.3 s for every CLI call otherwise

    be, bn, bu = (float(np.squeeze(c)) for c in ppigrf.igrf(lon_deg, lat_deg, alt_m / 1000.0, when))
    horizontal = math.hypot(be, bn)
    return (
        math.sqrt(be**2 + bn**2 + bu**2),
        math.degrees(math.atan2(-bu, horizontal)),
        math.degrees(math.atan2(be, bn)),
    )


def reference_for_site(
    lat_deg: float, lon_deg: float, alt_m: float, date: dt.date, gravity_g: float = 1.0
) -> Reference:
    field, dip, dec = igrf_field(lat_deg, lon_deg, alt_m, date)
    return Reference(
        gravity_g,
        field,
        dip,
        dec,
        source=f"IGRF-14 {lat_deg:.4f},{lon_deg:.4f},{alt_m:g} m {date.isoformat()}",
    )


__all__ = ["igrf_field", "reference_for_site"]
