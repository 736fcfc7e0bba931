"""The terminal of a replay or a recording: one line per survey, tool change, warning and alert."""

from __future__ import annotations

import sys
from typing import IO

from pipeline.runtime.records import StreamBatch
from pipeline.runtime.sinks.base import Sink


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
            if e.kind in ("survey", "tool", "rate", "warning", "alert"):
                stream = f"[{e.stream}] " if e.stream else ""
                tag = (
                    f"{e.kind.upper() if e.kind == 'alert' else e.kind}: "
                    if e.kind in ("warning", "alert")
                    else ""
                )
                print(f"{self.prefix}: {tag}{stream}{e.text}", file=out)
