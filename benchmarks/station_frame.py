"""Where a station frame's time goes (issue 15): the monitor's whole pipeline fed in process,
one sample a time, and each stage's and sink's thread CPU time on the frames that complete a
station, against an ordinary frame's.

    python -m benchmarks.station_frame [--repeat N] [--profile]

The input is the latency rows' run (:func:`benchmarks.live_sender.latency_run`: 100 Hz, five
stations) through the monitor's pipeline as the latency rows build it (MCAP, survey CSV, rerun
to a file, the terminal quiet). A frame's cost is its ``Runtime.feed``; a stage's is its
``process`` less the stages it hands pieces on to, a sink's its ``write``. ``--profile`` adds
cProfile's top functions over the station frames alone. Prints a table on stdout; asserts
nothing (the timed rows are ``bench_monitor``'s).

Round 19, the base (b726bbc) and this tree run in turns (load 1.6 to 2.1, each the median of 8
station frames): a station frame 4.42 -> 3.55 ms of thread CPU. The drift stage 1.33 -> 0.87
(the stretch's circle taken by the tracker when the drilling ends; one station's measurement
and its derivatives in plain floats), the live view 0.44 -> 0.04 (a live station frame's
intervals reduced with the next batch), the bench survey 0.29 -> 0.17 (the survey maths of one
station in plain floats). As they were: station detection's close 0.92 (the still mask's
last windows and the station's mean and scatter), the MCAP sink 0.45, the survey CSV 0.16,
the doctor's alerts 0.13, QC 0.10, decoding and the runtime about 0.55. Ordinary frames p50
0.82 and p99 1.41 ms either way.

Round 20, at load 3.6 to 7 (so each figure the median of 4 station frames, in turns):

- What merged main added against the i19-station tip (4592ede: 3.46, 3.71, 3.51, 3.67,
  3.89, 3.52 ms): the merge before i19-frame (a8179ab) 3.97, 3.80, 3.54; i19-frame's (4b48360)
  4.06, 3.83, 3.85; main (a19d11b) 3.96, 3.86, 3.84, 3.63, 4.02. By part: the MCAP sink
  0.43-0.49 -> 0.55-0.64 (i19-frame's periods; its ordinary frames halved, 0.040 -> 0.020; no
  collector pass on any station frame), the drift stage 0.85-0.94 -> 0.92-1.05 (the pair's
  bookkeeping), station detection's ordinary frame 0.090 -> 0.111-0.119 (the one-pinned-channel
  test, 18 numpy operations a sample).
- This round's branch against main in turns: a station frame 4.45, 4.50, 5.06 -> 3.81, 3.84,
  3.65 ms; decoding and the runtime 0.74-0.88 -> 0.20-0.26 (the CAN decoder's one-sample path:
  every station frame of this run ends on a TOOL_ID); ordinary frames p50 0.90-0.98 ->
  0.50-0.54, p99 1.82-2.21 -> 1.20-1.34; station detection's ordinary frame 0.12-0.14 ->
  0.11 (its close 0.95 -> 0.87 alone, in `estimators.core.stations`).
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import itertools
import pstats
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.bench_monitor import monitor_pipeline
from benchmarks.live_sender import latency_run
from pipeline.commands.monitor import MonitorPipeline
from pipeline.runtime.quiet_gc import freeze_start_up
from pipeline.runtime.sinks.base import Sink
from pipeline.runtime.stages.base import Stage
from pipeline.sim.can_outputs import run_frames
from transports.base import FrameBlock


def sample_blocks() -> list[FrameBlock]:
    """The latency run's CAN frames, one block a sample (ACC_RAW starts one, can.md)."""
    frames = run_frames(latency_run(), "")
    starts = [*np.flatnonzero(frames.can_id == frames.can_id[0]).tolist(), len(frames)]
    return [frames.select(slice(a, b)) for a, b in itertools.pairwise(starts)]


class _Clock:
    """Thread CPU time per name, with the time of what a stage calls inside it taken out."""

    def __init__(self) -> None:
        self.spent: dict[str, float] = defaultdict(float)
        self._stack: list[float] = []  # per open call: the time its callees took

    def _enter(self) -> float:
        self._stack.append(0.0)
        return time.thread_time()

    def _leave(self, name: str, t0: float) -> None:
        total = time.thread_time() - t0
        inner = self._stack.pop()
        self.spent[name] += total - inner
        if self._stack:
            self._stack[-1] += total

    @contextmanager
    def timing(self, name: str) -> Iterator[None]:
        t0 = self._enter()
        try:
            yield
        finally:
            self._leave(name, t0)

    @contextmanager
    def collections(self) -> Iterator[None]:
        """The garbage collector's passes timed too, each by its generation, and taken out of
        the stage or sink whose allocation set it off."""
        started: list[float] = []

        def callback(phase: str, info: dict[str, int]) -> None:
            if phase == "start":
                started.append(self._enter())
            elif started:
                self._leave(f"gc generation {info['generation']}", started.pop())

        gc.callbacks.append(callback)
        try:
            yield
        finally:
            gc.callbacks.remove(callback)


