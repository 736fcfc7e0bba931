"""End-to-end latency of a live run: from a frame's stamp to the survey (or batch) logged.

A :class:`LatencyProbe` is a raw tap and the last sink. As a tap it notes, per stream, the
newest frame stamp of each batch the runtime takes in: the frame's own time when the source
stamps frames on the wall clock (a live CAN bus: python-can's receive time; Zenoh: the
publisher's timestamp, so the transport is inside the measurement), else the moment the runtime
took the batch (the simulated tool, whose stamps are tool time). As the last sink it measures,
when a batch of that stream has been through every stage and every other sink (rerun included):

- ``batch``: now minus that stamp, for every batch (what a frame waits before it is shown);
- ``survey``: the same for each new survey (the frame that completed a station, to the survey
  logged): the figure a driller feels.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np

from pipeline.runtime.records import StreamBatch
from pipeline.runtime.sinks.base import Sink
from transports.base import FrameBlock, Item

MAX_KEPT = 200_000  # per kind: enough for percentiles, bounded for a run of days


class LatencyProbe(Sink):
    """See the module docstring. ``wall_clock_stamps``: frames carry ``time.time()`` stamps."""

    def __init__(self, wall_clock_stamps: bool) -> None:
        self.wall_clock_stamps = wall_clock_stamps
        self._origin: dict[str, float] = {}
        self._fresh: set[str] = set()  # streams with frames since the source was last quiet
        self.batch_s: dict[str, list[float]] = defaultdict(list)
        self.survey_s: dict[str, list[float]] = defaultdict(list)

    # raw tap
    def record(self, items: list[Item]) -> None:
        now = time.time()
        for item in items:
            if self.wall_clock_stamps:
                t = float(item.t_s[-1]) if isinstance(item, FrameBlock) else item.t_s
            else:
                t = now
            prev = self._origin.get(item.stream)
            self._origin[item.stream] = t if prev is None else max(prev, t)
            self._fresh.add(item.stream)

    def tick(self) -> None:
        """The source is quiet: what is written from now on (the decoders' and stages' flush
        at the end of input, after an idle timeout) was not waiting for a frame."""
        self._fresh.clear()

    def write(self, batch: StreamBatch) -> None:
        origin = self._origin.get(batch.stream)
        if origin is None or batch.final or batch.stream not in self._fresh:
            return
        lag = time.time() - origin
        kept = self.batch_s[batch.stream]
        if len(kept) < MAX_KEPT:
            kept.append(lag)
        for s in batch.surveys:
            if s.revision == 0 and len(self.survey_s[batch.stream]) < MAX_KEPT:
                self.survey_s[batch.stream].append(lag)

    def percentiles(self, kind: str = "survey", stream: str | None = None) -> dict[str, float]:
        """``n``, ``p50_ms``, ``p99_ms``, ``max_ms`` over one stream or all of them."""
        source = self.survey_s if kind == "survey" else self.batch_s
        values = [v for k, vs in source.items() if stream is None or k == stream for v in vs]
        if not values:
            return {"n": 0.0}
        a = 1e3 * np.asarray(values)
        return {
            "n": float(a.size),
            "p50_ms": float(np.percentile(a, 50)),
            "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()),
        }

    def text(self) -> str:
        """``survey latency p50 3.1 ms, p99 8.0 ms (n 48); batches p50 ...`` or ''."""
        parts = []
        for kind, label in (("survey", "frame to survey logged"), ("batch", "frame to shown")):
            p = self.percentiles(kind)
            if p["n"]:
                parts.append(
                    f"{label}: p50 {p['p50_ms']:.1f} ms, p99 {p['p99_ms']:.1f} ms, "
                    f"max {p['max_ms']:.1f} ms (n {int(p['n'])})"
                )
        return "; ".join(parts)
