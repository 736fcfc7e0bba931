"""The monitor's simulated tool generates as it plays (issue 15): memory flat in run length.

Rows:

- peak memory (RSS) of the whole process a user runs, ``pipeline monitor`` on the built-in
  simulated tool (``--stations N --station-s 20 --drill-s 40 --speed 0 --quiet``: short
  stations and stretches, played as fast as it goes, so that 400 stations take half a minute),
  400 stations (240,000 samples) against 48 (goal: within 1.2x);
- the same after an early impact (``--impact-after 5 --fault B:bias_jump:0.005``), the doctor's
  live watch judging from the sixth station on (goal: within 1.2x);
- the time to the run's first CAN frame, 400 stations at the scenario's own timings
  (1.4 M samples): planned and its first chunk made (``plan_run``, ``chunk_frames``), against
  what the monitor did before, the whole run made and encoded first (``simulate_run``,
  ``run_frames``) (goal: it falls).

What grows with the run in the monitor (in-process RSS at every 50th station of the 400-station
run above, and tracemalloc's growth from station 50 to 400; load 8 to 10):

- before: 260 MB at station 50, 319 MB at 400; without the rerun sink 243 and 264 MB;
- the doctor's live watch, 10.5 MB of samples: it kept 6 h of them (``ImpactWatch.keep_s``),
  the whole 6.7 h run, though a run without an impact never judges; now, until the first
  impact, only what a judgement would look at (:mod:`estimators.doctor.live_watch`);
- the drift tracker's history, 3 MB (the filter's step at every station and rotating
  stretch, kept for the RTS pass and the doctor's drift evidence: some 7 KB a station);
- rerun's native buffers, some 30 MB, given back when the recording is closed: the file
  sink's manifest of every chunk for the footer (9 MB less with ``write_footer=False``, which
  rerun 0.41 warns about on stderr for every file, so not used), and the well path each
  survey logs whole (3D path and stations with their labels, the plan view and the section:
  the run grows 29 MB instead of 57 without them);
- CAN decoding (4 MB): a feed's working arrays, not kept;
- after: 257 MB at station 50, 281 to 288 MB at 400; without the rerun sink 240 and 244 MB,
  flat; the process's peak (302 MB, sampled every 5 ms) comes while the simulated tool makes
  a chunk of its run.

The chunk does not set the peak (issue 15, load 7 to 8): made 30 s of tool time at a time
instead of 300, the row reads the same (400 against 48 stations: 306.8 / 258.4 and
306.2 / 255.1 MB, 1.187x and 1.200x, against 307.6 / 259.2 and 309.7 / 258.7 MB, 1.187x and
1.197x). In-process, RSS sampled every 5 ms: both runs peak at their end (the stages' finish and
rerun's close), and with the rerun sink's logging left out the peaks are 230 and 247 MB
(1.07x): of the 50 MB the 400-station run grows by, some 35 MB are rerun's. What the simulator
itself keeps that grows with the run (tracemalloc, 400 stations): the plan 1.2 MB (the stations'
truth, the 1 s thermal history) and the rig's WITS records, 0.8 MB when made whole, now made a
thousand at a time as they are sent (:func:`pipeline.sim.rig.iter_depth_records`); a chunk's
samples and frames add about 2 MB while it is made.

Rerun's part (issue 15, round 20; in-process peak RSS, load 5 to 8): 400 stations 312 MB with
the rerun sink, 250 MB with its logging left out (48 stations: 259 and 232). Of the 62 MB, the
well path logged whole at every survey 30 MB, the queue's batches and the Python side of the
view 18 MB, what rerun was sent the rest. Most of it was not rerun's own: pyarrow's default
memory pool (mimalloc) kept what the view's arrow arrays freed (the archetypes', the path's,
made anew at every survey and flush). From the system allocator (``RerunSink.open`` sets it)
the 400-station run peaks at 285 to 289 MB, the 48-station one at 256; the row reads 1.11x
(287.1 / 259.7 MB, load 6 to 7) against 1.18x (306.7 / 259.7) for the tree before, run in
turns. Rerun's batcher (``RERUN_FLUSH_TICK_SECS=0.02``, ``RERUN_FLUSH_NUM_BYTES=65536``:
316 MB) and the compaction at the end (``rerun rrd optimize``, a child process, which the row
counts: 99 MB at most) are not what grows; a served run's buffer is the viewer server's, in its
own process (``--server-memory-limit 25%``).

After an early impact (issue 15, the row above it): the live watch kept every sample from the
first impact on, up to 6 h of them (``keep_s``), since a judgement judged the stations and
rotating stretches since then; 400 against 48 stations read 321.9 / 263.1, 322.5 / 261.3 and
326.6 / 261.3 MB (1.22x, 1.23x, 1.25x, load 6 to 8). It now keeps, as they come, what a judgement
takes of the samples (:class:`estimators.doctor.diagnosis.SampleSummary`: each station's channel
statistics, each rotating stretch's swings, the stretches near each impact and the last ones,
the gaps) and lets the samples go after an impact as before it: 310.7 / 259.9, 310.2 / 258.8 and
306.2 / 258.8 MB (1.20x, 1.20x, 1.18x, same load). In three runs of this table (load 3 to 6)
it read 1.18x, 1.23x and 1.21x with the healthy row beside it at 1.19x, 1.20x and 1.205x; run in
turns, 400 stations read 310.8, 309.0 and 310.7 MB with the jar and 311.8, 312.7 and 310.3
without: an impact costs no memory now, and the row is at the limit the healthy run is at,
not clear of it (what grows is the healthy run's: rerun's buffers above). What the
watch holds at the end of the run (tracemalloc, the same run fed in 1 s blocks): 0.42 MB at 48
stations and 1.72 MB at 400 (some 3.7 KB a station: its channel statistics and spectrum, its
stretch's swings), against 2.32 and 16.2 MB before.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

from benchmarks.harness import Row
from benchmarks.processes import pipeline_command
from pipeline.sim import ImpactSpec, Scenario, plan_run, simulate_run
from pipeline.sim.can_outputs import chunk_frames, run_frames

SHORT, LONG = 48, 400
PLAY = ("--station-s", "20", "--drill-s", "40", "--speed", "0", "--quiet")
# a jar after the sixth station, B's bias changed by it: the doctor's live watch judges from then on
EARLY_IMPACT = ("--impact-after", "5", "--fault", "B:bias_jump:0.005")

# the child's peak RSS (KiB on Linux), as its parent sees it once it has ended
_PEAK_RSS = (
    "import resource, subprocess, sys; "
    "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL, "
    "stderr=subprocess.DEVNULL); "
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
)


def _monitor_peak_rss_mb(n_stations: int, folder: Path, extra: Sequence[str] = ()) -> float:
    argv = [*pipeline_command(), "monitor", "--stations", str(n_stations), *PLAY, *extra]
    out = subprocess.run(
        [sys.executable, "-c", _PEAK_RSS, *argv, "--out", str(folder / f"m{n_stations}")],
        check=True,
        capture_output=True,
        text=True,
    )
    return int(out.stdout.strip()) / 1024.0


def _first_frame_s(sc: Scenario, chunked: bool) -> float:
    t0 = time.perf_counter()
    if chunked:
        next(chunk_frames(plan_run(sc)))
    else:
        run_frames(simulate_run(sc))
    return time.perf_counter() - t0


def rows() -> Iterable[Row]:
    with tempfile.TemporaryDirectory() as tmp:
        yield Row(
            f"`pipeline monitor` (simulated tool) peak RSS, {LONG} stations",
            _monitor_peak_rss_mb(LONG, Path(tmp)),
            f"the same, {SHORT} stations",
            _monitor_peak_rss_mb(SHORT, Path(tmp)),
            unit="MB",
            goal="<= 1.2",
        )
    with tempfile.TemporaryDirectory() as tmp:
        yield Row(
            f"`pipeline monitor` (simulated tool) peak RSS, {LONG} stations, a jar after the "
            "sixth (the doctor judging from then on)",
            _monitor_peak_rss_mb(LONG, Path(tmp), EARLY_IMPACT),
            f"the same, {SHORT} stations",
            _monitor_peak_rss_mb(SHORT, Path(tmp), EARLY_IMPACT),
            unit="MB",
            goal="<= 1.2",
        )
    sc = Scenario(n_stations=LONG, impacts=(ImpactSpec(20),))
    _first_frame_s(Scenario(n_stations=4), chunked=True)  # imports, not the run's time
    yield Row(
        f"simulated tool: time to the first CAN frame, {LONG} stations, made as it plays",
        min(_first_frame_s(sc, chunked=True) for _ in range(3)),
        "the whole run made and encoded first",
        _first_frame_s(sc, chunked=False),
        goal="< 1 (falls)",
    )
