"""The survey CSV of a run (bench-csv.md columns, then the stages' own), rewritten on revision."""

from __future__ import annotations

import io
import sys
from pathlib import Path
from typing import IO, Any

from estimators.errors import InputError
from pipeline.files.bench_csv import write_rows
from pipeline.files.outputs import STDOUT, PendingFile, replacing
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import ROW_COLUMNS, RunSummary, StreamBatch, Survey
from pipeline.runtime.sinks.base import Sink


class SurveyCsvSink(Sink):
    """Survey rows (the record's ``ROW_COLUMNS``, bench-csv.md's first, then the columns the
    stages add) to a file, or ``-`` for stdout.

    A live run (``ctx.live``) appends and flushes rows as surveys arrive, so its file is always
    current (a kill -9 loses no survey shown); if a stage revised surveys (``revision`` > 0)
    the file is replaced at the end, whole, by the last revision of each station, in the order
    stations were first surveyed. A replay writes its file once, at the end, through a
    temporary renamed into place (:mod:`pipeline.files.outputs`): whole, or the old file left
    as it was if the run fails.
    """

    def __init__(self, path: str | Path, columns: tuple[str, ...] = ()) -> None:
        self.path = str(path)
        self.columns = ROW_COLUMNS + tuple(columns)
        self._rows: dict[tuple[str, int], Survey] = {}
        self._revised = False
        self._f: IO[str] | None = None  # a live run's file, written in place
        self._pending: PendingFile | None = None  # a replay's, renamed into place at the end

    def open(self, ctx: RunContext) -> None:
        extra = tuple(c for c in ctx.survey_columns if c not in self.columns)
        self.columns += extra
        if self.path == STDOUT:
            return
        try:
            if ctx.live:
                self._f = open(self.path, "w", encoding="utf-8", newline="")  # noqa: SIM115
            else:
                self._pending = PendingFile(self.path, newline="")
        except OSError as exc:
            raise InputError(f"cannot write surveys: {exc.strerror}", where=self.path) from None
        if self._f is not None:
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
        if self.path == STDOUT:
            write_rows(sys.stdout, self.columns, rows)
            sys.stdout.flush()
        elif self._pending is not None:
            if summary.failed:
                self._pending.discard()
                return
            assert self._pending.file is not None
            write_rows(self._pending.file, self.columns, rows)
            self._pending.commit()
        elif self._f is not None:
            self._f.close()
            if self._revised:
                with replacing(self.path, newline="") as f:
                    write_rows(f, self.columns, rows)


def _write_body(f: IO[str], columns: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    write_rows(buf, columns, rows)
    f.write(buf.getvalue().split("\n", 1)[1])
