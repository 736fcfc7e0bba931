"""Raw sensor time series for the stand-free check (`pipeline calibrate --no-stand`).

The format: a text file, one sample per line, fields separated by whitespace or commas, ``#``
starting a comment. Either

- no header, and 4 columns ``t_s v1 v2 v3`` (or 5 with ``temp_c`` last): the layout of imu_tk's
  ``xsens_acc.mat`` (which is ASCII despite its name); or
- a header row naming the columns: ``t_s`` (or ``time_s``), the triad's sensor columns
  (``v_a, v_b, v_c`` or ``v_x, v_y, v_z``), optionally ``temp_c``; other columns are ignored.

Values are the sensors' outputs in volts, so that the scale factors come out in V/g (V/nT) and
biases in g (nT) as everywhere else; a series recorded in ADC counts is converted first
(``V = (counts - zero) * volts_per_count``). Every bad line is an error naming it: a time series
with holes would make the still-interval detection silently wrong.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimators.core.sensor_model import SENSORS, FloatArray, TriadKind
from estimators.errors import InputError

_SPLIT = re.compile(r"[,\s]+")


@dataclass(frozen=True)
class RawSeries:
    t_s: FloatArray
    v: FloatArray  # (N, 3) volts
    temp_c: FloatArray | None

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def rate_hz(self) -> float:
        dt = np.diff(self.t_s)
        return float(1.0 / np.median(dt)) if dt.size else float("nan")


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class _Layout:
    """Where the columns are: time and the three sensors, temperature, and the row width."""

    columns: list[int]
    temp_col: int | None
    width: int


def read_raw_series(path: str | Path, kind: TriadKind) -> RawSeries:
    where = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"not a text file ({exc.reason})", where=where) from None
    sensors = [f"v_{s.lower()}" for s in SENSORS[kind]]
    layout: _Layout | None = None
    rows: list[list[float]] = []
    lines: list[int] = []
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = [t for t in _SPLIT.split(line) if t]
        if layout is None:
            layout = _layout(tokens, sensors, where, line_no)
            if not all(_is_number(t) for t in tokens):
                continue  # the header
        if len(tokens) != layout.width:
            raise InputError(
                f"{len(tokens)} fields where the others have {layout.width}",
                where=where,
                line=line_no,
            )
        rows.append(_numbers(tokens, where, line_no))
        lines.append(line_no)
    if layout is None or not rows:
        raise InputError("no samples", where=where)
    a = np.asarray(rows, dtype=np.float64)
    t_s = a[:, layout.columns[0]]
    if np.any(np.diff(t_s) <= 0):
        bad = int(np.flatnonzero(np.diff(t_s) <= 0)[0]) + 1
        raise InputError("time does not increase", where=where, line=lines[bad])
    temp = a[:, layout.temp_col] if layout.temp_col is not None else None
    return RawSeries(t_s, a[:, layout.columns[1:]], temp)


def _layout(tokens: list[str], sensors: list[str], where: str, line_no: int) -> _Layout:
    """The layout a header row names, or, from a first row of numbers, imu_tk's: ``t_s``, the
    three sensors and optionally ``temp_c``."""
    if not all(_is_number(t) for t in tokens):
        names = [t.strip().lower() for t in tokens]
        names = ["t_s" if n in ("time_s", "time", "t") else n for n in names]
        missing = [n for n in ["t_s", *sensors] if n not in names]
        if missing:
            raise InputError(
                f"header lacks {', '.join(missing)} (has {', '.join(tokens)})",
                where=where,
                line=line_no,
            )
        temp_col = names.index("temp_c") if "temp_c" in names else None
        return _Layout([names.index(n) for n in ["t_s", *sensors]], temp_col, len(names))
    if len(tokens) not in (4, 5):
        raise InputError(
            f"{len(tokens)} columns: expected t_s and 3 sensor columns (and temp_c)",
            where=where,
            line=line_no,
        )
    return _Layout([0, 1, 2, 3], 4 if len(tokens) == 5 else None, len(tokens))


def _numbers(tokens: list[str], where: str, line_no: int) -> list[float]:
    values = []
    for t in tokens:
        try:
            x = float(t)
        except ValueError:
            raise InputError(f"{t!r} is not a number", where=where, line=line_no) from None
        if not math.isfinite(x):
            raise InputError(f"{t} is not a finite number", where=where, line=line_no)
        values.append(x)
    return values
