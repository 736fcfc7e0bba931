"""What flows through the runtime: the survey record, batches per stream, the live view's rows,
each stream's state and the run's summary.

Time base: every time here is in seconds since the run's first message (``time_s`` of
conventions.md), as the decoders make them (:mod:`transports.decode`);
``RunContext.t0_s`` is that first message on the source's clock, for whoever needs absolute
times (MCAP log times, rerun's wall clock).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from estimators.core.samples import Samples
from estimators.core.sensor_model import FloatArray
from estimators.core.stations import StationReading
from estimators.core.survey import Surveys, true_azimuth_deg
from estimators.doctor.solution import FULL, SolutionPlan
from estimators.drift.tracker import DriftTracker, TrackedSecondShot, TrackedSurvey
from transports.decode import Event, FrameProblem, ToolIdentity

# the survey CSV's columns, in order (bench-csv.md's first, then the record's own); the tracker's
# columns follow where a drift stage ran (TRACKED_COLUMNS; with its optional states, soft iron and
# reference offsets, tracked_columns of its state: estimators.drift.tracker)
ROW_COLUMNS: tuple[str, ...] = (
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
    "stream",
    "md_m",
    "md_source",
    "azi_true_deg",
    "mtf_deg",
    "t_start_s",
    "t_end_s",
    "n_samples",
    "shock_max_g",
    "source",
    "note",
    "solution",
)


# the drift stage's columns of a run that looks for second shots (``--second-shots``), after the
# tracker's: which shot at its depth the row is (1, 2, ...), and for a second shot its pair
# with the shot before it, as the tracker took it (accepted, rejected or frozen) with its NIS
PAIR_COLUMNS: tuple[str, ...] = ("shot", "pair", "pair_nis")

# the clearance stage's columns (pipeline.runtime.stages.clearance), after the tracker's where it
# ran: the station's position (north, east, TVD from the run's tie-on), the 1-sigma highside,
# lateral and along-hole of the generic ISCWSA model and of the tool's own (drift tracking's
# covariance; empty without a tracker), and the lowest separation factor over the offset wells
# with the well, its closest point's MD and the centre-to-centre distance there
CLEARANCE_COLUMNS: tuple[str, ...] = (
    "n_m",
    "e_m",
    "tvd_m",
    "iscwsa_sigma_h_m",
    "iscwsa_sigma_l_m",
    "iscwsa_sigma_a_m",
    "tool_sigma_h_m",
    "tool_sigma_l_m",
    "tool_sigma_a_m",
    "sf_min",
    "sf_well",
    "sf_offset_md_m",
    "sf_ctc_m",
)

# the plan stage's columns (pipeline.runtime.stages.plan), after the tracker's where it ran
PLAN_COLUMNS: tuple[str, ...] = (
    "plan_md_m",
    "plan_high_m",
    "plan_right_m",
    "plan_dist_m",
    "dls_deg_30m",
    "bit_md_m",
    "bit_inc_deg",
    "bit_azi_deg",
)


@dataclass(frozen=True)
class OffsetSeparation:
    """The separation of one station from one offset well: the ISCWSA separation factor, the
    closest point's MD on the offset and the centre-to-centre distance there, m."""

    well: str
    sf: float
    offset_md_m: float
    ctc_m: float


@dataclass(frozen=True)
class ClearanceRow:
    """One survey's position uncertainty and clearance (``--offsets``).

    Attributes
    ----------
    md_m : the station's measured depth the well was computed with
    position_m : (3,) north, east, TVD, m
    iscwsa_cov_nev, tool_cov_nev : (3, 3) north-east-vertical covariance, m^2, of the generic
        ISCWSA model and of the tool's own (None without a drift tracker)
    iscwsa_sigma_hla_m, tool_sigma_hla_m : (3,) their highside, lateral, along-hole 1-sigma
    model : the model the separation factors use (``--error-model``)
    offsets : the separation from each offset well, in the order given
    """

    md_m: float
    position_m: FloatArray
    iscwsa_cov_nev: FloatArray
    iscwsa_sigma_hla_m: FloatArray
    tool_cov_nev: FloatArray | None
    tool_sigma_hla_m: FloatArray | None
    model: str
    offsets: tuple[OffsetSeparation, ...]

    @property
    def closest(self) -> OffsetSeparation | None:
        """The offset with the lowest separation factor (None without offsets)."""
        return min(self.offsets, key=lambda o: o.sf, default=None)

    def row(self) -> dict[str, Any]:
        tool = self.tool_sigma_hla_m if self.tool_sigma_hla_m is not None else [None] * 3
        c = self.closest
        values = (
            *self.position_m,
            *self.iscwsa_sigma_hla_m,
            *tool,
            c.sf if c else None,
            c.well if c else None,
            c.offset_md_m if c else None,
            c.ctc_m if c else None,
        )
        return dict(zip(CLEARANCE_COLUMNS, values, strict=True))

    def to_json(self) -> dict[str, Any]:
        """The MCAP clearance channel's part: the covariances and every offset's separation."""
        return {
            "md_m": _json(self.md_m),
            "model": self.model,
            "iscwsa_cov_nev": _json(self.iscwsa_cov_nev),
            "tool_cov_nev": None if self.tool_cov_nev is None else _json(self.tool_cov_nev),
            "offsets": [
                {
                    "well": o.well,
                    "sf": _json(o.sf),
                    "offset_md_m": _json(o.offset_md_m),
                    "ctc_m": _json(o.ctc_m),
                }
                for o in self.offsets
            ],
        }


