"""What every stage and sink of a run may read: the run's context, with its knobs grouped by
what uses them (the live view, the doctor's alerts, drift tracking, the well's depths and plan,
the clearance from offset wells)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from estimators.core.calibration import Calibration
from estimators.core.plan_compare import Trajectory
from estimators.core.reference import Reference, Tolerances
from estimators.core.sheets import SEVERE_SHOCK_G
from estimators.core.stations import StationCriteria
from estimators.drift.tracker import TrackerConfig
from estimators.uncertainty import ClearanceRule, SurveyReference, UncertainPath
from pipeline.runtime.depth_track import DepthTrack

# a shock peak above this (g) is a shock event of the live view: the drift tracker's freeze level
SHOCK_EVENT_G = SEVERE_SHOCK_G


@dataclass(frozen=True)
class LiveViewSettings:
    """The live view's reduction of the samples (:mod:`pipeline.runtime.stages.live_attitude`).

    ``dt_s``: one row per this much tool time; ``gate_g``: a sample is quiet (its inclination
    and azimuth are averaged) where G_L is within this of the reference; ``shock_event_g``: a
    peak above it starts a shock event.
    """

    dt_s: float = 0.5
    gate_g: float = 0.01
    shock_event_g: float = SHOCK_EVENT_G


@dataclass(frozen=True)
class AlertSettings:
    """The doctor's live alerts (:mod:`pipeline.runtime.stages.alerts`): a judgement at each of
    the first ``stations`` stations after an impact."""

    stations: int = 6


@dataclass(frozen=True)
class BhaChange:
    """A BHA change (a trip for a new bottom-hole assembly) the run is told of (``--bha-change``).

    ``at`` is the tool time (``unit`` ``s``: seconds since the run's first message, the survey
    CSV's ``time_s``) or the measured depth (``m``) at which the new BHA went in: the first
    station after that time, or the first whose MD is at or below that depth, is the new BHA's
    first.
    """

    at: float
    unit: Literal["s", "m"]

    @property
    def text(self) -> str:
        return f"BHA change at {self.at:g} {self.unit}"


@dataclass(frozen=True)
class DriftSettings:
    """Drift tracking (:mod:`pipeline.runtime.stages.drift`): the tracker's knobs (its optional
    soft-iron and reference-offset states among them), whether an RTS pass over the whole run
    revises every survey at the end of input (a replay), the BHA changes the run is told
    of, in the order given, and whether a station that follows the last with no pumping
    between is a second shot at its depth (``second_shots``: the simulator's ``--second-shot``)."""

    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    smooth: bool = False
    bha_changes: tuple[BhaChange, ...] = ()
    second_shots: bool = False


@dataclass(frozen=True)
class WellDepth:
    """Measured depths, which the tool does not send.

    Without a depth feed (``feed`` None) station k is at ``md_start_m + k * course_m`` (one
    stand a station by default), labelled ``estimated``. With one (``--depth``), the rig's bit
    depth at the station's mid-time less ``sensor_offset_m``, from the run's :class:`DepthTrack`
    (``feed`` names it, or ``recorded``: the recording being replayed carries one); ``utc_offset_h``
    and ``feet`` say how to read the feed (rig.md).
    """

    md_start_m: float = 0.0
    course_m: float = 30.0
    feed: str | None = None
    sensor_offset_m: float = 0.0
    utc_offset_h: float = 0.0
    feet: bool = False
    recorded: str | None = None
    track: DepthTrack = field(default_factory=DepthTrack)

    def md_m(self, station: int) -> float:
        return self.md_start_m + self.course_m * station

    @property
    def fed(self) -> bool:
        """Whether depths come from the rig's feed (``--depth``, the recording's, or one seen)."""
        return self.feed is not None or self.recorded is not None or self.track.seen

    def station_md_m(self, station: int, t_s: float) -> float:
        """Station ``station``'s MD as far as the run knows it now: from the feed (the bit depth
        at ``t_s`` less the sensor offset; NaN where the feed has none near it yet), else the
        course-length estimate."""
        if not self.fed:
            return self.md_m(station)
        bit_m = self.track.bit_depth_at(t_s)
        return math.nan if bit_m is None else bit_m - self.sensor_offset_m

    def feed_settings(self) -> dict[str, str]:
        """How the feed is read, as the MCAP recording's ``mwd.depth`` metadata keeps it."""
        return {
            "feed": self.feed or "",
            "sensor_offset_m": repr(self.sensor_offset_m),
            "utc_offset_h": repr(self.utc_offset_h),
            "units": "ft" if self.feet else "m",
        }

    @classmethod
    def from_flags(
        cls,
        args: argparse.Namespace,
        *,
        md_start_m: float = 0.0,
        course_m: float = 30.0,
        sensor_offset_m: float = 0.0,
        utc_offset_h: float = 0.0,
        units: str = "m",
        recorded: str | None = None,
    ) -> WellDepth:
        """From the flags of :func:`pipeline.cliargs.add_depth_args` (``--depth``,
        ``--sensor-offset-m``, ``--wits-utc-offset``, ``--wits-units``); the keywords are the
        defaults where a flag is not given (a recording's ``mwd.depth``); ``recorded``: the
        recording's own depth feed (its ``/wits/`` channel), where it has one."""

        def given(flag: float | str | None, default: float | str) -> float | str:
            return default if flag is None else flag

        return cls(
            md_start_m,
            course_m,
            feed=args.depth,
            sensor_offset_m=float(given(args.sensor_offset_m, sensor_offset_m)),
            utc_offset_h=float(given(args.wits_utc_offset, utc_offset_h)),
            feet=given(args.wits_units, units) == "ft",
            recorded=recorded,
        )


@dataclass(frozen=True)
class ClearanceSettings:
    """Position uncertainty and clearance after every survey
    (:mod:`pipeline.runtime.stages.clearance`, ``--offsets``, ``--error-model``).

    ``model``: the model the separation factors use, ``iscwsa-mwd-rev4``, ``iscwsa-mwd-rev5``
    or ``tool`` (the tool's own sensor terms from drift tracking over Rev 5's others); the
    generic one shown beside the tool's is Rev 4 where ``model`` names it, else Rev 5.
    ``offsets``: each offset well by name, with its covariance at every station.
    ``reference``: what the weighting functions take of the site. The well is tied on at its
    first survey, vertically below the origin of the offsets' frame (north 0, east 0, TVD its
    MD), as the simulated tool drills it.
    """

    offsets: Mapping[str, UncertainPath] = field(default_factory=dict)
    model: str = "iscwsa-mwd-rev5"
    reference: SurveyReference = field(default_factory=SurveyReference)
    rule: ClearanceRule = field(default_factory=ClearanceRule)


@dataclass(frozen=True)
class PlanSettings:
    """The well plan (:mod:`pipeline.runtime.stages.plan`): its stations and path, where the run
    has one (``--plan``)."""

    plan: Trajectory | None = None
    source: str = ""


@dataclass
class RunContext:
    """What every stage and sink of a run may read.

    ``t0_s`` (the run's first message on the source's clock) is set by the runtime at the first
    frame, ``survey_columns`` (the survey CSV columns the stages add) when it is made.
    """

    calibration: Calibration | None = None
    reference: Reference = field(default_factory=Reference)
    tolerances: Tolerances = field(default_factory=Tolerances)
    min_inc_deg: float = 0.05
    station_criteria: StationCriteria = field(default_factory=StationCriteria)
    source: str = ""
    command: str = "pipeline"
    live: bool = False
    t0_s: float | None = None
    live_view: LiveViewSettings = field(default_factory=LiveViewSettings)
    alerts: AlertSettings = field(default_factory=AlertSettings)
    drift: DriftSettings = field(default_factory=DriftSettings)
    depth: WellDepth = field(default_factory=WellDepth)
    clearance: ClearanceSettings | None = None  # --offsets, --error-model
    plan: PlanSettings = field(default_factory=PlanSettings)
    survey_columns: tuple[str, ...] = ()
    # a calibration whose serial is not the tool's: a warning (live: the rig decides), or bad
    # input that stops the run before anything is written (replay, unless --force-serial)
    refuse_other_serial: bool = False
    # frames of a stream held this long (source time) and put back in order before decoding
    # (merged logs; pipeline.runtime.reorder); 0: as they come (a live run: no added delay)
    reorder_s: float = 0.0
