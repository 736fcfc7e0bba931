"""Bench CSV (bench-csv.md): read stand and survey rows, write survey rows.

Reading never raises for a bad row: each one becomes a ``RowProblem`` naming its line, and the
row is left out. A row is bad when a numeric cell is not a finite number, or lies outside what
the sensor can read at all (``reading_limits``: the ADC's range for the voltages, the sensors'
operating range for the temperature): such a value is a corrupt row, not a reading, and would
only overflow the fit. Only a file that cannot be read at all (no header, a required column
missing) raises ``CsvFormatError``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.core.sheets import SHEETS
from pipeline.errors import CsvFormatError

NUMERIC_COLUMNS = (
    "time_s",
    "md_m",
    "tilt_deg",
    "azimuth_deg",
    "toolface_deg",
    "temp_c",
    "v_a",
    "v_b",
    "v_c",
    "v_x",
    "v_y",
    "v_z",
    "g_ref",
)
ACCEL_COLUMNS = ("v_a", "v_b", "v_c")
MAG_COLUMNS = ("v_x", "v_y", "v_z")
ALIASES = {
    "tilt": "tilt_deg",
    "temp": "temp_c",
    "azimuth": "azimuth_deg",
    "toolface": "toolface_deg",
    "time": "time_s",
    "md": "md_m",
}


@dataclass(frozen=True)
class Plausible:
    """The values a column can hold at all, in its unit, and where that range comes from."""

    low: float
    high: float
    unit: str
    source: str

    def problem(self, name: str, cell: str, x: float) -> str | None:
        if self.low <= x <= self.high:
            return None
        return (
            f"{name} = {cell} {self.unit} is outside {self.source} "
            f"{self.low:g}..{self.high:g} {self.unit}"
        )


def reading_limits(adc_range_v: Mapping[str, tuple[float, float]]) -> dict[str, Plausible]:
    """What a stand or survey row can read: each sensor voltage within the range of its ADC
    (``adc_range_v`` by signal name, ``V_A`` ... ``V_Z``: the tool's CAN database), the
    temperature within every sensor's operating range (the data sheets)."""
    limits = {
        column: Plausible(*adc_range_v[column.upper()], "V", "the ADC's range (mwd.dbc)")
        for column in (*ACCEL_COLUMNS, *MAG_COLUMNS)
    }
    low = max(sheet.operating_temp_c[0] for sheet in SHEETS.values())
    high = min(sheet.operating_temp_c[1] for sheet in SHEETS.values())
    limits["temp_c"] = Plausible(low, high, "degC", "the sensors' operating range")
    return limits


@dataclass(frozen=True)
class RowProblem:
    line: int
    message: str

    def text(self, path: str) -> str:
        return f"{path}:{self.line}: {self.message}"


ROW_LINES_LIMIT = 20  # a line per bad row up to here; past it, one summary (a 1e6-row file)


def problem_lines(problems: list[RowProblem], path: str, limit: int = ROW_LINES_LIMIT) -> list[str]:
    """One line per row left out, the first ``limit`` of them, then one line for the rest."""
    lines = [p.text(path) for p in problems[:limit]]
    rest = problems[limit:]
    if rest:
        lines.append(
            f"{path}: {len(rest)} more rows left out, lines {rest[0].line} to {rest[-1].line} "
            f"(a line each for the first {limit} only)"
        )
    return lines


@dataclass
class BenchTable:
    """The usable rows of a bench CSV, column-wise, with what was wrong with the others."""

    path: str
    columns: dict[str, FloatArray]
    station: list[str]
    lines: list[int]
    problems: list[RowProblem] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.lines)

    def has(self, *names: str) -> bool:
        return all(n in self.columns for n in names)

    def get(self, name: str) -> FloatArray:
        return self.columns[name]

    def stack(self, names: Sequence[str]) -> FloatArray:
        return (
            np.column_stack([self.columns[n] for n in names])
            if len(self)
            else np.zeros((0, len(names)))
        )

    def select(self, keep: Sequence[bool] | np.ndarray) -> BenchTable:
        k = np.asarray(keep, dtype=bool)
        return BenchTable(
            self.path,
            {n: c[k] for n, c in self.columns.items()},
            [s for s, m in zip(self.station, k, strict=True) if m],
            [ln for ln, m in zip(self.lines, k, strict=True) if m],
            self.problems,
        )


def canonical(name: str) -> str:
    key = name.strip().lower()
    return ALIASES.get(key, key)


