"""`pipeline qc`: the paper's roll-test QC, eqs (13)-(15), plus G_L, H_L and dip against references.

Exit 0 pass, 1 fail, 2 bad input (cli.md).
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from estimators.bench.rolltest import Criterion, RollLimits, RollTest, roll_test
from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import FloatArray
from pipeline.cliargs import (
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
    BenchTable,
    format_cell,
    problem_lines,
    read_bench_csv,
    reading_limits,
)
from pipeline.files.calibration_file import load_calibration
from pipeline.messages import warn

BAD_INPUT = 2
FAIL = 1
CMD = "qc"
ROLL_TEST_TILT_DEG = 45.0
ROLL_TEST_POSITIONS = 12
POSITIONS_SHOWN = 50  # rows of the text table; past it, a summary line (--json has every one)


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        CMD,
        help="roll-test QC of a calibration, eqs (13)-(15)",
        description="The paper's roll test: the tool at 45 deg turned through 12 rolls must read "
        "the same inclination (spread < 0.1 deg, eq 13), azimuth (< 1 deg, eq 14) and G_L "
        "(< 0.003 g, eq 15); G_L, H_L and dip are also checked against the references. "
        "Exit 0 pass, 1 fail, 2 bad input. The text lists the first "
        f"{POSITIONS_SHOWN} positions and the first {ROW_LINES_LIMIT} rows left out, then a "
        "summary of the rest (--json lists every one).",
    )
    p.add_argument("csv", metavar="ROLLTEST.csv", help="the roll test's rows (bench-csv.md)")
    add_cal_arg(p)
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    lim = RollLimits()
    g = p.add_argument_group("limits")
    g.add_argument(
        "--max-inc-spread",
        type=float,
        default=lim.inc_deg,
        metavar="DEG",
        help="pass if the inclination spread over the roll is within DEG, eq (13)",
    )
    g.add_argument(
        "--max-azi-spread",
        type=float,
        default=lim.azi_deg,
        metavar="DEG",
        help="pass if the azimuth spread over the roll is within DEG, eq (14)",
    )
    g.add_argument(
        "--max-gl-spread",
        type=float,
        default=lim.gl_g,
        metavar="G",
        help="pass if the total gravity's spread over the roll is within G, g, eq (15)",
    )
    add_tolerance_args(g)
    add_reference_args(p)
    return p


def run(args: argparse.Namespace) -> int:
    ref = reference_from_args(args)
    cal = load_calibration(args.cal)
    cal.require("accel", str(args.cal))
    table = _roll_table(args.csv)
    n = len(table)
    if table.has("temp_c"):
        temp = table.get("temp_c")
    else:
        temp = np.full(n, cal.T_C)
        warn(CMD, f"{args.csv}: no temp_c column: evaluated at T_C = {cal.T_C:g} degC")
    if table.has("g_ref"):
        ref = Reference(
            float(np.median(table.get("g_ref"))),
            ref.field_nt,
            ref.dip_deg,
            ref.declination_deg,
            ref.source,
        )
    G = cal.gravity(table.stack(ACCEL_COLUMNS), temp)
    rt = roll_test(
        G,
        _field(args, table, cal, temp, ref),
        ref,
        RollLimits(args.max_inc_spread, args.max_azi_spread, args.max_gl_spread),
        tolerances_from_args(args),
    )
    if args.json:
        print(json.dumps(_mapping(rt, table, temp, ref, str(args.cal)), indent=1))
    else:
        print(_text(rt, table, temp, args.cal))
    if table.problems:
        return BAD_INPUT
    return 0 if rt.passed else FAIL


def _roll_table(csv: str) -> BenchTable:
    """The roll-test rows; a test that is not the paper's 12 positions at 45 deg is checked all
    the same, with a warning."""
    from transports.can import voltage_ranges  # noqa: PLC0415  (cantools: for the DBC's ranges)

    table = read_bench_csv(
        csv, required=("tilt_deg", *ACCEL_COLUMNS), limits=reading_limits(voltage_ranges())
    )
    for line in problem_lines(table.problems, csv):
        warn(CMD, line)
    n = len(table)
    if n < 2:
        raise CsvFormatError(f"{n} usable rows: a roll test needs several positions", where=csv)
    tilt = table.get("tilt_deg")
    if n != ROLL_TEST_POSITIONS or np.any(np.abs(tilt - ROLL_TEST_TILT_DEG) > 1.0):
        warn(
            CMD,
            f"{csv}: the paper's roll test is {ROLL_TEST_POSITIONS} positions at "
            f"{ROLL_TEST_TILT_DEG:g} deg; this one has {n} at {np.min(tilt):g}..{np.max(tilt):g}"
            " deg (checked all the same)",
        )
    return table


def _field(
    args: argparse.Namespace, table: BenchTable, cal: Calibration, temp: FloatArray, ref: Reference
) -> FloatArray | None:
    """H at each row, or None (with the reason warned) where the file or calibration has none."""
    if not table.has(*MAG_COLUMNS):
        warn(CMD, f"{args.csv}: no magnetometer columns: azimuth, H_L and dip not checked")
        return None
    if cal.mag is None:
        warn(CMD, f"{args.cal}: no 'mag' section: azimuth, H_L and dip not checked")
        return None
    if not ref.has_field:
        warn(
            CMD,
            "no field reference (--ref-field/--ref-dip or --site/--date): H_L, dip "
            "not checked against it",
        )
    return cal.field(table.stack(MAG_COLUMNS), temp)


def _result(c: Criterion) -> str:
    return "not run" if c.passed is None else ("pass" if c.passed else "fail")


def _clean(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _positions(rt: RollTest, table: BenchTable, temp: np.ndarray) -> list[dict[str, Any]]:
    sv = rt.surveys
    out = []
    for i in range(len(table)):
        row: dict[str, Any] = {"station": table.station[i], "line": table.lines[i]}
        row["tilt_deg"] = float(table.get("tilt_deg")[i])
        row["toolface_deg"] = (
            float(table.get("toolface_deg")[i]) if table.has("toolface_deg") else None
        )
        for key in ("inc_deg", "azi_deg", "gtf_deg", "gl_g", "hl_nt", "dip_deg"):
            row[key] = _clean(float(getattr(sv, key)[i]))
        row["temp_c"] = float(temp[i])
        out.append(row)
    return out


def _mapping(
    rt: RollTest, table: BenchTable, temp: np.ndarray, ref: Reference, cal: str
) -> dict[str, Any]:
    return {
        "passed": rt.passed,
        "failed": rt.failed,
        "criteria": [
            {
                "name": c.name,
                "source": c.source,
                "value": _clean(c.value),
                "limit": c.limit,
                "unit": c.unit,
                "result": _result(c),
                "note": c.note,
            }
            for c in rt.criteria
        ],
        "positions": _positions(rt, table, temp),
        "reference": ref.to_mapping(),
        "calibration": cal,
        "rows_left_out": [{"line": p.line, "problem": p.message} for p in table.problems],
    }


def _text(rt: RollTest, table: BenchTable, temp: np.ndarray, cal: str) -> str:
    cols = (
        *("station", "tilt_deg", "toolface_deg", "inc_deg", "azi_deg", "gtf_deg", "gl_g"),
        *("hl_nt", "dip_deg", "temp_c"),
    )
    rows = [[format_cell(c, r.get(c)) for c in cols] for r in _positions(rt, table, temp)]
    widths = [max(len(c), *(len(r[i]) for r in rows)) for i, c in enumerate(cols)]
    lines = [f"roll test of {cal}: {len(table)} positions"]
    lines.append("  ".join(c.rjust(w) for c, w in zip(cols, widths, strict=True)))
    shown = rows[:POSITIONS_SHOWN]
    lines += ["  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in shown]
    if len(rows) > len(shown):
        lines.append(
            f"... {len(rows) - len(shown)} more positions, not listed: the criteria below are "
            "over all of them (--json lists every one)"
        )
    lines.append("")
    lines.append(f"{'criterion':<11} {'source':<9} {'value':>11} {'limit':>9} {'unit':<4} result")
    for c in rt.criteria:
        value = "-" if not math.isfinite(c.value) else f"{c.value:.4g}"
        note = f" ({c.note})" if c.note else ""
        lines.append(
            f"{c.name:<11} {c.source:<9} {value:>11} {c.limit:>9g} {c.unit:<4} {_result(c)}{note}"
        )
    verdict = "PASS" if rt.passed else f"FAIL ({', '.join(rt.failed)})"
    lines.append(f"QC: {verdict}")
    return "\n".join(lines)
