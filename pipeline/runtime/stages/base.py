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

After ``stations`` the runtime hands the later stages a batch one station at a time: station
detection cuts it (``Stage.split``, :func:`cut_at_stations`) so that each station comes with the
samples up to where it became known, and every later stage has done with it before the next one
comes (the doctor's judgement of a station sees what the drift tracker learnt from the one
before). So how the frames were batched never changes what a stage sees: a replay in blocks of
an hour goes through the stages as a live run does, sample by sample.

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

import numpy as np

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

    def split(self, batch: StreamBatch) -> list[StreamBatch]:
        """``batch`` as the later stages are to see it, once this stage has processed it: whole
        by default; station detection cuts it one station at a time (:func:`cut_at_stations`)."""
        return [batch]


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


def through(chain: Sequence[Stage], batch: StreamBatch, out: Callable[[StreamBatch], None]) -> None:
    """``batch`` through ``chain`` (``finish`` for the final batch, else ``process``), then to
    ``out``; where a stage cuts it (``split``), each piece through the rest of the chain and to
    ``out`` before the next."""
    for k, stage in enumerate(chain):
        if batch.final:
            stage.finish(batch)
        else:
            stage.process(batch)
        pieces = stage.split(batch)
        if len(pieces) != 1 or pieces[0] is not batch:
            for piece in pieces:
                through(chain[k + 1 :], piece, out)
            return
    out(batch)


def cut_at_stations(batch: StreamBatch, cuts: Sequence[int]) -> list[StreamBatch]:
    """``batch`` in pieces at its stations and its events, in the order a live run sees them.

    Station ``k`` of ``batch.stations`` (in that order) ends a piece, after the samples up to
    ``cuts[k]`` (exclusive; the cuts do not decrease): where it became known. An event already
    in the batch (a decoder's: a rate change, a tool's identity) starts a piece, before the
    samples from its time on, as it came before them from the source. Between the same samples
    they go by time (a station by its end: a stream of ready-made stations, mud-pulse, has no
    samples to place them by). The samples after the last mark go on in a last piece,
    left out when it would be empty and the batch is not the final one (the final piece carries
    ``final``). Problems, surveys and counters already in the batch go with the first piece.
    """
    samples = batch.samples
    t = samples.t_s
    marks = [(c, batch.stations[k].t_end_s, 0, k) for k, c in enumerate(cuts)]
    marks += [(int(np.searchsorted(t, e.t_s)), e.t_s, 1, k) for k, e in enumerate(batch.events)]
    marks.sort()
    pieces: list[StreamBatch] = []
    piece = StreamBatch(batch.stream)
    start = 0
    for cut, _, is_event, k in marks:
        if cut > start:
            piece.samples = samples.select(slice(start, cut))
            start = cut
            if is_event:
                pieces.append(piece)
                piece = StreamBatch(batch.stream)
        if is_event:
            piece.events.append(batch.events[k])
        else:
            piece.stations = [batch.stations[k]]
            pieces.append(piece)
            piece = StreamBatch(batch.stream)
    if start < len(samples):
        piece.samples = samples.select(slice(start, None))
    piece.final = batch.final
    if batch.final or not piece.empty or not pieces:
        pieces.append(piece)
    first = pieces[0]
    first.problems, first.surveys = list(batch.problems), list(batch.surveys)
    first.counters = dict(batch.counters)
    return pieces
