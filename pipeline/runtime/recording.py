"""Reading a recording for ``pipeline doctor``: every tool's samples, stations and drift track.

RECORDING is what users have:

- an MCAP file the pipeline recorded (``pipeline record``, ``replay --record``, ``monitor
  --record``, ``simulate --outputs mcap``): its raw channels are replayed;
- a CAN log in any format python-can reads (``.log`` candump, ``.asc``, ``.blf``, ``.trc``,
  ``.csv``, ``.db``; also ``.gz``);
- the simulator's ``samples.npz`` (``pipeline simulate --outputs raw``);
- or a folder holding one of them (``samples.npz``, ``run.mcap``, ``run.log`` ...).

MCAP and CAN logs go through the runtime exactly as ``pipeline replay`` takes them
(:func:`pipeline.runtime.replay.replay`): decoded per stream (tool), stations found by the
runtime's station detection (:data:`estimators.doctor.diagnosis.STATION_CRITERIA`), surveyed and,
with a field reference, drift-tracked by the runtime's drift stage, whose tracker is kept for the
doctor's evidence. The samples of ``samples.npz`` go through the same stages directly. Every
problem is a ``RecordingError`` naming the file; a cut file is reported in
:attr:`Recording.truncated` (what was read before the cut, what is lost) for the command to
decide on.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference, Tolerances
from estimators.core.samples import Samples
from estimators.core.stations import StationCriteria, StationReading
from estimators.doctor.diagnosis import STATION_CRITERIA
from estimators.doctor.gaps import Gap, find_gaps
from estimators.drift.tracker import DriftTracker
from pipeline.runtime.context import DriftSettings, RunContext
from pipeline.runtime.records import RunSummary, StreamBatch, StreamState, Survey
from pipeline.runtime.replay import replay
from pipeline.runtime.sinks.memory import CollectSink
from pipeline.runtime.stages.base import StageFactory
from pipeline.runtime.stages.chains import doctor_stages
from pipeline.runtime.summary_text import count_text, examples, progress_text
from transports.base import Transport, open_transport
from transports.can.logs import LOG_SUFFIXES, TEXT_FORMATS, CanLogTransport
from transports.decode import Event, EventKind
from transports.errors import RecordingError, TransportError
from transports.mcap.source import McapTransport

SAMPLES_FORMAT = "mwd-samples/1"
_ARRAYS = {"t_s": 1, "v": 2, "temp_c": 1, "shock_g": 1, "status": 1}
FOLDER_FILES = ("samples.npz", "run.mcap", *(f"run{s}" for s in LOG_SUFFIXES))
FORMS = (
    "MCAP recorded by the pipeline (.mcap), a CAN log python-can reads (.log candump, .asc, "
    ".blf, .trc, .csv, .db; also .gz), or the simulator's samples.npz"
)


@dataclass(frozen=True)
class StreamRecording:
    """One tool (stream) of a recording.

    ``samples`` is None for a stream of station averages only (mud-pulse SURVEY frames);
    ``serials`` every tool serial the stream named (TOOL_ID frames), else what the recording's
    metadata says, with ``serial_from`` saying which; ``tracker`` the runtime's drift tracker of
    the stream after the whole recording (None without a field reference); ``gaps`` the
    stretches of the recording with no samples (a dropped chunk, a cut log), from the sample
    times (:func:`estimators.doctor.gaps.find_gaps`), which the doctor judges as lost evidence;
    ``surveys`` the runtime's surveys of the stream (their last revision, by station: MD and its
    source).
    """

    stream: str
    samples: Samples | None
    stations: list[StationReading]
    serials: tuple[str, ...] = ()
    serial_from: str = ""
    tracker: DriftTracker | None = None
    events: tuple[Event, ...] = ()
    gaps: tuple[Gap, ...] = ()
    surveys: tuple[Survey, ...] = ()

    @property
    def serial(self) -> str | None:
        return self.serials[-1] if self.serials else None

    def describe(self) -> str:
        """``can0 (serial 4242): 10380 samples over 0-1110 s, 10 stations``."""
        name = self.stream or "the tool"
        serial = f" (serial {self.serial})" if self.serial else ""
        parts = []
        if self.samples is not None and len(self.samples):
            t = self.samples.t_s
            parts.append(f"{len(self.samples)} samples over {t[0]:.0f}-{t[-1]:.0f} s")
        if self.gaps:
            lost = sum(g.length_s for g in self.gaps)
            parts.append(f"{len(self.gaps)} gap{'s' if len(self.gaps) != 1 else ''} ({lost:.0f} s)")
        parts.append(f"{len(self.stations)} station{'s' if len(self.stations) != 1 else ''}")
        return f"{name}{serial}: {', '.join(parts)}"


@dataclass(frozen=True)
class Recording:
    """What a recording holds, per stream, and what went wrong reading it.

    ``truncated``: None for a whole file, else one line saying where it was cut, what was read
    before the cut and what is lost. ``notes``: other problems (bad frames counted, with the
    first few named by line or frame).
    """

    path: Path
    form: str
    streams: dict[str, StreamRecording]
    notes: tuple[str, ...] = field(default_factory=tuple)
    truncated: str | None = None

    @property
    def serial(self) -> str | None:
        """The serial of a single-stream recording (None if unknown or several streams)."""
        return next(iter(self.streams.values())).serial if len(self.streams) == 1 else None


def recording_path(path: str | Path) -> Path:
    """The recording a path names: the file itself, or the known file inside a folder."""
    p = Path(path)
    if p.is_dir():
        for name in FOLDER_FILES:
            if (p / name).is_file():
                return p / name
        raise RecordingError(
            f"a folder with no recording in it (looked for {', '.join(FOLDER_FILES[:3])}, "
            "run.<log suffix>)",
            where=str(p),
        )
    if not p.exists():
        raise RecordingError("no such file", where=str(p))
    return p


def load_recording(
    path: str | Path,
    cal: Calibration,
    ref: Reference,
    *,
    criteria: StationCriteria = STATION_CRITERIA,
    tolerances: Tolerances | None = None,
    track: bool = True,
    drift: DriftSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> Recording:
    """Open a recording (see the module docstring) and take it through the runtime's stages.

    ``track``: run the drift stage (needs a field reference and both triads calibrated),
    ``drift`` its settings (the tracker's optional states, the BHA changes told of);
    ``progress``: told how far the reading has got after every batch, as text
    (:func:`pipeline.runtime.summary_text.progress_text`).
    """
    p = recording_path(path)
    track = track and ref.has_field and cal.accel is not None and cal.mag is not None
    ctx = RunContext(
        calibration=cal,
        reference=ref,
        tolerances=tolerances or Tolerances(),
        station_criteria=criteria,
        source=str(p),
        command="pipeline doctor",
        drift=drift or DriftSettings(),
    )
    if p.suffix.lower() == ".npz":
        return _from_samples(p, read_samples_npz(p), ctx, doctor_stages(track))
    try:
        source = open_transport(str(p))
    except TransportError:
        raise RecordingError(f"not a recording: the doctor reads {FORMS}", where=str(p)) from None
    return _from_runtime(p, source, ctx, doctor_stages(track), progress)


def _told(progress: Callable[[str], None], source: Transport) -> Callable[[RunSummary], None]:
    return lambda summary: progress(progress_text(summary, source.fraction_read))


def _from_runtime(
    path: Path,
    source: Transport,
    ctx: RunContext,
    stages: list[StageFactory],
    progress: Callable[[str], None] | None,
) -> Recording:
    # the replay command's own function: the doctor sees exactly what a replay sees
    where = str(path)
    sink = CollectSink()
    told = None if progress is None else _told(progress, source)
    summary = replay(source, ctx, stages=stages, sinks=[sink], progress=told)
    form = _form(source, path)
    streams: dict[str, StreamRecording] = {}
    meta_serial = _metadata_serial(source)
    for name, state in summary.streams.items():
        samples = sink.all_samples(name)
        stations = sorted(sink.stations.get(name, []), key=lambda s: s.t_start_s)
        if not len(samples) and not stations:
            continue
        events = tuple(e for e in sink.events if e.stream == name)
        serials = tuple(str(e.data.get("serial")) for e in events if e.kind is EventKind.TOOL)
        serial_from = "TOOL_ID frames" if serials else ""
        streams[name] = StreamRecording(
            name,
            samples if len(samples) else None,
            stations,
            serials,
            serial_from,
            state.drift,
            events,
            find_gaps(samples.t_s),
            tuple(s for (stream, _), s in sorted(sink.surveys.items()) if stream == name),
        )
    if meta_serial is not None and len(streams) == 1:
        only = next(iter(streams.values()))
        if not only.serials:
            streams[only.stream] = StreamRecording(
                only.stream, only.samples, only.stations, (meta_serial,),
                "the recording's metadata", only.tracker, only.events, only.gaps,
                only.surveys,
            )  # fmt: skip
    line_numbers = isinstance(source, CanLogTransport) and source.format in (".log", *TEXT_FORMATS)
    truncated = _truncation(summary, streams, where)
    notes = [
        line
        for line in examples(summary, where, line_numbers)
        if not (truncated and line in truncated)
    ]
    counts = count_text(summary, told=("truncated",) if truncated else ())
    if counts:
        notes.append(f"{where}: {counts}")
    if not streams:
        if truncated is not None:
            raise RecordingError(f"{truncated}: nothing to judge")
        if summary.frames == 0:
            raise RecordingError(
                f"not a recording: nothing in it could be read as frames ({counts or 'empty'}); "
                f"the doctor reads {FORMS}",
                where=where,
            )
        raise RecordingError(
            f"not a recording of the tool: {summary.frames} frames but no samples or stations "
            f"decoded ({counts or 'no CAN frames of the tool, can.md'})",
            where=where,
        )
    return Recording(path, form, streams, tuple(notes), truncated)


def _form(source: Transport, path: Path) -> str:
    if isinstance(source, McapTransport):
        return "MCAP recording"
    if isinstance(source, CanLogTransport):
        return "candump log" if source.format == ".log" else f"CAN log ({source.format})"
    return path.suffix or "recording"


def _metadata_serial(source: Transport) -> str | None:
    """The tool serial an MCAP file's metadata names (the simulator writes its scenario)."""
    if not isinstance(source, McapTransport):
        return None
    for m in source.metadata:
        if m.name == "mwd.scenario":
            try:
                serial = json.loads(m.metadata.get("json", "{}")).get("serial")
            except (ValueError, AttributeError):
                continue
            if serial is not None:
                return str(serial)
    return None


def _truncation(summary: RunSummary, streams: dict[str, StreamRecording], where: str) -> str | None:
    cut = [p for _, p in summary.problems if p.what == "truncated"]
    if not summary.totals.get("truncated", 0):
        return None
    why = cut[0].detail if cut else f"{where}: truncated"
    saved = "; ".join(s.describe() for s in streams.values()) or "nothing usable"
    return f"{why}; read before the cut: {saved}; whatever the file held after the cut is lost"


def _from_samples(
    path: Path, rec: tuple[Samples, str | None, tuple[str, ...]], ctx: RunContext,
    stages: list[StageFactory],
) -> Recording:  # fmt: skip
    """The samples through the runtime's stages directly (nothing to decode)."""
    samples, serial, notes = rec
    state = StreamState("")
    chain = [f(ctx, state) for f in stages]
    batch = StreamBatch("", samples)
    for stage in chain:
        stage.process(batch)
    last = StreamBatch("", final=True)
    for stage in chain:
        stage.finish(last)
    stations = sorted(batch.stations + last.stations, key=lambda s: s.t_start_s)
    surveys = {s.station: s for s in batch.surveys + last.surveys}  # the last revision each
    stream = StreamRecording(
        "", samples, stations, (serial,) if serial else (), "samples.npz" if serial else "",
        state.drift, tuple(batch.events + last.events), find_gaps(samples.t_s),
        tuple(surveys[k] for k in sorted(surveys)),
    )  # fmt: skip
    return Recording(path, "samples.npz", {"": stream}, notes)


def read_samples_npz(path: Path) -> tuple[Samples, str | None, tuple[str, ...]]:
    """``samples.npz`` of the simulator: arrays ``t_s, v, temp_c, shock_g, status`` (+ serial).

    Returns the samples in time order, the serial (None if absent) and notes.
    """
    arrays, serial = _load_npz(path)
    _check_shapes(arrays, str(path))
    samples, notes = _usable_in_time_order(arrays, str(path))
    return samples, serial, notes


def _load_npz(path: Path) -> tuple[dict[str, NDArray[Any]], str | None]:
    """The arrays and the serial of a samples archive; bad input is a ``RecordingError``."""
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
        raise RecordingError(
            f"truncated or corrupt ({exc}): an .npz archive cut short cannot be read at all",
            where=where,
        ) from None
    except (OSError, ValueError) as exc:
        raise RecordingError(f"not a samples recording ({exc})", where=where) from None
    if fmt != SAMPLES_FORMAT:
        raise RecordingError(f"format {fmt!r} is not {SAMPLES_FORMAT!r}", where=where)
    return arrays, serial


def _check_shapes(arrays: dict[str, NDArray[Any]], where: str) -> None:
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


def _usable_in_time_order(
    arrays: dict[str, NDArray[Any]], where: str
) -> tuple[Samples, tuple[str, ...]]:
    """The samples with finite time and volts, sorted by time, and notes on what was done."""
    t = arrays["t_s"].astype(np.float64)
    v = arrays["v"].astype(np.float64)
    good = np.isfinite(t) & np.all(np.isfinite(v), axis=1)
    notes = []
    if not good.all():
        notes.append(
            f"{where}: {int((~good).sum())} samples with non-finite time or volts left out"
        )
    order = np.argsort(t[good], kind="stable")
    if np.any(np.diff(t[good]) < 0):
        notes.append(f"{where}: samples out of time order: sorted")
    idx = np.flatnonzero(good)[order]
    samples = Samples(
        t[idx],
        v[idx],
        arrays["temp_c"].astype(np.float64)[idx],
        arrays["shock_g"].astype(np.float64)[idx],
        arrays["status"].astype(np.uint16)[idx],
    )
    return samples, tuple(notes)
