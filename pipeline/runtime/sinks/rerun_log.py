"""The rerun sink: every tool's run, live, as one rerun recording per tool (stream).

The entity tree and the layout are :mod:`pipeline.runtime.sinks.rerun_blueprint`'s. What is logged:

- per reduced interval of raw samples (``batch.live``, from
  :mod:`pipeline.runtime.stages.live_attitude`, 2 a second of tool time by default): live
  inclination, azimuth, toolface, temperature, shock peak, and the tool's attitude
  (``Transform3D``), buffered and sent as one ``send_columns`` call per series every
  ``flush_s`` (0.5 s) of wall time, so the cost follows tool time, not the raw sample rate,
  and a viewer gets a few large chunks rather than many small ones;
- per survey: the survey and bench values, G_L, H_L and dip against their references with the
  QC bands, every drift state with its 1-sigma band, NIS and its gate, the well path again
  (minimum curvature through every station so far) in 3D, in plan view and in the vertical
  section with the projection to the bit, the distance to the plan and the dogleg severity,
  the status document (the values that share a plot are instances of one entity), some 35
  entities in all, each survey's rows buffered like the live rows (the paths as the component
  batches one log call of them would send) and sent as one ``send_columns`` call per entity
  every ``flush_s`` (rerun 0.41's cost is per call and chunk: a flush that holds several
  surveys pays it once); the plan itself once, at the start;
- per event: a line in the events log and, for stations, QC failures, rejected surveys, shocks,
  warnings and alerts (kind ``EventKind.ALERT``, from whichever stage raises them), a marker.

Batches are queued and logged together every ``flush_s`` of wall time, in the order they came:
at a live source's quiet moment, the last before ``flush_s`` has passed
(:class:`~pipeline.runtime.sinks.quiet.Periodic`; a survey's flush is 10 to 14 ms of CPU, a
100 Hz sample's frames come every 10 ms); on a frame only where no quiet moment came in time (a
replay, a source that never pauses), and never on one that completes a survey; and at the
end. The recording is the same as if each were logged as it came (every row carries its times),
a viewer sees a survey up to ``flush_s`` later, as it sees the live rows, and the frame that
completes a station, the one a driller waits for, never carries rerun's cost (some 90 us an
entity in rerun 0.41, whatever the call: 30 entities a survey).

Every survey is logged at its measured depth (``Survey.md_m``, timeline ``md``) and its time;
the live rows between surveys at the last survey's MD. Azimuths are true (the magnetic ones plus
the declination), as in the plan view and the section. Recordings go to a file per tool or to a
gRPC server (a viewer, or the web viewer's proxy); one tool's logging failing disables that
tool's recording only. A replay's files are written to a temporary beside each and renamed into
place when closed (:mod:`pipeline.files.outputs`); a live run's as it goes (a viewer can open
them meanwhile), and compacted when closed (``rerun rrd optimize``, renamed into place): a
chunk or two per entity instead of thousands of small ones, which a viewer opening the
finished run would ingest one by one. A served run is written to its file as well, and that
file is compacted; the server's copy cannot be: rerun's gRPC server is a message proxy that
keeps what the SDK sent, as sent, and plays it to each viewer that connects, with no call to
replace or merge it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
from scipy.stats import chi2

from estimators.core.plan_compare import (
    Trajectory,
    closure_azimuth_deg,
    project_to_bit,
    vertical_section,
)
from estimators.core.sensor_model import FloatArray
from estimators.drift import (
    REFERENCE_OFFSET_NAMES,
    SOFT_IRON_NAMES,
    STATE_NAMES,
    TrackerConfig,
    state_names,
)
from pipeline.files.outputs import PendingFile
from pipeline.messages import warn
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import LiveRows, RunSummary, StreamBatch, Survey
from pipeline.runtime.sinks import rerun_blueprint as bp
from pipeline.runtime.sinks.base import Sink
from pipeline.runtime.sinks.quiet import Periodic
from pipeline.runtime.sinks.rerun_clearance import ClearanceView
from pipeline.runtime.sinks.rerun_viewer import compact_rrd
from pipeline.runtime.stages.plan import plan_text
from pipeline.runtime.text import deg_text, md_text
from transports.decode import Event, EventKind

QC_PASS = (70, 190, 110)
QC_FAIL = (225, 65, 60)
QC_NONE = (150, 150, 150)
LIVE = (100, 160, 255)
SURVEY = (255, 200, 60)
BENCH = (170, 170, 170)
BAND = (120, 120, 120)
PLAN = (90, 200, 255)
WELL_LINE = (255, 160, 40)
BIT = (255, 70, 200)
TO_PLAN = ((230, 90, 90), (90, 200, 90), SURVEY)  # high / low, right / left, 3D distance
PLAN_STEP_M = 10.0  # the plan drawn at this MD step: its arcs look round
SENSOR_COLORS = {
    "A": (230, 90, 90),
    "B": (90, 200, 90),
    "C": (90, 140, 240),
    "X": (230, 150, 60),
    "Y": (180, 100, 220),
    "Z": (60, 200, 200),
}
Marker = rr.components.MarkerShape
MARK_STYLE: dict[str, tuple[tuple[int, int, int], Marker, str]] = {  # by bp.MARK_KINDS
    "station": ((110, 170, 255), Marker.Circle, "station"),
    "qc_fail": (QC_FAIL, Marker.Cross, "QC failed"),
    "rejected": ((240, 150, 40), Marker.Diamond, "survey rejected by drift tracking"),
    "shock": ((250, 220, 50), Marker.Up, "shock"),
    "warning": ((240, 150, 40), Marker.Square, "warning"),
    "alert": ((255, 40, 40), Marker.Asterisk, "alert"),
}
LEVELS = {EventKind.ALERT: "CRITICAL", EventKind.WARNING: "WARN", EventKind.SHOCK: "WARN"}
# an alert's level by the verdict it tells (the doctor's judgement) or its own (clearance)
ALERT_LEVELS = {"healthy": "INFO", "degraded": "WARN", "warning": "WARN"}
# the drift states of each plot of the drift tab, as indices into STATE_NAMES
_STATE_INDEX = {
    g: [
        STATE_NAMES.index(
            {"accel_bias": "b_{}_mg", "mag_bias": "b_{}_nt"}.get(g, "sf_{}_ppm").format(sensor)
        )
        for sensor in sensors
    ]
    for g, sensors in bp.DRIFT_GROUPS.items()
}
# the tracker's optional states of each optional plot (bp.OPTIONAL_DRIFT_GROUPS), in its order
_OPTIONAL_STATES = {"soft_iron": SOFT_IRON_NAMES, "ref_offset": REFERENCE_OFFSET_NAMES}
OPTIONAL_COLORS = [(230, 150, 60), (60, 200, 200), (180, 100, 220)]
MARKDOWN = "text/markdown"  # the status document's media type
TOOL_LENGTH_M = 60.0  # drawn far larger than life: a 10 m tool would vanish on a 2 km path
TOOL_RADIUS_M = 4.0


def drift_groups(config: TrackerConfig) -> tuple[str, ...]:
    """The optional drift plots a run's tracker has states for."""
    names = state_names(config.n_states)
    return tuple(g for g, states in _OPTIONAL_STATES.items() if states[0] in names)


