"""Well files (cli.md): a survey CSV written by this project, or any CSV with
``md_m, inc_deg, azi_deg``; ``n_m, e_m, tvd_m`` on the first row give the tie-on (else 0, 0, 0).

Column names are matched without regard to case. Bad input is an error naming the file and
line: a missing column, a value that is not a number (NaN included), MDs not increasing, an
inclination outside 0-180 deg. An empty azimuth is accepted at a vertical station (inclination
below ``VERTICAL_INC_DEG``, where the project's survey CSV leaves it undefined) and taken as 0,
which changes nothing there. The other numeric columns (toolface, G_L, H_L, dip, temperature,
the drift tracker's sigmas ...) are kept, NaN where a cell is empty.

A survey CSV of ours says which north its azimuths are from: ``azi_deg`` is magnetic and
``azi_true_deg`` true (bench-csv.md), so with true north asked for, ``azi_true_deg`` is read
where it is there.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.errors import InputError
from pipeline.errors import CsvFormatError
from pipeline.files.witsml import read_trajectory

REQUIRED = ("md_m", "inc_deg", "azi_deg")
TIE_ON = ("n_m", "e_m", "tvd_m")
VERTICAL_INC_DEG = 0.1
AziRef = Literal["true", "grid", "magnetic"]


@dataclass(frozen=True)
class WellFile:
    """The stations of a well file, column-wise, with the file line of each."""

    path: str
    md_m: FloatArray
    inc_deg: FloatArray
    azi_deg: FloatArray
    tie_on_m: tuple[float, float, float]
    columns: dict[str, FloatArray]  # by lower-case name
    lines: list[int]

    @property
    def name(self) -> str:
        """The file's name without its extension (the clearance table's ``offset``)."""
        return Path(self.path).stem

    def __len__(self) -> int:
        return int(self.md_m.size)

    def has(self, *names: str) -> bool:
        return all(n.lower() in self.columns for n in names)

    def column(self, name: str) -> FloatArray:
        """A numeric column by name, any case (KeyError where the file has none)."""
        return self.columns[name.lower()]

    def azimuths(self, azi_ref: AziRef, declination_deg: float) -> FloatArray:
        """The azimuths in the frame of ``azi_ref`` (true, grid), magnetic ones made true."""
        if azi_ref == "true" and "azi_true_deg" in self.columns:
            return self._defined(self.columns["azi_true_deg"], "azi_true_deg")
        if azi_ref == "magnetic":
            true: FloatArray = np.mod(self.azi_deg + declination_deg, 360.0)
            return true
        return self.azi_deg

    def _defined(self, azi: FloatArray, name: str) -> FloatArray:
        bad = np.isnan(azi) & (self.inc_deg >= VERTICAL_INC_DEG)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise CsvFormatError(
                f"{name} is empty at inclination {self.inc_deg[k]:g} deg",
                where=self.path,
                line=self.lines[k],
            )
        filled: FloatArray = np.where(np.isnan(azi), 0.0, azi)
        return filled


def _cells(text: str, where: str) -> tuple[list[str], int, list[tuple[int, list[str]]]]:
    """Header names (lower case), its line, and the other rows with their lines."""
    rows = [
        (line, row)
        for line, row in enumerate(csv.reader(io.StringIO(text)), start=1)
        if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")
    ]
    if not rows:
        raise CsvFormatError("empty file: no header row", where=where)
    header_line, header = rows[0]
    names = [h.strip().lower() for h in header]
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise CsvFormatError(
            f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
            f"(a well file has md_m, inc_deg, azi_deg)",
            where=where,
            line=header_line,
        )
    return names, header_line, rows[1:]


def _number(cell: str, name: str, where: str, line: int, empty_ok: bool) -> float:
    text = cell.strip()
    if not text:
        if empty_ok:
            return math.nan
        raise CsvFormatError(f"{name} is empty", where=where, line=line)
    try:
        x = float(text)
    except ValueError:
        raise CsvFormatError(f"{name} {text!r} is not a number", where=where, line=line) from None
    if not math.isfinite(x):
        raise CsvFormatError(f"{name} is {text}", where=where, line=line)
    return x


def _numeric_columns(names: list[str], rows: list[tuple[int, list[str]]]) -> list[int]:
    """Columns holding numbers (or nothing) in every row: the optional ones worth keeping."""
    keep = []
    for i, name in enumerate(names):
        if name in REQUIRED or not name:
            continue
        try:
            for _, row in rows:
                cell = row[i].strip() if i < len(row) else ""
                if cell:
                    float(cell)
        except ValueError:
            continue
        keep.append(i)
    return keep


def read_well_file(path: str | Path) -> WellFile:
    """Read and check a well file (CSV, or a WITSML 2.1 Trajectory); raise an
    :class:`InputError` naming the file and line (or station)."""
    where = str(path)
    try:
        if Path(path).read_bytes()[:256].lstrip().startswith(b"<"):
            return _from_witsml(where)
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise CsvFormatError(f"not a text CSV file ({exc.reason})", where=where) from None
    names, _, rows = _cells(text, where)
    idx = {n: names.index(n) for n in REQUIRED}
    extra = _numeric_columns(names, rows)
    md: list[float] = []
    inc: list[float] = []
    azi: list[float] = []
    lines: list[int] = []
    columns: dict[str, list[float]] = {names[i]: [] for i in extra}
    for line, row in rows:
        if len(row) != len(names):
            raise CsvFormatError(
                f"{len(row)} fields where the header has {len(names)}", where=where, line=line
            )
        m = _number(row[idx["md_m"]], "md_m", where, line, empty_ok=False)
        i = _number(row[idx["inc_deg"]], "inc_deg", where, line, empty_ok=False)
        a = _number(row[idx["azi_deg"]], "azi_deg", where, line, empty_ok=i < VERTICAL_INC_DEG)
        if not 0.0 <= i <= 180.0:
            raise CsvFormatError(f"inc_deg {i:g} is outside 0-180", where=where, line=line)
        if md and m <= md[-1]:
            raise CsvFormatError(
                f"md_m {m:g} does not increase (the row before has {md[-1]:g})",
                where=where,
                line=line,
            )
        md.append(m)
        inc.append(i)
        azi.append(0.0 if math.isnan(a) else a)
        lines.append(line)
        for k in extra:
            columns[names[k]].append(_number(row[k], names[k], where, line, empty_ok=True))
    if len(md) < 2:
        raise CsvFormatError(
            f"{len(md)} station{'s' * (len(md) != 1)}: a well needs two", where=where
        )
    tie = tuple(columns[c][0] if c in columns else math.nan for c in TIE_ON)
    for c, v in zip(TIE_ON, tie, strict=True):
        if c in columns and math.isnan(v):
            raise CsvFormatError(f"{c} is empty on the tie-on row", where=where, line=lines[0])
    return WellFile(
        where,
        np.asarray(md),
        np.asarray(inc),
        np.asarray(azi),
        (
            0.0 if math.isnan(tie[0]) else tie[0],
            0.0 if math.isnan(tie[1]) else tie[1],
            0.0 if math.isnan(tie[2]) else tie[2],
        ),
        {n: np.asarray(v) for n, v in columns.items()},
        lines,
    )


def _from_witsml(where: str) -> WellFile:
    """A WITSML 2.1 Trajectory as a well file: its stations, tied on at the origin (true north:
    a trajectory in another reference is refused, as the plan's reader refuses it)."""
    tr = read_trajectory(where)
    if tr.azi_ref.strip().lower() != "true north":
        raise InputError(f"azimuths referenced to {tr.azi_ref!r}: give true north", where=where)
    for k in range(len(tr.md_m)):
        at = f"{where}: station {k + 1}"
        if not 0.0 <= tr.inc_deg[k] <= 180.0:
            raise InputError(f"Incl {tr.inc_deg[k]:g} deg is outside 0-180", where=at)
        if k and tr.md_m[k] <= tr.md_m[k - 1]:
            raise InputError(
                f"Md {tr.md_m[k]:g} m does not increase (the station before has "
                f"{tr.md_m[k - 1]:g})",
                where=at,
            )
    if len(tr.md_m) < 2:
        raise InputError(f"{len(tr.md_m)} station: a well needs two", where=where)
    stations = list(range(1, len(tr.md_m) + 1))
    return WellFile(where, tr.md_m, tr.inc_deg, tr.azi_deg, (0.0, 0.0, 0.0), {}, stations)
