"""The runtime: sources through decoders and per-stream stages into sinks (live and replay).

See :mod:`pipeline.runtime.engine` for the flow, :mod:`pipeline.runtime.stages.base` and
:mod:`pipeline.runtime.sinks.base` for the two interfaces later work plugs into.
"""

from pipeline.runtime.engine import Runtime, coalesce
from pipeline.runtime.records import RunContext, RunSummary, StreamBatch, StreamState, Survey
from pipeline.runtime.sinks.base import RawTap, Sink
from pipeline.runtime.sinks.mcap_record import McapSink
from pipeline.runtime.sinks.memory import CollectSink
from pipeline.runtime.sinks.survey_csv import SurveyCsvSink
from pipeline.runtime.sinks.terminal import TerminalSink
from pipeline.runtime.stages.base import Stage, StageFactory, insert_after, insert_before
from pipeline.runtime.stages.chains import default_stages
from pipeline.runtime.stages.qc import FieldQC
from pipeline.runtime.stages.stations import StationDetection
from pipeline.runtime.stages.survey import BenchSurvey

__all__ = [
    "BenchSurvey",
    "CollectSink",
    "FieldQC",
    "McapSink",
    "RawTap",
    "RunContext",
    "RunSummary",
    "Runtime",
    "Sink",
    "Stage",
    "StageFactory",
    "StationDetection",
    "StreamBatch",
    "StreamState",
    "Survey",
    "SurveyCsvSink",
    "TerminalSink",
    "coalesce",
    "default_stages",
    "insert_after",
    "insert_before",
]
