"""Surveys out to the rig (``--wits-out``): WITS record 07 per accepted survey (rig.md).

Accepted: QC passed and not rejected by the drift tracker. Each station is sent once, as it is
first surveyed (a later revision, the RTS pass at the end of a replay, is not sent again: the
rig has logged the station). Times go out as UTC date and time: the run's clock (``t0_s``)
plus the survey's time.
"""

from __future__ import annotations

from pipeline.messages import warn
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import RunSummary, StreamBatch, Survey
from pipeline.runtime.sinks.base import Sink
from transports.wits import SurveyValues, open_destination, survey_record


def accepted(s: Survey) -> bool:
    return s.qc == "pass" and s.drift_status != "rejected"


class WitsOutSink(Sink):
    """Record 07 to ``dest`` (``tcp:HOST:PORT`` or ``serial:DEVICE[:BAUD]``) per accepted survey."""

    def __init__(self, dest: str, command: str) -> None:
        self.dest = dest
        self.command = command
        self.link = open_destination(dest)
        self.sent: set[tuple[str, int]] = set()
        self._ctx = RunContext()
        self._broken = False

    def open(self, ctx: RunContext) -> None:
        self._ctx = ctx

    def write(self, batch: StreamBatch) -> None:
        for s in batch.surveys:
            if s.revision or s.key in self.sent or not accepted(s) or self._broken:
                continue
            t0 = self._ctx.t0_s or 0.0
            record = survey_record(
                SurveyValues(t0 + s.time_s, s.md_m, s.inc_deg, s.azi_true_deg, s.mtf_deg, s.gtf_deg)
            )
            try:
                self.link.send(record)
            except OSError as exc:  # the rig went away: the run goes on, said once
                self._broken = True
                warn(self.command, f"--wits-out {self.dest}: {exc}: no more surveys sent")
                continue
            self.sent.add(s.key)

    def close(self, summary: RunSummary) -> None:
        self.link.close()
