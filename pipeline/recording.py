"""Reading a recording for the commands that work on one (``pipeline doctor``).

A reader turns a file into a :class:`Recording`: raw samples (and, where the source has them,
ready-made station readings) plus the tool's serial. Readers register by file suffix;
``samples.npz`` (``pipeline simulate --outputs raw``) is built in, and the transports add MCAP
and CAN logs with :func:`register_reader`. Every problem is a ``RecordingError`` naming the
file.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimators.errors import RecordingError
from estimators.samples import Samples
from estimators.stations import StationReading

SAMPLES_FORMAT = "mwd-samples/1"
_ARRAYS = {"t_s": 1, "v": 2, "temp_c": 1, "shock_g": 1, "status": 1}


@dataclass(frozen=True)
class Recording:
    """What a recording holds: samples (None for station-only sources), stations if the source
    made them (None: find them in the samples), the tool serial if known, and notes."""

    path: Path
    samples: Samples | None
    stations: list[StationReading] | None = None
    serial: str | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)


Reader = Callable[[Path], Recording]
READERS: dict[str, Reader] = {}


def register_reader(*suffixes: str) -> Callable[[Reader], Reader]:
    def deco(fn: Reader) -> Reader:
        for suffix in suffixes:
            READERS[suffix.lower()] = fn
        return fn

    return deco


def load_recording(path: str | Path) -> Recording:
    """Open a recording by its suffix (a folder with ``samples.npz`` in it works too)."""
    p = Path(path)
    if p.is_dir():
        inner = p / "samples.npz"
        if not inner.is_file():
            raise RecordingError(
                "a folder, with no samples.npz in it (make one with "
                "`pipeline simulate --outputs ...,raw`)",
                where=str(p),
            )
        p = inner
    if not p.exists():
        raise RecordingError("no such file", where=str(p))
    reader = READERS.get(p.suffix.lower())
    if reader is None:
        known = ", ".join(sorted(READERS))
        raise RecordingError(
            f"not a recording this build reads (suffix {p.suffix or '(none)'!r}; known: {known})",
            where=str(p),
        )
    return reader(p)


@register_reader(".npz")
def read_samples_npz(path: Path) -> Recording:
    """``samples.npz`` of the simulator: arrays ``t_s, v, temp_c, shock_g, status`` (+ serial)."""
    where = str(path)
    try:
        # our own handle: np.load leaves its file open when it fails on a truncated zip
        with open(path, "rb") as f:
            if f.read(4) != b"PK\x03\x04":
                raise RecordingError("not a samples recording (not an .npz archive)", where=where)
            f.seek(0)
            with np.load(f, allow_pickle=False) as z:
                names = set(z.files)
                missing = sorted(set(_ARRAYS) - names)
                if missing:
                    raise RecordingError(
                        f"not a samples recording: no {', '.join(missing)} "
                        f"(has {', '.join(sorted(names)) or 'nothing'})",
                        where=where,
                    )
                arrays = {k: z[k] for k in _ARRAYS}
                serial = str(z["serial"]) if "serial" in names else None
                fmt = str(z["format"]) if "format" in names else SAMPLES_FORMAT
    except RecordingError:
        raise
    except (zipfile.BadZipFile, EOFError) as exc:
        raise RecordingError(f"truncated or corrupt ({exc})", where=where) from None
    except (OSError, ValueError) as exc:
        raise RecordingError(f"not a samples recording ({exc})", where=where) from None
    if fmt != SAMPLES_FORMAT:
        raise RecordingError(f"format {fmt!r} is not {SAMPLES_FORMAT!r}", where=where)
    for name, ndim in _ARRAYS.items():
        if arrays[name].ndim != ndim:
            raise RecordingError(
                f"{name} has {arrays[name].ndim} dimensions, not {ndim}", where=where
            )
    n = len(arrays["t_s"])
    if arrays["v"].shape != (n, 6) or any(len(arrays[k]) != n for k in _ARRAYS):
        shapes = ", ".join(f"{k} {arrays[k].shape}" for k in _ARRAYS)
        raise RecordingError(f"arrays disagree in length ({shapes})", where=where)
    if n == 0:
        raise RecordingError("holds no samples", where=where)
    t = arrays["t_s"].astype(np.float64)
    v = arrays["v"].astype(np.float64)
    good = np.isfinite(t) & np.all(np.isfinite(v), axis=1)
    notes = []
    if not good.all():
        notes.append(f"{int((~good).sum())} samples with non-finite time or volts left out")
    order = np.argsort(t[good], kind="stable")
    if np.any(np.diff(t[good]) < 0):
        notes.append("samples out of time order: sorted")
    idx = np.flatnonzero(good)[order]
    samples = Samples(
        t[idx],
        v[idx],
        arrays["temp_c"].astype(np.float64)[idx],
        arrays["shock_g"].astype(np.float64)[idx],
        arrays["status"].astype(np.uint16)[idx],
    )
    return Recording(path, samples, None, serial, tuple(notes))
