"""Reference values a survey is checked against, and the tolerances of that check."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray
from estimators.core.survey import wrap_deg

STANDARD_GRAVITY_MS2 = 9.80665


@dataclass(frozen=True)
class Reference:
    """Gravity (g), total field (nT), dip (deg, positive down) and declination (deg, east +).

    ``field_nt`` and ``dip_deg`` are None when no field reference was given; checks that need
    them are then not run (and say so), rather than run against an invented value.
    """

    gravity_g: float = 1.0
    field_nt: float | None = None
    dip_deg: float | None = None
    declination_deg: float = 0.0
    source: str = "explicit"

    @property
    def has_field(self) -> bool:
        return self.field_nt is not None and self.dip_deg is not None

    def to_mapping(self) -> dict[str, object]:
        return {
            "gravity_g": self.gravity_g,
            "field_nt": self.field_nt,
            "dip_deg": self.dip_deg,
            "declination_deg": self.declination_deg,
            "source": self.source,
        }


@dataclass(frozen=True)
class Tolerances:
    """Field QC limits (conventions.md): |G_L - g| , |H_L - F| and |dip - dip_ref|."""

    gl_g: float = 0.003
    hl_nt: float = 300.0
    dip_deg: float = 0.3


def normal_gravity_g(lat_deg: float, alt_m: float = 0.0) -> float:
    """WGS84 normal gravity (Somigliana) with the free-air gradient, in units of standard g."""
    s2 = np.sin(np.radians(lat_deg)) ** 2
    g = 9.7803253359 * (1 + 0.00193185265241 * s2) / np.sqrt(1 - 0.00669437999013 * s2)
    return float((g - 3.086e-6 * alt_m) / STANDARD_GRAVITY_MS2)


def qc_flags(
    gl_g: ArrayLike,
    hl_nt: ArrayLike,
    dip_deg: ArrayLike,
    ref: Reference,
    tol: Tolerances = Tolerances(),
) -> dict[str, FloatArray]:
    """Which checks fail per station: boolean arrays under 'gl', 'hl', 'dip'.

    A NaN measurement fails its check. Field checks are absent without a field reference.
    """
    out: dict[str, FloatArray] = {
        "gl": np.asarray(~(np.abs(np.asarray(gl_g) - ref.gravity_g) <= tol.gl_g)),
    }
    if ref.field_nt is not None:
        out["hl"] = np.asarray(~(np.abs(np.asarray(hl_nt) - ref.field_nt) <= tol.hl_nt))
    if ref.dip_deg is not None:
        out["dip"] = np.asarray(
            ~(np.abs(wrap_deg(np.asarray(dip_deg) - ref.dip_deg)) <= tol.dip_deg)
        )
    return out


def qc_text(flags: dict[str, FloatArray]) -> list[str]:
    """Per station: 'pass' or the failed checks joined by ';' (bench-csv.md)."""
    n = len(next(iter(flags.values())))
    return [
        ";".join(k for k in ("gl", "hl", "dip") if k in flags and flags[k][i]) or "pass"
        for i in range(n)
    ]
