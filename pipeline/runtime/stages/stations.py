"""Station detection: static survey stations found in each stream's samples."""

from __future__ import annotations

from estimators.core.stations import StationDetector, StationReading
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import StreamBatch, StreamState
from pipeline.runtime.stages.base import Stage


class StationDetection(Stage):
    """Static survey stations found in the stream's samples (estimators.core.stations)."""

    name = "stations"

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        self.detector = StationDetector(ctx.station_criteria, state.stream)

    def _add(self, batch: StreamBatch, found: list[StationReading]) -> None:
        if found:
            batch.stations = sorted(batch.stations + found, key=lambda s: s.t_mid_s)

    def process(self, batch: StreamBatch) -> None:
        self._add(batch, self.detector.feed(batch.samples))

    def finish(self, batch: StreamBatch) -> None:
        self._add(batch, self.detector.feed(batch.samples) + self.detector.flush())