def read_bench_csv(
    path: str | Path,
    required: Iterable[str] = (),
    *,
    limits: Mapping[str, Plausible] | None = None,
    text: str | None = None,
) -> BenchTable:
    """Read a bench CSV. ``required`` columns must be in the header; each row needs them valid.

    Any known numeric column present in the header must parse as a finite number in a row, and
    lie within its ``limits`` where it has one, for the row to be used; unknown columns are
    ignored.
    """
    where = str(path)
    if text is None:
        try:
            text = Path(path).read_text(encoding="utf-8-sig")
        except UnicodeDecodeError as exc:
            raise CsvFormatError(f"not a text CSV file ({exc.reason})", where=where) from None
    rows = csv.reader(io.StringIO(text))
    header, header_line, names = _header(rows, required, where)
    numeric = [(i, n) for i, n in enumerate(names) if n in NUMERIC_COLUMNS]
    station_col = names.index("station") if "station" in names else None
    values: dict[str, list[float]] = {n: [] for _, n in numeric}
    stations: list[str] = []
    lines: list[int] = []
    problems: list[RowProblem] = []
    for line, row in enumerate(rows, start=header_line + 1):
        if _blank(row):
            continue
        if len(row) != len(header):
            problems.append(
                RowProblem(line, f"{len(row)} fields where the header has {len(header)}")
            )
            continue
        parsed, bad = _numbers(row, numeric, limits or {})
        if bad:
            problems.append(RowProblem(line, "; ".join(bad) + " (row left out)"))
            continue
        for n, x in parsed.items():
            values[n].append(x)
        stations.append(
            row[station_col].strip() if station_col is not None else str(len(lines) + 1)
        )
        lines.append(line)
    return BenchTable(
        where,
        {n: np.asarray(v, dtype=np.float64) for n, v in values.items()},
        stations,
        lines,
        problems,
    )


def _blank(row: list[str]) -> bool:
    """An empty row, or a ``#`` comment."""
    return not row or not any(c.strip() for c in row) or row[0].lstrip().startswith("#")


def _header(
    rows: Iterator[list[str]], required: Iterable[str], where: str
) -> tuple[list[str], int, list[str]]:
    """The first row that is not blank: the header, its line and its canonical names, which
    must be unique and hold every ``required`` column."""
    header: list[str] | None = None
    header_line = 0
    for header_line, row in enumerate(rows, start=1):  # noqa: B007
        if not _blank(row):
            header = row
            break
    if header is None:
        raise CsvFormatError("empty file: no header row", where=where)
    names = [canonical(h) for h in header]
    dupes = sorted({n for n in names if n and names.count(n) > 1})
    if dupes:
        raise CsvFormatError(
            f"column {dupes[0]!r} appears twice in the header", where=where, line=header_line
        )
    missing = [c for c in required if c not in names]
    if missing:
        raise CsvFormatError(
            f"missing column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)} (header has {', '.join(header)})",
            where=where,
            line=header_line,
        )
    return header, header_line, names


def _numbers(
    row: list[str], numeric: list[tuple[int, str]], limits: Mapping[str, Plausible]
) -> tuple[dict[str, float], list[str]]:
    """The row's numeric cells by column name, and what is wrong with those that are not
    finite numbers within their limits."""
    parsed: dict[str, float] = {}
    bad = []
    for i, n in numeric:
        cell = row[i].strip()
        try:
            x = float(cell)
        except ValueError:
            bad.append(f"{n} {cell!r} is not a number" if cell else f"{n} is empty")
            continue
        if not math.isfinite(x):
            bad.append(f"{n} is {cell}")
            continue
        outside = limits[n].problem(n, cell, x) if n in limits else None
        if outside is not None:
            bad.append(outside)
            continue
        parsed[n] = x
    return parsed, bad


SURVEY_COLUMNS = (
    "station",
    "time_s",
    "inc_deg",
    "azi_deg",
    "gtf_deg",
    "gl_g",
    "hl_nt",
    "dip_deg",
    "temp_c",
    "inc_bench_deg",
    "azi_bench_deg",
    "qc",
)

_FORMATS = {
    "time_s": "{:.3f}",
    "md_m": "{:.2f}",
    "gl_g": "{:.6f}",
    "hl_nt": "{:.2f}",
    "temp_c": "{:.3f}",
}
_ANGLE_FORMAT = "{:.5f}"


def format_cell(name: str, value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    if isinstance(value, float | np.floating):
        if not math.isfinite(float(value)):
            return ""
        fmt = _FORMATS.get(name)
        if fmt is None:
            fmt = _ANGLE_FORMAT if name.endswith("_deg") else "{:.10g}"
        return fmt.format(float(value))
    return str(value)


def write_rows(out: IO[str], columns: Sequence[str], rows: Iterable[Mapping[str, object]]) -> None:
    """CSV with the given columns; floats formatted per column, NaN and None as blank."""
    w = csv.writer(out, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([format_cell(c, r.get(c)) for c in columns])


def write_columns(path: str | Path, columns: Mapping[str, FloatArray | Sequence[object]]) -> None:
    """A column-wise table to CSV (the simulator's bench files)."""
    names = list(columns)
    n = len(next(iter(columns.values())))
    with open(path, "w", encoding="utf-8", newline="") as f:
        write_rows(f, names, ({k: _cell(columns[k][i]) for k in names} for i in range(n)))


def _cell(x: object) -> object:
    if isinstance(x, np.floating):
        return float(x)
    return x
