"""Standpipe pressure records on disk: ``.npz`` (as the simulated tool writes) or ``.csv``.

``.npz``: ``pressure_psi`` (N,), ``rate_hz``, optional ``t_start_s`` and ``tool``.
``.csv``: a header with ``time_s`` and ``pressure_psi`` columns, uniformly sampled rows.
A leading-edge list (``.txt``/``.csv`` with one time per line, or a ``time_s`` column) is read
by :func:`load_pulse_times`.
"""

from __future__ import annotations

import csv
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.errors import InputError
from transports.errors import RecordingError


@dataclass(frozen=True)
class PressureRecord:
    t_start_s: float
    rate_hz: float
    pressure_psi: FloatArray
    tool: str | None = None


def load_pressure(path: str | Path) -> PressureRecord:
    p = Path(path)
    if p.suffix.lower() == ".npz":
        return _npz(p)
    if p.suffix.lower() == ".csv":
        return _csv(p)
    raise InputError("a pressure record is .npz or .csv", where=str(p))


def _npz(p: Path) -> PressureRecord:
    try:
        with np.load(p, allow_pickle=False) as z:
            if "pressure_psi" not in z or "rate_hz" not in z:
                raise RecordingError("needs arrays pressure_psi and rate_hz", where=str(p))
            pressure = np.asarray(z["pressure_psi"], dtype=np.float64).ravel()
            rate = float(z["rate_hz"])
            t0 = float(z["t_start_s"]) if "t_start_s" in z else 0.0
            tool = str(z["tool"]) if "tool" in z else None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise RecordingError(f"not a readable .npz ({exc})", where=str(p)) from None
    if not (np.isfinite(rate) and rate > 0):
        raise RecordingError(f"rate_hz {rate!r} is not a positive number", where=str(p))
    return PressureRecord(t0, rate, pressure, tool)


def _csv(p: Path) -> PressureRecord:
    times, values = [], []
    with p.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = [h.strip() for h in next(reader, [])]
        if "time_s" not in header or "pressure_psi" not in header:
            raise InputError("needs a header with time_s and pressure_psi", where=str(p), line=1)
        it, ip = header.index("time_s"), header.index("pressure_psi")
        for row in reader:
            if not row or not "".join(row).strip():
                continue
            try:
                times.append(float(row[it]))
                values.append(float(row[ip]))
            except (IndexError, ValueError):
                raise InputError(f"bad row {row!r}", where=str(p), line=reader.line_num) from None
    t = np.asarray(times)
    if t.size < 2:
        raise InputError("fewer than 2 samples", where=str(p))
    dt = np.diff(t)
    step = float(np.median(dt))
    off = np.flatnonzero(~(np.abs(dt - step) <= 0.01 * step))
    if step <= 0 or off.size:
        line = int(off[0]) + 3 if off.size else 2
        raise InputError(f"not uniformly sampled (step {step:g} s)", where=str(p), line=line)
    return PressureRecord(float(t[0]), 1.0 / step, np.asarray(values, dtype=np.float64))


def load_pulse_times(path: str | Path) -> FloatArray:
    """Leading-edge times, s: one number a line (``#`` comments), or a ``time_s`` CSV column."""
    p = Path(path)
    lines = p.read_text(encoding="utf-8").splitlines()
    col = 0
    out: list[float] = []
    for n, line in enumerate(lines, start=1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        cells = [c.strip() for c in text.split(",")]
        if not out and "time_s" in cells:
            col = cells.index("time_s")
            continue
        try:
            out.append(float(cells[col]))
        except (IndexError, ValueError):
            raise InputError(f"{text!r} is not a time in seconds", where=str(p), line=n) from None
    return np.asarray(out, dtype=np.float64)
