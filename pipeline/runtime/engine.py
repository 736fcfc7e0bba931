"""The runtime: one code path for a live run and a replay.

    source transport --> raw taps (MCAP: recorded first, before anything can reject a frame)
                     --> decoder per (decoder key, stream)   [transports.decode registry]
                     --> stages per stream                   [stations, survey, qc, ...]
                     --> sinks                               [MCAP derived, CSV, terminal ...]

A live monitor and a replay differ only in their source (a bus that never ends, a file that
does) and their sinks. ``Runtime.feed`` is the push form (tests, embedding); ``Runtime.run``
pulls from a transport until it ends, a stop event is set, Ctrl-C, an idle timeout or a
duration. Every stream (tool) gets its own decoders and its own chain of stages; sinks see all
streams.

One station at a time: a stage may cut the batch it has processed (``Stage.split``); station
detection does, one piece per station (with the samples up to the one that made it known) and
the samples after the last station in a piece of their own, which goes on at once (a live view
must not wait for the next station). Each piece goes through the rest of the chain and into the
sinks before the next one, so a batch of an hour of frames is processed as a live run processes
it frame by frame, and what comes out never depends on how the source batched its frames.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Sequence

from pipeline.runtime.context import RunContext
from pipeline.runtime.quiet_gc import QuietCollections
from pipeline.runtime.records import RunSummary, StreamBatch, StreamState
from pipeline.runtime.reorder import ReorderBuffer
from pipeline.runtime.sinks.base import RawTap, Sink
from pipeline.runtime.stages.base import Stage, StageFactory, stage_columns, through
from pipeline.runtime.stages.chains import default_stages
from transports.base import FrameBlock, Item, RawFrame, Transport, item_time
from transports.decode import (
    Decoded,
    Decoder,
    EventKind,
    FrameProblem,
    decoder_for,
    decoder_key,
)
from transports.errors import TransportError
from transports.unparsed import CHANNEL as UNPARSED
from transports.wits import CHANNEL as DEPTH_CHANNEL

MAX_PROBLEMS_KEPT = 1000  # per run, in the summary (counters are never capped)


def coalesce(items: Iterable[Item]) -> list[Item]:
    """Consecutive CAN ``RawFrame`` objects of one stream joined into ``FrameBlock`` objects,
    so that recording and decoding see blocks whatever the source delivered."""
    out: list[Item] = []
    run: list[RawFrame] = []
    for item in items:
        if isinstance(item, RawFrame) and item.channel == "can":
            if run and run[-1].stream != item.stream:
                out.append(FrameBlock.from_frames(run))
                run = []
            run.append(item)
            continue
        if run:
            out.append(FrameBlock.from_frames(run))
            run = []
        out.append(item)
    if run:
        out.append(FrameBlock.from_frames(run))
    return out


def _depth_first(batch: list[Item]) -> list[Item]:
    """The rig's depth feed's lines of a batch ahead of the tool's frames, each in its order: a
    station found in the batch finds the depth at its time wherever the lines came (a feed beside
    a log brings a batch's lines after its frames, a loaded monitor records them late)."""
    depth = [item for item in batch if item.channel == DEPTH_CHANNEL]
    if not depth:
        return batch
    return depth + [item for item in batch if item.channel != DEPTH_CHANNEL]


class _Silence:
    """How long a live source has been quiet, told every ``every_s`` to ``on_quiet``."""

    def __init__(
        self, t_s: float, on_quiet: Callable[[float], None] | None, every_s: float
    ) -> None:
        self.last_data_s = t_s
        self.on_quiet = on_quiet
        self.every_s = every_s
        self.told = 0

    def data(self, t_s: float) -> None:
        self.last_data_s = t_s
        self.told = 0

    def quiet(self, t_s: float) -> float:
        """Seconds since the last data (or the start), after telling ``on_quiet`` if due."""
        quiet_s = t_s - self.last_data_s
        if self.on_quiet is not None and self.every_s > 0:
            due = int(quiet_s // self.every_s)
            if due > self.told:
                self.told = due
                self.on_quiet(due * self.every_s)
        return quiet_s


class Runtime:
    """Wires a source through decoders and per-stream stages into sinks.

    ``progress(summary)``, where given, is told how far the run has got after every batch fed
    and every wait of a live source that brought nothing: once per batch, never per frame, so
    that a progress line costs nothing a replay would notice.
    """

    def __init__(
        self,
        ctx: RunContext,
        stages: Sequence[StageFactory] | None = None,
        sinks: Sequence[Sink] = (),
        taps: Sequence[RawTap] = (),
        progress: Callable[[RunSummary], None] | None = None,
    ) -> None:
        self.ctx = ctx
        self.stages = list(default_stages() if stages is None else stages)
        self.sinks = list(sinks)
        self.taps = list(taps)
        self.progress = progress
        self.summary = RunSummary()
        self._decoders: dict[tuple[str, str], Decoder] = {}
        self._chains: dict[str, list[Stage]] = {}
        self._reorder: dict[tuple[str, str], ReorderBuffer] = {}
        self._started = False
        self._finished = False
        self._t_wall = 0.0
        ctx.survey_columns = stage_columns(self.stages)

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        if not self._started:
            self._started = True
            self._t_wall = time.perf_counter()
            for sink in self.sinks:
                sink.open(self.ctx)

    def finish(self) -> RunSummary:
        """End of input: decoders flushed, stages finished, sinks closed. Idempotent."""
        if self._finished:
            return self.summary
        self.start()
        self._finished = True
        try:
            for buf in self._reorder.values():
                self._process(buf.flush())
            for (_, stream), dec in list(self._decoders.items()):
                self._dispatch(stream, dec.flush())
            for stream, chain in self._chains.items():
                through(chain, StreamBatch(stream, final=True), self._deliver)
        finally:
            self.summary.wall_s = time.perf_counter() - self._t_wall
            self.summary.t0_s = self.ctx.t0_s
            for sink in self.sinks:
                sink.close(self.summary)
        return self.summary

    # --- push ------------------------------------------------------------------------------
    def feed(self, items: Sequence[Item]) -> None:
        """One batch of raw items from a source, in arrival order."""
        self.start()
        batch = coalesce(items)
        if not batch:
            return
        if self.ctx.t0_s is None:
            self.ctx.t0_s = item_time(batch[0])
        self.summary.t0_s = self.ctx.t0_s  # as it will end: how far a run has got, meanwhile
        for tap in self.taps:
            tap.record(batch)
        self.summary.items += len(batch)
        if self.ctx.reorder_s > 0:
            batch = self._reordered(batch)
        self._process(_depth_first(batch))
        self._tell()

    def _tell(self) -> None:
        if self.progress is not None:
            self.progress(self.summary)

    def _reordered(self, batch: list[Item]) -> list[Item]:
        """CAN blocks through their stream's reorder buffer; other items as they are."""
        out: list[Item] = []
        for item in batch:
            if not isinstance(item, FrameBlock):
                out.append(item)
                continue
            key = (item.channel, item.stream)
            buf = self._reorder.get(key)
            if buf is None:
                buf = self._reorder[key] = ReorderBuffer(self.ctx.reorder_s)
            late_before = buf.late
            out += buf.push(item)
            if buf.late > late_before:
                self._late(item, buf.late - late_before)
        return out

    def _late(self, block: FrameBlock, n: int) -> None:
        self._state(block.stream).counters["late"] += n
        t0 = self.ctx.t0_s or 0.0
        text = f"{n} frames more than {self.ctx.reorder_s:g} s out of order (left as they came)"
        if len(self.summary.problems) < MAX_PROBLEMS_KEPT:
            self.summary.problems.append(
                (block.stream, FrameProblem(block.t_first_s - t0, "late", text, -1))
            )

    def _process(self, batch: Sequence[Item]) -> None:
        """Counted, then decoded in runs of one decoder and stream."""
        group: list[RawFrame] = []
        group_key: tuple[str, str] | None = None
        for item in batch:
            if isinstance(item, FrameBlock):
                self.summary.frames += len(item)
                self.summary.t_last_s = float(item.t_s[-1])
                if group:
                    self._decode_frames(group_key, group)
                    group, group_key = [], None
                self._decode_block(item)
                continue
            if item.channel != UNPARSED:  # a bad line is counted as a problem, not a frame
                self.summary.frames += 1
            self.summary.t_last_s = item.t_s
            key = (decoder_key(item.channel) or f"?{item.channel}", item.stream)
            if group and key != group_key:
                self._decode_frames(group_key, group)
                group = []
            group.append(item)
            group_key = key
        if group:
            self._decode_frames(group_key, group)

    def _decoder(self, key: tuple[str, str], channel: str) -> Decoder | None:
        dec = self._decoders.get(key)
        if dec is None and not key[0].startswith("?"):
            assert self.ctx.t0_s is not None  # set by feed before anything is decoded
            dec = decoder_for(channel, key[1], t0_s=self.ctx.t0_s)
            if dec is not None:
                self._decoders[key] = dec
        return dec

    def _no_decoder(self, stream: str, channel: str, n: int) -> None:
        state = self._state(stream)
        state.counters[f"no_decoder[{channel}]"] += n

    def _decode_block(self, block: FrameBlock) -> None:
        key = (decoder_key(block.channel) or f"?{block.channel}", block.stream)
        dec = self._decoder(key, block.channel)
        if dec is None:
            self._no_decoder(block.stream, block.channel, len(block))
            return
        fast = getattr(dec, "decode_block", None)
        decoded = fast(block) if fast is not None else dec.decode(block.frames())
        self._dispatch(block.stream, decoded)

    def _decode_frames(self, key: tuple[str, str] | None, frames: list[RawFrame]) -> None:
        assert key is not None
        dec = self._decoder(key, frames[0].channel)
        if dec is None:
            self._no_decoder(frames[0].stream, frames[0].channel, len(frames))
            return
        self._dispatch(frames[0].stream, dec.decode(frames))

    # --- per stream ------------------------------------------------------------------------
    def _state(self, stream: str) -> StreamState:
        state = self.summary.streams.get(stream)
        if state is None:
            state = self.summary.streams[stream] = StreamState(stream)
        return state

    def _chain(self, stream: str) -> list[Stage]:
        chain = self._chains.get(stream)
        if chain is None:
            state = self._state(stream)
            chain = self._chains[stream] = [f(self.ctx, state) for f in self.stages]
        return chain

    def _dispatch(self, stream: str, decoded: Decoded) -> None:
        """A decoder's output (on the run's time base already) through the stream's stages.

        The rig's depth feed is not a tool: its readings and problems go to the run's depth
        track (``ctx.depth.track``), where every tool's depth stage finds them (and reports the
        problems); it has no stream state, no chain and no batch of its own.
        """
        if decoded.depths is not None:
            depth = self.ctx.depth
            depth.track.add(
                decoded.depths,
                decoded.problems,
                utc_offset_h=depth.utc_offset_h,
                feet=depth.feet,
            )
            return
        batch = StreamBatch(
            stream,
            decoded.samples,
            list(decoded.stations),
            events=list(decoded.events),
            problems=list(decoded.problems),
            counters=dict(decoded.counters),
        )
        state = self._state(stream)
        state.counters.update(decoded.counters)
        if decoded.tool is not None:
            state.tool = decoded.tool
        through(self._chain(stream), batch, self._deliver)

    def _deliver(self, batch: StreamBatch) -> None:
        room = MAX_PROBLEMS_KEPT - len(self.summary.problems)
        if room > 0:
            self.summary.problems += [(batch.stream, p) for p in batch.problems[:room]]
        for sv in batch.surveys:
            self.summary.surveys[sv.key] = sv
        self.summary.events += [e for e in batch.events if e.kind is not EventKind.SURVEY]
        for sink in self.sinks:
            sink.write(batch)

    # --- pull ------------------------------------------------------------------------------
    def run(
        self,
        source: Transport,
        stop: threading.Event | None = None,
        *,
        max_frames: int = 65536,
        poll_s: float = 0.2,
        idle_timeout_s: float | None = None,
        duration_s: float | None = None,
        on_quiet: Callable[[float], None] | None = None,
        quiet_every_s: float = 10.0,
    ) -> RunSummary:
        """Pull from ``source`` until it ends (or stop / Ctrl-C / idle / duration), then finish.

        ``idle_timeout_s`` ends a live run that has been quiet that long, counted from the start
        when no frame ever came (an adapter on a dead bus must not record forever).
        ``on_quiet(s)`` is told every ``quiet_every_s`` of silence how long it has lasted. A
        live source (``ctx.live``) that fails while running (an adapter unplugged) ends the run
        like the end of input, with ``summary.source_error`` saying why: what came before is
        kept.
        Sinks are closed whatever happens, so a recording is always left readable. A live
        run's full garbage collections are made at its quiet moments, after the sinks' work
        (:class:`~pipeline.runtime.quiet_gc.QuietCollections`).
        """
        self.start()
        t_start = time.monotonic()
        silence = _Silence(t_start, on_quiet, quiet_every_s)
        collections = QuietCollections(self.ctx.live)
        try:
            with collections:
                while not (stop is not None and stop.is_set()):
                    try:
                        items = source.receive_batch(max_frames, poll_s)
                    except TransportError as exc:
                        if not self.ctx.live:  # a file that fails is the caller's error to report
                            raise
                        self.summary.source_error = str(exc)
                        break
                    now = time.monotonic()
                    if items:
                        silence.data(now)
                        self.feed(items)
                        collections.after_frames()
                    elif source.at_end:
                        break
                    else:
                        for sink in self.sinks:
                            sink.tick()
                        collections.at_quiet()
                        self._tell()
                        quiet_s = silence.quiet(now)
                        if idle_timeout_s is not None and quiet_s > idle_timeout_s:
                            break
                    if duration_s is not None and now - t_start >= duration_s:
                        break
        except KeyboardInterrupt:
            pass
        except BaseException:
            self.summary.failed = True
            raise
        finally:
            self.finish()
        return self.summary