@dataclass(frozen=True)
class PlanRow:
    """One survey against the well plan: the closest point on the plan (its MD, the survey's
    offsets high (+) / low (-) and right (+) / left (-) of it in the plan's frame there, the 3D
    distance), the dogleg severity from the previous survey (deg/30 m), and the bit projected
    from this survey over the sensor offset (MD, inclination, true azimuth)."""

    plan_md_m: float
    plan_high_m: float
    plan_right_m: float
    plan_dist_m: float
    dls_deg_30m: float
    bit_md_m: float
    bit_inc_deg: float
    bit_azi_deg: float

    def row(self) -> dict[str, float]:
        return dict(zip(PLAN_COLUMNS, self.values(), strict=True))

    def values(self) -> tuple[float, ...]:
        return (
            self.plan_md_m,
            self.plan_high_m,
            self.plan_right_m,
            self.plan_dist_m,
            self.dls_deg_30m,
            self.bit_md_m,
            self.bit_inc_deg,
            self.bit_azi_deg,
        )


@dataclass(frozen=True)
class Survey:
    """One surveyed station of one stream: the one survey record, from the stage that makes it
    to every sink (CSV, terminal, monitor status, MCAP, rerun, memory, the doctor's reader).

    Attributes
    ----------
    stream, station : the tool and the station's number on it (0-based)
    reading : the station's averaged raw reading (times in seconds since the run's first message)
    bench : the station's solution with the bench calibration alone, every sensor (the bench
        stage's; ``inc_bench_deg`` ... whatever the doctor judged)
    best : the best estimate: ``bench`` until a drift stage replaces it with the tracker's
        corrected solution, each under the doctor's verdict after an impact (``solution``);
        both are one-station :class:`Surveys` (vectors and survey)
    solution : the solution ``best`` is (:class:`estimators.doctor.solution.SolutionPlan`):
        ``full``, ``without X`` (X judged failed: its component rebuilt), ``corrected B +4.1
        mg`` (a fitted change corrected), or both joined by ``; ``
    solution_holds : False where the solution without a failed sensor does not hold at this
        station (its geometry, ``note`` says why): QC fails it (``solution``)
    declination_deg : east-positive, from the run's reference (``azi_true_deg``)
    qc, qc_flags : field QC of ``best`` ("pass" or the failed checks joined by ";"), by check
    drift : the drift tracker's record of the station (its corrected solution is ``best``, and
        the state, NIS, accepted / rejected / frozen), where a drift stage ran; the state is the
        12 core terms, then any soft iron and reference offsets (``--soft-iron``,
        ``--reference-offsets``), every one a CSV column with its sigma
    note : why something is missing (azimuth undefined near vertical ...)
    clearance : the station's position uncertainty and separation from the offset wells, where
        a clearance stage ran (``--offsets``)
    plan : the survey against the well plan, where a plan stage ran (``--plan``)
    revision : > 0 for a later, better estimate of the same station (the RTS smoother at the
        end of a replay): sinks keep the highest revision
    md_m : the sensor's measured depth at the station, m (NaN where no depth is known: the
        CSV cell is empty)
    md_source : where ``md_m`` came from (cli.md): ``wits`` (the rig's depth feed, bit depth
        at the station's mid-time less the sensor offset), ``input`` (given with the station)
        or ``estimated`` (the course-length estimate, :class:`pipeline.runtime.context.WellDepth`)
    shot : which shot at its depth the station is (1, 2, ...; ``PAIR_COLUMNS``) where the run
        looks for second shots (``ctx.drift.second_shots``), else 0 (no such columns)
    pair : for a second shot, its pair with the shot before it as the tracker took it

    A field a later issue adds (a degraded solution beside the full one, position
    covariance) goes here, and into ``ROW_COLUMNS`` and :meth:`row` or
    :meth:`to_json` where a file shows it (the MCAP schema is checked against them by a test).
    """

    stream: str
    station: int
    reading: StationReading
    bench: Surveys
    best: Surveys
    declination_deg: float = 0.0
    qc: str = ""
    qc_flags: Mapping[str, bool] = field(default_factory=dict)
    drift: TrackedSurvey | None = None
    note: str = ""
    clearance: ClearanceRow | None = None
    plan: PlanRow | None = None
    revision: int = 0
    md_m: float = math.nan
    md_source: str = ""
    solution: str = FULL
    solution_holds: bool = True
    shot: int = 0
    pair: TrackedSecondShot | None = None

    @property
    def key(self) -> tuple[str, int]:
        return (self.stream, self.station)

    @property
    def time_s(self) -> float:
        return self.reading.t_mid_s

    @property
    def run_clock_s(self) -> float:
        """The station's mid-time on the run's clock, where a depth feed's times are (a
        mud-pulse stream's own times count from its first frame)."""
        return self.reading.t_mid_s + self.reading.run_offset_s

    @property
    def temp_c(self) -> float:
        return self.reading.temp_c

    # the best estimate's values, one station
    @property
    def G(self) -> FloatArray:
        return np.asarray(self.best.G[0])

    @property
    def H(self) -> FloatArray:
        return np.asarray(self.best.H[0])

    @property
    def inc_deg(self) -> float:
        return float(self.best.inc_deg[0])

    @property
    def azi_deg(self) -> float:
        return float(self.best.azi_deg[0])

    @property
    def gtf_deg(self) -> float:
        return float(self.best.gtf_deg[0])

    @property
    def mtf_deg(self) -> float:
        return float(self.best.mtf_deg[0])

    @property
    def gl_g(self) -> float:
        return float(self.best.gl_g[0])

    @property
    def hl_nt(self) -> float:
        return float(self.best.hl_nt[0])

    @property
    def dip_deg(self) -> float:
        return float(self.best.dip_deg[0])

    @cached_property
    def azi_true_deg(self) -> float:
        """``azi_deg`` east of true north; worked out once (every sink reads it)."""
        return float(true_azimuth_deg(self.best.azi_deg, self.declination_deg)[0])

    @property
    def inc_bench_deg(self) -> float:
        return float(self.bench.inc_deg[0])

    @property
    def azi_bench_deg(self) -> float:
        return float(self.bench.azi_deg[0])

    @property
    def drift_status(self) -> str | None:
        """accepted / rejected / frozen where a drift stage ran, else None."""
        return None if self.drift is None else self.drift.status

    def row(self) -> dict[str, Any]:
        """The survey CSV row: ``ROW_COLUMNS``, then the tracker's columns where it ran (and
        ``PAIR_COLUMNS`` where it looked for second shots), then the clearance columns where a
        clearance stage ran, the plan's where a plan stage ran."""
        r = self.reading
        values = (
            self.station,
            self.time_s,
            self.inc_deg,
            self.azi_deg,
            self.gtf_deg,
            self.gl_g,
            self.hl_nt,
            self.dip_deg,
            self.temp_c,
            self.inc_bench_deg,
            self.azi_bench_deg,
            self.qc,
            self.stream,
            self.md_m,
            self.md_source,
            self.azi_true_deg,
            self.mtf_deg,
            r.t_start_s,
            r.t_end_s,
            r.n_samples,
            r.shock_max_g,
            r.source,
            self.note,
            self.solution,
        )
        out = dict(zip(ROW_COLUMNS, values, strict=True))
        if self.drift is not None:
            out.update(self.drift.state_row())
        if self.shot:
            pair = self.pair
            out.update(
                shot=self.shot,
                pair="" if pair is None else pair.status,
                pair_nis=math.nan if pair is None else pair.nis,
            )
        if self.clearance is not None:
            out.update(self.clearance.row())
        if self.plan is not None:
            out.update(self.plan.row())
        return out

    def to_json(self) -> dict[str, Any]:
        """For the MCAP surveys channel: the row, the vectors and the reading; NaN as null."""
        out = {k: _json(v) for k, v in self.row().items()}
        out.update(
            G_bench=_json(self.bench.G[0]),
            H_bench=_json(self.bench.H[0]),
            G=_json(self.G),
            H=_json(self.H),
            v=_json(self.reading.v),
            v_std=_json(self.reading.v_std),
            status=self.reading.status,
            qc_flags=dict(self.qc_flags),
            revision=self.revision,
        )
        return out


