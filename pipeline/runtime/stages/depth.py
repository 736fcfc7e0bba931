"""Measured depth: every survey's ``md_m`` and where it came from (``md_source``).

The tool knows no depth. With the rig's depth feed (``--depth``, rig.md) a survey's MD is the
bit depth at the station's mid-time, interpolated in the run's
:class:`~pipeline.runtime.depth_track.DepthTrack`, less the sensor offset, ``wits``; where no
reading is within 60 s of that time, ``md_m`` is empty and a warning says so (never a made-up
value). A survey waits here until the feed has passed its mid-time (a live feed and a
recording's interleaving bring the depth a little after the tool's frames), or until the tool's
own time is 60 s past it while the feed has been silent for a while (``SILENT_S``, wall clock),
or the end of input. Without a feed the course-length estimate of
:class:`~pipeline.runtime.context.WellDepth` stands in, labelled ``estimated``.
"""

from __future__ import annotations

import dataclasses
import math

from pipeline.runtime.context import RunContext
from pipeline.runtime.depth_track import NEAR_S
from pipeline.runtime.records import StreamBatch, StreamState, Survey
from pipeline.runtime.stages.base import Stage
from transports.decode import Event, EventKind


class MeasuredDepth(Stage):
    """Every survey's measured depth: from the rig's depth feed where the run has one
    (``wits``), else station k at ``md_start_m + k * course_m`` (``estimated``)."""

    name = "depth"

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        self._held: list[Survey] = []
        self._t_tool_s = -math.inf  # the latest tool time seen on this stream

    def process(self, batch: StreamBatch) -> None:
        depth = self.ctx.depth
        if not depth.fed:
            batch.surveys[:] = [
                dataclasses.replace(s, md_m=depth.md_m(s.station), md_source="estimated")
                for s in batch.surveys
            ]
            return
        self._report_feed(batch)
        if len(batch.samples):
            self._t_tool_s = max(self._t_tool_s, float(batch.samples.t_s[-1]))
        self._held += batch.surveys
        batch.surveys.clear()
        track = depth.track
        while self._held and (
            batch.final
            or track.last_t_s >= self._held[0].run_clock_s
            or (self._t_tool_s > self._held[0].run_clock_s + NEAR_S and track.silent)
        ):
            batch.surveys.append(self._with_depth(self._held.pop(0), batch))

    def _with_depth(self, s: Survey, batch: StreamBatch) -> Survey:
        md_m = self.ctx.depth.station_md_m(s.station, s.run_clock_s)
        if math.isnan(md_m) and s.revision == 0:
            batch.events.append(
                Event(
                    s.time_s,
                    EventKind.WARNING,
                    f"station {s.station}: no depth from {self._feed} within {NEAR_S:g} s "
                    f"of {s.time_s:.1f} s: md_m left empty",
                    s.stream,
                    {"station": s.station, "feed": self._feed},
                )
            )
        return dataclasses.replace(s, md_m=md_m, md_source="wits")

    @property
    def _feed(self) -> str:
        depth = self.ctx.depth
        return depth.feed or depth.recorded or "the recording's WITS feed"

    def _report_feed(self, batch: StreamBatch) -> None:
        """The depth feed's problems, each once a run, as warnings naming the line."""
        feed = self._feed
        for p in self.ctx.depth.track.unreported():
            batch.events.append(
                Event(
                    p.t_s,
                    EventKind.WARNING,
                    f"depth feed {feed}: {p.detail}",
                    self.state.stream,
                    {"feed": feed, "what": p.what, "line": p.index},
                )
            )
