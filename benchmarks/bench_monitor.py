"""`pipeline monitor` (issue 6): throughput with rerun logging on against off, live latency.

Rows:

- the default simulated run (48 stations, five hours, 171,780 samples at 10 Hz) through the
  whole monitor (every stage, MCAP, survey CSV, terminal) as fast as it goes, rerun logging
  to a ``.rrd`` on against off: the cost of the live view;
- live latency on loopback at 100 Hz input, a simulated tool sending in real time from another
  process: over slcan on a pseudo-terminal pair (what a USB-CAN adapter looks like), and as CAN
  blocks over Zenoh through a router (one block a sample). Latency is each frame's, from the
  moment the sender wrote it to the moment the monitor had it through every stage and every
  sink (rerun included), p50 and p99 over all frames; and from the frame that completed a
  station to its survey logged (the last station waits for the end of input and is left out);
  and the medium's share: frame sent to the monitor's source handing it over, nothing
  processed (10 s).
  The peer is the bare medium measured the same way in the
  same run: python-can's slcan ``recv`` alone, a plain Zenoh subscriber alone;
- the per-station numpy work (a drift tracker over the latency run's stations, the circle
  of a drilling stretch) with BLAS pinned to one thread (threadpoolctl) against its default
  thread count, in turns (the live loop does not pin: on this machine the two are within noise).

Where a frame's time goes (the latency run fed one sample a time in-process, CPU time per
stage, issue 15). Before: a frame that completed a station cost 37 to 54 ms, the rerun sink 12
to 33 (the survey's ~30 entities at some 90 us each in rerun 0.41, the path views), station
detection's close 12 (``still_mask`` over the station's samples, the run re-joined), the drift
stage 9 (the rotation circle fitted over the drilling stretch, the tracker's update), MCAP 6.
Now the rerun sink logs its queue every 0.5 s, never on the frame that completes a survey
(:mod:`pipeline.runtime.sinks.rerun_log`); the circle is fitted when the drilling ends; the
still mask is worked out as the run grows (:class:`estimators.core.stations.StillMask`).

Issue 15's round 18 profile (thread CPU time, load 4 to 8 on 2 shared cores): the station
frame 5.3 to 5.7 ms: drift stage 1.85 (the tracker's update 0.85, the stretch's circle taken
0.3), station detection's close 1.24, live attitude 0.76 (the frame also ends a 0.5 s interval
of the view), MCAP 0.69, the bench survey 0.41, the survey CSV 0.23, QC 0.12, alerts 0.10,
decoding and the runtime about 1. The three ``compute_surveys`` of a station are three
solutions (the bench calibration's, the tracked one's, the live view's samples), none a
repeat. An ordinary frame p50 0.93 ms, p99 2.6 ms; the slowest 1.5 % (2.3 ms and more) carry
the rerun sink's 0.5 s flush (1.6 ms), the still mask's step every 256 samples (0.7), a view
interval (0.3), the doctor's scan (0.24). A station's cost is some 700 numpy calls of a few
rows each: ``total``, ``dip_rad`` and the temperature powers without numpy's wrappers (norm,
cross, stack) took the tracker's update from 0.84 to 0.70 ms, the bench survey from 0.21 to
0.14 ms, a view interval from 0.39 to 0.31 ms (min of three A/B runs), to the bit. The media:
on slcan a gather waited out its 0.5 ms gap after a sample's AUX frame, 1 ms in fact (an
empty port's read blocks for the port's timeout); it now ends at the AUX frame: frame sent
to gather returned p50 3.74 -> 2.30 ms at load 10 (the bare ``recv`` 0.40 ms at load 7).
Zenoh's transport adds 0.3 ms at p50 to the bare subscriber (0.95 against 0.68 ms, load 8:
the callback's parse and the queue; zenoh-python's handler channels have no timed receive,
so the callback stays). A live source now hands over a quiet moment (nothing waiting) at most
every 0.4 s (``live_source.QUIET_S``), where the runtime ticks its sinks: rerun's flush falls
between frames, not on one. On a shared machine the bare medium's own p99 is several ms.
After all of it, at load 0.6 to 1.1 (the round's one quiet run): slcan every frame p50 1.86
and p99 19.6 ms (7.5 to 8.8 in three runs at load 2 to 3), station -> survey p99 7.79 ms, the
medium's share p50 0.51 ms (bare recv 0.27); Zenoh p50 1.50 and p99 4.24 ms, station ->
survey p99 5.40 ms, the medium's share p50 0.55 ms (bare subscriber 0.80); 4 surveys each.

Rerun's cost (issue 15: 1.16x a round before, 1.37x on the merged tree). The tree of the round
before (61cfab0) and the merged one, measured in turns on the same machine (load 7 to 9, best of
3 each, wall and CPU): the old tree 1.41x and 1.89x wall, 1.52x and 1.56x CPU; the merged tree
1.16x and 1.50x wall, 1.33x and 1.41x CPU. The old tree was no cheaper: on a shared machine the
ratio moves by more than the rise. What the sink paid for was the number of rerun calls, some 32
a survey (1,519 log calls and 48 ``send_columns`` in the run; under load a log call took 2 ms of
wall time), each a chunk to encode. Every survey's entities (the plots, the status document,
the events log, the well path's) now go with the live rows, one ``send_columns`` per entity
every ``flush_s``: 128 log calls in the run (the static styles and the plan), the
``send_columns`` one per entity and flush (70 to 140, by how many flushes the run took). On a
quiet machine (load 0.7 to 0.9, best of 4, in turns): rerun logging 1.27x and 1.25x wall
(1.28x and 1.27x CPU), its cost 0.22 s, against 1.27x and 1.28x (1.31x and 1.32x CPU), 0.29 s,
before.

Every frame (issue 15, round 19). The latency rows now time every stage, sink and raw tap of
each feed (:class:`StepClock`, some 20 pairs of clock reads a frame) and say where the time of
the slowest frame went (the medium; waiting for the loop, and for which step; its own feed,
its largest step and its CPU time: wall time beyond the CPU's went to other processes), and
what the slowest 1 % mostly waited for. The MCAP sink's 2 s flush used to land on a frame
(some 80 frames of the 140 s run carried 0.3 to 0.7 ms of it, load 3 to 6); it is now done at
the quiet moment before it is due (:mod:`pipeline.runtime.sinks.quiet`), as is the status
line, and a frame flushes only when none came in time. The live sample means appended a
one-sample batch to the open 10 s period by joining the period so far: 18.5 us a batch at
p50, 263 ms over the run at 100 Hz; now 3.6 us, 69 ms. The slowest frame of a run is its start
(the rerun recording's first write, 30 to 45 ms); after it, the slowest are a survey's rerun
flush, up to 37 ms of CPU at load 2, more than a 100 Hz sample's 10 ms. The medium: the
gather hands a frame over with its sample's AUX frame, the bare ``recv`` at once (0.42 against
0.17 ms at p50, quiet); python-can's ``recv`` on a reader thread of its own, with 1 ms of work
a batch standing in for the chain (load 6), handed frames over at p50 0.46 and 0.54 ms, p99 5.0
and 12.0 ms, against 0.60 and 0.49, 5.9 and 6.2 in the loop thread: no gain beyond the noise,
so the loop reads its bus itself. On a quiet machine (load 0.4 to 0.7): slcan every frame
p50 1.39 and p99 2.62 ms, station -> survey p99 4.95 ms; Zenoh p50 1.57 and p99 3.06 ms,
station -> survey 7.31 ms (4 surveys each); the slowest 1 % over Zenoh: 48 % their own feed
with no one step taking half of it, 40 % the medium (its share at p50 0.76 ms against the bare
subscriber's 0.61). Under load (2 to 7) every frame's p99 is 4 to 17 ms, mostly the medium's
and the machine's.

Quiet moments, round 20 (issue 15). The rerun sink's flush is scheduled by
:class:`~pipeline.runtime.sinks.quiet.Periodic`, as the MCAP flush is: at the last quiet moment
before its 0.5 s is due, on a frame only where none came in time (on a quiet machine both
trees flush at 347 quiet moments of a latency run and on its first frame or none: it is the
loaded machine, quiet moments late, that the schedule is for); its time columns are built
from int64 nanoseconds (a survey's flush 10.6 against 11.7 ms of CPU on average, in-process at
load 3; it stays more than a 100 Hz sample's 10 ms). A live run's older garbage collections are
made at its quiet moments (:mod:`pipeline.runtime.quiet_gc`): generation-1 passes on frames, 8 a run
at up to 4.7 ms (slcan, load 4), are now none; the full passes (none on a frame in either tree
once start-up is frozen) come at a quiet moment, one a run, 16 ms. `pipeline record` opens its
source with quiet moments too (:func:`pipeline.runtime.live_source.open_live`). In turns at load
0.5 to 0.7, this tree against the one before (a19d11b): slcan every frame p99 3.79 against
4.87 ms (the slowest 1 % waiting for the loop 13 against 18 %), Zenoh 4.09 against 4.22 ms;
p50 1.96 and 2.38 against 1.89 and 2.02 ms; station -> survey p99 9.14 and 8.44 against 8.38
and 9.53 ms; rerun logging on against off 1.25x both. The machine was slower than the round
before's (the tree before gave 2.67 to 3.55 ms then): the goal's misses are the frames' own
feeds now (50 to 68 % of the slowest 1 %, no one step), not the sinks' periodic work.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from threadpoolctl import ThreadpoolController

from benchmarks.harness import Row, best_of, best_of_pair
from benchmarks.live_sender import latency_run
from estimators.core.samples import FLOW
from estimators.core.stations import detect_stations
from estimators.drift.rotation_circle import rotation_reading
from estimators.drift.tracker import DriftTracker
from pipeline.commands.monitor import MonitorPipeline, build_pipeline
from pipeline.runtime import MonitorTerminal, RunContext, RunSummary, StreamBatch, WellDepth
from pipeline.runtime.live_source import open_live
from pipeline.runtime.sinks.base import Sink
from pipeline.runtime.sinks.rerun_log import RerunTarget
from pipeline.runtime.stages.base import Stage
from pipeline.runtime.tool_chains import CalibrationBook, ToolChain
from pipeline.sim import Scenario, SimulatedRun, simulate_run
from pipeline.sim.live import SimulatedSource
from pipeline.sim.run import scenario_reference
from transports.base import FrameBlock, Item
from transports.can.bus import CanBusTransport
from transports.zenoh.transport import ZenohTransport, open_session

ROOT = Path(__file__).resolve().parents[1]


# --- throughput ------------------------------------------------------------------------------
def _throughput(sim: SimulatedRun, folder: Path, rerun: bool) -> float:
    cal = sim.tool.calibration()
    ctx = RunContext(
        calibration=cal,
        reference=scenario_reference(sim.scenario),
        depth=WellDepth(md_start_m=500.0, course_m=30.0),
    )
    target = RerunTarget(rrd=lambda s: folder / "run.rrd") if rerun else None
    pipe = build_pipeline(
        ctx,
        CalibrationBook([("cal", cal)]),
        True,
        record=folder / "run.mcap",
        surveys=str(folder / "surveys.csv"),
        rerun=target,
        wall_clock_stamps=False,
        terminal=MonitorTerminal(quiet=True),
    )
    t0 = time.perf_counter()
    with SimulatedSource(sim, 0.0) as source:
        summary = pipe.runtime.run(source)
    assert len(summary.surveys) == 48
    return time.perf_counter() - t0


# --- latency ---------------------------------------------------------------------------------
class StepClock:
    """Wall time per step of the live loop: each stage's ``process``, each sink's ``write``
    and ``tick``, each raw tap's ``record`` (installed on their classes for the latency run
    only; a pair of clock reads a step, some 20 a frame)."""

    def __init__(self) -> None:
        self.steps: dict[str, float] = defaultdict(float)

    def take(self) -> dict[str, float]:
        out = dict(self.steps)
        self.steps.clear()
        return out

    def _timed(self, name: str, fn: Callable[..., None]) -> Callable[..., None]:
        steps = self.steps

        def step(*args: object) -> None:
            t0 = time.perf_counter()
            try:
                fn(*args)
            finally:
                steps[name] += time.perf_counter() - t0

        return step

    @contextmanager
    def installed(self) -> Iterator[StepClock]:
        classes = [*_subclasses(Stage), *_subclasses(Sink)]
        saved = [(c, m, c.__dict__[m]) for c in classes for m in _TIMED if m in c.__dict__]
        for cls, method, fn in saved:
            if cls not in (ToolChain, SentProbe):  # the tool's chain times its own stages
                setattr(cls, method, self._timed(f"{cls.__name__}.{method}", fn))
        try:
            yield self
        finally:
            for cls, method, fn in saved:
                setattr(cls, method, fn)


_TIMED = ("process", "write", "tick", "record")


def _subclasses(cls: type) -> Iterator[type]:
    subs: list[type] = cls.__subclasses__()
    for sub in subs:
        yield sub
        yield from _subclasses(sub)


@dataclass
class Feed:
    """One batch the runtime took in: its frames (by arrival order), when it was handed over
    and when every sink was done with it, where its time went, and where the loop's went
    between the feed before it and this one (its quiet moments' work)."""

    first: int
    end: int
    t_fed: float
    t_done: float = math.nan  # a feed that gave no sample yet is done with the next that does
    steps: dict[str, float] = field(default_factory=dict)
    t_free: float = 0.0  # when the loop was next free to take frames: after this feed and ticks
    cpu_s: float = 0.0  # the loop thread's CPU time in it (wall time beyond it: the machine's)
    cpu0_s: float = 0.0
    before: dict[str, float] = field(default_factory=dict)


class SentProbe(Sink):
    """Per feed (:class:`Feed`), with the step clock's figures: the first raw tap (when the
    feed was handed over) and the last sink (when every sink was done with it)."""

    def __init__(self, clock: StepClock) -> None:
        self.clock = clock
        self.count = 0
        self.feeds: list[Feed] = []
        # per survey: its station, the newest frame so far, when logged
        self.surveys: list[tuple[int, int, float]] = []
        self._ticks: dict[str, float] = {}  # the quiet moments' steps since the last feed
        self._unwritten = 0  # feeds from here on have not been written yet
        self._open = False  # the last feed's pieces are still being written (no quiet moment)

    def record(self, items: list[Item]) -> None:
        now = time.time()
        n = sum(len(i) if isinstance(i, FrameBlock) else 1 for i in items)
        feed = Feed(self.count, self.count + n, now, before=self._ticks)
        self._ticks = {}
        feed.cpu0_s = time.thread_time()
        self.feeds.append(feed)
        self._open = True
        self.count += n

    def write(self, batch: StreamBatch) -> None:
        if not self.feeds:
            return
        now = time.time()
        feed = self.feeds[-1]
        feed.t_free = now
        if self._open:  # its last piece's, once every piece is written
            feed.t_done = now
            feed.cpu_s = time.thread_time() - feed.cpu0_s
            _add_steps(feed.steps, self.clock.take())
        for waited in self.feeds[self._unwritten :]:
            waited.t_done = now
        self._unwritten = len(self.feeds)
        self.surveys += [(s.station, self.count - 1, now) for s in batch.surveys if s.revision == 0]

    def tick(self) -> None:
        """After every other sink's tick: what the quiet moment cost the loop. A feed not yet
        written waits for frames to come, not for the loop: it is left out (as the monitor's
        latency sink leaves it out), and so is what the end of input writes."""
        _add_steps(self._ticks, self.clock.take())
        if self.feeds:
            self.feeds[-1].t_free = time.time()
        self._unwritten = len(self.feeds)
        self._open = False

    def _written(self, sent: np.ndarray) -> list[Feed]:
        return [f for f in self.feeds if f.end <= len(sent) and not math.isnan(f.t_done)]

    def latencies(self, sent: np.ndarray) -> np.ndarray:
        out = [f.t_done - sent[f.first : f.end] for f in self._written(sent)]
        return np.concatenate(out) if out else np.zeros(0)

    def _why(self, feeds: list[Feed], k: int, i: int, sent: np.ndarray) -> tuple[str, str]:
        """Frame ``i`` of feed ``k``: what most of its time went to (for :meth:`tail`), and
        the whole account (medium, waiting for the loop and on what, its own feed)."""
        f, prev = feeds[k], feeds[k - 1] if k else None
        free = prev.t_free if prev is not None else sent[i]
        wait = max(0.0, free - sent[i])
        medium = f.t_fed - max(sent[i], free)
        own = f.t_done - f.t_fed
        busy = dict(prev.steps) if prev is not None else {}
        _add_steps(busy, f.before)
        most = max(
            (medium, "the medium"),
            (wait, "waiting for the loop" + _step_of(busy, wait)),
            (own, "its own feed" + _step_of(f.steps, own)),
        )
        text = (
            f"{1e3 * (f.t_done - sent[i]):.1f} ms, frame {i} ({sent[i] - sent[0]:.1f} s in): "
            f"medium {1e3 * medium:.1f}, waiting for the loop {1e3 * wait:.1f} "
            f"({_largest_text(busy)}), own feed of {f.end - f.first} frames "
            f"{1e3 * own:.1f} ({_largest_text(f.steps)}; CPU {1e3 * f.cpu_s:.1f} ms)"
        )
        return most[1], text

    def _frames(self, sent: np.ndarray) -> tuple[list[Feed], list[tuple[int, int]], np.ndarray]:
        feeds = self._written(sent)
        at = [(k, i) for k, f in enumerate(feeds) for i in range(f.first, f.end)]
        lag = np.array([feeds[k].t_done - sent[i] for k, i in at])
        return feeds, at, lag

    def worst(self, sent: np.ndarray) -> str:
        """Where the slowest frame's time went (:meth:`_why`)."""
        feeds, at, lag = self._frames(sent)
        if not at:
            return "no frame"
        k, i = at[int(np.argmax(lag))]
        return self._why(feeds, k, i, sent)[1]

    def tail(self, sent: np.ndarray, q: float = 99.0) -> str:
        """What the frames at or above the ``q`` th percentile mostly waited for, the three
        largest shares."""
        feeds, at, lag = self._frames(sent)
        if not at:
            return "no frame"
        slow = np.flatnonzero(lag >= np.percentile(lag, q))
        causes = Counter(self._why(feeds, *at[j], sent)[0] for j in slow)
        return ", ".join(f"{100 * n / slow.size:.0f} % {c}" for c, n in causes.most_common(3))


def _add_steps(into: dict[str, float], steps: dict[str, float]) -> None:
    for name, s in steps.items():
        into[name] = into.get(name, 0.0) + s


def _largest(steps: dict[str, float]) -> str:
    """The step that took longest, or ``nothing``."""
    return max(steps, key=steps.__getitem__) if steps else "nothing"


def _step_of(steps: dict[str, float], s: float) -> str:
    """``: STEP`` where one step took at least half of ``s``; else that none did (the time
    went to many steps, or to the machine: another process on the CPU)."""
    name = _largest(steps)
    return f": {name}" if steps and steps[name] >= s / 2 else ", no one step"


def _largest_text(steps: dict[str, float]) -> str:
    name = _largest(steps)
    return f"most in {name} {1e3 * steps[name]:.1f} ms" if steps else name


def _sender(kind: str, where: str, out: Path, seconds: float | None) -> subprocess.Popen[str]:
    args = [sys.executable, "-m", "benchmarks.live_sender", kind, where, str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [*args, *([str(seconds)] if seconds else [])], stdout=subprocess.PIPE, text=True, env=env
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "ready"
    return proc


def monitor_pipeline(folder: Path) -> MonitorPipeline:
    """The monitor's pipeline for the latency run's tool, every sink writing under ``folder``
    (the latency rows' and the probes' in ``benchmarks.station_*``)."""
    run = latency_run()
    cal = run.tool.calibration()
    ctx = RunContext(
        calibration=cal,
        reference=scenario_reference(run.scenario),
        live=True,
    )
    return build_pipeline(
        ctx,
        CalibrationBook([("cal", cal)]),
        True,
        record=folder / "live.mcap",
        surveys=str(folder / "live.csv"),
        rerun=RerunTarget(rrd=lambda s: folder / "live.rrd"),
        wall_clock_stamps=True,
        terminal=MonitorTerminal(quiet=True),
    )


def _monitor(folder: Path, clock: StepClock) -> tuple[MonitorPipeline, SentProbe]:
    """:func:`monitor_pipeline` with the probe first among the taps and last among the sinks."""
    pipe = monitor_pipeline(folder)
    probe = SentProbe(clock)
    pipe.runtime.taps.insert(0, probe)  # handed over: before the recording takes it
    pipe.runtime.sinks.append(probe)
    return pipe, probe


def live_spec(kind: str, pipeline_side: str) -> str:
    """The monitor's ``--source`` for the pipeline's end of the medium (``can``: slcan over the
    pty, ``zenoh``: the router's endpoint)."""
    if kind == "can":
        return f"can:slcan:{pipeline_side}?sleep_after_open=0"
    return f"zenoh:{pipeline_side}"


def monitored_run(
    kind: str, folder: Path, pipeline_side: str, tool_side: str, sent_file: Path
) -> tuple[RunSummary, SentProbe]:
    """The latency run sent in real time over an open medium, through the monitor with the
    probe; the sender's send times go to ``sent_file``."""
    source = open_live(live_spec(kind, pipeline_side))
    with StepClock().installed() as clock:
        pipe, probe = _monitor(folder, clock)
        sender = _sender(kind, _tool_spec(kind, tool_side), sent_file, None)
        with source:
            # the idle timeout counts from the start: the sender's start-up is inside it
            summary = pipe.runtime.run(source, idle_timeout_s=10.0, max_frames=65536, poll_s=0.1)
    sender.wait(timeout=60)
    return summary, probe


def _latency(kind: str, folder: Path) -> tuple[dict[str, float], str, str]:
    """Monitor and bare medium, frame sent to done, over one medium; where the slowest
    frame's time went and what the slowest 1 % waited for (:meth:`SentProbe.worst`, ``tail``)."""
    sent_file, bare_file = folder / f"{kind}-sent.npy", folder / f"{kind}-bare.npy"
    with _null_modem_process() if kind == "can" else _router() as (tool_side, pipeline_side):
        summary, probe = monitored_run(kind, folder, pipeline_side, tool_side, sent_file)
        sent = np.load(sent_file)
        frames = probe.latencies(sent)
        worst, tail = probe.worst(sent), probe.tail(sent)
        # the run's last station has no frame that completes it: the end of input does (the
        # idle timeout), in a piece of the final batch, so its survey is not a frame's latency
        last = max((st for st, _, _ in probe.surveys), default=-1)
        surveys = np.array([done - sent[i] for st, i, done in probe.surveys if st != last])
        assert summary.frames == len(sent), (summary.frames, len(sent))
        # the bare medium, 15 s of the same telemetry
        bare = _bare(kind, pipeline_side, tool_side, bare_file, sent_file)
        # the medium's share of the monitor's: its source alone, 10 s, nothing processed
        gathered = _gathered(
            kind, live_spec(kind, pipeline_side), tool_side, folder / f"{kind}-gather.npy"
        )
    return (
        {
            "gather_p50": float(np.percentile(gathered, 50)),
            "gather_p99": float(np.percentile(gathered, 99)),
            "p50": float(np.percentile(frames, 50)),
            "p99": float(np.percentile(frames, 99)),
            "max": float(frames.max()),
            "survey_p99": float(np.percentile(surveys, 99)) if surveys.size else float("nan"),
            "n_surveys": float(surveys.size),
            "bare_p50": float(np.percentile(bare, 50)),
            "bare_p99": float(np.percentile(bare, 99)),
            "bare_max": float(bare.max()),
        },
        worst,
        tail,
    )


def _gathered(kind: str, spec: str, tool_side: str, out: Path) -> np.ndarray:
    """Each frame's time from sent to the monitor's source handing it over (``open_live``'s
    gather, quiet moments and all), with no processing between two gathers."""
    source = open_live(spec)
    got: list[tuple[int, float]] = []  # frames so far, when handed over
    n = 0
    with source:
        sender = _sender(kind, _tool_spec(kind, tool_side), out, 10.0)
        last = time.monotonic()
        while time.monotonic() - last < 2.0:
            items = source.receive_batch(65536, 0.5)
            if items:
                n += sum(len(i) if isinstance(i, FrameBlock) else 1 for i in items)
                got.append((n, time.time()))
                last = time.monotonic()
        sender.wait(timeout=60)
    sent = np.asarray(np.load(out), dtype=np.float64)
    starts = [0, *(k for k, _ in got[:-1])]
    return np.concatenate(
        [t - sent[a:b] for a, (b, t) in zip(starts, got, strict=True) if b <= len(sent)]
    )


def _tool_spec(kind: str, tool_side: str) -> str:
    return f"slcan:{tool_side}?sleep_after_open=0" if kind == "can" else tool_side


@contextmanager
def _null_modem_process() -> Iterator[tuple[str, str]]:
    """The null modem relaying in a process of its own, as a USB adapter's serial line is
    outside the monitor (a relay thread in the monitor's process would wait for its GIL, up
    to the 5 ms switch interval a hop)."""
    code = (
        "import sys\nfrom transports.testing.null_modem import null_modem\n"
        "with null_modem() as ends:\n    print(*ends, flush=True)\n    sys.stdin.read()\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert proc.stdin is not None
    assert proc.stdout is not None
    tool_side, pipeline_side = proc.stdout.readline().split()
    try:
        yield tool_side, pipeline_side
    finally:
        proc.stdin.close()
        proc.wait(timeout=10)
        proc.stdout.close()


@contextmanager
def _router() -> Iterator[tuple[str, str]]:
    """A Zenoh router on loopback (what zenohd is); both sides connect to it."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    session = open_session(listen=[endpoint], mode="router")
    try:
        yield endpoint, endpoint
    finally:
        session.close()  # type: ignore[no-untyped-call]


def _bare(kind: str, pipeline_side: str, tool_side: str, out: Path, sent_file: Path) -> np.ndarray:
    got: list[float] = []
    if kind == "can":
        bus = CanBusTransport(f"slcan:{pipeline_side}?sleep_after_open=0")
        sender = _sender(kind, _tool_spec(kind, tool_side), out, 15.0)
        while True:
            msg = bus.bus.recv(timeout=2.0)
            if msg is None:
                break
            got.append(time.time())
        bus.close()
    else:
        z = ZenohTransport([pipeline_side])

        def on_sample(sample: object) -> None:
            got.append(time.time())

        z.open()
        assert z._session is not None
        sub = z._session.declare_subscriber("mwd/**", on_sample)
        sender = _sender(kind, _tool_spec(kind, tool_side), out, 15.0)
        sender.wait(timeout=60)
        time.sleep(1.0)
        sub.undeclare()  # type: ignore[no-untyped-call]
        z.close()
        sent = np.asarray(np.load(out), dtype=np.float64)
        # one sample a block: its frames share the publish time
        starts = np.flatnonzero(np.concatenate([[True], np.diff(sent) != 0]))
        return np.asarray(got, dtype=np.float64) - sent[starts][: len(got)]
    sender.wait(timeout=60)
    sent = np.asarray(np.load(out), dtype=np.float64)
    return np.asarray(got, dtype=np.float64) - sent[: len(got)]


# --- BLAS threads --------------------------------------------------------------------------
def _per_station_work() -> Callable[[], object]:
    """What a station costs in numpy (the latency run's stations through a fresh drift
    tracker, and the circle of a drilling stretch): small matrices, where BLAS threads may
    cost more than they give."""
    run = latency_run()
    cal, ref = run.tool.calibration(), scenario_reference(run.scenario)
    stations = detect_stations(run.samples)
    s = run.samples
    between = (s.t_s > stations[0].t_end_s) & (s.t_s < stations[1].t_start_s)
    drilling = s.select(between & ((s.status & FLOW) != 0))

    def work() -> None:
        tracker = DriftTracker(cal, ref)
        for station in stations:
            tracker.update(station)
        rotation_reading(drilling, cal)

    return work


def _blas_threads() -> tuple[float, float, int]:
    """Best time of the per-station work with BLAS on its default threads and pinned to one,
    in turns (the limit is entered once per turn, as a run would: entering it costs more than
    a station); and the default thread count."""
    work = _per_station_work()
    controller = ThreadpoolController()
    threads = max(
        (i.num_threads for i in controller.select(user_api="blas").lib_controllers), default=1
    )

    def pinned() -> None:
        with controller.limit(limits=1, user_api="blas"):
            for _ in range(20):
                work()

    def default() -> None:
        for _ in range(20):
            work()

    t_default, t_pinned = best_of_pair(default, pinned, repeat=5)
    return t_default / 20, t_pinned / 20, threads


def rows() -> Iterable[Row]:
    t_default, t_pinned, threads = _blas_threads()
    yield Row(
        "per-station numpy work (5 stations tracked, a rotation circle), BLAS pinned to 1 thread",
        t_pinned,
        f"BLAS on its default {threads} thread(s)",
        t_default,
        goal="< 1",
    )
    run = simulate_run(Scenario())
    samples = len(run.samples)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        on = best_of(lambda: _throughput(run, folder, True), repeat=3)
        off = best_of(lambda: _throughput(run, folder, False), repeat=3)
        yield Row(
            "monitor, 48-station simulated run at full speed, rerun logging on",
            on,
            "rerun logging off",
            off,
            goal="<= 1.3",
        )
        yield Row(
            "monitor throughput, rerun logging on, samples/s",
            samples / on,
            "rerun logging off",
            samples / off,
            unit="samples/s",
            higher_is_better=True,
        )
        for kind, label, peer in (
            ("can", "CAN slcan over a pty", "bare python-can slcan recv"),
            ("zenoh", "CAN blocks over Zenoh (router)", "bare Zenoh subscriber"),
        ):
            r, worst, tail = _latency(kind, folder)
            yield Row(
                f"live latency p50, {label}, 100 Hz: frame sent -> through every stage and sink",
                r["p50"],
                peer,
                r["bare_p50"],
                goal="",
            )
            yield Row(
                f"live latency p99, {label}, 100 Hz: frame sent -> through every stage and sink "
                f"(the slowest 1 %: {tail})",
                r["p99"],
                peer,
                r["bare_p99"],
                goal="< 3 ms",
            )
            yield Row(
                f"live latency max, {label}: the slowest frame, {worst}",
                r["max"],
                peer + " (max)",
                r["bare_max"],
                goal="none: the p99 row's goal; this row says what the slowest frame waited for",
            )
            yield Row(
                f"live latency p50, {label}, 100 Hz: frame sent -> the monitor's source hands "
                "it over (the medium's share, nothing processed)",
                r["gather_p50"],
                peer,
                r["bare_p50"],
                goal="",
            )
            yield Row(
                f"live latency p99, {label}: frame completing a station -> survey logged, "
                f"{int(r['n_surveys'])} surveys",
                r["survey_p99"],
                peer + " (p99)",
                r["bare_p99"],
                goal="< 5 ms",
            )