def _wrap(clock: _Clock, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def timed(*args: Any, **kwargs: Any) -> Any:
        with clock.timing(name):
            return fn(*args, **kwargs)

    return timed


def _instrument(pipe: MonitorPipeline, clock: _Clock) -> None:
    """Every stage class's ``process`` and every sink's ``write`` timed by ``clock``."""
    seen: set[type] = set()

    def stages(cls: type) -> Iterator[type]:
        sub: type
        for sub in cls.__subclasses__():
            yield sub
            yield from stages(sub)

    for cls in stages(Stage):
        if cls in seen or "process" not in cls.__dict__:
            continue
        seen.add(cls)
        setattr(cls, "process", _wrap(clock, f"stage {cls.__name__}", cls.__dict__["process"]))  # noqa: B010
    sinks: list[Sink] = pipe.runtime.sinks
    for sink in sinks:
        setattr(sink, "write", _wrap(clock, f"sink {type(sink).__name__}", sink.write))  # noqa: B010


def profile(repeat: int, with_cprofile: bool) -> str:
    """The table (and with ``with_cprofile`` cProfile's) over ``repeat`` runs."""
    blocks = sample_blocks()
    station_ms: list[float] = []
    other_ms: list[float] = []
    per_station: dict[str, list[float]] = defaultdict(list)
    per_other: dict[str, float] = defaultdict(float)
    kept: list[cProfile.Profile] = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            pipe = monitor_pipeline(Path(tmp))
            clock = _Clock()
            _instrument(pipe, clock)
            runtime = pipe.runtime
            freeze_start_up()  # as a live run's loop does first (QuietCollections)
            runtime.start()
            with clock.collections():
                for block in blocks:
                    before = dict(clock.spent)
                    n_surveys = len(runtime.summary.surveys)
                    prof = cProfile.Profile() if with_cprofile else None
                    if prof is not None:
                        prof.enable()
                    t0 = time.thread_time()
                    runtime.feed([block])
                    dt_ms = 1e3 * (time.thread_time() - t0)
                    if prof is not None:
                        prof.disable()
                    spent = {k: 1e3 * (v - before.get(k, 0.0)) for k, v in clock.spent.items()}
                    if len(runtime.summary.surveys) > n_surveys:
                        if prof is not None:
                            kept.append(prof)
                        station_ms.append(dt_ms)
                        for k, v in spent.items():
                            per_station[k].append(v)
                    else:
                        other_ms.append(dt_ms)
                        for k, v in spent.items():
                            per_other[k] += v
            runtime.finish()
    out = _table(station_ms, other_ms, per_station, per_other, len(other_ms))
    if kept:
        s = io.StringIO()
        pstats.Stats(*kept, stream=s).sort_stats("cumulative").print_stats(120)
        out.write(s.getvalue())
    return out.getvalue()


def _table(
    station_ms: list[float],
    other_ms: list[float],
    per_station: dict[str, list[float]],
    per_other: dict[str, float],
    n_other: int,
) -> io.StringIO:
    out = io.StringIO()
    st = np.array(station_ms)
    print(
        f"station frames: {st.size}, thread CPU ms: median {np.median(st):.2f}, "
        f"min {st.min():.2f}, max {st.max():.2f}; each: {' '.join(f'{v:.2f}' for v in st)}",
        file=out,
    )
    oth = np.array(other_ms)
    print(
        f"other frames: {oth.size}, thread CPU ms: p50 {np.percentile(oth, 50):.3f}, "
        f"p99 {np.percentile(oth, 99):.3f}",
        file=out,
    )
    head = (
        f"{'where':<36} {'station frame ms (median)':>26} {'(max)':>7} "
        f"{'other frame ms (mean)':>22}"
    )
    print(head, file=out)
    # a name first seen after some station frames (a collector's pass) took nothing on those
    each = {k: [*v, *[0.0] * (st.size - len(v))] for k, v in per_station.items()}
    names = sorted(each, key=lambda k: -float(np.median(each[k])))
    for k in names:
        print(
            f"{k:<36} {np.median(each[k]):>26.3f} {max(each[k]):>7.3f} "
            f"{per_other.get(k, 0.0) / n_other:>22.4f}",
            file=out,
        )
    accounted = sum(float(np.median(each[k])) for k in names)
    rest = float(np.median(st)) - accounted
    print(f"{'not in a stage or sink (decode, runtime)':<36} {rest:>26.3f}", file=out)
    return out


def main() -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.station_frame")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--profile", action="store_true")
    args = p.parse_args()
    print(profile(args.repeat, args.profile), end="")


if __name__ == "__main__":
    main()
