"""The calibration value type and its `mwd-calibration/1` mapping (cli.md).

This module turns a JSON-compatible mapping into validated coefficients and back; reading and
writing the file itself is the pipeline's job (``pipeline.files.calibration_file``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import (
    DEFAULT_T_C,
    SENSORS,
    FloatArray,
    TriadCoefficients,
    TriadKind,
    coefficient_names,
)
from estimators.core.sheets import SHEETS
from estimators.errors import CalibrationFileError

FORMAT = "mwd-calibration/1"
_TRIADS: tuple[TriadKind, ...] = ("accel", "mag")

# Plausible magnitudes; outside them a value is almost surely in the wrong unit.
_BIAS_PLAUSIBLE = {"accel": 0.5, "mag": 20000.0}
_M_PLAUSIBLE = 0.1
_T_C_RANGE = (-40.0, 200.0)


@dataclass(frozen=True)
class Calibration:
    """Coefficients of both triads, the nominal temperature, and free-form extra fields."""

    accel: TriadCoefficients | None = None
    mag: TriadCoefficients | None = None
    T_C: float = DEFAULT_T_C
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def serial(self) -> str | None:
        value = self.extra.get("serial")
        return None if value is None else str(value)

    def triad(self, kind: TriadKind) -> TriadCoefficients | None:
        return self.accel if kind == "accel" else self.mag

    def require(self, kind: TriadKind, where: str = "") -> TriadCoefficients:
        """The triad's coefficients, or a clear error when the calibration lacks them."""
        coeffs = self.triad(kind)
        if coeffs is None:
            raise CalibrationFileError(
                f"the calibration has no '{kind}' section", where=where or None
            )
        return coeffs

    def with_triad(self, kind: TriadKind, coeffs: TriadCoefficients | None) -> Calibration:
        return replace(self, accel=coeffs) if kind == "accel" else replace(self, mag=coeffs)

    def gravity(self, volts_abc: ArrayLike, temp_c: ArrayLike) -> FloatArray:
        """G in g from accelerometer voltages ``(N, 3)``."""
        return self.require("accel").to_vector_frame(volts_abc, temp_c, self.T_C)

    def field(self, volts_xyz: ArrayLike, temp_c: ArrayLike) -> FloatArray:
        """H in nT from magnetometer voltages ``(N, 3)``."""
        return self.require("mag").to_vector_frame(volts_xyz, temp_c, self.T_C)

    @classmethod
    def nominal(cls, accel_sf: float = 3.0, mag_sf: float = 8.0e-5) -> Calibration:
        """The manufacturer's values (paper, Table 1): SF only, everything else zero."""
        return cls(
            TriadCoefficients.nominal("accel", accel_sf),
            TriadCoefficients.nominal("mag", mag_sf),
            extra={"source": "nominal"},
        )

    # --- mapping <-> value -----------------------------------------------------------------
    def to_mapping(self) -> dict[str, Any]:
        out: dict[str, Any] = {"format": FORMAT, "T_C": self.T_C}
        for kind in _TRIADS:
            coeffs = self.triad(kind)
            if coeffs is not None:
                out[kind] = coeffs.as_dict()
        for key, value in self.extra.items():
            if key not in out:
                out[key] = value
        return out

    @classmethod
    def from_mapping(cls, data: Any, where: str = "") -> Calibration:
        """Validate a parsed calibration file. Every problem is one line naming the field."""
        loc = where or None
        if not isinstance(data, Mapping):
            raise CalibrationFileError("a calibration file holds one JSON object", where=loc)
        fmt = data.get("format")
        if fmt is None:
            raise CalibrationFileError(f"missing 'format' (expected \"{FORMAT}\")", where=loc)
        if fmt != FORMAT:
            raise CalibrationFileError(f"format {fmt!r} is not {FORMAT!r}", where=loc)
        T_C = data.get("T_C", DEFAULT_T_C)
        T_C = _number(T_C, "T_C", loc)
        if not _T_C_RANGE[0] <= T_C <= _T_C_RANGE[1]:
            raise CalibrationFileError(
                f"T_C = {T_C} degC is not a plausible nominal temperature", where=loc
            )
        triads: dict[TriadKind, TriadCoefficients | None] = {"accel": None, "mag": None}
        for kind in _TRIADS:
            if kind in data and data[kind] is not None:
                triads[kind] = _triad_from_mapping(kind, data[kind], loc)
        if triads["accel"] is None and triads["mag"] is None:
            raise CalibrationFileError("neither an 'accel' nor a 'mag' section", where=loc)
        extra = {k: v for k, v in data.items() if k not in ("format", "T_C", *_TRIADS)}
        return cls(triads["accel"], triads["mag"], T_C, extra)


