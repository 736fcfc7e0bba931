"""What flows through the runtime: batches per stream, surveys, the run's context and summary.

Time base: everything a stage or sink sees is in seconds since the recording's first message
(``time_s`` of conventions.md); ``RunContext.t0_s`` is that first message on the source's clock,
for whoever needs absolute times (MCAP log times).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference, Tolerances
from estimators.core.samples import Samples
from estimators.core.sensor_model import FloatArray
from estimators.core.stations import StationCriteria, StationReading
from transports.decode import Event, FrameProblem


@dataclass
class Survey:
    """One surveyed station of one stream: the best estimate and the bench-only values.

    ``inc_deg``, ``azi_deg`` ... are the best estimate (the bench calibration, plus tracked
    drift once a drift stage corrects ``G``/``H`` and the angles); ``*_bench_*`` stay the bench
    calibration alone. ``revision`` > 0 marks a later, better estimate of the same station
    (an offline smoother at the end of a replay): sinks keep the highest revision.
    """

    stream: str
    station: int
    reading: StationReading
    G_bench: FloatArray
    H_bench: FloatArray
    inc_bench_deg: float
    azi_bench_deg: float
    gtf_bench_deg: float
    G: FloatArray
    H: FloatArray
    inc_deg: float
    azi_deg: float
    gtf_deg: float
    mtf_deg: float
    gl_g: float
    hl_nt: float
    dip_deg: float
    azi_true_deg: float
    qc: str = ""
    qc_flags: dict[str, bool] = field(default_factory=dict)
    note: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    revision: int = 0

    @property
    def time_s(self) -> float:
        return self.reading.t_mid_s

    @property
    def temp_c(self) -> float:
        return self.reading.temp_c

    @property
    def key(self) -> tuple[str, int]:
        return (self.stream, self.station)

    def row(self) -> dict[str, Any]:
        """The survey CSV row (bench-csv.md columns, then the extras)."""
        r = self.reading
        return {
            "station": self.station,
            "time_s": self.time_s,
            "inc_deg": self.inc_deg,
            "azi_deg": self.azi_deg,
            "gtf_deg": self.gtf_deg,
            "gl_g": self.gl_g,
            "hl_nt": self.hl_nt,
            "dip_deg": self.dip_deg,
            "temp_c": self.temp_c,
            "inc_bench_deg": self.inc_bench_deg,
            "azi_bench_deg": self.azi_bench_deg,
            "qc": self.qc,
            "stream": self.stream,
            "azi_true_deg": self.azi_true_deg,
            "mtf_deg": self.mtf_deg,
            "t_start_s": r.t_start_s,
            "t_end_s": r.t_end_s,
            "n_samples": r.n_samples,
            "shock_max_g": r.shock_max_g,
            "source": r.source,
            "note": self.note,
            **self.extra,
        }

    def to_json(self) -> dict[str, Any]:
        """For the MCAP surveys channel: every field, NaN as null."""
        out = {k: _json(v) for k, v in self.row().items()}
        out.update(
            G_bench=_json(self.G_bench),
            H_bench=_json(self.H_bench),
            G=_json(self.G),
            H=_json(self.H),
            v=_json(self.reading.v),
            v_std=_json(self.reading.v_std),
            status=self.reading.status,
            qc_flags=self.qc_flags,
            revision=self.revision,
        )
        return out


def _json(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return [_json(float(v)) for v in x.ravel()]
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


@dataclass
class StreamBatch:
    """What one decoding step of one stream produced, handed from stage to stage to sinks.

    Stages read what the earlier ones left and add their own: station detection adds
    ``stations``, the survey stage ``surveys``, a drift tracker corrects ``surveys``, QC sets
    their ``qc`` ... ``final`` is set on the batch of ``Stage.finish`` (end of input).
    ``extra`` carries what a stage derives for the sinks beyond these (by the stage's name:
    the monitor's decimated live attitude, for instance).
    """

    stream: str
    samples: Samples = field(default_factory=Samples.empty)
    stations: list[StationReading] = field(default_factory=list)
    surveys: list[Survey] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    problems: list[FrameProblem] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    final: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def empty(self) -> bool:
        return not (
            len(self.samples)
            or self.stations
            or self.surveys
            or self.events
            or self.problems
            or self.counters
            or self.extra
        )


@dataclass
class RunContext:
    """What every stage and sink of a run may read. ``t0_s`` is set at the first frame."""

    calibration: Calibration | None = None
    reference: Reference = field(default_factory=Reference)
    tolerances: Tolerances = field(default_factory=Tolerances)
    min_inc_deg: float = 0.05
    station_criteria: StationCriteria = field(default_factory=StationCriteria)
    source: str = ""
    command: str = "pipeline"
    live: bool = False
    t0_s: float | None = None
    options: dict[str, Any] = field(default_factory=dict)


@dataclass
class StreamState:
    """Per-stream state shared by the stages of that stream (one tool)."""

    stream: str
    tool: dict[str, Any] | None = None  # latest TOOL_ID: serial, fw_version, rate_hz
    stations: int = 0  # stations numbered so far (survey numbers are 0-based)
    counters: Counter[str] = field(default_factory=Counter)
    data: dict[str, Any] = field(default_factory=dict)  # free slots for stages, by stage name


@dataclass
class RunSummary:
    """How a run went: counts per stream, the problems seen, every survey's last revision."""

    frames: int = 0
    items: int = 0
    wall_s: float = 0.0
    t0_s: float | None = None
    t_last_s: float | None = None
    streams: dict[str, StreamState] = field(default_factory=dict)
    problems: list[tuple[str, FrameProblem]] = field(default_factory=list)
    surveys: dict[tuple[str, int], Survey] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)

    def counter(self, key: str) -> int:
        return sum(s.counters.get(key, 0) for s in self.streams.values())

    @property
    def totals(self) -> Counter[str]:
        out: Counter[str] = Counter()
        for s in self.streams.values():
            out.update(s.counters)
        return out
