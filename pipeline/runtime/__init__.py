"""The runtime: sources through decoders and per-stream stages into sinks (live and replay).

See :mod:`pipeline.runtime.engine` for the flow, :mod:`pipeline.runtime.stages` and
:mod:`pipeline.runtime.sinks` for the two interfaces later work plugs into.
"""

from pipeline.runtime.engine import Runtime, coalesce
from pipeline.runtime.mcap_sink import McapSink
from pipeline.runtime.model import RunContext, RunSummary, StreamBatch, StreamState, Survey
from pipeline.runtime.sinks import CollectSink, RawTap, Sink, SurveyCsvSink, TerminalSink
from pipeline.runtime.stages import (
    BenchSurvey,
    FieldQC,
    Stage,
    StageFactory,
    StationDetection,
    default_stages,
    insert_after,
    insert_before,
)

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
