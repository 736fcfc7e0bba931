"""Station detection: static survey stations found in each stream's samples.

The stage cuts its batch at the stations (:func:`pipeline.runtime.stages.base.cut_at_stations`):
a station detected in the samples goes on with the samples up to the one that made it known
(``StationDetector.known_at``: the sample closing its run), a station that came ready-made from a
decoder (mud-pulse) with the samples up to its end, so the later stages take one at a time.
"""

from __future__ import annotations

import numpy as np

from estimators.core.stations import StationDetector, StationReading
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import StreamBatch, StreamState
from pipeline.runtime.stages.base import Stage, cut_at_stations


class StationDetection(Stage):
    """Static survey stations found in the stream's samples (estimators.core.stations)."""

    name = "stations"

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        self.detector = StationDetector(ctx.station_criteria, state.stream)
        self._cuts: list[int] = []  # where the batch just processed is cut, station by station

    def _add(self, batch: StreamBatch, found: list[StationReading], known_at: list[int]) -> None:
        """``found`` into the batch, each with where it became known; ``known_at`` per station."""
        t = batch.samples.t_s
        ready = [(s, int(np.searchsorted(t, s.t_end_s, side="right"))) for s in batch.stations]
        pairs = sorted([*ready, *zip(found, known_at, strict=True)], key=lambda p: p[0].t_mid_s)
        batch.stations = [s for s, _ in pairs]
        self._cuts = np.maximum.accumulate([c for _, c in pairs]).tolist() if pairs else []

    def process(self, batch: StreamBatch) -> None:
        found = self.detector.feed(batch.samples)
        self._add(batch, found, [k + 1 for k in self.detector.known_at])

    def finish(self, batch: StreamBatch) -> None:
        found = self.detector.feed(batch.samples)
        known = [k + 1 for k in self.detector.known_at]
        flushed = self.detector.flush()
        self._add(batch, found + flushed, known + [len(batch.samples)] * len(flushed))

    def split(self, batch: StreamBatch) -> list[StreamBatch]:
        return cut_at_stations(batch, self._cuts) if batch.stations or batch.events else [batch]