def _json(x: Any) -> Any:
    """``x`` as JSON holds it: a float (numpy's too) as a Python float, NaN and infinities as
    None, a numpy integer as an int, an array as the flat list of its values as floats.

    A survey's document holds some ninety numbers and goes out at every station of a live
    run, so each is tested with ``math.isfinite`` on the Python float, not with numpy."""
    if type(x) is float:  # the common case first
        return x if math.isfinite(x) else None
    if isinstance(x, float | np.floating):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, np.ndarray):
        return [f if math.isfinite(f) else None for f in x.ravel().astype(np.float64).tolist()]
    if isinstance(x, np.integer):
        return int(x)
    return x


@dataclass(frozen=True)
class LiveRows:
    """The live view's reduction of one stream's samples: one row per interval of tool time.

    ``t_s``: the time of each interval's last sample, seconds since the run's first message;
    ``n``: samples in it; ``temp_c``: their mean; ``shock_max_g``: their largest peak;
    ``attitude``: the solution per interval (the last sample's, with inclination and azimuth
    averaged over the interval's quiet samples and toolface steadied by the last survey, see
    :mod:`pipeline.runtime.stages.live_attitude`).
    """

    t_s: FloatArray
    n: FloatArray
    temp_c: FloatArray
    shock_max_g: FloatArray
    attitude: Surveys

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass
class StreamBatch:
    """What one decoding step of one stream produced, handed from stage to stage to sinks.

    Stages read what the earlier ones left and add their own: station detection adds
    ``stations``, the survey stage ``surveys``, a drift stage replaces their best estimate, QC
    sets their ``qc`` ... ``final`` is set on the batch of ``Stage.finish`` (end of input);
    ``live`` holds the live view's rows where that stage ran (the monitor).
    """

    stream: str
    samples: Samples = field(default_factory=Samples.empty)
    stations: list[StationReading] = field(default_factory=list)
    surveys: list[Survey] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    problems: list[FrameProblem] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    final: bool = False
    live: LiveRows | None = None

    @property
    def empty(self) -> bool:
        return not (
            len(self.samples)
            or self.stations
            or self.surveys
            or self.events
            or self.problems
            or self.counters
            or self.live is not None
        )


