"""`pipeline replay`: a recording (MCAP, or a CAN log in any format python-can reads) through
the same processing as a live run: stations, the doctor's impact alerts, bench surveys, drift
tracking, QC, optionally re-recorded.

The doctor's alerts (:mod:`pipeline.runtime.stages.alerts`) are on by default: a replay is the
processing of a live run, and the monitor raises them live; a replay that stayed silent about a
jar impact, and let the drift tracker learn from a sensor it had broken, would not be that.
``--no-alerts`` leaves them out (and the drift tracker then learns through a failed sensor).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from estimators.errors import InputError
from pipeline.cliargs import (
    add_cal_arg,
    add_depth_args,
    add_drift_args,
    add_offset_args,
    add_reference_args,
    add_station_args,
    add_tolerance_args,
    reference_from_args,
    station_criteria_from_args,
    tolerances_from_args,
    tracker_config_from_args,
)
from pipeline.files.calibration_file import load_calibration
from pipeline.files.outputs import refuse_overwrite
from pipeline.files.well_plan import read_plan
from pipeline.messages import info, warn
from pipeline.progress import ProgressLine, progress_line
from transports.errors import RecordingError, TransportError

if TYPE_CHECKING:
    from pipeline.runtime import RunSummary
    from transports.base import Transport

BAD_INPUT = 2
COMMAND = "replay"


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "replay",
        help="replay a recording (MCAP or CAN log) through the pipeline",
        description="Replay a recording through the same processing as a live run: decode the "
        "raw frames, find the static survey stations, survey them with the calibration, QC "
        "them. RECORDING is an MCAP file the pipeline recorded, or a CAN log in any format "
        "python-can reads (.log candump, .asc, .blf, .trc, .csv; also .gz). After each shock "
        "or jar impact the doctor's alerts follow as they would live (the impact, then a "
        "judgement of every sensor at each of the next 6 stations; a sensor judged failed "
        "holds the drift tracker), unless --no-alerts. Bad input (garbage lines, unknown ids, "
        "wrong DLC, a cut file) is counted and reported; the good part is replayed and the "
        "exit code is 2.",
    )
    p.add_argument(
        "recording", type=Path, metavar="RECORDING", help="MCAP, or a CAN log python-can reads"
    )
    add_cal_arg(p)
    p.add_argument(
        "--surveys", metavar="OUT.csv", help="survey rows (bench-csv.md columns); '-' for stdout"
    )
    p.add_argument(
        "--record",
        type=Path,
        metavar="OUT.mcap",
        help="record the replay: raw frames and derived channels",
    )
    p.add_argument(
        "--rrd",
        type=Path,
        metavar="OUT.rrd",
        help="rerun recording of the replay, the layout of `pipeline monitor` (one tool; with "
        "several, OUT-<tool>.rrd each)",
    )
    p.add_argument(
        "--witsml",
        type=Path,
        metavar="OUT.xml",
        help="the run's surveys as a WITSML 2.1 Trajectory (rig.md)",
    )
    p.add_argument(
        "--plan",
        type=Path,
        metavar="FILE",
        help="the well plan (CSV md_m,inc_deg,azi_deg or a WITSML 2.1 Trajectory): distance "
        "to it, dogleg severity and the projection to the bit at each survey",
    )
    add_station_args(p)
    add_tolerance_args(p)
    p.add_argument(
        "--no-track",
        action="store_true",
        help="bench calibration only: no drift tracking (it needs a field reference)",
    )
    p.add_argument(
        "--no-smooth",
        action="store_true",
        help="keep the filtered (causal) drift estimate: no RTS pass over the whole run",
    )
    p.add_argument(
        "--no-alerts",
        action="store_true",
        help="no impact alerts (the doctor's live judgement; on by default, as in a live run)",
    )
    p.add_argument(
        "--force-serial",
        action="store_true",
        help="replay with a calibration whose tool serial is not the recording's (else exit 2)",
    )
    p.add_argument("--quiet", action="store_true", help="no line per survey, no progress line")
    add_drift_args(p)
    add_offset_args(p)
    add_depth_args(p)
    add_reference_args(p)
    return p


def _rrd_for(path: Path) -> Callable[[str], Path]:
    """The first tool's recording at ``path``, any other tool's beside it (``OUT-<tool>.rrd``)."""
    from pipeline.runtime.sinks.rerun_log import slug  # noqa: PLC0415 - rerun: only with --rrd

    first: list[str] = []

    def name(stream: str) -> Path:
        if not first or first[0] == stream:
            first[:] = [stream]
            return path
        return path.with_name(f"{path.stem}-{slug(stream)}{path.suffix or '.rrd'}")

    return name


def check_recording(path: Path) -> None:
    text = str(path)
    if ":" in text.split("/", maxsplit=1)[0] and not path.exists():
        raise InputError(
            f"{text!r} is a live source, not a recording: `pipeline record` takes live sources"
        )
    if not path.exists():
        raise RecordingError("no such file", where=text)
    if path.is_dir():
        raise RecordingError("a folder, not a recording", where=text)


def run(args: argparse.Namespace) -> int:
    # the runtime (scipy, filterpy, the recorder) is imported when a replay runs, not for the
    # parser: `pipeline replay --help` starts in a fraction of a second
    from pipeline.runtime import (  # noqa: PLC0415
        REORDER_WINDOW_S,
        ClearanceSettings,
        DriftSettings,
        PlanSettings,
        RunContext,
        WellDepth,
        open_rig,
        recorded_depth,
    )
    from pipeline.runtime.replay import replay  # noqa: PLC0415
    from pipeline.runtime.stages.base import insert_after  # noqa: PLC0415
    from pipeline.runtime.stages.chains import (  # noqa: PLC0415
        tracking_stages,
        with_alerts,
        with_clearance,
        with_plan,
    )
    from pipeline.wells import live_clearance  # noqa: PLC0415
    from transports.base import open_transport  # noqa: PLC0415

    refuse_overwrite(
        [
            ("RECORDING", args.recording),
            ("--cal", args.cal),
            ("--depth", args.depth),
            ("--plan", args.plan),
            *(("--offsets", w) for w in args.offsets or ()),
        ],
        [
            ("--surveys", args.surveys),
            ("--record", args.record),
            ("--rrd", args.rrd),
            ("--witsml", args.witsml),
        ],
    )
    ref = reference_from_args(args)
    cal = load_calibration(args.cal)
    cal.require("accel", str(args.cal))
    clearance = live_clearance(args, ref)
    plan = read_plan(args.plan) if args.plan is not None else None
    check_recording(args.recording)
    try:
        source = open_transport(str(args.recording))
    except TransportError:
        raise RecordingError(
            "not a recording the pipeline replays: MCAP (.mcap) or a CAN log in a format "
            "python-can reads (.log, .asc, .blf, .trc, .csv, .db; also .gz)",
            where=str(args.recording),
        ) from None
    if not ref.has_field:
        warn(
            COMMAND,
            "no field reference (--ref-field and --ref-dip, or --site and --date): "
            "hl and dip not checked, drift not tracked",
        )
    track = ref.has_field and not args.no_track
    alerts = not args.no_alerts and cal.mag is not None  # the judgement needs both triads
    if cal.mag is None:
        warn(COMMAND, f"{args.cal}: no 'mag' section: azimuth, H_L and dip not computed")
    ctx = RunContext(
        calibration=cal,
        reference=ref,
        tolerances=tolerances_from_args(args),
        min_inc_deg=args.min_inc,
        station_criteria=station_criteria_from_args(args),
        source=str(args.recording),
        command="pipeline replay",
        drift=DriftSettings(
            tracker_config_from_args(args),
            smooth=not args.no_smooth,
            bha_changes=_told_bha_changes(args),
            second_shots=args.second_shots,
        ),
        refuse_other_serial=not args.force_serial,
        depth=_depth(args, recorded_depth(args.recording), WellDepth),
        reorder_s=REORDER_WINDOW_S,
        plan=PlanSettings(plan, str(args.plan or "")),
    )
    stages = tracking_stages(track, ctx.drift.tracker, ctx.drift.second_shots)
    stages = with_alerts(stages) if alerts else stages
    if plan is not None:
        stages = with_plan(stages)
    if clearance is not None:
        ctx.clearance = ClearanceSettings(
            clearance.offsets, clearance.model_name, clearance.reference
        )
        stages = with_clearance(stages)
    merged, sinks = open_rig(source, ctx.depth, args.wits_out, COMMAND)
    if args.witsml is not None:
        from pipeline.runtime.sinks.witsml_out import WitsmlSink  # noqa: PLC0415

        sinks.append(WitsmlSink(args.witsml))
    rerun_sink = None
    if args.rrd is not None:
        from pipeline.runtime.sinks.rerun_log import RerunSink, RerunTarget  # noqa: PLC0415 - rerun
        from pipeline.runtime.stages.live_attitude import LiveAttitude  # noqa: PLC0415

        # the monitor's live view of the samples too, and one recording per tool
        stages = insert_after(stages, "qc", LiveAttitude)
        rerun_sink = RerunSink(RerunTarget(rrd=_rrd_for(args.rrd), run_id="replay"))
        sinks.append(rerun_sink)
    with progress_line(f"pipeline {COMMAND}", quiet=args.quiet) as line:
        summary = replay(
            merged,
            ctx,
            record=args.record,
            surveys=args.surveys,
            terminal=not args.quiet,
            stages=stages,
            sinks=sinks,
            progress=None if line is None else _reading(line, source, str(args.recording)),
        )
    if rerun_sink is not None:
        info(COMMAND, "rerun: " + ", ".join(str(p) for p in rerun_sink.files.values()))
    return report(args, summary, source)


def _reading(line: ProgressLine, source: Transport, where: str) -> Callable[[RunSummary], None]:
    """The part of the recording read (the transport's ``fraction_read``), the surveys so far,
    the time taken: drawn at most every ``REFRESH_S``, and once more when the whole file is
    read (while the run finishes: the drift's smoothing over the whole run)."""
    from pipeline.runtime import progress_text  # noqa: PLC0415 - the runtime, as in run

    line.show(f"reading {where}")

    def tell(summary: RunSummary) -> None:
        fraction = source.fraction_read
        if fraction == 1.0 or line.due():
            line.show(f"{where}: {progress_text(summary, fraction)}")

    return tell


def _told_bha_changes(args: argparse.Namespace) -> tuple[Any, ...]:
    from pipeline.runtime import told_bha_changes  # noqa: PLC0415 - the runtime, as in run

    changes, note = told_bha_changes(args.bha_change, args.recording)
    if note:
        info(COMMAND, note)
    return changes


def _depth(args: argparse.Namespace, recorded: tuple[str, dict[str, str]] | None, cls: Any) -> Any:
    """The run's depths: ``--depth``, else the recording's own feed read as it was recorded
    (its ``mwd.depth``; the flags override), else the course-length estimate."""
    if recorded is None or args.depth is not None:
        return cls.from_flags(args)
    topic, meta = recorded
    return cls.from_flags(
        args,
        sensor_offset_m=float(meta.get("sensor_offset_m", "0")),
        utc_offset_h=float(meta.get("utc_offset_h", "0")),
        units=meta.get("units", "m"),
        recorded=topic,
    )


def _echo_events(args: argparse.Namespace, summary: Any) -> None:
    """Warnings and alerts when ``--quiet`` kept the terminal sink silent, and what
    ``--force-serial`` let through."""
    from transports.decode import EventKind  # noqa: PLC0415

    for e in summary.events:
        if args.quiet:  # otherwise the terminal sink has shown them as they came
            if e.kind is EventKind.WARNING:
                warn(COMMAND, f"{e.stream + ': ' if e.stream else ''}{e.text}")
            elif e.kind is EventKind.ALERT:
                info(COMMAND, f"ALERT: {e.stream + ': ' if e.stream else ''}{e.text}")
    if not args.force_serial:
        return  # another tool's calibration stopped the run
    serial = load_calibration(args.cal).serial
    for state in summary.streams.values():
        if serial is not None and state.tool is not None and str(state.tool.serial) != serial:
            warn(
                COMMAND,
                f"--force-serial: surveyed with the calibration of serial {serial} on tool "
                f"{state.tool.serial}'s data anyway",
            )


def report(args: argparse.Namespace, summary: Any, source: Any) -> int:
    from pipeline.runtime.summary_text import bad_input, count_text, examples  # noqa: PLC0415
    from transports.can.logs import TEXT_FORMATS, CanLogTransport  # noqa: PLC0415 - python-can

    where = str(args.recording)
    line_numbers = isinstance(source, CanLogTransport) and source.format in (".log", *TEXT_FORMATS)
    _echo_events(args, summary)
    for line in examples(summary, where, line_numbers):
        warn(COMMAND, line)
    counts = count_text(summary)
    if counts:
        warn(COMMAND, f"{where}: {counts}; the good frames were replayed")
    samples = summary.counter("samples")
    surveys = list(summary.surveys.values())
    failed = sum(s.qc != "pass" for s in surveys)
    wrote = []
    if args.surveys and args.surveys != "-":
        wrote.append(f"surveys to {args.surveys}")
    if args.record is not None:
        wrote.append(f"recording to {args.record}")
    if args.witsml is not None:
        wrote.append(f"WITSML to {args.witsml}")
    info(
        COMMAND,
        f"{summary.frames} frames, {samples} samples, {len(surveys)} surveys "
        f"({failed} fail QC) from {where} in {summary.wall_s:.1f} s"
        + (f"; wrote {' and '.join(wrote)}" if wrote else ""),
    )
    if summary.frames == 0:
        raise RecordingError("no frames: nothing to replay", where=where)
    if samples == 0 and not surveys:  # a mud-pulse recording has surveys and no samples
        warn(COMMAND, f"{where}: no samples and no surveys decoded (is this the tool's bus?)")
        return BAD_INPUT
    if not surveys:  # samples, but not one station in them: nothing usable (a shuffled log)
        warn(COMMAND, f"{where}: {samples} samples but no survey station found in them")
        return BAD_INPUT
    return BAD_INPUT if bad_input(summary) else 0
