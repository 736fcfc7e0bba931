"""`pipeline doctor`: which sensor did the shock break, and can we keep surveying? (cli.md)

Exit codes: 0 healthy, 1 degraded (survey on with the degraded solution), 2 failed (pull the
tool), 3 bad input. Stations are found in the raw samples by the doctor's own simple detection
(pumps off, still tool: ``estimators.quiet_stations``) until the recording carries them.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from estimators.diagnosis import DoctorConfig, diagnose
from estimators.errors import InputError, InsufficientDataError
from estimators.quiet_stations import quiet_stations
from estimators.reference import Tolerances
from pipeline.calfile import load_calibration, save_calibration
from pipeline.doctor_report import render
from pipeline.messages import info, warn
from pipeline.recording import load_recording
from pipeline.refargs import add_reference_args, reference_from_args

BAD_INPUT = 3
EXIT = {"healthy": 0, "degraded": 1, "failed": 2}


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "doctor",
        help="find shocks and jar impacts, judge every sensor before and after",
        description="Find shocks and jar impacts in a recording, judge every sensor before "
        "and after each (station residuals and their pattern over attitude, noise, "
        "rotation, pinned outputs), and say whether surveying can go on. Exit 0 healthy, "
        "1 degraded, 2 failed, 3 bad input.",
    )
    p.add_argument("recording", type=Path, metavar="RECORDING", help="samples.npz (or its folder)")
    p.add_argument("--cal", required=True, type=Path, metavar="CAL.json")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout (cli.md)")
    p.add_argument("--plot", type=Path, metavar="DIR", help="write PNG evidence into DIR")
    p.add_argument("--verbose", action="store_true", help="evidence for every sensor")
    p.add_argument(
        "--corrected-cal",
        type=Path,
        metavar="OUT.json",
        help="write the calibration with the fitted corrections (bias, scale, tilt) applied",
    )
    p.add_argument("--tol-gl", type=float, default=Tolerances.gl_g, metavar="G")
    p.add_argument("--tol-hl", type=float, default=Tolerances.hl_nt, metavar="NT")
    p.add_argument("--tol-dip", type=float, default=Tolerances.dip_deg, metavar="DEG")
    add_reference_args(p)
    return p


def run(args: argparse.Namespace) -> int:
    ref = reference_from_args(args)
    cal = load_calibration(args.cal)
    cal.require("accel", str(args.cal))
    cal.require("mag", str(args.cal))
    rec = load_recording(args.recording)
    for note in rec.notes:
        warn("doctor", f"{rec.path}: {note}")
    if rec.serial is not None and cal.serial is not None and rec.serial != cal.serial:
        raise InputError(
            f"the calibration is for tool serial {cal.serial}, the recording {rec.path} is "
            f"from tool {rec.serial}",
            where=str(args.cal),
        )
    if rec.serial is None or cal.serial is None:
        which = "recording" if rec.serial is None else "calibration"
        warn("doctor", f"the {which} names no tool serial: cannot check they belong together")
    if not ref.has_field:
        warn(
            "doctor",
            "no field reference (--ref-field and --ref-dip, or --site and --date): total field "
            "and dip judged against their own level before the impact",
        )
    stations = rec.stations
    if stations is None:
        if rec.samples is None:
            raise InsufficientDataError("neither samples nor stations", where=str(rec.path))
        stations = quiet_stations(rec.samples)
    if not stations:
        raise InsufficientDataError(
            "no static survey station (pumps off, tool still) to judge the sensors by",
            where=str(rec.path),
        )
    config = replace(DoctorConfig(), tolerances=Tolerances(args.tol_gl, args.tol_hl, args.tol_dip))
    d = diagnose(rec.samples, stations, cal, ref, config=config)
    if args.json:
        out = d.to_mapping() | {"recording": str(rec.path), "tool_serial": rec.serial}
        json.dump(out, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(render(d, str(rec.path), rec.serial, args.verbose))
    if args.plot is not None:
        # matplotlib costs a second to import: only when plots are asked for
        from pipeline.doctor_plots import write_plots  # noqa: PLC0415

        written = write_plots(d, args.plot, config.tolerances)
        info("doctor", "wrote " + ", ".join(str(w) for w in written))
    if args.corrected_cal is not None:
        if d.corrections:
            save_calibration(d.compensated, args.corrected_cal)
            info("doctor", f"wrote the corrected calibration to {args.corrected_cal}")
        else:
            warn("doctor", "no correction fitted: --corrected-cal not written")
    return EXIT[d.verdict]