def slug(stream: str) -> str:
    """A stream name as a file-name part: ``rig1/4242`` -> ``rig1_4242``."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", stream).strip("_") or "tool"


@dataclass(frozen=True)
class RerunTarget:
    """Where the recordings go: a file per tool (``rrd(stream)``), a gRPC server ``url``, or
    both (a served run kept on disk as well)."""

    rrd: Callable[[str], Path] | None = None
    url: str | None = None
    run_id: str = "monitor"


def _qc_color(s: Survey) -> tuple[int, int, int]:
    if not s.qc:
        return QC_NONE
    return QC_PASS if s.qc == "pass" else QC_FAIL


def _num(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


@dataclass
class _Counts:
    surveys: int = 0
    qc_fail: int = 0
    rejected: int = 0
    shocks: int = 0
    warnings: int = 0
    alerts: int = 0
    last_alert: str = ""
    last_warning: str = ""


@dataclass
class ToolRecording:
    """One tool's recording and what it needs to draw the next step."""

    stream: str
    rec: rr.RecordingStream
    ctx: RunContext
    t0_s: float
    surveys: dict[int, Survey] = field(default_factory=dict)
    position: FloatArray = field(default_factory=lambda: np.zeros(3))
    last: Survey | None = None
    tool: dict[str, Any] = field(default_factory=dict)
    counts: _Counts = field(default_factory=_Counts)
    pending: dict[str, list[tuple[Any, ...]]] = field(default_factory=dict)
    # the well path's entities, as the component batches of each row (see :meth:`_spatial`)
    spatial: dict[str, list[tuple[float, float, list[Any]]]] = field(default_factory=dict)
    queue: list[StreamBatch] = field(default_factory=list)  # batches not yet logged
    md_m: float = math.nan  # the last survey's MD: where the live rows sit on the md timeline
    _now: tuple[float, float] = (0.0, math.nan)  # the time and MD :meth:`_at` last set

    def __post_init__(self) -> None:
        self.gate = float(chi2.ppf(self.ctx.drift.tracker.gate_confidence, 3))
        cs = self.ctx.clearance
        self.clearance = ClearanceView(self.rec, self.ctx, cs) if cs is not None else None
        if not math.isfinite(self.md_m):
            self.md_m = self.ctx.depth.md_start_m

    # --- time --------------------------------------------------------------------------------
    def _times(self, t_s: FloatArray, md_m: FloatArray) -> list[_Index]:
        """The rows' times as :meth:`_at` sets them: to the nearest nanosecond (a float array
        given to ``TimeColumn`` would be cut to the nanosecond below)."""
        ns = np.rint(t_s * 1e9).astype(np.int64)
        clock_ns = np.rint((self.t0_s + t_s) * 1e9).astype(np.int64)
        return [
            _Index(bp.MD, pa.array(np.rint(md_m).astype(np.int64), pa.int64())),
            _Index(bp.TIMELINE, pa.array(ns, pa.duration("ns"))),
            _Index(bp.CLOCK, pa.array(clock_ns, pa.timestamp("ns"))),
        ]

    def _at(self, t_s: float, md_m: float | None = None) -> None:
        """The time (and MD: the last survey's unless given) of what is logged next."""
        md = self.md_m if md_m is None or not math.isfinite(md_m) else md_m
        self._now = (t_s, md)
        self.rec.set_time(bp.MD, sequence=round(md))
        self.rec.set_time(bp.TIMELINE, duration=t_s)
        self.rec.set_time(bp.CLOCK, timestamp=self.t0_s + t_s)

    def _column(self, path: str, t_s: FloatArray, values: FloatArray) -> None:
        """Rows of a live series, sent with the next :meth:`flush` (one chunk per series).

        Rows without a value (NaN: no live inclination while drilling) are left out: rerun
        would draw them as garbage, and a missing point says it better."""
        ok = np.isfinite(values)
        if ok.any():
            md = np.full(int(ok.sum()), self.md_m)
            self.pending.setdefault(path, []).append((t_s[ok], md, values[ok]))

    def flush(self) -> None:
        """Every queued batch logged, in order, then every buffered series (live rows and
        the surveys' plots) as one ``send_columns`` call each. Logging a batch later than it
        came changes nothing in the recording: every row carries its own times, and the
        batches are taken in order."""
        queue, self.queue = self.queue, []
        for batch in queue:
            self._write(batch)
        for path, parts in self.pending.items():
            t = np.concatenate([p[0] for p in parts])
            md = np.concatenate([p[1] for p in parts])
            columns: Any
            if path == bp.TOOL:
                q = np.concatenate([p[2] for p in parts])
                xyz = np.concatenate([p[3] for p in parts])
                columns = rr.Transform3D.columns(translation=xyz, quaternion=q)
            elif path == bp.STATUS:
                texts = [p[2] for p in parts]
                columns = rr.TextDocument.columns(text=texts, media_type=[MARKDOWN] * len(texts))
            elif path == bp.EVENTS_LOG:
                lines, levels = [p[2] for p in parts], [p[3] for p in parts]
                columns = rr.TextLog.columns(text=lines, level=levels)
            else:
                columns = rr.Scalars.columns(scalars=np.concatenate([p[2] for p in parts]))
            self.rec.send_columns(path, indexes=self._times(t, md), columns=columns)
        self.pending = {}
        for path, rows in self.spatial.items():
            self.rec.send_columns(
                path, indexes=self._times(*_row_times(rows)), columns=_stacked(rows)
            )
        self.spatial = {}

    def _scalar(self, path: str, value: float | FloatArray) -> None:
        """A row of a plot (one value, or the instances of one entity) at the time :meth:`_at`
        set, sent with the next :meth:`flush` with the entity's other rows: one chunk per
        entity and flush, not per survey (rerun 0.41's cost is per chunk, some 35 us an entity).
        """
        t_s, md = self._now
        v = np.asarray(value, dtype=np.float64)
        row = v.reshape(1) if v.size == 1 else v.reshape(1, -1)
        self.pending.setdefault(path, []).append((np.array([t_s]), np.array([md]), row))

    def _spatial(self, path: str, *archetypes: Any) -> None:
        """A row of the well path's entities (the archetypes' component batches, as one log
        call of them would send), sent with the next :meth:`flush` as :meth:`_scalar`'s."""
        t_s, md = self._now
        batches = [b for a in archetypes for b in a.as_component_batches()]
        self.spatial.setdefault(path, []).append((t_s, md, batches))

    def _text(self, path: str, text: str, level: str = "") -> None:
        """A line of the events log (``level``) or the status document, as :meth:`_scalar`."""
        t_s, md = self._now
        self.pending.setdefault(path, []).append((np.array([t_s]), np.array([md]), text, level))

    # --- static parts -------------------------------------------------------------------------
    def start(self) -> None:
        rec = self.rec
        rec.send_recording_name(self.stream or "tool")
        rec.log(bp.WELL, rr.ViewCoordinates.FRD, static=True)  # north, east, down
        rec.log(
            bp.AXES,
            rr.Arrows3D(
                vectors=[[50, 0, 0], [0, 50, 0], [0, 0, 50]],
                colors=[(230, 80, 80), (80, 200, 80), (90, 140, 240)],
                labels=["N", "E", "down"],
            ),
            static=True,
        )
        rec.log(
            bp.TOOL_BODY,
            rr.Cylinders3D(
                lengths=[TOOL_LENGTH_M],
                radii=[TOOL_RADIUS_M],
                centers=[[0, 0, TOOL_LENGTH_M / 2]],
                colors=[(200, 200, 210)],
            ),
            static=True,
        )
        rec.log(
            bp.TOOL_FACE,
            rr.Arrows3D(
                vectors=[[TOOL_RADIUS_M * 5, 0, 0]],
                origins=[[0, 0, TOOL_LENGTH_M * 0.8]],
                colors=[(255, 200, 60)],
                labels=["toolface"],
            ),
            static=True,
        )
        styles: list[tuple[str, Any]] = [
            (f"{bp.INC}/live", _points(LIVE, "live (pumps off)", 1.0)),
            (f"{bp.AZI}/live", _points(LIVE, "live (pumps off)", 1.0)),
            (f"{bp.TOOLFACE}/live", rr.SeriesPoints(colors=LIVE, names="live", marker_sizes=1.0)),
            (f"{bp.TEMP}/live", rr.SeriesLines(colors=LIVE, names="live", widths=1.0)),
            (
                f"{bp.SHOCK}/peak",
                rr.SeriesLines(
                    colors=(250, 220, 50), names="peak", widths=1.0, aggregation_policy="max"
                ),
            ),
            (f"{bp.SHOCK}/limit", rr.SeriesLines(colors=QC_FAIL, names="shock event", widths=1.0)),
            (f"{bp.TEMP}/station", _points(SURVEY, "station")),
            (f"{bp.NIS}/value", _points(SURVEY, "NIS")),
            (f"{bp.NIS}/gate", rr.SeriesLines(colors=QC_FAIL, names="gate (99 %)", widths=1.0)),
            (f"{bp.TOOLFACE}/mudpulse", _points(LIVE, "mud-pulse", 2.0)),
        ]
        pair = rr.SeriesPoints(  # [best estimate, bench calibration only]
            colors=[SURVEY, BENCH],
            names=["survey", "bench only"],
            markers=[Marker.Circle, Marker.Cross],
            marker_sizes=[4.0, 2.5],
        )
        styles.append((f"{bp.TOOLFACE}/survey", _points(SURVEY, "survey")))
        for q in (bp.INC, bp.AZI, bp.GL, bp.HL, bp.DIP):
            styles.append((f"{q}/survey" if q in (bp.INC, bp.AZI) else f"{q}/value", pair))
        for q in (bp.GL, bp.HL, bp.DIP):
            styles.append(
                (
                    f"{q}/band",
                    rr.SeriesLines(colors=[BAND, BAND], names=["+tol", "-tol"], widths=[1.0, 1.0]),
                )
            )
        for g, sensors in bp.DRIFT_GROUPS.items():
            colors = [SENSOR_COLORS[s] for s in sensors]
            light = [tuple(int(0.5 * v + 60) for v in c) for c in colors]
            styles.append(
                (
                    bp.drift_path(g),
                    rr.SeriesLines(colors=colors, names=list(sensors), widths=[2.0] * 3),
                )
            )
            names = [f"{s} {sign}1 sigma" for sign in "+-" for s in sensors]
            styles.append(
                (
                    bp.drift_path(g, "band"),
                    rr.SeriesLines(colors=light * 2, names=names, widths=[0.7] * 6),
                )
            )
        for g in drift_groups(self.ctx.drift.tracker):
            series = bp.OPTIONAL_DRIFT_GROUPS[g]
            colors = OPTIONAL_COLORS[: len(series)]
            light = [tuple(int(0.5 * v + 60) for v in c) for c in colors]
            styles.append(
                (
                    bp.drift_path(g),
                    rr.SeriesLines(colors=colors, names=list(series), widths=[2.0] * len(series)),
                )
            )
            styles.append(
                (
                    bp.drift_path(g, "band"),
                    rr.SeriesLines(
                        colors=light * 2,
                        names=[f"{s} {sign}1 sigma" for sign in "+-" for s in series],
                        widths=[0.7] * (2 * len(series)),
                    ),
                )
            )
        for kind, (color, marker, name) in MARK_STYLE.items():
            styles.append((f"{bp.MARKS}/{kind}", _points(color, name, 5.0, marker)))
        styles.append(
            (
                bp.TO_PLAN,
                rr.SeriesPoints(
                    colors=list(TO_PLAN),
                    names=["high (+) / low", "right (+) / left", "3D distance"],
                    marker_sizes=[3.0] * 3,
                ),
            )
        )
        styles.append((bp.DLS, _points(SURVEY, "DLS")))
        for path, style in styles:
            rec.log(path, style, static=True)
        if self.clearance is not None:
            self.clearance.start()
        self._plan()

    def _section_azimuth(self, xyz: FloatArray) -> float:
        """The vertical section's direction: the plan's closure azimuth, else the well's."""
        plan = self.ctx.plan.plan
        return closure_azimuth_deg(plan.xyz if plan is not None else xyz)

    def _plan(self) -> None:
        """The plan in plan view and in the section, once (it does not change)."""
        plan = self.ctx.plan.plan
        if plan is None:
            return
        md = np.append(np.arange(plan.md_m[0], plan.md_m[-1], PLAN_STEP_M), plan.md_m[-1])
        xyz, _ = plan.at(md)
        az = self._section_azimuth(xyz)
        for path, xy in ((bp.PLAN_VIEW, _plan_view(xyz)), (bp.SECTION, _section(xyz, az))):
            strip = rr.LineStrips2D([xy], colors=[PLAN], radii=[1.0], labels=["plan"])
            self.rec.log(f"{path}/plan", strip, static=True)

    # --- per batch ------------------------------------------------------------------------------
    @property
    def unlogged(self) -> bool:
        """Whether anything is queued or buffered for the next :meth:`flush`."""
        return bool(self.queue or self.pending or self.spatial)

    def _write(self, batch: StreamBatch) -> None:
        if batch.live is not None and len(batch.live):
            self._rows(batch.live)
        for s in batch.surveys:
            self._survey(s)
            self._path(s)  # at each station's time and MD: scrubbing back shows the well then
        for e in batch.events:
            self._event(e)
        counts = {k: v for k, v in batch.counters.items() if _is_problem(k)}
        if counts and batch.problems:
            self._at(batch.problems[0].t_s)
            text = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in sorted(counts.items()))
            self._text(bp.EVENTS_LOG, f"bad frames: {text}", "WARN")

    def _rows(self, rows: LiveRows) -> None:
        t, att = rows.t_s, rows.attitude
        decl = self.ctx.reference.declination_deg
        self._column(f"{bp.INC}/live", t, att.inc_deg)
        self._column(f"{bp.AZI}/live", t, np.mod(att.azi_deg + decl, 360.0))
        self._column(f"{bp.TOOLFACE}/live", t, att.gtf_deg)
        self._column(f"{bp.TEMP}/live", t, rows.temp_c)
        self._column(f"{bp.SHOCK}/peak", t, rows.shock_max_g)
        # while drilling there is mostly no live inclination or azimuth: the last survey's
        last = self.last
        inc0 = last.inc_deg if last is not None and np.isfinite(last.inc_deg) else 0.0
        azi0 = last.azi_true_deg if last is not None and np.isfinite(last.azi_true_deg) else 0.0
        azi = np.where(np.isfinite(att.azi_deg), att.azi_deg + decl, azi0)
        tf = np.where(np.isfinite(att.gtf_deg), att.gtf_deg, 0.0)
        inc = np.where(np.isfinite(att.inc_deg), att.inc_deg, inc0)
        self._tool(t, inc, azi, tf)

    def _tool(self, t_s: FloatArray, inc: FloatArray, azi: FloatArray, tf: FloatArray) -> None:
        """The tool body at the last station, turned to the attitude ``Rz(azi) Ry(inc) Rz(tf)``."""
        quat = attitude_quaternions(np.radians(inc), np.radians(azi), np.radians(tf))
        xyz = np.tile(self.position, (len(t_s), 1))
        md = np.full(len(t_s), self.md_m)
        self.pending.setdefault(bp.TOOL, []).append((np.asarray(t_s, np.float64), md, quat, xyz))

    def _survey(self, s: Survey) -> None:
        self.surveys[s.station] = s
        if s.revision:
            return  # a later estimate of a station: the path shows it, the series keep the first
        self.last = s
        if math.isfinite(s.md_m):
            self.md_m = s.md_m
        c = self.counts
        c.surveys += 1
        t = s.time_s
        ref, tol = self.ctx.reference, self.ctx.tolerances
        self._at(t)
        # one log call per plot: each is a batch of the rerun SDK, the cost of a survey
        self._scalar(f"{bp.INC}/survey", np.array([s.inc_deg, s.inc_bench_deg]))
        azi_bench_true = np.mod(s.azi_bench_deg + s.declination_deg, 360.0)
        self._scalar(f"{bp.AZI}/survey", np.array([s.azi_true_deg, azi_bench_true]))
        self._scalar(f"{bp.TOOLFACE}/survey", s.gtf_deg)
        bench = s.bench
        gl_bench, hl_bench, dip_bench = bench.gl_g[0], bench.hl_nt[0], bench.dip_deg[0]
        field_nt = ref.field_nt if ref.field_nt is not None else math.nan
        dip_ref = ref.dip_deg if ref.dip_deg is not None else math.nan
        for path, value, bench, band in (
            (
                bp.GL,
                1e3 * (s.gl_g - ref.gravity_g),
                1e3 * (gl_bench - ref.gravity_g),
                1e3 * tol.gl_g,
            ),
            (bp.HL, s.hl_nt - field_nt, hl_bench - field_nt, tol.hl_nt),
            (bp.DIP, s.dip_deg - dip_ref, dip_bench - dip_ref, tol.dip_deg),
        ):
            self._scalar(f"{path}/value", np.array([value, bench]))
            self._scalar(f"{path}/band", np.array([band, -band]))
        self._scalar(f"{bp.TEMP}/station", s.temp_c)
        self._scalar(f"{bp.SHOCK}/limit", self.ctx.live_view.shock_event_g)
        if s.drift is not None:
            self._drift(s.drift.x, s.drift.sigma, s.drift.nis)
        self._mark("station")
        if s.qc and s.qc != "pass":
            c.qc_fail += 1
            self._mark("qc_fail")
        if s.drift_status == "rejected":
            c.rejected += 1
            self._mark("rejected")
        if self.clearance is not None and s.clearance is not None:
            self.clearance.survey(s.station, s.clearance)
        p = s.plan
        if p is not None:
            self._scalar(bp.TO_PLAN, np.array([p.plan_high_m, p.plan_right_m, p.plan_dist_m]))

    def _drift(self, x: FloatArray, sigma: FloatArray, nis: float) -> None:
        """Every drift state with its 1-sigma band, one plot a group, and the NIS with its gate."""
        names = state_names(x.size)
        optional = {
            g: [names.index(n) for n in states]
            for g, states in _OPTIONAL_STATES.items()
            if states[0] in names
        }
        for g, index in {**_STATE_INDEX, **optional}.items():
            xg, sd = x[index], sigma[index]
            self._scalar(bp.drift_path(g), xg)
            self._scalar(bp.drift_path(g, "band"), np.concatenate([xg + sd, xg - sd]))
        self._scalar(f"{bp.NIS}/value", float(nis))
        self._scalar(f"{bp.NIS}/gate", self.gate)

    def _mark(self, kind: str) -> None:
        """A marker on the events plot, one row per kind of event."""
        self._scalar(f"{bp.MARKS}/{kind}", float(bp.MARK_KINDS.index(kind)))

    def _path(self, s: Survey) -> None:
        """The well up to survey ``s``, minimum curvature through every station's best estimate
        so far, in 3D, plan view and section, at ``s``'s time and MD."""
        t_s = s.time_s
        stations = [
            self.surveys[k]
            for k in sorted(self.surveys)
            if self.surveys[k].time_s <= t_s and math.isfinite(self.surveys[k].md_m)
        ]
        if not stations:
            return
        md = np.array([st.md_m for st in stations], dtype=np.float64)
        keep = np.concatenate([[True], np.diff(md) > 0])  # one station per MD, as the plan's
        stations = [st for st, ok in zip(stations, keep, strict=True) if ok]
        md = md[keep]
        inc = np.array([st.inc_deg for st in stations])
        azi = np.array([st.azi_true_deg for st in stations])
        inc = np.where(np.isfinite(inc), inc, 0.0)
        well = Trajectory.from_stations(md, inc, azi, tvd0_m=md[0])
        xyz = well.xyz - well.xyz[0]  # from the first station
        colors = [_qc_color(st) for st in stations]
        self._at(t_s, s.md_m)
        if len(xyz) > 1:  # one segment a course, as one (n, 2, 3) array: 6x cheaper to log
            strips = np.stack([xyz[:-1], xyz[1:]], axis=1)
            rgb = np.array(colors[1:], dtype=np.uint8)
            self._spatial(bp.PATH, rr.LineStrips3D(strips, colors=rgb, radii=1.5))
        labels = [
            f"{st.station}: MD {m:.0f} TVD {v:.0f} inc {st.inc_deg:.1f} azi {st.azi_true_deg:.1f}"
            for st, m, v in zip(stations, md, well.path.tvd_m, strict=True)
        ]
        self._spatial(
            bp.STATIONS,
            rr.Points3D(
                xyz, colors=colors, radii=[3.0] * len(xyz), labels=labels, show_labels=False
            ),
        )
        self._directional(well, colors, latest=stations[-1] is s and not s.revision)
        self.position = xyz[-1]
        last = stations[-1]
        tf = last.gtf_deg if np.isfinite(last.gtf_deg) else 0.0
        self._tool(
            np.array([t_s]),
            np.array([inc[-1]]),
            np.array([azi[-1] if np.isfinite(azi[-1]) else 0.0]),
            np.array([tf]),
        )
        self._status(t_s)

    def _directional(
        self, well: Trajectory, colors: list[tuple[int, int, int]], latest: bool
    ) -> None:
        """The actual path and its projection to the bit in plan view and in the section (on
        the plan where there is one: tied on at the first survey), and the dogleg severity of
        the last course when it is the newest survey."""
        plan = self.ctx.plan.plan
        shift = -well.xyz[0] + (plan.at(well.md_m[:1])[0][0] if plan is not None else well.xyz[0])
        xyz = well.xyz + shift
        bit = project_to_bit(well, self.ctx.depth.sensor_offset_m).xyz[-1] + shift
        az = self._section_azimuth(xyz)
        for path, to_2d in ((bp.PLAN_VIEW, _plan_view), (bp.SECTION, partial(_section, az=az))):
            xy, bit_xy = to_2d(xyz), to_2d(bit[None, :])
            # one entity, one log call a view: the path and its projection to the bit (strips),
            # the stations coloured by QC and the bit, labelled (points)
            self._spatial(
                f"{path}/well",
                rr.LineStrips2D(
                    [xy, np.vstack([xy[-1:], bit_xy])],
                    colors=[WELL_LINE, BIT],
                    radii=[1.0, 1.0],
                    labels=["actual", ""],
                ),
                rr.Points2D(
                    np.vstack([xy, bit_xy]),
                    colors=[*colors, BIT],
                    radii=[2.5] * len(xy) + [3.0],
                    labels=[""] * len(xy) + ["bit"],
                    draw_order=20.0,
                ),
            )
        dls = well.path.dls_deg_per_30m
        if latest and len(dls) > 1:
            self._scalar(bp.DLS, float(dls[-1]))

    def _event(self, e: Event) -> None:
        kind = e.kind
        if kind is EventKind.TOOLFACE:
            self._mudpulse_toolface(e)
            return
        if kind is EventKind.SHOCK and not self._shock(e):
            return
        if kind in (EventKind.WARNING, EventKind.ALERT):
            self._warning_or_alert(e)
        elif kind in (EventKind.TOOL, EventKind.RATE):
            self.tool.update({k: v for k, v in e.data.items() if k != "calibration"})
        self._at(e.t_s)
        level = LEVELS.get(kind, "INFO")
        if kind is EventKind.SURVEY and e.data.get("qc") not in (None, "", "pass"):
            level = "WARN"
        if kind is EventKind.ALERT:  # as bad as what it tells: a HEALTHY judgement is no alarm
            told = str(e.data.get("verdict") or e.data.get("level") or "")
            level = ALERT_LEVELS.get(told, level)
        self._text(bp.EVENTS_LOG, f"{kind}: {e.text}", level)
        if kind is EventKind.ALERT:
            self._status(e.t_s)

    def _mudpulse_toolface(self, e: Event) -> None:
        """A mud-pulse TOOLFACE frame: a point, and the tool turned."""
        tf = _num(e.data.get("tf_deg"))
        self._at(e.t_s)
        self._scalar(f"{bp.TOOLFACE}/mudpulse", tf)
        last = self.last
        if last is not None and np.isfinite(tf):
            azi = last.azi_true_deg if np.isfinite(last.azi_true_deg) else 0.0
            gtf = tf - azi if e.data.get("tf_kind") == 1 else tf
            self._tool(
                np.array([e.t_s]), np.array([last.inc_deg]), np.array([azi]), np.array([gtf])
            )

    def _shock(self, e: Event) -> bool:
        """A shock's marker (a mud-pulse SHOCK frame: its peak, a marker only above the shock
        event level); whether it is a shock event for the log."""
        if e.data.get("source") != "samples":
            peak = _num(e.data.get("peak_g"))
            self._at(e.t_s)
            self._scalar(f"{bp.SHOCK}/peak", peak)
            if not peak > self.ctx.live_view.shock_event_g:
                return False
        self.counts.shocks += 1
        self._at(e.t_s)
        self._mark("shock")
        return True

    def _warning_or_alert(self, e: Event) -> None:
        c = self.counts
        if e.kind is EventKind.ALERT:
            c.alerts += 1
            c.last_alert = e.text
        else:
            c.warnings += 1
            c.last_warning = e.text
        self._at(e.t_s)
        self._mark(str(e.kind))

    def _status(self, t_s: float) -> None:
        s, c = self.last, self.counts
        serial = self.tool.get("serial")
        head = f"### {self.stream or 'tool'}" + (f" - serial {serial}" if serial else "")
        lines = []
        if c.last_alert:
            lines.append(f"**ALERT: {c.last_alert}**")
        lines += self._survey_lines(s) if s is not None else ["waiting for the first station"]
        lines.append(
            f"Surveys {c.surveys} ({c.qc_fail} fail QC, {c.rejected} rejected), shocks "
            f"{c.shocks}, warnings {c.warnings}, alerts {c.alerts}"
        )
        self._at(t_s)
        text = head + "\n\n" + "\n".join(f"- {line}" for line in lines)
        self._text(bp.STATUS, text)

    def _survey_lines(self, s: Survey) -> list[str]:
        """The status document's lines on the last survey."""
        lines = [
            f"**Station {s.station}** at {s.time_s:.0f} s, {md_text(s)}: "
            f"inc **{s.inc_deg:.2f}**, azi **{deg_text(s.azi_true_deg, 2)} true** "
            f"(mag {deg_text(s.azi_deg, 2)}, decl {s.declination_deg:.2f}), "
            f"toolface {deg_text(s.gtf_deg, 2)}",
            f"QC **{s.qc or '-'}**: G_L {s.gl_g:.5f} g, H_L {s.hl_nt:.0f} nT, dip {s.dip_deg:.3f}",
        ]
        if s.solution != "full":  # the doctor's verdict after an impact: what the plots show
            lines.append(f"Solution: **{s.solution}** (bench only, every sensor: the other series)")
        if s.plan is not None:
            lines.append(plan_text(s.plan))
        rec = s.drift
        if rec is not None:
            lines.append(
                f"Drift tracking: {rec.status}"
                + (f" ({rec.reason})" if rec.reason else "")
                + f", NIS {float(rec.nis):.2f} (gate {self.gate:.2f})"
            )
        return lines


