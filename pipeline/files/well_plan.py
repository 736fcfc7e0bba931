"""The well plan (``--plan FILE``): a CSV of ``md_m, inc_deg, azi_deg`` or a WITSML 2.1
Trajectory (:mod:`pipeline.files.witsml`, the reader of every WITSML trajectory).

Azimuths are true north. The CSV has a header naming at least those three columns (others are
left alone), ``#`` comments and blank lines allowed; stations in increasing MD. Anything else is
an :class:`InputError` naming the file and the row (the CSV's line number; a WITSML station's
``uid``), which the commands print as one line and exit 2.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from estimators.core.plan_compare import Trajectory
from estimators.errors import InputError
from pipeline.files.witsml import read_trajectory

PLAN_COLUMNS = ("md_m", "inc_deg", "azi_deg")
_TRUE_NORTH = "true north"


def read_plan(path: str | Path) -> Trajectory:
    """The plan's stations and their minimum-curvature path (origin: its first station)."""
    where = str(path)
    try:
        head = Path(path).read_bytes()[:256].lstrip()
    except OSError as exc:
        raise InputError(exc.strerror or str(exc), where=where) from None
    if head.startswith(b"<"):
        tr = read_trajectory(path)
        if tr.azi_ref.strip().lower() != _TRUE_NORTH:
            raise InputError(
                f"azimuths referenced to {tr.azi_ref!r}: a plan is in true north", where=where
            )
        md, inc, azi, lines = tr.md_m, tr.inc_deg, tr.azi_deg, None
    else:
        md, inc, azi, lines = _read_csv(where)
    _check(where, md, inc, azi, lines)
    return Trajectory.from_stations(md, inc, azi)


def _read_csv(where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    rows: list[tuple[float, float, float]] = []
    lines: list[int] = []
    with open(where, newline="", encoding="utf-8-sig") as f:
        numbered = ((k, line) for k, line in enumerate(f, start=1))
        content = [(k, line) for k, line in numbered if line.strip() and not line.startswith("#")]
    if not content:
        raise InputError("empty: a plan needs a header and stations", where=where)
    header_line, header = content[0]
    names = [c.strip() for c in next(csv.reader([header]))]
    missing = [c for c in PLAN_COLUMNS if c not in names]
    if missing:
        raise InputError(
            f"no column {', '.join(missing)} in the header (a plan has {', '.join(PLAN_COLUMNS)})",
            where=where,
            line=header_line,
        )
    index = [names.index(c) for c in PLAN_COLUMNS]
    for k, line in content[1:]:
        cells = next(csv.reader([line]))
        try:
            values = tuple(float(cells[i]) for i in index)
        except (IndexError, ValueError):
            raise InputError(
                f"not a plan row ({', '.join(PLAN_COLUMNS)} as numbers): {line.strip()!r}",
                where=where,
                line=k,
            ) from None
        rows.append(values)  # type: ignore[arg-type]
        lines.append(k)
    if not rows:
        raise InputError("no stations below the header", where=where)
    a = np.array(rows)
    return a[:, 0], a[:, 1], a[:, 2], lines


def _check(
    where: str, md: np.ndarray, inc: np.ndarray, azi: np.ndarray, lines: list[int] | None
) -> None:
    """Finite values, inclination 0..180, MD increasing: the first row that is not, named."""
    for k in range(md.size):
        line = lines[k] if lines is not None else None
        at = where if lines is not None else f"{where}: station {k + 1}"
        values = (md[k], inc[k], azi[k])
        if not all(math.isfinite(v) for v in values):
            raise InputError("md_m, inc_deg and azi_deg must be numbers", where=at, line=line)
        if not 0.0 <= inc[k] <= 180.0:
            raise InputError(f"inclination {inc[k]:g} deg is not 0..180", where=at, line=line)
        if k and md[k] <= md[k - 1]:
            raise InputError(
                f"MD {md[k]:g} m is not below the station before ({md[k - 1]:g} m)",
                where=at,
                line=line,
            )
