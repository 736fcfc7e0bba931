"""What every stage and sink of a run may read: the run's context, with its knobs grouped by
what uses them (the live view, the doctor's alerts, drift tracking, the well's depths and plan)."""

from __future__ import annotations

from dataclasses import dataclass, field

from estimators.core.calibration import Calibration
from estimators.core.plan_compare import Trajectory
from estimators.core.reference import Reference, Tolerances
from estimators.core.sheets import SEVERE_SHOCK_G
from estimators.core.stations import StationCriteria
from estimators.drift.tracker import TrackerConfig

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
class DriftSettings:
    """Drift tracking (:mod:`pipeline.runtime.stages.drift`): the tracker's knobs, and whether an
    RTS pass over the whole run revises every survey at the end of input (a replay)."""

    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    smooth: bool = False


@dataclass(frozen=True)
class WellDepth:
    """Measured depths, which the tool does not send: station k is at ``md_start_m + k *
    course_m`` (one stand a station by default)."""

    md_start_m: float = 0.0
    course_m: float = 30.0
    sensor_offset_m: float = 0.0  # bit to the directional sensors: the bit is this far below

    def md_m(self, station: int) -> float:
        return self.md_start_m + self.course_m * station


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
    plan: PlanSettings = field(default_factory=PlanSettings)
    survey_columns: tuple[str, ...] = ()
