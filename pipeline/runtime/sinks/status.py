"""The monitor's terminal: a line per survey, warning and alert, and a live status per tool.

On a terminal (stderr a TTY) the status block, one line per tool, is redrawn in place below the
log lines at most ``refresh_s`` apart; in a log file it is printed every ``log_every_s``
instead. A tool's status: last survey (station, inc, azi, toolface, QC), drift tracking (state
of the last station, NIS), live toolface, frames received, lost and bad, shocks and alerts.
``quiet``: nothing at all while running (the command prints its summary at the end).
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from dataclasses import dataclass, field
from typing import IO

from estimators.doctor import FULL
from pipeline.runtime.context import LiveViewSettings, RunContext
from pipeline.runtime.records import RunSummary, StreamBatch, Survey
from pipeline.runtime.sinks.base import Sink
from pipeline.runtime.sinks.quiet import Periodic
from pipeline.runtime.summary_text import BAD_INPUT
from pipeline.runtime.text import deg_text, md_text, shot_text
from transports.base import FrameBlock, Item
from transports.decode import Event, EventKind

LOST = ("seq_gap", "incomplete", "orphan", "mudpulse_invalid")
BAD = (*BAD_INPUT, "unknown_id", "mudpulse_problems")
SHOWN = (
    EventKind.SURVEY,
    EventKind.WARNING,
    EventKind.ALERT,
    EventKind.TOOL,
    EventKind.RATE,
    EventKind.BHA,
    EventKind.PAIR,
    EventKind.SHOCK,
)
TAGS = {EventKind.WARNING: "warning: ", EventKind.PAIR: "warning: ", EventKind.ALERT: "ALERT: "}


@dataclass
class ToolStatus:
    stream: str
    frames: int = 0
    counters: Counter[str] = field(default_factory=Counter)
    last: Survey | None = None
    surveys: int = 0
    qc_fail: int = 0
    rejected: int = 0
    shocks: int = 0
    alerts: int = 0
    live_tf_deg: float = float("nan")
    serial: str | None = None

    def line(self) -> str:
        name = self.stream or "tool"
        head = f"{name}" + (f" #{self.serial}" if self.serial else "")
        s = self.last
        if s is None:
            survey = "no station yet"
        else:
            survey = (
                f"st {s.station} {md_text(s)} inc {s.inc_deg:.2f} "
                f"azi {deg_text(s.azi_true_deg, 1)} true "
                f"tf {deg_text(s.gtf_deg, 1)} QC {s.qc or '-'}"
            )
            if s.solution != FULL:
                survey += f" ({s.solution})"
            if s.shot:
                survey += f" {shot_text(s)}"
            if s.drift is not None:
                nis = s.drift.nis
                survey += f" | drift {s.drift.status}" + (
                    f" NIS {nis:.1f}" if math.isfinite(nis) else ""
                )
        lost = sum(self.counters.get(k, 0) for k in LOST)
        bad = sum(v for k, v in self.counters.items() if k.split("[")[0] in BAD)
        live = f" | tf now {self.live_tf_deg:.0f}" if math.isfinite(self.live_tf_deg) else ""
        tail = f" | frames {self.frames} lost {lost} bad {bad}"
        if self.qc_fail or self.rejected:
            tail += f" | {self.qc_fail} QC fail, {self.rejected} rejected"
        if self.shocks or self.alerts:
            tail += f" | shocks {self.shocks} alerts {self.alerts}"
        return f"{head}: {survey}{live}{tail}"


class MonitorTerminal(Sink):
    """See the module docstring; also a raw tap (it counts frames per tool)."""

    def __init__(
        self,
        out: IO[str] | None = None,
        *,
        quiet: bool = False,
        prefix: str = "pipeline monitor",
        refresh_s: float = 0.5,
        log_every_s: float = 30.0,
        tty: bool | None = None,
    ) -> None:
        self.out = out or sys.stderr
        self.quiet = quiet
        self.prefix = prefix
        self.tty = self.out.isatty() if tty is None else tty
        self.refresh_s = refresh_s
        self.log_every_s = log_every_s
        self.tools: dict[str, ToolStatus] = {}
        self._drawn = 0  # status lines on screen below the log (TTY)
        # the status redrawn (TTY) or logged, at a quiet moment where it can (not on a frame)
        self._status_due = Periodic(refresh_s if self.tty else log_every_s)
        self._view = LiveViewSettings()

    def open(self, ctx: RunContext) -> None:
        self._view = ctx.live_view

    def _status(self, stream: str) -> ToolStatus:
        st = self.tools.get(stream)
        if st is None:
            st = self.tools[stream] = ToolStatus(stream)
        return st

    def record(self, items: list[Item]) -> None:
        for item in items:
            self._status(item.stream).frames += len(item) if isinstance(item, FrameBlock) else 1

    def write(self, batch: StreamBatch) -> None:
        st = self._status(batch.stream)
        st.counters.update(batch.counters)
        if batch.live is not None and len(batch.live):
            st.live_tf_deg = float(batch.live.attitude.gtf_deg[-1])
        for s in batch.surveys:
            if s.revision:
                continue
            st.last, st.surveys = s, st.surveys + 1
            st.qc_fail += bool(s.qc and s.qc != "pass")
            st.rejected += s.drift_status == "rejected"
        lines = [line for e in batch.events if (line := self._event(st, e)) is not None]
        if not self.quiet:
            self._emit(lines, self._status_due.overdue())

    def _event(self, st: ToolStatus, e: Event) -> str | None:
        """Count what the status shows of an event; its log line, if it has one."""
        if e.kind is EventKind.TOOL:
            serial = e.data.get("serial")
            if serial is not None:
                st.serial = str(serial)
        elif e.kind is EventKind.SHOCK:
            peak = e.data.get("peak_g") or 0
            if e.data.get("source") != "samples" and not peak > self._view.shock_event_g:
                return None  # a mud-pulse SHOCK frame of everyday vibration
            st.shocks += 1
        elif e.kind is EventKind.ALERT:
            st.alerts += 1
        if e.kind not in SHOWN:
            return None
        stream = f"[{e.stream}] " if e.stream else ""
        return f"{self.prefix}: {TAGS.get(e.kind, '')}{stream}{e.text}"

    def _emit(self, lines: list[str], status: bool) -> None:
        """The log ``lines``, and the status where it is due (``status``); on a terminal the
        status block is redrawn below any new line."""
        if self.tty:
            if lines or status:
                self._clear()
                for line in lines:
                    print(line, file=self.out)
                self._draw()
                self._status_due.done()
        else:
            for line in lines:
                print(line, file=self.out)
            if status:
                self._status_due.done()
                for st in self.tools.values():
                    print(f"{self.prefix}: status: {st.line()}", file=self.out)
        self.out.flush()

    def _clear(self) -> None:
        if self._drawn:
            self.out.write(f"\x1b[{self._drawn}F\x1b[J")  # up to the block's start, erase below
            self._drawn = 0

    def _draw(self) -> None:
        for st in self.tools.values():
            print(f"  {st.line()}"[:240], file=self.out)
        self._drawn = len(self.tools)

    def tick(self) -> None:
        if not self.quiet:
            self._emit([], self._status_due.at_quiet())

    def close(self, summary: RunSummary) -> None:
        if not self.quiet and self.tty:
            self._clear()
            self.out.flush()
