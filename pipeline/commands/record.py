"""`pipeline record`: record a live source to MCAP (raw first), surveying it on the way."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from estimators.core.reference import Tolerances
from estimators.core.stations import StationCriteria
from pipeline.cliargs import (
    MIN_INC_HELP,
    add_depth_args,
    add_live_stop_args,
    add_reference_args,
    reference_from_args,
)
from pipeline.files.calibration_file import load_calibration
from pipeline.files.outputs import refuse_overwrite
from pipeline.messages import info, warn
from pipeline.progress import ProgressLine, progress_line

if TYPE_CHECKING:
    from pipeline.runtime import RunSummary
    from pipeline.runtime.sinks.base import Sink
    from pipeline.runtime.stages.base import StageFactory

BAD_INPUT = 2
SOURCE_FAILED = 1  # the source failed while recording (an adapter unplugged): the file is whole
COMMAND = "record"


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "record",
        help="record a live source (CAN bus ...) to MCAP, surveying it with --cal",
        description="Record a live source to MCAP: every raw frame first, as it arrives, then "
        "samples, stations and (with --cal) surveys beside it. The file is flushed every "
        "--flush-s seconds, so a crash loses at most that much. Stops on Ctrl-C, after "
        "--duration, or after --idle-timeout seconds without frames. Exit 0; 1 the source "
        "failed while recording (an adapter unplugged: what came before is recorded, the file "
        "closed); 2 bad input.",
    )
    p.add_argument("source", metavar="SRC", help="can:INTERFACE:CHANNEL (cli.md), memory:NAME ...")
    p.add_argument(
        "-o", "--out", required=True, type=Path, metavar="OUT.mcap", help="the recording"
    )
    p.add_argument("--cal", type=Path, metavar="CAL.json", help="survey the stations with it")
    p.add_argument("--surveys", metavar="OUT.csv", help="survey rows, as they come (needs --cal)")
    add_live_stop_args(p)
    p.add_argument(
        "--witsml",
        type=Path,
        metavar="OUT.xml",
        help="the surveys as a WITSML 2.1 Trajectory (rig.md), written at the end (needs --cal)",
    )
    p.add_argument(
        "--flush-s",
        type=float,
        default=2.0,
        metavar="S",
        help="write the file out every S s of wall time: a crash loses at most that (default 2)",
    )
    p.add_argument("--min-inc", type=float, default=0.05, metavar="DEG", help=MIN_INC_HELP)
    p.add_argument("--quiet", action="store_true", help="no line per survey, no progress line")
    add_depth_args(p)
    add_reference_args(p)
    return p


def run(args: argparse.Namespace) -> int:
    # the runtime (scipy, filterpy, the recorder) and the bus are imported when a recording
    # runs, not for the parser: `pipeline record --help` starts in a fraction of a second
    from pipeline.runtime import (  # noqa: PLC0415
        McapSink,
        RunContext,
        Runtime,
        SurveyCsvSink,
        TerminalSink,
        WellDepth,
        open_live,
        open_rig,
    )
    from pipeline.runtime.stages.chains import default_stages  # noqa: PLC0415
    from pipeline.runtime.stages.stations import StationDetection  # noqa: PLC0415
    from pipeline.runtime.summary_text import count_text  # noqa: PLC0415

    # written in place as it records (flushed every --flush-s), so never over an input
    refuse_overwrite(
        [("--cal", args.cal), ("--depth", args.depth)],
        [("-o", args.out), ("--surveys", args.surveys), ("--witsml", args.witsml)],
    )
    ref = reference_from_args(args)
    cal = load_calibration(args.cal) if args.cal else None
    if cal is not None:
        cal.require("accel", str(args.cal))
    if args.surveys and cal is None:
        warn(COMMAND, "--surveys needs --cal: no surveys will be written")
    stages: list[StageFactory] = default_stages() if cal is not None else [StationDetection]
    source = open_live(args.source, gather=False)  # quiet moments: flushes off the frames
    ctx = RunContext(
        calibration=cal,
        reference=ref,
        tolerances=Tolerances(),
        min_inc_deg=args.min_inc,
        station_criteria=StationCriteria(),
        source=args.source,
        command="pipeline record",
        live=True,
        depth=WellDepth.from_flags(args),
    )
    source, rig_sinks = open_rig(source, ctx.depth, args.wits_out, COMMAND)
    mcap = McapSink(args.out, flush_interval_s=args.flush_s)
    sinks: list[Sink] = [mcap]
    if args.surveys and cal is not None:
        sinks.append(SurveyCsvSink(args.surveys))
    sinks += rig_sinks
    if args.witsml is not None and cal is not None:
        from pipeline.runtime.sinks.witsml_out import WitsmlSink  # noqa: PLC0415

        sinks.append(WitsmlSink(args.witsml))
    sinks.append(TerminalSink(prefix=f"pipeline {COMMAND}", quiet=args.quiet))
    stop = threading.Event()

    def on_term(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_term)
    info(COMMAND, f"listening on {args.source}, recording to {args.out}")
    with progress_line(f"pipeline {COMMAND}", quiet=args.quiet) as line, source:
        runtime = Runtime(
            ctx,
            stages=stages,
            sinks=sinks,
            taps=[mcap],
            progress=None if line is None else _recording(line, args.out),
        )
        summary = runtime.run(
            source,
            stop,
            idle_timeout_s=args.idle_timeout,
            duration_s=args.duration,
            on_quiet=lambda s: warn(COMMAND, f"no frames for {s:g} s"),
            quiet_every_s=args.warn_idle,
        )
    counts = count_text(summary)
    if counts:
        warn(COMMAND, f"{args.source}: {counts}")
    recorded = (
        f"{summary.frames} frames, {summary.counter('samples')} samples, "
        f"{len(summary.surveys)} surveys recorded to {args.out}"
    )
    if summary.source_error is not None:
        print(f"pipeline {COMMAND}: error: {summary.source_error}; {recorded}", file=sys.stderr)
        return SOURCE_FAILED
    info(COMMAND, recorded)
    return 0


def _recording(line: ProgressLine, out: Path) -> Callable[[RunSummary], None]:
    """The time recorded (the tool's), the frames and the surveys so far, at most every
    ``REFRESH_S``; the time since the start goes on while the source is quiet."""
    from pipeline.runtime import progress_text  # noqa: PLC0415 - the runtime, as in run

    def tell(summary: RunSummary) -> None:
        if line.due():
            line.show(f"recording to {out}: {progress_text(summary)}")

    return tell
