"""A tool's true coefficients, drawn within the sensor sheets."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.sensor_model import (
    DEFAULT_T_C,
    TriadCoefficients,
    TriadKind,
    coefficient_names,
)
from estimators.core.sheets import SHEETS, SensorSheet
from estimators.errors import InputError

# Higher temperature powers are scaled so that each contributes at most what the linear
# term does at this temperature offset: a cubic that stays within the sheet over the range.
_TEMPCO_SPAN_C = 60.0


@dataclass(frozen=True)
class SimulatedTool:
    serial: int
    accel: TriadCoefficients
    mag: TriadCoefficients
    T_C: float = DEFAULT_T_C

    def calibration(self, source: str = "simulator truth") -> Calibration:
        return Calibration(
            self.accel, self.mag, self.T_C, {"serial": str(self.serial), "source": source}
        )

    def with_offsets(self, offsets: Mapping[str, float]) -> SimulatedTool:
        """The same tool with coefficients shifted, e.g. ``{"B_A": 0.005}`` (a 5 mG bias shift)."""
        out = self
        for name, delta in offsets.items():
            kind: TriadKind = "accel" if name in coefficient_names("accel") else "mag"
            names = coefficient_names(kind)
            if name not in names:
                raise InputError(f"unknown coefficient {name!r} (e.g. B_A, SF_X, m_AB)")
            x = (out.accel if kind == "accel" else out.mag).to_vector()
            x[names.index(name)] += delta
            coeffs = TriadCoefficients.from_vector(kind, x)
            out = replace(out, accel=coeffs) if kind == "accel" else replace(out, mag=coeffs)
        return out


def draw_triad(
    kind: TriadKind, rng: np.random.Generator, sheet: SensorSheet | None = None
) -> TriadCoefficients:
    """Coefficients drawn uniformly within every tolerance of the sheet."""
    sheet = sheet or SHEETS[kind]
    sf0 = sheet.sf_nominal * (1 + rng.uniform(-sheet.sf_tolerance, sheet.sf_tolerance, 3))
    span = _TEMPCO_SPAN_C ** np.arange(4)
    rel = rng.uniform(-1, 1, (3, 3)) * sheet.sf_tempco_max / span[:3]
    sf = np.column_stack([sf0, sf0[:, None] * rel])
    bias = np.column_stack(
        [
            rng.uniform(-sheet.bias_max, sheet.bias_max, 3),
            rng.uniform(-1, 1, (3, 3)) * sheet.bias_tempco_max / span[:3],
        ]
    )
    m = rng.uniform(-sheet.alignment_max_rad, sheet.alignment_max_rad, (3, 3))
    np.fill_diagonal(m, 0.0)
    return TriadCoefficients(kind, sf, bias, m)


def draw_tool(seed: int, serial: int = 4242, nominal: bool = False) -> SimulatedTool:
    rng = np.random.default_rng([seed, 0x7001])
    if nominal:
        return SimulatedTool(
            serial,
            TriadCoefficients.nominal("accel", SHEETS["accel"].sf_nominal),
            TriadCoefficients.nominal("mag", SHEETS["mag"].sf_nominal),
        )
    return SimulatedTool(serial, draw_triad("accel", rng), draw_triad("mag", rng))