def attitude_quaternions(
    inc_rad: FloatArray, azi_rad: FloatArray, tf_rad: FloatArray
) -> FloatArray:
    """Unit quaternions ``(x, y, z, w)`` (rerun's order) of ``R = Rz(azi) Ry(inc) Rz(tf)``.

    With ``qz(a) = (0, 0, sin a/2, cos a/2)`` and ``qy(i) = (0, sin i/2, 0, cos i/2)``, the
    product ``qz(azi) qy(inc) qz(tf)`` is, with ``s = (azi + tf)/2`` and ``d = (azi - tf)/2``,
    ``(-sin(i/2) sin d, sin(i/2) cos d, cos(i/2) sin s, cos(i/2) cos s)``.
    """
    ci, si = np.cos(inc_rad / 2), np.sin(inc_rad / 2)
    s, d = (azi_rad + tf_rad) / 2, (azi_rad - tf_rad) / 2
    return np.column_stack([-si * np.sin(d), si * np.cos(d), ci * np.sin(s), ci * np.cos(s)])


@dataclass(frozen=True)
class _Index:
    """A timeline's column, the arrow array ``rr.TimeColumn`` would make (the same types), made
    from int64 nanoseconds: ``TimeColumn`` takes numpy's datetime64 through pyarrow's pandas
    path, 5x the cost (the three columns of an entity 331 against 64 us, load 4; a survey's
    flush, 35 entities, 10.6 against 11.7 ms of CPU on average, load 3)."""

    timeline: str
    array: pa.Array

    def timeline_name(self) -> str:
        return self.timeline

    def as_arrow_array(self) -> pa.Array:
        return self.array


