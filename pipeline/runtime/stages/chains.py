"""The chains of stages that replay, record and the doctor run: composed here, in one place.

A chain is a list of stage factories, run in order for every stream (tool). The monitor's own
chain (with the live view) is ``monitor_stages`` in :mod:`pipeline.commands.monitor`.
"""

from __future__ import annotations

from collections.abc import Sequence

from estimators.drift.tracker import TrackerConfig
from pipeline.runtime.stages.alerts import ImpactAlerts
from pipeline.runtime.stages.base import StageFactory, insert_after, insert_before
from pipeline.runtime.stages.clearance import Clearance
from pipeline.runtime.stages.depth import MeasuredDepth
from pipeline.runtime.stages.drift import DriftTracking, drift_stage
from pipeline.runtime.stages.plan import PlanComparison
from pipeline.runtime.stages.qc import FieldQC
from pipeline.runtime.stages.stations import StationDetection
from pipeline.runtime.stages.survey import BenchSurvey


def default_stages() -> list[StageFactory]:
    """The chain a replay runs: station detection, bench survey, measured depth, field QC."""
    return [StationDetection, BenchSurvey, MeasuredDepth, FieldQC]


def tracking_stages(
    track: bool, tracker: TrackerConfig | None = None, second_shots: bool = False
) -> list[StageFactory]:
    """The default chain, with drift tracking between the bench survey and the depth if
    ``track`` (the depth stage sees every revision the tracker makes, so each keeps its MD);
    ``tracker``: the run's ``ctx.drift.tracker`` where it has optional states (their columns);
    ``second_shots``: the run's ``ctx.drift.second_shots`` (the pairs' columns)."""
    stages = default_stages()
    if not track:
        return stages
    if tracker is None and not second_shots:
        return insert_before(stages, "depth", DriftTracking)
    stage = drift_stage(tracker or TrackerConfig(), second_shots)
    return insert_before(stages, "depth", stage)


def with_alerts(stages: Sequence[StageFactory]) -> list[StageFactory]:
    """``stages`` with :class:`ImpactAlerts` right after station detection."""
    return insert_after(stages, "stations", ImpactAlerts)


def with_clearance(stages: Sequence[StageFactory]) -> list[StageFactory]:
    """``stages`` with :class:`Clearance` right after QC (``--offsets``, ``--error-model``)."""
    return insert_after(stages, "qc", Clearance)


def with_plan(stages: Sequence[StageFactory]) -> list[StageFactory]:
    """``stages`` with :class:`PlanComparison` right after QC (``--plan``)."""
    return insert_after(stages, "qc", PlanComparison)


def doctor_stages(track: bool) -> list[StageFactory]:
    """The chain the doctor replays with: stations, bench survey and, if ``track``, drift, then
    the measured depth."""
    if not track:
        return [StationDetection]
    return [StationDetection, BenchSurvey, DriftTracking, MeasuredDepth]
