"""The survey CSV of a run (bench-csv.md columns, then the stages' own), rewritten on revision."""

from __future__ import annotations

import io
import sys
from pathlib import Path
from typing import IO, Any

from estimators.errors import InputError
from pipeline.files.bench_csv import write_rows
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import ROW_COLUMNS, RunSummary, StreamBatch, Survey
from pipeline.runtime.sinks.base import Sink


class SurveyCsvSink(Sink):
    """Survey rows (the record's ``ROW_COLUMNS``, bench-csv.md's first, then the columns the
    stages add) to a file, or ``-`` for stdout.

    Rows are appended and flushed as surveys arrive (a live run's file is always current); if
    a stage revised surveys (``revision`` > 0) the file is rewritten at the end with the last
    revision of each station, in the order stations were first surveyed.
    """

    def __init__(self, path: str | Path, columns: tuple[str, ...] = ()) -> None:
        self.path = str(path)
        self.columns = ROW_COLUMNS + tuple(columns)
        self._rows: dict[tuple[str, int], Survey] = {}
        self._revised = False
        self._f: IO[str] | None = None

    def open(self, ctx: RunContext) -> None:
        extra = tuple(c for c in ctx.survey_columns if c not in self.columns)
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
