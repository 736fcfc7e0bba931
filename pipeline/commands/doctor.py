"""`pipeline doctor`: which sensor did the shock break, and can we keep surveying? (cli.md)

Exit codes: 0 healthy, 1 degraded (survey on with the degraded solution), 2 failed (pull the
tool), 3 bad input. The recording (MCAP, a CAN log, samples.npz: :mod:`pipeline.runtime.recording`)
goes through the runtime as a replay does: the runtime's station detection and, with a field
reference, its drift tracker, whose state across each impact joins the evidence
(:mod:`estimators.doctor.drift_evidence`) and whose calibration before the failure the degraded
survey starts from.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference, Tolerances
from estimators.doctor.diagnosis import STATION_CRITERIA, Diagnosis, DoctorConfig, diagnose
from estimators.doctor.drift_evidence import DriftInputs, drift_inputs
from estimators.doctor.impacts import Impact, detect_impacts, impacts_from_readings
from estimators.doctor.sensor_judgement import rails
from estimators.errors import InputError, InsufficientDataError
from pipeline.cliargs import (
    add_cal_arg,
    add_drift_args,
    add_reference_args,
    add_tolerance_args,
    reference_from_args,
    tolerances_from_args,
    tracker_config_from_args,
)
from pipeline.files.calibration_file import load_calibration, save_calibration
from pipeline.files.outputs import refuse_overwrite, replacing_path
from pipeline.messages import info, warn
from pipeline.progress import ProgressLine, progress_line
from pipeline.reports.doctor_text import render
from transports.errors import RecordingError

if TYPE_CHECKING:
    from pipeline.runtime.recording import Recording, StreamRecording

BAD_INPUT = 3
EXIT = {"healthy": 0, "degraded": 1, "failed": 2}
COMMAND = "doctor"

TRUNCATED_WHY = (
    "a truncated file is bad input (exit 3): a judgement must not rest on a recording that "
    "stops where nobody chose, since the stations that would show a change may be the ones "
    "lost"
)


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "doctor",
        help="find shocks and jar impacts, judge every sensor before and after",
        description="Find shocks and jar impacts in a recording, judge every sensor before "
        "and after each (station residuals and their pattern over attitude, the drift "
        "tracker's coefficient jumps, noise, rotation, pinned outputs), and say whether "
        "surveying can go on. RECORDING: an MCAP file the pipeline recorded, a CAN log in any "
        "format python-can reads (.log candump, .asc, .blf, .trc, .csv, .db; also .gz), the "
        "simulator's samples.npz, or a folder holding one (samples.npz, run.mcap, run.log "
        "...). It is replayed through the same runtime as `pipeline replay` (stations found "
        "by its station detection, drift tracked with a field reference). Exit 0 healthy, 1 "
        "degraded, 2 failed, 3 bad input: not a recording, a truncated file (refused: "
        "the part after the cut may hold exactly the stations that would show a change; "
        "--allow-truncated judges what was read, with a warning), a calibration for another "
        "tool serial, no station to judge by, several tools and no --stream. Bad frames "
        "inside an otherwise whole file are counted and named on stderr, and the rest judged.",
    )
    p.add_argument("recording", type=Path, metavar="RECORDING", help="MCAP, CAN log or samples.npz")
    add_cal_arg(p)
    p.add_argument("--json", action="store_true", help="one JSON object on stdout (cli.md)")
    p.add_argument("--plot", type=Path, metavar="DIR", help="write PNG evidence into DIR")
    p.add_argument("--verbose", action="store_true", help="evidence for every sensor")
    p.add_argument(
        "--stream",
        metavar="NAME",
        help="the tool to judge in a recording of several (e.g. can0, rig1/tool7)",
    )
    p.add_argument(
        "--allow-truncated",
        action="store_true",
        help="judge what a cut file holds before the cut (with a warning) instead of exit 3",
    )
    p.add_argument(
        "--no-drift",
        action="store_true",
        help="leave the drift tracker out (its jumps as evidence, its calibration for the "
        "degraded survey): the station residuals alone",
    )
    p.add_argument(
        "--corrected-cal",
        type=Path,
        metavar="OUT.json",
        help="write the calibration with the fitted corrections (bias, scale, tilt) applied",
    )
    p.add_argument(
        "--min-station-s",
        type=float,
        default=STATION_CRITERIA.min_duration_s,
        metavar="S",
        help="shortest static window taken as a station, s",
    )
    add_tolerance_args(p)
    add_reference_args(p)
    add_drift_args(p)
    return p


def pick_stream(rec: Recording, name: str | None) -> StreamRecording:
    """The stream to judge: the one named, or the only one (several and none named: exit 3)."""
    listing = "; ".join(s.describe() for s in rec.streams.values())
    if name is not None:
        if name not in rec.streams:
            raise InputError(f"no stream {name!r} in it (it holds {listing})", where=str(rec.path))
        return rec.streams[name]
    if len(rec.streams) > 1:
        names = ", ".join(repr(s) for s in rec.streams)
        raise InputError(
            f"{len(rec.streams)} tools in one recording ({listing}): name the one to judge "
            f"with --stream ({names}); each is judged on its own",
            where=str(rec.path),
        )
    return next(iter(rec.streams.values()))


def check_serial(stream: StreamRecording, cal: Calibration, cal_path: Path, where: str) -> None:
    """A calibration for another tool is bad input; an unknown serial on either side a warning."""
    if cal.serial is not None and stream.serials and cal.serial not in stream.serials:
        said = " then ".join(dict.fromkeys(stream.serials))
        raise InputError(
            f"the calibration is for tool serial {cal.serial}, but {where} is from tool "
            f"{said} ({stream.serial_from}{', stream ' + stream.stream if stream.stream else ''})"
            ": give the calibration of that tool",
            where=str(cal_path),
        )
    if len(set(stream.serials)) > 1:
        warn(COMMAND, f"{where}: the tool serial changes within the recording: {stream.serials}")
    if not stream.serials or cal.serial is None:
        which = "recording" if not stream.serials else "calibration"
        warn(COMMAND, f"the {which} names no tool serial: cannot check they belong together")


def find_impacts(stream: StreamRecording, cal: Calibration, config: DoctorConfig) -> list[Impact]:
    """What :func:`estimators.doctor.diagnosis.diagnose` would find itself (found first here, so the
    drift evidence can be measured across them)."""
    if stream.samples is not None and len(stream.samples):
        return detect_impacts(stream.samples, rails(cal)[0][:3], config.impact)
    return impacts_from_readings(stream.stations, config.impact)


def judge(
    stream: StreamRecording,
    cal: Calibration,
    ref: Reference,
    config: DoctorConfig | None = None,
    *,
    drift: bool = True,
) -> Diagnosis:
    """The doctor's judgement of one stream, with the drift tracker's evidence where the
    stream has a tracker and ``drift`` is set (what the command prints)."""
    config = config or DoctorConfig()
    impacts = find_impacts(stream, cal, config)
    inputs = (
        drift_inputs(stream.tracker.history, cal, ref, stream.stations, impacts, gaps=stream.gaps)
        if drift and stream.tracker is not None
        else DriftInputs()
    )
    return diagnose(
        stream.samples, stream.stations, cal, ref, impacts=impacts, config=config, drift=inputs
    )


def run(args: argparse.Namespace) -> int:
    ref = reference_from_args(args)
    cal = load_calibration(args.cal)
    cal.require("accel", str(args.cal))
    cal.require("mag", str(args.cal))
    _refuse_overwrite(args)
    if not ref.has_field:
        warn(
            COMMAND,
            "no field reference (--ref-field and --ref-dip, or --site and --date): total field "
            "and dip judged against their own level before the impact, drift not tracked",
        )
    tolerances = tolerances_from_args(args)
    config = replace(DoctorConfig(), tolerances=tolerances)
    with progress_line(f"pipeline {COMMAND}") as line:
        rec, stream = _read(args, cal, ref, tolerances, line)
        if line is not None:
            line.show(f"judging the sensors ({stream.describe()})")
        d = judge(stream, cal, ref, config, drift=not args.no_drift)
    where = str(rec.path)
    label = f"{where} [{stream.stream}]" if len(rec.streams) > 1 else where
    md = station_md(stream, d.station_t_s)
    if args.json:
        out = with_md(d.to_mapping(), d, md) | {
            "recording": where,
            "stream": stream.stream,
            "tool_serial": stream.serial,
            "drift_tracked": stream.tracker is not None,
        }
        json.dump(out, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(render(d, label, stream.serial, args.verbose, [m for m, _ in md]))
    _write_files(args, d, config)
    return EXIT[d.verdict]


def _refuse_overwrite(args: argparse.Namespace) -> None:
    """No output over an input, or over another output (exit 3, nothing written)."""
    outputs: list[tuple[str, Path | None]] = [("--corrected-cal", args.corrected_cal)]
    if args.plot is not None:
        from pipeline.reports.doctor_plots import PLOT_NAMES  # noqa: PLC0415 - matplotlib

        outputs += [("--plot", args.plot / name) for name in PLOT_NAMES]
    refuse_overwrite([("RECORDING", args.recording), ("--cal", args.cal)], outputs)


def _read(
    args: argparse.Namespace,
    cal: Calibration,
    ref: Reference,
    tolerances: Tolerances,
    line: ProgressLine | None,
) -> tuple[Recording, StreamRecording]:
    """The recording through the runtime, its problems said, and the stream to judge."""
    # the runtime and the readers of every recording format: for a diagnosis, not the parser
    from pipeline.runtime import (  # noqa: PLC0415
        DriftSettings,
        recording_path,
        told_bha_changes,
    )
    from pipeline.runtime.recording import load_recording  # noqa: PLC0415

    bha_changes, note = told_bha_changes(args.bha_change, recording_path(args.recording))
    if note:
        info(COMMAND, note)

    what = f"reading {args.recording}"
    if line is not None:
        line.show(what)
    rec = load_recording(
        args.recording,
        cal,
        ref,
        criteria=replace(STATION_CRITERIA, min_duration_s=args.min_station_s),
        tolerances=tolerances,
        track=not args.no_drift,
        drift=DriftSettings(tracker_config_from_args(args), bha_changes=bha_changes),
        progress=None if line is None else lambda text: line.update(f"{what}: {text}"),
    )
    where = str(rec.path)
    for note in rec.notes:
        warn(COMMAND, note)
    if rec.truncated is not None:
        if not args.allow_truncated:
            fix = (
                f"`pipeline recover {where} -o OUT.mcap` saves what was read as a whole file"
                if rec.form == "MCAP recording"
                else "trim the file to its last whole frame"
            )
            raise RecordingError(
                f"{rec.truncated}. Not judged: {TRUNCATED_WHY}; {fix}, or --allow-truncated "
                "judges what was read"
            )
        warn(COMMAND, f"{rec.truncated}; judged on what was read (--allow-truncated)")
    stream = pick_stream(rec, args.stream)
    check_serial(stream, cal, args.cal, where)
    if not stream.stations:
        raise InsufficientDataError(
            "no static survey station (pumps off, tool still for "
            f"{args.min_station_s:g} s) to judge the sensors by",
            where=where,
        )
    return rec, stream


def _write_files(args: argparse.Namespace, d: Diagnosis, config: DoctorConfig) -> None:
    """``--plot DIR`` and ``--corrected-cal``, each file whole or not at all."""
    if args.plot is not None:
        # matplotlib costs a second to import: only when plots are asked for
        from pipeline.reports.doctor_plots import write_plots  # noqa: PLC0415

        written = write_plots(d, args.plot, replacing_path, config.tolerances)
        info(COMMAND, "wrote " + ", ".join(str(w) for w in written))
    if args.corrected_cal is not None:
        if d.corrections:
            with replacing_path(args.corrected_cal) as tmp:
                save_calibration(d.compensated, tmp)
            info(COMMAND, f"wrote the corrected calibration to {args.corrected_cal}")
        else:
            warn(COMMAND, "no correction fitted: --corrected-cal not written")


def station_md(stream: Any, station_t_s: Any) -> list[tuple[float, str]]:
    """Each diagnosis station's measured depth and its source (cli.md): the runtime's survey
    whose station holds that time, (NaN, "") where none does."""
    out = []
    for t in station_t_s:
        s = next((s for s in stream.surveys if s.reading.t_start_s <= t <= s.reading.t_end_s), None)
        out.append((math.nan, "") if s is None else (s.md_m, s.md_source))
    return out


def with_md(out: dict[str, Any], d: Any, md: list[tuple[float, str]]) -> dict[str, Any]:
    """The JSON object with ``md_m`` (null where not known) and ``md_source`` in each station of
    the degraded survey's table."""
    table = out.get("degraded_survey", {}).get("stations", [])
    for row, k in zip(table, d.degraded_stations, strict=True):
        md_m, source = md[k]
        row["md_m"] = round(md_m, 2) if math.isfinite(md_m) else None
        row["md_source"] = source
    return out
