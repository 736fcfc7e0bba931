"""The paper's roll-test QC: the tool at one tilt (usually 45 deg) turned through 12 rolls.

A calibrated tool reads the same inclination, azimuth and total gravity whatever its roll; the
paper accepts it when (eqs 13-15)

.. math::

    |\\max(Inc) - \\min(Inc)| < 0.1^\\circ, \\quad
    |\\max(Azi) - \\min(Azi)| < 1^\\circ, \\quad
    |\\max(G_L) - \\min(G_L)| < 0.003\\,g

The azimuth spread is taken on the circle (the shortest arc holding every reading), so that a
heading near north is not a 360 deg spread. Beside those, every position's G_L, H_L and dip are
checked against the references with the field-QC tolerances (conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.reference import Reference, Tolerances
from estimators.core.sensor_model import FloatArray
from estimators.core.survey import Surveys, compute_surveys, wrap_deg


@dataclass(frozen=True)
class RollLimits:
    """Eqs (13)-(15): spreads over the roll positions."""

    inc_deg: float = 0.1
    azi_deg: float = 1.0
    gl_g: float = 0.003


@dataclass(frozen=True)
class Criterion:
    """One pass/fail check. ``passed`` is None where the check could not be run (and why)."""

    name: str
    source: str  # "eq 13", "eq 15", "reference"
    value: float
    limit: float
    unit: str
    passed: bool | None
    note: str = ""


@dataclass(frozen=True)
class RollTest:
    surveys: Surveys
    criteria: list[Criterion]

    @property
    def passed(self) -> bool:
        return all(c.passed is not False for c in self.criteria)

    @property
    def failed(self) -> list[str]:
        return [c.name for c in self.criteria if c.passed is False]


def circular_spread_deg(a: ArrayLike) -> float:
    """Length of the shortest arc that holds every angle (deg); NaN if any is NaN."""
    x = np.sort(np.mod(np.asarray(a, dtype=np.float64), 360.0))
    if x.size == 0 or np.isnan(x).any():
        return float("nan")
    gaps = np.diff(np.concatenate([x, [x[0] + 360.0]]))
    return float(360.0 - gaps.max())


def _spread(a: FloatArray) -> float:
    return float(np.max(a) - np.min(a)) if a.size and not np.isnan(a).any() else float("nan")


def roll_test(
    G: ArrayLike,
    H: ArrayLike | None,
    reference: Reference,
    limits: RollLimits | None = None,
    tolerances: Tolerances | None = None,
) -> RollTest:
    """Eqs (13)-(15) and the reference checks on G ``(N, 3)`` (g) and H ``(N, 3)`` (nT)."""
    limits = limits or RollLimits()
    tolerances = tolerances or Tolerances()
    G = np.asarray(G, dtype=np.float64)
    has_h = H is not None
    Hm = np.asarray(H, dtype=np.float64) if H is not None else np.full_like(G, np.nan)
    sv = compute_surveys(G, Hm)
    out = [
        _check("inc_spread", "eq 13", _spread(sv.inc_deg), limits.inc_deg, "deg", strict=True),
    ]
    if has_h:
        out.append(
            _check(
                "azi_spread",
                "eq 14",
                circular_spread_deg(sv.azi_deg),
                limits.azi_deg,
                "deg",
                strict=True,
            )
        )
    else:
        out.append(
            Criterion(
                "azi_spread", "eq 14", np.nan, limits.azi_deg, "deg", None, "no magnetometers"
            )
        )
    out.append(_check("gl_spread", "eq 15", _spread(sv.gl_g), limits.gl_g, "g", strict=True))
    out.append(
        _check(
            "gl_ref",
            "reference",
            float(np.max(np.abs(sv.gl_g - reference.gravity_g))),
            tolerances.gl_g,
            "g",
        )
    )
    if has_h and reference.field_nt is not None:
        out.append(
            _check(
                "hl_ref",
                "reference",
                float(np.max(np.abs(sv.hl_nt - reference.field_nt))),
                tolerances.hl_nt,
                "nT",
            )
        )
    else:
        out.append(
            Criterion(
                "hl_ref",
                "reference",
                np.nan,
                tolerances.hl_nt,
                "nT",
                None,
                "no magnetometers" if not has_h else "no field reference",
            )
        )
    if has_h and reference.dip_deg is not None:
        out.append(
            _check(
                "dip_ref",
                "reference",
                float(np.max(np.abs(wrap_deg(sv.dip_deg - reference.dip_deg)))),
                tolerances.dip_deg,
                "deg",
            )
        )
    else:
        out.append(
            Criterion(
                "dip_ref",
                "reference",
                np.nan,
                tolerances.dip_deg,
                "deg",
                None,
                "no magnetometers" if not has_h else "no dip reference",
            )
        )
    return RollTest(sv, out)


def _check(
    name: str, source: str, value: float, limit: float, unit: str, strict: bool = False
) -> Criterion:
    if np.isnan(value):
        return Criterion(name, source, value, limit, unit, False, "undefined (NaN) readings")
    ok = value < limit if strict else value <= limit
    return Criterion(name, source, value, limit, unit, bool(ok))