def _number(value: Any, name: str, where: str | None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CalibrationFileError(f"{name} must be a number, not {value!r}", where=where)
    out = float(value)
    if not math.isfinite(out):
        raise CalibrationFileError(f"{name} is not finite ({value!r})", where=where)
    return out


def _triad_from_mapping(kind: TriadKind, section: Any, where: str | None) -> TriadCoefficients:
    if not isinstance(section, Mapping):
        raise CalibrationFileError(f"'{kind}' must be an object of coefficients", where=where)
    names = coefficient_names(kind)
    unknown = sorted(set(section) - set(names))
    if unknown:
        hint = ""
        other: TriadKind = "mag" if kind == "accel" else "accel"
        if set(unknown) <= set(coefficient_names(other)):
            hint = f" (they belong in '{other}')"
        raise CalibrationFileError(
            f"'{kind}' has unknown coefficients {', '.join(unknown)}{hint}", where=where
        )
    sheet = SHEETS[kind]
    values = {}
    for name in names:
        values[name] = _number(section.get(name, 0.0), f"{kind}.{name}", where)
    for s in SENSORS[kind]:
        key = f"SF_{s}"
        if key not in section:
            raise CalibrationFileError(
                f"'{kind}' has no {key} (a scale factor is never assumed)", where=where
            )
        _check_sf(kind, key, values[key], where)
        bias = values[f"B_{s}"]
        if abs(bias) > _BIAS_PLAUSIBLE[kind]:
            hint = (
                " (looks like mG; biases are in g)"
                if kind == "accel" and abs(bias) / 1000 <= _BIAS_PLAUSIBLE[kind]
                else ""
            )
            raise CalibrationFileError(
                f"{kind}.B_{s} = {bias:g} {sheet.unit} is implausibly large{hint}", where=where
            )
    for name in names[24:]:
        if abs(values[name]) > _M_PLAUSIBLE:
            hint = (
                " (looks like mrad; m terms are in rad)"
                if abs(values[name]) / 1000 <= _M_PLAUSIBLE
                else ""
            )
            raise CalibrationFileError(
                f"{kind}.{name} = {values[name]:g} is implausibly large{hint}", where=where
            )
    return TriadCoefficients.from_vector(kind, np.array([values[n] for n in names]))


def _check_sf(kind: TriadKind, key: str, sf: float, where: str | None) -> None:
    low, high = SHEETS[kind].sf_plausible
    if low <= sf <= high:
        return
    unit = "V/g" if kind == "accel" else "V/nT"
    guesses = (
        {"V/(m/s^2)": sf * 9.80665, "mV/g": sf / 1000.0}
        if kind == "accel"
        else {"V/uT (or mV/nT)": sf / 1000.0, "V/gauss": sf / 1.0e5}
    )
    hint = next((f"; it looks like {u}" for u, v in guesses.items() if low <= v <= high), "")
    raise CalibrationFileError(
        f"{kind}.{key} = {sf:g} is outside the plausible {low:g}..{high:g} {unit}{hint}",
        where=where,
    )
