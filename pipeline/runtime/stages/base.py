"""Stages: the per-stream steps between decoding and the sinks.

A stage is made once per stream (tool) by its factory, ``factory(ctx, state)``; a ``Stage``
subclass is its own factory. The runtime hands every ``StreamBatch`` of that stream through
the stages in order (``process``), and at the end of input one final, empty batch
(``finish``: flush what is held back, run offline passes, revise surveys). The default chain:

1. ``stations``: station detection on the samples (stations that came ready-made from a
   decoder, mud-pulse SURVEY frames, are already in the batch and pass through);
2. ``survey``: the bench calibration applied to every station: a ``Survey`` record each, its
   bench solution also its best estimate;
3. ``depth``: the measured depth of every survey (the rig's depth feed, or the estimate);
4. ``qc``: field QC of the best estimate against the references.

A drift tracker goes between ``survey`` and ``depth`` (``insert_before(stages, "depth", ...)``):
it replaces each survey's best estimate with its corrected solution, and may revise earlier
surveys in ``finish`` (an RTS pass) by adding them again with a higher ``revision``. Records
are frozen: a stage that changes one puts a ``dataclasses.replace`` of it in its place in
``batch.surveys``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import ClassVar

from pipeline.runtime.context import RunContext
from pipeline.runtime.records import StreamBatch, StreamState


class Stage(ABC):
    """One step of per-stream processing; one instance per stream."""

    name: ClassVar[str] = ""
    extra_columns: ClassVar[tuple[str, ...]] = ()  # survey CSV columns this stage adds

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        self.ctx = ctx
        self.state = state

    @abstractmethod
    def process(self, batch: StreamBatch) -> None:
        """Read what earlier stages put in ``batch``, add or correct what this stage knows."""

    def finish(self, batch: StreamBatch) -> None:
        """End of input (``batch.final``): flush held-back data; by default, ``process``.

        The final batch may carry what earlier stages flushed (the last station, its survey):
        a stage that overrides ``finish`` processes the batch too.
        """
        self.process(batch)


StageFactory = Callable[[RunContext, StreamState], Stage]


def stage_columns(stages: Sequence[StageFactory]) -> tuple[str, ...]:
    """The survey CSV columns a chain's stages add (``extra_columns``), each once, in order."""
    columns: list[str] = []
    for f in stages:
        columns += [c for c in getattr(f, "extra_columns", ()) if c not in columns]
    return tuple(columns)


def stage_name(factory: StageFactory) -> str:
    return str(getattr(factory, "name", "") or getattr(factory, "__name__", ""))


def insert_before(
    stages: Sequence[StageFactory], name: str, factory: StageFactory
) -> list[StageFactory]:
    """``stages`` with ``factory`` before the stage called ``name`` (at the end if none is)."""
    out = list(stages)
    names = [stage_name(s) for s in out]
    out.insert(names.index(name) if name in names else len(out), factory)
    return out


def insert_after(
    stages: Sequence[StageFactory], name: str, factory: StageFactory
) -> list[StageFactory]:
    out = list(stages)
    names = [stage_name(s) for s in out]
    out.insert(names.index(name) + 1 if name in names else len(out), factory)
    return out
