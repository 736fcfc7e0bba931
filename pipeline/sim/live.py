"""The built-in simulated tool as a live source: its CAN frames played out in time (``sim``).

The run's samples become the frames the tool's firmware sends (``can_outputs.chunk_frames``, on
the rig logger's clock: midnight UTC of the scenario's date at t = 0), made a chunk of tool time
at a time as the run plays (one chunk in memory, whatever the run's length), and the source hands
them out as a bus would: a frame is released once ``speed`` times the wall time since the first one
has passed its tool time (``speed`` 1 is real time, 300 plays a five-hour run in a minute, 0 as
fast as the pipeline takes them). Blocks come out column-wise (``FrameBlock``), so the runtime
sees exactly what a recording of the same bus would give it.

Source spec ``sim[:KEY=VALUE&...]`` with keys ``stations``, ``seed``, ``serial``, ``speed``,
``station_s``, ``drill_s``, ``impact_after`` (comma-separated stations), ``no_drift``;
``pipeline monitor`` builds the source from its own flags instead.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from estimators.errors import InputError
from pipeline.sim.can_outputs import PLAY_CHUNK_S, STREAM, chunk_frames, run_frames
from pipeline.sim.run import RunPlan, SimulatedRun, plan_run
from pipeline.sim.scenario import ImpactSpec, Scenario
from transports.base import FrameBlock, Item, RawFrame, Transport, register
from transports.errors import TransportError

_EMPTY = FrameBlock.from_frames([])


class SimulatedSource(Transport):
    """The frames of one simulated run, released at ``speed`` times real time.

    ``run``: a :class:`RunPlan`, whose frames are made ``chunk_s`` of tool time at a time as
    they are played (memory flat in the run's length), or a whole :class:`SimulatedRun`.
    """

    scheme = "sim"

    def __init__(
        self,
        run: RunPlan | SimulatedRun,
        speed: float = 0.0,
        stream: str = STREAM,
        chunk_s: float = PLAY_CHUNK_S,
    ) -> None:
        if not speed >= 0:
            raise InputError(f"--speed {speed} must be 0 (as fast as possible) or positive")
        self.run = run
        self.speed = float(speed)
        self.stream = stream
        self._chunks: Iterator[FrameBlock] = (
            iter([run_frames(run, stream)])
            if isinstance(run, SimulatedRun)
            else chunk_frames(run, chunk_s, stream)
        )
        self._block = _EMPTY
        self._next = 0  # into the current chunk's block
        self._more = True  # chunks not yet made
        self._t_first: float | None = None
        self._t_out: float | None = None  # the last frame handed out
        self._wall0: float | None = None
        self._closed = False
        self._pending: list[RawFrame] = []
        self._load()

    def _load(self) -> None:
        """The next chunk's frames once the current chunk's are all out."""
        while self._more and self._next >= len(self._block):
            block = next(self._chunks, None)
            if block is None:
                self._more = False
                return
            self._block, self._next = block, 0
            if self._t_first is None and len(block):
                self._t_first = float(block.t_s[0])

    @property
    def frames(self) -> FrameBlock:
        """Every frame of the run as one block (a plan's are all made again: for checks)."""
        if isinstance(self.run, SimulatedRun):
            return run_frames(self.run, self.stream)
        return FrameBlock.concatenate(list(chunk_frames(self.run, stream=self.stream)))

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    def wall_time_of(self, t_s: float) -> float | None:
        """When (``time.monotonic``) the frame of tool time ``t_s`` is due, once started."""
        if self._wall0 is None or self.speed <= 0 or self._t_first is None:
            return None
        return self._wall0 + (t_s - self._t_first) / self.speed

    @property
    def started(self) -> bool:
        """Whether the first frame has been asked for (the run's wall clock has begun)."""
        return self._wall0 is not None

    def clock_s(self) -> float:
        """Now on the rig logger's clock (the frames' clock): what a logger beside the tool
        would stamp on something that arrives now (the simulated rig's WITS lines)."""
        if self._t_first is None:
            return 0.0
        if self._wall0 is None:
            return self._t_first
        if self.speed <= 0:  # as fast as possible: the last frame handed out
            return self._t_first if self._t_out is None else self._t_out
        return self._t_first + (time.monotonic() - self._wall0) * self.speed

    def _due(self, now: float) -> int:
        """How far into the current chunk the frames are due."""
        if self.speed <= 0:
            return len(self._block)
        assert self._wall0 is not None
        assert self._t_first is not None
        t_due = self._t_first + (now - self._wall0) * self.speed
        return int(np.searchsorted(self._block.t_s, t_due, side="right"))

    def receive_batch(self, max_frames: int = 4096, timeout_s: float | None = None) -> list[Item]:
        """The frames due now (at most ``max_frames``), waiting up to ``timeout_s`` for one."""
        self._load()
        if self._closed or self._next >= len(self._block):
            return []
        now = time.monotonic()
        if self._wall0 is None:
            self._wall0 = now
        deadline = now + (timeout_s or 0.0)
        while True:
            if self._due(now) > self._next:
                block = self._take_due(now, max(1, max_frames))
                self._t_out = float(block.t_s[-1])
                return [block]
            due = self.wall_time_of(float(self._block.t_s[self._next]))
            assert due is not None
            if due > deadline:
                time.sleep(max(0.0, deadline - now))
                return []
            time.sleep(max(0.0, due - now))
            now = time.monotonic()

    def _take_due(self, now: float, max_frames: int) -> FrameBlock:
        """The frames due at ``now``, at most ``max_frames``, as one block across chunks (the
        batches a whole run's frames would give)."""
        parts: list[FrameBlock] = []
        left = max_frames
        while left and self._next < len(self._block):
            end = min(self._due(now), self._next + left)
            if end <= self._next:
                break
            parts.append(self._block.select(slice(self._next, end)))
            left -= end - self._next
            self._next = end
            self._load()
        return parts[0] if len(parts) == 1 else FrameBlock.concatenate(parts)

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        if not self._pending:
            for item in self.receive_batch(256, timeout_s):
                if isinstance(item, FrameBlock):
                    self._pending += item.frames()
                else:
                    self._pending.append(item)
        return self._pending.pop(0) if self._pending else None

    @property
    def at_end(self) -> bool:
        done = not self._more and self._next >= len(self._block)
        return self._closed or (done and not self._pending)

    def close(self) -> None:
        self._closed = True


def parse_sim_spec(rest: str) -> tuple[Scenario, float]:
    """``KEY=VALUE&...`` of a ``sim:`` spec -> the scenario and the speed."""
    opts: dict[str, str] = {}
    for pair in filter(None, rest.split("&")):
        key, eq, value = pair.partition("=")
        if not eq or not key:
            raise TransportError(f"sim:{rest}: option {pair!r} is not KEY=VALUE")
        opts[key] = value
    known = {"stations", "seed", "serial", "speed", "station_s", "drill_s", "impact_after"}
    unknown = sorted(set(opts) - known - {"no_drift"})
    if unknown:
        raise TransportError(f"sim:{rest}: unknown option {unknown[0]!r} (known: {sorted(known)})")
    try:
        kw: dict[str, Any] = {}
        if "stations" in opts:
            kw["n_stations"] = int(opts["stations"])
        for key in ("seed", "serial"):
            if key in opts:
                kw[key] = int(opts[key])
        for key in ("station_s", "drill_s"):
            if key in opts:
                kw[key] = float(opts[key])
        if opts.get("impact_after"):
            kw["impacts"] = tuple(ImpactSpec(int(k)) for k in opts["impact_after"].split(","))
        speed = float(opts.get("speed", "0"))
    except ValueError as exc:
        raise TransportError(f"sim:{rest}: {exc}") from None
    sc = Scenario(**kw)
    if opts.get("no_drift", "false").lower() in ("", "1", "true", "yes"):
        sc = sc.without_drift()
    return sc, speed


@register("sim")
def _open(rest: str) -> SimulatedSource:
    scenario, speed = parse_sim_spec(rest)
    return SimulatedSource(plan_run(scenario), speed)
