"""The runtime: sources through decoders and per-stream stages into sinks, live and in replay.

Owns the engine (``engine``; a live source as the live commands open it, ``live_source``, and a
live run's full garbage collections at its quiet moments, ``quiet_gc``), what every stage and
sink may read (``context``: the run's context and its knobs), what flows through it (``records``:
the survey record, batches, the live view's rows, each stream's state, the summary), the stages
(``stages/``: station detection, bench survey, drift tracking, QC, the doctor's alerts, position
uncertainty and clearance, the live view; composed in ``stages/chains``), the sinks (``sinks/``:
survey CSV, terminal, memory, MCAP, rerun, the monitor's status, latency), many tools on one
source (``tool_chains``), a recording through it (``replay``, and ``recording`` for the doctor)
and the summary as text (``summary_text``).
Imports estimators, transports, :mod:`pipeline.files` and the pipeline's top-level modules.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from pipeline.runtime.context import (
    SHOCK_EVENT_G,
    AlertSettings,
    BhaChange,
    ClearanceSettings,
    DriftSettings,
    LiveViewSettings,
    PlanSettings,
    RunContext,
    WellDepth,
)
from pipeline.runtime.depth_feed import open_rig, recorded_depth
from pipeline.runtime.engine import Runtime, coalesce
from pipeline.runtime.live_source import open_live
from pipeline.runtime.recording import Recording, StreamRecording, load_recording, recording_path
from pipeline.runtime.records import (
    CLEARANCE_COLUMNS,
    ROW_COLUMNS,
    LiveRows,
    RunSummary,
    StreamBatch,
    StreamState,
    Survey,
)
from pipeline.runtime.reorder import REORDER_WINDOW_S
from pipeline.runtime.replay import replay
from pipeline.runtime.sinks.base import RawTap, Sink
from pipeline.runtime.sinks.latency import LatencyProbe
from pipeline.runtime.sinks.mcap_record import McapSink, recorded_bha_changes, told_bha_changes
from pipeline.runtime.sinks.memory import CollectSink
from pipeline.runtime.sinks.status import MonitorTerminal
from pipeline.runtime.sinks.survey_csv import SurveyCsvSink
from pipeline.runtime.sinks.terminal import TerminalSink
from pipeline.runtime.sinks.witsml_out import WitsmlSink
from pipeline.runtime.stages.base import Stage, StageFactory, insert_after, insert_before
from pipeline.runtime.stages.chains import (
    default_stages,
    tracking_stages,
    with_alerts,
    with_clearance,
    with_plan,
)
from pipeline.runtime.stages.clearance import CRITICAL_SF, WARNING_SF, Clearance
from pipeline.runtime.stages.live_attitude import LiveAttitude
from pipeline.runtime.stages.plan import PlanComparison
from pipeline.runtime.stages.qc import FieldQC
from pipeline.runtime.stages.stations import StationDetection
from pipeline.runtime.stages.survey import BenchSurvey
from pipeline.runtime.summary_text import bad_input, count_text, examples, progress_text
from pipeline.runtime.tool_chains import CalibrationBook, ToolChains

if TYPE_CHECKING:  # rerun takes a second to import: imported on first use (__getattr__)
    from pipeline.runtime.sinks.rerun_log import RerunSink, RerunTarget, slug
    from pipeline.runtime.sinks.rerun_viewer import ViewerServer, spawn_viewer

_LAZY = {
    "RerunSink": "pipeline.runtime.sinks.rerun_log",
    "RerunTarget": "pipeline.runtime.sinks.rerun_log",
    "slug": "pipeline.runtime.sinks.rerun_log",
    "ViewerServer": "pipeline.runtime.sinks.rerun_viewer",
    "spawn_viewer": "pipeline.runtime.sinks.rerun_viewer",
}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CLEARANCE_COLUMNS",
    "CRITICAL_SF",
    "REORDER_WINDOW_S",
    "ROW_COLUMNS",
    "SHOCK_EVENT_G",
    "WARNING_SF",
    "AlertSettings",
    "BenchSurvey",
    "BhaChange",
    "CalibrationBook",
    "Clearance",
    "ClearanceSettings",
    "CollectSink",
    "DriftSettings",
    "FieldQC",
    "LatencyProbe",
    "LiveAttitude",
    "LiveRows",
    "LiveViewSettings",
    "McapSink",
    "MonitorTerminal",
    "PlanComparison",
    "PlanSettings",
    "RawTap",
    "Recording",
    "RerunSink",
    "RerunTarget",
    "RunContext",
    "RunSummary",
    "Runtime",
    "Sink",
    "Stage",
    "StageFactory",
    "StationDetection",
    "StreamBatch",
    "StreamRecording",
    "StreamState",
    "Survey",
    "SurveyCsvSink",
    "TerminalSink",
    "ToolChains",
    "ViewerServer",
    "WellDepth",
    "WitsmlSink",
    "bad_input",
    "coalesce",
    "count_text",
    "default_stages",
    "examples",
    "insert_after",
    "insert_before",
    "load_recording",
    "open_live",
    "open_rig",
    "progress_text",
    "recorded_bha_changes",
    "recorded_depth",
    "recording_path",
    "replay",
    "slug",
    "spawn_viewer",
    "told_bha_changes",
    "tracking_stages",
    "with_alerts",
    "with_clearance",
    "with_plan",
]
