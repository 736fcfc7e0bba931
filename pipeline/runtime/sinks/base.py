"""Sinks: where a run's results go (survey CSV, the terminal, memory; MCAP in mcap_sink).

A sink is opened once with the run's context, sees every ``StreamBatch`` of every stream after
the stages (``write``), is poked while a live source is quiet (``tick``), and is closed with
the run's summary. Sinks hold no per-stream processing state of their own beyond what they
show or store; they must tolerate many streams at once (each batch names its stream).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Protocol

from pipeline.runtime.context import RunContext
from pipeline.runtime.records import RunSummary, StreamBatch
from transports.base import Item


class RawTap(Protocol):
    """Sees every raw item before anything decodes it (the MCAP recorder)."""

    def record(self, items: list[Item]) -> None: ...


class Sink(ABC):
    def open(self, ctx: RunContext) -> None:  # noqa: B027 - optional hook
        """Before the first batch."""

    @abstractmethod
    def write(self, batch: StreamBatch) -> None:
        """One stream's batch, after every stage."""

    def tick(self) -> None:  # noqa: B027
        """A live source was quiet for a while (refresh displays, flush files)."""

    def close(self, summary: RunSummary) -> None:  # noqa: B027
        """After the last batch, with the run's totals."""
