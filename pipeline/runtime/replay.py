"""A recording through the runtime: what ``pipeline replay`` and the doctor both run."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from pipeline.runtime.context import RunContext
from pipeline.runtime.engine import Runtime
from pipeline.runtime.records import RunSummary
from pipeline.runtime.sinks.base import Sink
from pipeline.runtime.sinks.mcap_record import McapSink
from pipeline.runtime.sinks.survey_csv import SurveyCsvSink
from pipeline.runtime.sinks.terminal import TerminalSink
from pipeline.runtime.stages.base import StageFactory
from transports.base import Transport


def replay(  # noqa: PLR0913  (the recording, its context, the outputs, an observer)
    source: Transport,
    ctx: RunContext,
    *,
    record: Path | None = None,
    surveys: str | Path | None = None,
    terminal: bool = False,
    prefix: str = "pipeline replay",
    stages: list[StageFactory] | None = None,
    sinks: list[Sink] | None = None,
    progress: Callable[[RunSummary], None] | None = None,
) -> RunSummary:
    """A recording through the runtime (what the command does, for scripts and benchmarks).

    ``record``: MCAP re-recording (raw first, derived beside); ``surveys``: CSV path or '-';
    ``stages``: the chain (default: stations, survey, qc); ``sinks``: more sinks; ``prefix``:
    what the terminal's lines start with; ``progress``: told how far the run has got after
    every batch (:class:`Runtime`).
    """
    out: list[Sink] = []
    taps = []
    if record is not None:
        mcap = McapSink(record, live=False)  # the same bytes each time, renamed into place
        out.append(mcap)
        taps.append(mcap)
    if surveys:
        out.append(SurveyCsvSink(surveys))
    out += sinks or []
    if terminal:
        out.append(TerminalSink(prefix=prefix))
    runtime = Runtime(ctx, stages=stages, sinks=out, taps=taps, progress=progress)
    with source:
        return runtime.run(source)