@dataclass(frozen=True)
class _Arrow:
    """An arrow array as rerun's column constructor takes a component batch."""

    array: pa.Array

    def as_arrow_array(self) -> pa.Array:
        return self.array


def _row_times(rows: list[tuple[float, float, list[Any]]]) -> tuple[FloatArray, FloatArray]:
    return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])


def _stacked(rows: list[tuple[float, float, list[Any]]]) -> list[rr.ComponentColumn]:
    """The rows' component batches as columns, a row each: every row of an entity here has
    the same components (one archetype call's), of any length."""
    arrays: dict[str, tuple[Any, list[pa.Array]]] = {}
    for _, _, batches in rows:
        for b in batches:
            d = b.component_descriptor()
            arrays.setdefault(d.component, (d, []))[1].append(b.as_arrow_array())
    return [
        rr.ComponentColumn(d, _Arrow(pa.concat_arrays(a)), lengths=[len(x) for x in a])
        for d, a in arrays.values()
    ]


def _plan_view(xyz: FloatArray) -> FloatArray:
    """North, east, down as a 2D view's x (east, right) and y (2D views point y down: -north)."""
    return np.column_stack([xyz[:, 1], -xyz[:, 0]])


def _section(xyz: FloatArray, az: float) -> FloatArray:
    """The vertical section along ``az`` (deg true): displacement right, TVD down."""
    return np.column_stack([vertical_section(xyz, az), xyz[:, 2]])


