"""Replay throughput (issue 4): a full replay against a bare read of the same file.

One simulated 48-station run (drilling stretches, one jar impact: 171,780 samples, 532,320 CAN
frames) is written as a candump log; replaying it with ``--record`` gives the MCAP file. Rows:

- full replay of the CAN log (decode, stations, surveys, record) vs a bare python-can
  ``LogReader`` pass over the same log; and the whole process a user runs,
  ``pipeline replay run.log --cal cal_true.json --quiet`` (start-up, imports, the doctor's
  alerts, no field reference so no drift tracking), vs a bare ``python -c`` ``LogReader`` pass
  (import of python-can included), each the median of several fresh processes;
- full replay of the MCAP file (the same, re-recorded) vs a bare ``mcap`` ``iter_messages``
  pass over it; and without ``--record``;
- samples per second replayed from MCAP (goals: two million without ``--record``, within 2x of
  the bare pass; a million with it), against the bare pass's;
- the replay command (in-process, ``--quiet``) with stderr a terminal, so that its progress line
  is drawn, against the same with stderr not a terminal (goal: no slower, to noise).

A bare ``iter_messages`` pass over block-packed raw channels does nothing but decompress: the
goals are measured against that floor, on the same file. (A row that timed the bare pass over
another file, the same frames one message a frame, compared two files; it is gone.)

MCAP replay reads blocks as large as the runtime asks (65,536 frames: no 15 s cap since the
runtime takes every batch one station at a time); a block that takes a batch's frames ends it, so
the 48-station file is 11 blocks (it was 26: the frames a block's estimate left over went to a
small block of their own). The MCAP rows time ours and the bare pass in turns
(``best_of_pair``). Where the time goes (issue 15), CPU seconds of the replay without
``--record``, each part timed in one process, best of five (load 5 to 8; a profiler's figures
inflate the Python parts): 0.20 s in all against the bare pass's 0.12 to 0.13 (it was 0.24).
Reading the file 0.096: the walk over its records 0.054 (zstd 0.02 and CRC-32 0.01 of it; a
record's head and a message's fields are one ``struct`` call, its payload one slice), the hex
columns to arrays (``frame_json.decode_can_blocks``) 0.043 (0.057 before: a head matched with
the block's stream, channel and width written in, the columns placed once per frame count; what
is left is ``binascii`` and five separators checked a message); CAN decoding 0.040 (0.050 in 26
blocks), numpy's work on the frames; the stages (stations, surveys, QC) and the engine about
0.065. ``--record`` adds 0.17 s of CPU: zstd at level 3 and CRC-32 over the 25 MB of chunk
records 0.10 (on the writer's worker thread, ``transports.mcap.writer``: in parallel where a
core is free; the level is ``mcap``'s, whose bytes the files keep), the recorder writing the
8,361 raw messages as read 0.025 (0.030: their times taken at once, each straight to the
writer), the derived channels (``pipeline.runtime.sinks.mcap_record``) about 0.03, and the
file's fsync. The bare pass itself is 0.12 s of CPU for 171,780 samples (1.4e6 samples/s at
best), so the throughput goals (2e6, 1e6 with ``--record``) are beyond this machine whatever the
replay costs.
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path

import can
from mcap.reader import make_reader

from benchmarks.harness import Row, best_of, best_of_pair
from benchmarks.processes import median_wall_s, pipeline_command
from pipeline.cli import main
from pipeline.runtime import RunContext
from pipeline.runtime.replay import replay
from pipeline.sim import ImpactSpec, Scenario, simulate_run
from pipeline.sim.can_outputs import run_frames
from pipeline.sim.outputs import write_outputs
from transports.base import open_transport


def _replay(path: Path, cal: object, record: Path | None) -> int:
    ctx = RunContext(calibration=cal, source=str(path))  # type: ignore[arg-type]
    summary = replay(open_transport(str(path)), ctx, record=record)
    return summary.counter("samples")


class _Terminal(io.StringIO):
    """stderr as a terminal: the progress line is drawn (into memory, as fast as it can go)."""

    def isatty(self) -> bool:
        return True


def _replay_command(path: Path, cal_file: str, stderr: io.StringIO) -> None:
    with contextlib.redirect_stderr(stderr):
        code = main(["replay", str(path), "--cal", cal_file, "--quiet"])
    assert code == 0, stderr.getvalue()[-500:]


def _bare_log(path: Path) -> int:
    with can.LogReader(str(path)) as reader:
        return sum(1 for _ in reader)


BARE_LOG_PASS = "import can, sys; sum(1 for _ in can.LogReader(sys.argv[1]))"


def _bare_mcap(path: Path) -> int:
    with path.open("rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages())


def rows() -> Iterable[Row]:
    run = simulate_run(Scenario(impacts=(ImpactSpec(20),)))
    cal = run.tool.calibration()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_outputs(run, folder, ("can-log", "cal"))
        log = folder / "run.log"
        mcap = folder / "replay.mcap"
        samples = _replay(log, cal, mcap)
        frames = len(run_frames(run))
        label = f"{frames} frames, {samples} samples"

        ours = best_of(lambda: _replay(log, cal, folder / "again.mcap"), repeat=2)
        peer = best_of(lambda: _bare_log(log), repeat=2)
        yield Row(
            f"replay CAN log, record MCAP ({label})",
            ours,
            "python-can LogReader pass",
            peer,
            goal="<= 1.5",
        )
        cal_file = str(folder / "cal_true.json")
        with_line, without = best_of_pair(
            lambda: _replay_command(log, cal_file, _Terminal()),
            lambda: _replay_command(log, cal_file, io.StringIO()),
            repeat=4,
        )
        yield Row(
            "replay CAN log (the command, in-process), with its progress line on a terminal",
            with_line,
            "the same, stderr not a terminal",
            without,
            goal="<= 1.05",
        )
        yield Row(
            f"`pipeline replay run.log --cal cal_true.json --quiet`, whole process ({label})",
            median_wall_s(
                [*pipeline_command(), "replay", str(log), "--cal", cal_file, "--quiet"], repeat=3
            ),
            "python -c LogReader pass",
            median_wall_s([sys.executable, "-c", BARE_LOG_PASS, str(log)], repeat=3),
            goal="<= 1.5",
        )

        # each against the bare pass in turns: the ratio is what the goals read, and the load
        # from elsewhere on the machine then falls on both alike
        ours_plain, bare = best_of_pair(
            lambda: _replay(mcap, cal, None), lambda: _bare_mcap(mcap), repeat=6
        )
        ours_rec, bare_rec = best_of_pair(
            lambda: _replay(mcap, cal, folder / "again.mcap"), lambda: _bare_mcap(mcap), repeat=4
        )
        yield Row(
            f"replay MCAP, record MCAP ({label})",
            ours_rec,
            "mcap iter_messages pass",
            bare_rec,
            goal="none: its goal is the throughput row's (>= 1e6 samples/s)",
        )
        yield Row(
            f"replay MCAP, no record ({label})",
            ours_plain,
            "mcap iter_messages pass",
            bare,
            goal="<= 2",
        )
        yield Row(
            "replay MCAP throughput, no record",
            samples / ours_plain,
            "iter_messages pass, same file",
            samples / bare,
            unit="samples/s",
            goal=">= 2e6 samples/s",
            higher_is_better=True,
        )
        yield Row(
            "replay MCAP throughput, record MCAP",
            samples / ours_rec,
            "iter_messages pass, same file",
            samples / bare_rec,
            unit="samples/s",
            goal=">= 1e6 samples/s",
            higher_is_better=True,
        )