@dataclass
class StreamState:
    """Per-stream state shared by the stages of that stream (one tool), and read after the run.

    Attributes
    ----------
    tool : the latest identity the tool sent (CAN TOOL_ID), None until it does
    stations : stations numbered so far (survey numbers are 0-based)
    counters : what the decoders counted (frames, samples, problems by kind)
    drift : the stream's drift tracker, where a drift stage runs: the alert stage steers it,
        the doctor's recording reader takes its history
    calibration_source : where the stream's calibration came from (many tools: chosen by serial)
    solutions : what the doctor's latest judgement after each impact puts in force, by the
        impact's time (the alert stage's; the survey and drift stages survey by it)
    """

    stream: str
    tool: ToolIdentity | None = None
    stations: int = 0
    counters: Counter[str] = field(default_factory=Counter)
    drift: DriftTracker | None = None
    calibration_source: str | None = None
    solutions: dict[float, SolutionPlan] = field(default_factory=dict)


@dataclass
class RunSummary:
    """How a run went: counts per stream, the problems seen, every survey's last revision.

    ``t0_s`` and ``t_last_s`` are the first and the last raw item's times, on the source's clock
    (like the frames'); everything else is on the run's time base. ``failed``: the run stopped on
    an error, so a sink that renames its file into place at the end leaves the old one instead.
    ``source_error``: the live source failed while running (an adapter unplugged); the run
    ended there, what came before it is whole.
    """

    frames: int = 0
    items: int = 0
    wall_s: float = 0.0
    t0_s: float | None = None
    t_last_s: float | None = None
    streams: dict[str, StreamState] = field(default_factory=dict)
    problems: list[tuple[str, FrameProblem]] = field(default_factory=list)
    surveys: dict[tuple[str, int], Survey] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    failed: bool = False
    source_error: str | None = None

    def counter(self, key: str) -> int:
        return sum(s.counters.get(key, 0) for s in self.streams.values())

    @property
    def totals(self) -> Counter[str]:
        out: Counter[str] = Counter()
        for s in self.streams.values():
            out.update(s.counters)
        return out
