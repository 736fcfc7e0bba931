"""The terminal of a replay or a recording: one line per survey, tool change, warning and alert."""

from __future__ import annotations

import sys
from typing import IO

from pipeline.runtime.records import StreamBatch
from pipeline.runtime.sinks.base import Sink
from transports.decode import EventKind

SHOWN = (
    EventKind.SURVEY,
    EventKind.TOOL,
    EventKind.RATE,
    EventKind.BHA,
    EventKind.PAIR,
    EventKind.WARNING,
    EventKind.ALERT,
)
TAGS = {EventKind.WARNING: "warning: ", EventKind.PAIR: "warning: ", EventKind.ALERT: "ALERT: "}


class TerminalSink(Sink):
    """One line per survey, tool change, warning and alert, for a person watching."""

    def __init__(
        self, out: IO[str] | None = None, prefix: str = "pipeline", quiet: bool = False
    ) -> None:
        self.out = out
        self.prefix = prefix
        self.quiet = quiet

    def write(self, batch: StreamBatch) -> None:
        if self.quiet:
            return
        out = self.out or sys.stderr
        for e in batch.events:
            if e.kind in SHOWN:
                stream = f"[{e.stream}] " if e.stream else ""
                print(f"{self.prefix}: {TAGS.get(e.kind, '')}{stream}{e.text}", file=out)