def _points(
    color: tuple[int, ...], name: str, size: float = 4.0, marker: Marker = Marker.Circle
) -> Any:
    return rr.SeriesPoints(colors=color, names=name, marker_sizes=size, markers=marker)


_PROBLEM_KINDS = (
    "unknown_id",
    "dlc",
    "range",
    "incomplete",
    "seq_gap",
    "garbage",
    "truncated",
    "unreadable",
    "crc",
    "timing",
    "invalid",
    "mudpulse_problems",
)


def _is_problem(key: str) -> bool:
    return key.split("[", maxsplit=1)[0] in _PROBLEM_KINDS


class RerunSink(Sink):
    """One recording per tool, made when its first batch arrives (see the module docstring)."""

    def __init__(self, target: RerunTarget, flush_s: float = 0.5) -> None:
        if target.rrd is None and target.url is None:
            raise ValueError("a rerun target is a file per tool, a server URL, or both")
        self.target = target
        # an early flush costs a few more, smaller chunks; a late one lands on a frame
        self._flush = Periodic(flush_s, first_gap_s=flush_s)
        self.tools: dict[str, ToolRecording] = {}
        self.broken: dict[str, str] = {}
        self.files: dict[str, Path] = {}
        self._pending: dict[str, PendingFile] = {}  # a replay's files, renamed at the end
        self._ctx: RunContext | None = None

    def open(self, ctx: RunContext) -> None:
        self._ctx = ctx
        # the view's arrow arrays (rerun's archetypes; the well path, whole at every survey)
        # from the system allocator: pyarrow's default, mimalloc, kept what they freed, 28 MB
        # of a 400-station run's 62 MB of rerun's, where malloc gives it to the next arrays
        pa.set_memory_pool(pa.system_memory_pool())

    def _tool(self, stream: str) -> ToolRecording | None:
        view = self.tools.get(stream)
        if view is not None or stream in self.broken:
            return view
        assert self._ctx is not None
        rec = rr.RecordingStream(
            bp.APPLICATION_ID, recording_id=f"{self.target.run_id}-{slug(stream)}"
        )
        plan = self._ctx.plan.plan
        blueprint = bp.blueprint(
            closure_azimuth_deg(plan.xyz) if plan is not None else None,
            drift_groups(self._ctx.drift.tracker),
        )
        if self.target.rrd is not None:
            path = self.target.rrd(stream)
            path.parent.mkdir(parents=True, exist_ok=True)
            if not self._ctx.live:
                self._pending[stream] = PendingFile(path, open_file=False)
            file = self._pending[stream].temp if stream in self._pending else path
            self.files[stream] = path
            if self.target.url is None:
                rec.save(file, default_blueprint=blueprint)
            else:  # served and kept: the file is compacted at the end, the server's copy not
                sinks = (rr.GrpcSink(self.target.url), rr.FileSink(file))
                rec.set_sinks(*sinks, default_blueprint=blueprint)
        else:
            rec.connect_grpc(self.target.url, default_blueprint=blueprint)
        view = ToolRecording(stream, rec, self._ctx, self._ctx.t0_s or 0.0)
        view.start()
        self.tools[stream] = view
        return view

    def write(self, batch: StreamBatch) -> None:
        if batch.empty:
            return
        stream = batch.stream

        def queue() -> None:
            view = self._tool(stream)
            if view is not None:
                view.queue.append(batch)

        self._guarded(stream, queue)
        # on a frame only once no quiet moment came in time, and never on the one that
        # completes a survey (the frame a driller waits for)
        if not batch.surveys and self._flush.overdue():
            self._flush_all()

    def _guarded(self, stream: str, step: Callable[[], None]) -> None:
        """``step`` of one tool's logging: its failing stops that tool's only."""
        try:
            step()
        except Exception as exc:  # one tool's view failing must not stop the others
            self.broken[stream] = f"{type(exc).__name__}: {exc}"
            warn("monitor", f"{stream or 'tool'}: rerun logging stopped: {exc}")

    def tick(self) -> None:
        """A quiet moment: every tool's queue logged where the next quiet moment would come
        after ``flush_s`` (:class:`Periodic`)."""
        if self._flush.at_quiet():
            self._flush_all()

    def _flush_all(self) -> None:
        for stream, view in self.tools.items():
            if view.unlogged and stream not in self.broken:
                self._guarded(stream, view.flush)
        self._flush.done()

    def close(self, summary: RunSummary) -> None:
        for stream, view in self.tools.items():
            if stream not in self.broken:
                self._guarded(stream, view.flush)
            try:
                view.rec.flush(timeout_sec=30.0)
                view.rec.disconnect()
            except Exception as exc:  # close every other tool's recording regardless
                warn("monitor", f"{stream or 'tool'}: closing the rerun recording: {exc}")
        for pending in self._pending.values():
            if summary.failed:
                pending.discard()
            else:
                pending.commit()
        for stream, path in self.files.items():
            if stream not in self._pending:  # a live run's, written as it went: compacted
                why = compact_rrd(path)
                if why is not None:
                    warn("monitor", f"{path}: left as written, not compacted: {why}")
