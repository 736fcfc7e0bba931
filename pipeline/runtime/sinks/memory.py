"""Everything of a run, per stream, in memory: for tests, the doctor, notebooks."""

from __future__ import annotations

from collections import defaultdict

from estimators.core.samples import Samples
from estimators.core.stations import StationReading
from pipeline.runtime.records import RunSummary, StreamBatch, Survey
from pipeline.runtime.sinks.base import Sink
from transports.decode import Event, FrameProblem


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
