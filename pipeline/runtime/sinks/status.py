"""The monitor's terminal: a line per survey, warning and alert, and a live status per tool.

On a terminal (stderr a TTY) the status block, one line per tool, is redrawn in place below the
log lines at most ``refresh_s`` apart; in a log file it is printed every ``log_every_s``
instead. A tool's status: last survey (station, inc, azi, toolface, QC), drift tracking (state
of the last station, NIS), live toolface, frames received, lost and bad, shocks and alerts.
``quiet``: nothing at all while running (the command prints its summary at the end).
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import IO

import numpy as np

from pipeline.runtime.records import RunSummary, StreamBatch, Survey
from pipeline.runtime.sinks.base import Sink
from pipeline.runtime.stages.live_attitude import AttitudeRows
from pipeline.runtime.summary_text import BAD_INPUT
from transports.base import FrameBlock, Item

LOST = ("seq_gap", "incomplete", "orphan", "mudpulse_invalid")
BAD = (*BAD_INPUT, "unknown_id", "mudpulse_problems")
SHOWN = ("survey", "warning", "alert", "tool", "rate", "shock")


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
                f"st {s.station} inc {s.inc_deg:.2f} azi {_deg(s.azi_deg)} tf {_deg(s.gtf_deg)} "
                f"QC {s.qc or '-'}"
            )
            if "drift" in s.extra:
                nis = s.extra.get("nis")
                survey += f" | drift {s.extra['drift']}" + (
                    f" NIS {nis:.1f}" if isinstance(nis, float) and np.isfinite(nis) else ""
                )
        lost = sum(self.counters.get(k, 0) for k in LOST)
        bad = sum(v for k, v in self.counters.items() if k.split("[")[0] in BAD)
        live = f" | tf now {self.live_tf_deg:.0f}" if np.isfinite(self.live_tf_deg) else ""
        tail = f" | frames {self.frames} lost {lost} bad {bad}"
        if self.qc_fail or self.rejected:
            tail += f" | {self.qc_fail} QC fail, {self.rejected} rejected"
        if self.shocks or self.alerts:
            tail += f" | shocks {self.shocks} alerts {self.alerts}"
        return f"{head}: {survey}{live}{tail}"


def _deg(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{x:.1f}"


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
        self._last_draw = 0.0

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
        rows = batch.extra.get("attitude")
        if isinstance(rows, AttitudeRows) and len(rows):
            st.live_tf_deg = float(rows.gtf_deg[-1])
        for s in batch.surveys:
            if s.revision:
                continue
            st.last, st.surveys = s, st.surveys + 1
            st.qc_fail += bool(s.qc and s.qc != "pass")
            st.rejected += s.extra.get("drift") == "rejected"
        lines = []
        for e in batch.events:
            if e.kind == "tool" and e.data.get("serial") is not None:
                st.serial = str(e.data["serial"])
            if e.kind == "shock" and (
                e.data.get("source") == "samples" or (e.data.get("peak_g") or 0) > 100
            ):
                st.shocks += 1
            elif e.kind == "shock":
                continue  # a mud-pulse SHOCK frame of everyday vibration
            if e.kind == "alert":
                st.alerts += 1
            if e.kind in SHOWN:
                stream = f"[{e.stream}] " if e.stream else ""
                tag = {"warning": "warning: ", "alert": "ALERT: "}.get(e.kind, "")
                lines.append(f"{self.prefix}: {tag}{stream}{e.text}")
        if not self.quiet:
            self._emit(lines)

    def _emit(self, lines: list[str]) -> None:
        now = time.monotonic()
        if self.tty:
            if lines or now - self._last_draw >= self.refresh_s:
                self._clear()
                for line in lines:
                    print(line, file=self.out)
                self._draw()
                self._last_draw = now
        else:
            for line in lines:
                print(line, file=self.out)
            if now - self._last_draw >= self.log_every_s:
                self._last_draw = now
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
            self._emit([])

    def close(self, summary: RunSummary) -> None:
        if not self.quiet and self.tty:
            self._clear()
            self.out.flush()
