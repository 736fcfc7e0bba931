"""Sinks: where a run's results go (survey CSV, the terminal, memory; MCAP in mcap_sink).

A sink is opened once with the run's context, sees every ``StreamBatch`` of every stream after
the stages (``write``), is poked while a live source is quiet (``tick``), and is closed with
the run's summary. Sinks hold no per-stream processing state of their own beyond what they
show or store; they must tolerate many streams at once (each batch names its stream).
"""

from __future__ import annotations

import io
import sys
from abc import ABC, abstractmethod
from collections import defaultdict
from pathlib import Path
from typing import IO, Any, Protocol

from estimators.errors import InputError
from estimators.samples import Samples
from estimators.stations import StationReading
from pipeline.benchcsv import SURVEY_COLUMNS, write_rows
from pipeline.runtime.model import RunContext, RunSummary, StreamBatch, Survey
from transports.base import Item
from transports.decode import Event, FrameProblem

SURVEY_EXTRA_COLUMNS = (
    "stream",
    "azi_true_deg",
    "mtf_deg",
    "t_start_s",
    "t_end_s",
    "n_samples",
    "shock_max_g",
    "source",
    "note",
)


class RawTap(Protocol):
    """Sees every raw item before anything decodes it (the MCAP recorder)."""

    def record(self, items: list[Item]) -> None: ...


class Sink(ABC):
    def open(self, ctx: RunContext) -> None:  # noqa: B027 - optional hook
        """Before the first batch."""

    @abstractmethod
    def write(self, batch: StreamBatch) -> None:
        """One stream's batch, after every stage."""

    def tick(self) -> None:  # noqa: B027
        """A live source was quiet for a while (refresh displays, flush files)."""

    def close(self, summary: RunSummary) -> None:  # noqa: B027
        """After the last batch, with the run's totals."""


class SurveyCsvSink(Sink):
    """Survey rows (bench-csv.md columns, then extras) to a file, or ``-`` for stdout.

    Rows are appended and flushed as surveys arrive (a live run's file is always current); if
    a stage revised surveys (``revision`` > 0) the file is rewritten at the end with the last
    revision of each station, in the order stations were first surveyed.
    """

    def __init__(self, path: str | Path, columns: tuple[str, ...] = ()) -> None:
        self.path = str(path)
        self.columns = SURVEY_COLUMNS + SURVEY_EXTRA_COLUMNS + tuple(columns)
        self._rows: dict[tuple[str, int], Survey] = {}
        self._revised = False
        self._f: IO[str] | None = None

    def open(self, ctx: RunContext) -> None:
        extra = tuple(c for c in ctx.options.get("survey_columns", ()) if c not in self.columns)
        self.columns += extra
        if self.path != "-":
            try:
                self._f = open(self.path, "w", encoding="utf-8", newline="")  # noqa: SIM115
            except OSError as exc:
                raise InputError(f"cannot write surveys: {exc.strerror}", where=self.path) from None
            write_rows(self._f, self.columns, [])
            self._f.flush()

    def write(self, batch: StreamBatch) -> None:
        for s in batch.surveys:
            if s.key in self._rows:
                self._revised = True
            self._rows[s.key] = s
            if self._f is not None and not self._revised:
                _write_body(self._f, self.columns, [s.row()])
        if self._f is not None and batch.surveys:
            self._f.flush()

    def close(self, summary: RunSummary) -> None:
        rows = [s.row() for s in self._rows.values()]
        if self.path == "-":
            write_rows(sys.stdout, self.columns, rows)
            sys.stdout.flush()
            return
        if self._f is None:
            return
        if self._revised:
            self._f.seek(0)
            self._f.truncate()
            write_rows(self._f, self.columns, rows)
        self._f.close()


def _write_body(f: IO[str], columns: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    write_rows(buf, columns, rows)
    f.write(buf.getvalue().split("\n", 1)[1])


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


class CollectSink(Sink):
    """Everything of a run, per stream, in memory: for tests, the doctor, notebooks."""

    def __init__(self) -> None:
        self.samples: dict[str, list[Samples]] = defaultdict(list)
        self.stations: dict[str, list[StationReading]] = defaultdict(list)
        self.surveys: dict[tuple[str, int], Survey] = {}
        self.events: list[Event] = []
        self.problems: list[tuple[str, FrameProblem]] = []
        self.summary: RunSummary | None = None

    def write(self, batch: StreamBatch) -> None:
        if len(batch.samples):
            self.samples[batch.stream].append(batch.samples)
        self.stations[batch.stream] += batch.stations
        for s in batch.surveys:
            self.surveys[s.key] = s
        self.events += batch.events
        self.problems += [(batch.stream, p) for p in batch.problems]

    def close(self, summary: RunSummary) -> None:
        self.summary = summary

    def all_samples(self, stream: str = "") -> Samples:
        return Samples.concatenate(self.samples.get(stream, []))

    def survey_list(self, stream: str | None = None) -> list[Survey]:
        return [s for s in self.surveys.values() if stream is None or s.stream == stream]
