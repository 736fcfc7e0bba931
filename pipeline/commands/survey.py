"""`pipeline survey`: bench-style rows and a calibration to survey rows (bench-csv.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference, qc_flags, qc_text
from estimators.core.sensor_model import FloatArray
from estimators.core.survey import Surveys, compute_surveys, true_azimuth_deg
from pipeline.cliargs import (
    MIN_INC_HELP,
    add_cal_arg,
    add_reference_args,
    add_tolerance_args,
    reference_from_args,
    tolerances_from_args,
)
from pipeline.errors import CsvFormatError
from pipeline.files.bench_csv import (
    ACCEL_COLUMNS,
    MAG_COLUMNS,
    ROW_LINES_LIMIT,
    SURVEY_COLUMNS,
    BenchTable,
    problem_lines,
    read_bench_csv,
    reading_limits,
    write_rows,
)
from pipeline.files.calibration_file import load_calibration
from pipeline.files.outputs import STDOUT, refuse_overwrite, replacing
from pipeline.messages import info, warn

BAD_INPUT = 2
EXTRA_COLUMNS = ("md_m", "md_source", "azi_true_deg", "mtf_deg", "note")


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "survey",
        help="bench-style rows + calibration -> surveys",
        description="Turn rows of sensor voltages into inclination, azimuth, toolface, G_L, H_L "
        "and dip, with field QC against the references. Every usable row gives a survey row; "
        f"of the rows left out, the first {ROW_LINES_LIMIT} are named by line on stderr, the "
        "rest in one summary line.",
    )
    p.add_argument("csv", type=Path, metavar="RAW.csv", help="bench-style rows (bench-csv.md)")
    add_cal_arg(p)
    p.add_argument("-o", "--out", default="-", metavar="OUT.csv", help="default: stdout")
    p.add_argument(
        "--min-inc",
        type=float,
        default=0.05,
        metavar="DEG",
        help=MIN_INC_HELP,
    )
    add_tolerance_args(p)
    add_reference_args(p)
    return p


def run(args: argparse.Namespace) -> int:
    from transports.can import voltage_ranges  # noqa: PLC0415  (cantools: for the DBC's ranges)

    refuse_overwrite([("RAW.csv", args.csv), ("--cal", args.cal)], [("-o", args.out)])
    ref = reference_from_args(args)
    cal = load_calibration(args.cal)
    cal.require("accel", str(args.cal))
    table = read_bench_csv(
        args.csv, required=ACCEL_COLUMNS, limits=reading_limits(voltage_ranges())
    )
    for line in problem_lines(table.problems, str(args.csv)):
        warn("survey", line)
    if len(table) == 0:
        raise CsvFormatError("no usable rows", where=str(args.csv))
    has_mag = table.has(*MAG_COLUMNS)
    if not has_mag:
        warn("survey", f"{args.csv}: no v_x, v_y, v_z columns: azimuth, H_L and dip not computed")
    elif cal.mag is None:
        warn("survey", f"{args.cal}: no 'mag' section: azimuth, H_L and dip not computed")
        has_mag = False
    temp = _temperature(args.csv, table, cal)
    G = cal.gravity(table.stack(ACCEL_COLUMNS), temp)
    H = cal.field(table.stack(MAG_COLUMNS), temp) if has_mag else np.full_like(G, np.nan)
    sv = compute_surveys(G, H, args.min_inc)
    if not ref.has_field:
        warn(
            "survey",
            "no field reference (--ref-field and --ref-dip, or --site and --date): "
            "hl and dip not checked",
        )
    tol = tolerances_from_args(args)
    flags = qc_flags(sv.gl_g, sv.hl_nt, sv.dip_deg, ref, tol)
    if not has_mag:
        flags = {k: v for k, v in flags.items() if k == "gl"}
    qc = qc_text(flags)
    rows = _rows(table, sv, temp, qc, ref, args.min_inc)
    columns = SURVEY_COLUMNS + EXTRA_COLUMNS
    if args.out == STDOUT:
        write_rows(sys.stdout, columns, rows)
    else:
        with replacing(args.out, newline="") as f:
            write_rows(f, columns, rows)
    failed = sum(q != "pass" for q in qc)
    info(
        "survey",
        f"{len(rows)} surveys{'' if args.out == STDOUT else ' written to ' + args.out}; "
        f"{failed} fail QC; {len(table.problems)} bad rows left out",
    )
    return BAD_INPUT if table.problems else 0


def _temperature(csv: str, table: BenchTable, cal: Calibration) -> FloatArray:
    """The rows' temperatures, or T_C for every row (warned where the calibration has
    temperature terms)."""
    if table.has("temp_c"):
        temp: FloatArray = table.get("temp_c")
        return temp
    if _has_temperature_terms(cal):
        warn(
            "survey",
            f"{csv}: no temp_c column: the calibration's temperature terms "
            f"are evaluated at T_C = {cal.T_C} degC",
        )
    return np.full(len(table), cal.T_C)


def _rows(
    table: BenchTable,
    sv: Surveys,
    temp: FloatArray,
    qc: list[str],
    ref: Reference,
    min_inc_deg: float,
) -> list[dict[str, Any]]:
    """One survey row per table row, the columns of bench-csv.md."""
    rows = []
    md_m = table.get("md_m") if table.has("md_m") else np.full(len(table), np.nan)
    for i in range(len(table)):
        note = ""
        if np.isnan(sv.gtf_deg[i]):
            note = f"inclination below {min_inc_deg:g} deg: azimuth and gravity toolface undefined"
        rows.append(
            {
                "station": table.station[i],
                "time_s": table.get("time_s")[i] if table.has("time_s") else None,
                "md_m": md_m[i] if np.isfinite(md_m[i]) else None,
                "md_source": "input" if np.isfinite(md_m[i]) else "",  # cli.md: the row's own
                "inc_deg": sv.inc_deg[i],
                "azi_deg": sv.azi_deg[i],
                "gtf_deg": sv.gtf_deg[i],
                "gl_g": sv.gl_g[i],
                "hl_nt": sv.hl_nt[i],
                "dip_deg": sv.dip_deg[i],
                "temp_c": temp[i],
                "inc_bench_deg": sv.inc_deg[i],
                "azi_bench_deg": sv.azi_deg[i],
                "qc": qc[i],
                "azi_true_deg": true_azimuth_deg(sv.azi_deg[i : i + 1], ref.declination_deg)[0],
                "mtf_deg": sv.mtf_deg[i],
                "note": note,
            }
        )
    return rows


def _has_temperature_terms(cal: Any) -> bool:
    return any(
        t is not None and (np.any(t.sf[:, 1:]) or np.any(t.bias[:, 1:]))
        for t in (cal.accel, cal.mag)
    )
