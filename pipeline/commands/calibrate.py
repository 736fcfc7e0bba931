"""`pipeline calibrate`: stand rows to a calibration file by the paper's damped Newton-Raphson.

The accelerometers are fitted first (E_g and E_T, eqs 16-20, plus the stand's roll position
where the file has ``toolface_deg``); the magnetometers then use the calibrated G for their dip
and azimuth residuals. Each fit looks for gross errors (a misread tilt) by its residuals and
reports them; ``--drop-outliers`` leaves them out. With ``--no-stand`` the input is a raw time
series (:mod:`pipeline.files.raw_series`) and the fit is the magnitude-only stand-free check.
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import DEFAULT_T_C, FloatArray, TriadCoefficients, TriadKind
from estimators.core.sheets import FLUXGATE, JA5M36, SHEETS
from estimators.errors import (
    CalibrationFileError,
    InputError,
    InsufficientDataError,
    NotConvergedError,
    ReferenceValueError,
)
from pipeline.cliargs import add_reference_args, reference_from_args
from pipeline.files.bench_csv import (
    ACCEL_COLUMNS,
    MAG_COLUMNS,
    ROW_LINES_LIMIT,
    BenchTable,
    problem_lines,
    read_bench_csv,
    reading_limits,
)
from pipeline.files.calibration_file import load_calibration, save_calibration
from pipeline.files.outputs import refuse_overwrite
from pipeline.files.raw_series import read_raw_series
from pipeline.messages import info, warn
from pipeline.progress import ProgressLine, progress_line

if TYPE_CHECKING:
    from estimators.bench.fit import FitProgress, TriadFit
    from estimators.bench.outliers import Outlier
    from estimators.bench.stand import Noise, Stand

# The fits (scipy) and the statistics' report (which imports the doctor's, and so filterpy) are
# imported by the functions that fit, not for the parser: `pipeline calibrate --help` is quick.

BAD_INPUT = 2
NOT_FITTED = 1
CMD = "calibrate"


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        CMD,
        help="fit the paper's model to bench rows (damped Newton-Raphson)",
        description="Fit the 12- or 30-coefficient model of each triad to calibration-stand "
        "rows by the paper's damped Newton-Raphson, and write the calibration with its fit "
        "statistics. Exit 0 fitted; 1 not converged or not enough data; 2 bad input. Of the "
        f"rows left out, the first {ROW_LINES_LIMIT} are named by line, the rest in one line.",
    )
    p.add_argument("bench", type=Path, metavar="BENCH.csv", help="the stand's rows (bench-csv.md)")
    p.add_argument(
        "--params",
        type=int,
        choices=(12, 30),
        required=True,
        help="coefficients per triad: 12 at one temperature, 30 with the temperature cubics",
    )
    p.add_argument(
        "--sensors",
        choices=("accel", "mag", "both"),
        help="default: both when the file has magnetometer columns and a field reference is "
        "given, else accel",
    )
    p.add_argument(
        "-o", "--out", required=True, type=Path, metavar="CAL.json", help="the calibration file"
    )
    p.add_argument(
        "--tc",
        type=float,
        default=DEFAULT_T_C,
        metavar="DEGC",
        help=f"T_C, the nominal temperature of the polynomials (default {DEFAULT_T_C:g})",
    )
    p.add_argument(
        "--noise-g",
        type=float,
        default=JA5M36.noise,
        metavar="G",
        help=f"accelerometer noise per axis of one reading, g; the weights' basis (default "
        f"{JA5M36.noise:g}, the {JA5M36.name} sheet)",
    )
    p.add_argument(
        "--noise-nt",
        type=float,
        default=FLUXGATE.noise,
        metavar="NT",
        help=f"magnetometer noise per axis of one reading, nT (default {FLUXGATE.noise:g})",
    )
    p.add_argument(
        "--exclude",
        action="append",
        default=[],
        metavar="STATIONS",
        help="comma-separated station ids to leave out (repeatable)",
    )
    p.add_argument(
        "--drop-outliers",
        action="store_true",
        help="leave out the positions found to have gross errors, and refit",
    )
    p.add_argument("--plot", type=Path, metavar="DIR", help="write PNG figures here")
    p.add_argument("--serial", help="tool serial number for the calibration file")
    p.add_argument(
        "--cal",
        type=Path,
        metavar="CAL.json",
        help="with --sensors mag: take G from this calibration's accelerometers "
        "(default: fit them from the same rows)",
    )
    p.add_argument("--quiet", action="store_true", help="no summary on stdout, no progress line")
    ns = p.add_argument_group("stand-free check")
    ns.add_argument(
        "--no-stand",
        action="store_true",
        help="BENCH is a raw time series (t_s and three sensor columns, volts; see the README): "
        "find the still intervals and fit the magnitude-only model (9 coefficients)",
    )
    ns.add_argument(
        "--init-s",
        type=float,
        default=30.0,
        metavar="S",
        help="the tool is still for this long at the start, s (threshold basis; default 30)",
    )
    ns.add_argument("--window", type=int, default=101, metavar="N", help="variance window, samples")
    ns.add_argument(
        "--min-still-s",
        type=float,
        default=1.0,
        metavar="S",
        help="shortest still interval used (default 1 s)",
    )
    add_reference_args(p)
    return p


def run(args: argparse.Namespace) -> int:
    refuse_overwrite([("BENCH.csv", args.bench), ("--cal", args.cal)], [("-o", args.out)])
    try:
        return _stand_free(args) if args.no_stand else _stand(args)
    except (InsufficientDataError, NotConvergedError) as exc:
        print(f"pipeline {CMD}: error: {exc}", file=sys.stderr)
        return NOT_FITTED


@dataclass
class _Result:
    fit: TriadFit
    outliers: list[Outlier]
    dropped: bool


class _FitProgress:
    """The fit on the progress line: each Newton step at once, the rows of a pass at most every
    :data:`pipeline.progress.REFRESH_S`."""

    def __init__(self, line: ProgressLine) -> None:
        self.line = line
        self.step: tuple[str, int] | None = None

    def __call__(self, p: FitProgress) -> None:
        step = (p.kind, p.iteration)
        if step == self.step and not self.line.due():
            return
        self.step = step
        E = "" if math.isnan(p.E) else f", E {p.E:.6g}"
        self.line.show(
            f"{p.kind} fit: iteration {p.iteration}{E}, rows {p.rows_done}/{p.rows_total}"
        )


def _fit_checked(
    stand: Stand, n_params: int, T_C: float, noise: Noise, drop: bool, quiet: bool
) -> _Result:
    from estimators.bench.fit import fit_triad  # noqa: PLC0415
    from estimators.bench.outliers import find_outliers  # noqa: PLC0415

    with progress_line(f"pipeline {CMD}", quiet=quiet) as line:  # never into a file or a pipe
        told = None if line is None else _FitProgress(line)
        full = fit_triad(stand, n_params, T_C, noise, progress=told)
        outliers, keep, _ = find_outliers(
            stand, fit=full, n_params=n_params, T_C=T_C, noise=noise, progress=told
        )
        if outliers and drop:  # refit for the positions that would determine what is held
            refit = fit_triad(stand.select(keep), n_params, T_C, noise, progress=told)
            return _Result(refit, outliers, True)
        return _Result(full, outliers, False)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _exclude(table: BenchTable, items: list[str]) -> tuple[BenchTable, list[str]]:
    ids = [s.strip() for item in items for s in item.split(",") if s.strip()]
    unknown = [s for s in ids if s not in table.station]
    if unknown:
        raise InputError(f"--exclude: no station {unknown[0]!r} in the file", where=table.path)
    keep = [s not in ids for s in table.station]
    return table.select(keep), ids


@dataclass(frozen=True)
class _Rows:
    """The table's columns the fits take, each with its default where the file has none."""

    temp_c: FloatArray
    g_ref: FloatArray
    tilt_deg: FloatArray | None
    toolface_deg: FloatArray | None
    azimuth_deg: FloatArray | None


@dataclass(frozen=True)
class _Fits:
    """The fits of the triads, and the gravity the magnetometers were fitted with."""

    results: dict[str, _Result]
    G: FloatArray  # (N, 3) g at each row
    gravity_from: str


def _stand(args: argparse.Namespace) -> int:

    ref = reference_from_args(args)
    need_accel_fit = args.sensors != "mag" or args.cal is None
    table, excluded = _bench_table(args, need_accel_fit)
    sensors = _sensors(args.sensors, table, ref)
    if len(table) == 0:
        raise InsufficientDataError("no usable rows", where=str(args.bench))
    rows = _rows(args, table, ref)
    fits = _fit_triads(args, table, rows, ref, sensors, need_accel_fit)
    results = fits.results
    written = [k for k in ("accel", "mag") if k in results and (k != "accel" or sensors != "mag")]
    magnitude = {"accel": float(np.median(rows.g_ref)), "mag": ref.field_nt or 0.0}
    extra = _provenance(args, ref, table, excluded, fits, written, magnitude)
    cal = Calibration(
        results["accel"].fit.coefficients if "accel" in written else None,
        results["mag"].fit.coefficients if "mag" in written else None,
        args.tc,
        extra,
    )
    save_calibration(_as_others_read_it(cal), args.out)
    _report(args, results, written, table, magnitude)
    if args.plot is not None:
        _plots(args, table, rows, fits, ref)
    info(CMD, f"wrote {args.out}", args.quiet)
    return BAD_INPUT if table.problems else 0


def _as_others_read_it(cal: Calibration) -> Calibration:
    """The calibration, once the checks every command reading ``--cal`` makes accept it: a fit
    the others would refuse is refused here, and nothing is written."""
    try:
        Calibration.from_mapping(cal.to_mapping())
    except CalibrationFileError as exc:
        raise InsufficientDataError(
            f"fit refused: the commands that read a calibration would refuse this one "
            f"({exc.message})"
        ) from None
    return cal


def _bench_table(args: argparse.Namespace, need_accel_fit: bool) -> tuple[BenchTable, list[str]]:
    """The stand rows with the columns the fits need, the stations ``--exclude`` names left
    out (and their ids); every row left out of the file is warned about."""
    from transports.can import voltage_ranges  # noqa: PLC0415  (cantools: for the DBC's ranges)

    sensors = args.sensors
    required: list[str] = []
    if need_accel_fit:
        required += ["tilt_deg", *ACCEL_COLUMNS]
    elif sensors == "mag":
        required += list(ACCEL_COLUMNS)
    if sensors in ("mag", "both"):
        required += list(MAG_COLUMNS)
    if args.params == 30:
        required.append("temp_c")
    table = read_bench_csv(args.bench, required=required, limits=reading_limits(voltage_ranges()))
    for line in problem_lines(table.problems, str(args.bench)):
        warn(CMD, line)
    return _exclude(table, args.exclude)


def _sensors(sensors: str | None, table: BenchTable, ref: Reference) -> str:
    """``--sensors``, or its default: both where the file and the references allow."""
    if sensors is None:
        sensors = "both" if table.has(*MAG_COLUMNS) and ref.has_field else "accel"
        if table.has(*MAG_COLUMNS) and not ref.has_field:
            warn(
                CMD,
                "magnetometer columns but no field reference (--ref-field and --ref-dip, or "
                "--site and --date): calibrating the accelerometers only",
            )
    if sensors in ("mag", "both") and not ref.has_field:
        raise ReferenceValueError(
            "magnetometer calibration needs the field and dip: --ref-field NT --ref-dip DEG, "
            "or --site LAT,LON --date YYYY-MM-DD"
        )
    return sensors


def _rows(args: argparse.Namespace, table: BenchTable, ref: Reference) -> _Rows:
    n, T_C = len(table), args.tc
    if table.has("temp_c"):
        temp = table.get("temp_c")
    else:
        temp = np.full(n, T_C)
        warn(CMD, f"{args.bench}: no temp_c column: the rows are taken at T_C = {T_C:g} degC")
    if args.params == 12 and np.ptp(temp) > 5.0:
        warn(
            CMD,
            f"the rows span {np.ptp(temp):.0f} degC but the 12-parameter model has no "
            "temperature terms: its coefficients average over that span (use --params 30)",
        )
    return _Rows(
        temp,
        table.get("g_ref") if table.has("g_ref") else np.full(n, ref.gravity_g),
        *(
            table.get(c) if table.has(c) else None
            for c in ("tilt_deg", "toolface_deg", "azimuth_deg")
        ),
    )


def _fit_triads(
    args: argparse.Namespace,
    table: BenchTable,
    rows: _Rows,
    ref: Reference,
    sensors: str,
    need_accel_fit: bool,
) -> _Fits:
    """The accelerometers (or the G of ``--cal``), then the magnetometers with that G."""
    from estimators.bench.stand import AccelStand, MagStand, Noise  # noqa: PLC0415

    T_C, temp = args.tc, rows.temp_c
    results: dict[str, _Result] = {}
    if need_accel_fit:
        stand = AccelStand(
            table.stack(ACCEL_COLUMNS), temp, rows.g_ref, rows.tilt_deg, rows.toolface_deg
        )
        results["accel"] = _fit_checked(
            stand, args.params, T_C, Noise(args.noise_g), args.drop_outliers, args.quiet
        )
        G = results["accel"].fit.coefficients.to_vector_frame(stand.volts, temp, T_C)
        gravity_from = "the accelerometer fit of the same rows"
    else:
        prior = load_calibration(args.cal)
        G = prior.gravity(table.stack(ACCEL_COLUMNS), temp)
        gravity_from = f"the accelerometers of {args.cal}"
    if sensors in ("mag", "both"):
        assert ref.field_nt is not None
        mstand = MagStand(
            table.stack(MAG_COLUMNS), temp, G, ref.field_nt, ref.dip_deg, rows.azimuth_deg,
            rows.tilt_deg,
        )  # fmt: skip
        results["mag"] = _fit_checked(
            mstand,
            args.params,
            T_C,
            Noise(args.noise_nt, args.noise_g),
            args.drop_outliers,
            args.quiet,
        )
    return _Fits(results, G, gravity_from)


def _provenance(
    args: argparse.Namespace,
    ref: Reference,
    table: BenchTable,
    excluded: list[str],
    fits: _Fits,
    written: Sequence[str],
    magnitude: dict[str, float],
) -> dict[str, Any]:
    """What the calibration file says of itself: source, bench file, references, fits."""
    from pipeline.reports.fit_stats import fit_mapping  # noqa: PLC0415

    results = fits.results
    starts = {
        k: f"manufacturer's values ({SHEETS[k].name} sheet; paper Table 1): SF "
        f"{SHEETS[k].sf_nominal:g} {'V/g' if k == 'accel' else 'V/nT'}, B 0, m 0"
        for k in ("accel", "mag")
    }
    extra: dict[str, Any] = {
        "serial": args.serial,
        "source": "pipeline calibrate",
        "created": dt.date.today().isoformat(),
        "bench": {
            "file": str(args.bench),
            "sha256": _digest(args.bench),
            "rows_used": len(table),
            "rows_left_out": [{"line": p.line, "problem": p.message} for p in table.problems],
            "excluded_stations": excluded,
        },
        "reference": ref.to_mapping(),
        "gravity_for_magnetometers": fits.gravity_from if "mag" in results else None,
        "fit": {
            k: fit_mapping(
                results[k].fit,
                table.station,
                table.lines,
                magnitude[k],
                results[k].outliers,
                results[k].dropped,
                starts[k],
            )
            for k in written
        },
    }
    if args.serial is None:
        del extra["serial"]
    return extra


def _report(
    args: argparse.Namespace,
    fits: dict[str, _Result],
    written: Sequence[str],
    table: BenchTable,
    magnitude: dict[str, float],
) -> None:
    from pipeline.reports.fit_stats import outlier_text, summary_lines  # noqa: PLC0415

    for k, res in fits.items():  # a triad fitted only to give G still reports its outliers
        for o in res.outliers:
            action = (
                "left out (--drop-outliers)"
                if res.dropped
                else f"leave it out with --exclude {table.station[o.position]} or --drop-outliers"
            )
            tilt = float(table.get("tilt_deg")[o.position]) if table.has("tilt_deg") else None
            text = outlier_text(o, table.station, table.lines, magnitude[k], tilt)
            warn(CMD, f"{k}: {text}; {action}")
        for text in _fit_warnings(res.fit):
            warn(CMD, f"{k}: {text}")
        if not args.quiet and k in written:
            print("\n".join(summary_lines(res.fit, magnitude[k])))


def _fit_warnings(fit: TriadFit) -> list[str]:
    """What the data could not decide, and how it was decided for them."""
    out = []
    conventions = [g for g in fit.gauge if g.fixed_by.startswith("convention")]
    if conventions and len(fit.references) > 1:
        out.append(
            f"the rows do not show the triad's rotation about the "
            f"{', '.join(g.axis for g in conventions)}: fixed by "
            f"{'; '.join(g.fixed_by for g in conventions)}; toolface from this calibration "
            "carries that unknown roll offset (a toolface_deg column would remove it)"
        )
    if fit.sign_fixed_by is not None:
        out.append(f"the sign of G is fixed by {fit.sign_fixed_by}")
    u = fit.undetermined
    if u is not None and u.noise_scale > 1.0:
        out.append(
            f"the residuals are {u.noise_scale:.3g} times their expected noise (reduced "
            f"chi-square {fit.chi2_reduced:.3g}): the stand references (tilts set by eye?) or the "
            "noise (--noise-g, --noise-nt) do not describe these rows; judged at that noise"
        )
    if u is not None:
        prior = ", ".join(f"{name} {v:g} +- {sd:.2g}" for name, (v, sd) in u.prior.items())
        out.append(
            f"not determined by these positions, held at the data-sheet prior: {prior} "
            "(positions that would determine them are in the summary and the calibration file)"
        )
    return out


def _plots(
    args: argparse.Namespace, table: BenchTable, rows: _Rows, fits: _Fits, ref: Reference
) -> None:
    # matplotlib takes longer to import than a fit takes to run: only when figures are asked for
    from pipeline.reports.calibration_plots import (  # noqa: PLC0415
        StandReadings,
        plot_accel,
        plot_mag,
    )

    T_C, temp, results = args.tc, rows.temp_c, fits.results
    stand = StandReadings(temp, rows.tilt_deg, rows.azimuth_deg)
    written: list[Path] = []
    if "accel" in results:
        before = TriadCoefficients.nominal("accel", JA5M36.sf_nominal)
        v = table.stack(ACCEL_COLUMNS)
        G_before = before.to_vector_frame(v, temp, T_C)
        written += plot_accel(args.plot, stand, G_before, fits.G, rows.g_ref, args.params)
    if "mag" in results and ref.field_nt is not None:
        before = TriadCoefficients.nominal("mag", FLUXGATE.sf_nominal)
        v = table.stack(MAG_COLUMNS)
        H_before = before.to_vector_frame(v, temp, T_C)
        H_after = results["mag"].fit.coefficients.to_vector_frame(v, temp, T_C)
        written += plot_mag(args.plot, stand, fits.G, H_before, H_after, ref, args.params)
    info(CMD, f"figures: {', '.join(str(p) for p in written)}", args.quiet)


def _stand_free(args: argparse.Namespace) -> int:
    from estimators.bench.stand_free import StillSearch, stand_free_fit  # noqa: PLC0415
    from pipeline.reports.fit_stats import fit_mapping, summary_lines  # noqa: PLC0415

    ref = reference_from_args(args)
    if args.sensors == "both":
        raise InputError("--no-stand fits one triad at a time: --sensors accel or mag")
    kind: TriadKind = "mag" if args.sensors == "mag" else "accel"
    series = read_raw_series(args.bench, kind)
    if args.params == 30 and series.temp_c is None:
        raise InputError("a 30-parameter fit needs a temp_c column", where=str(args.bench))
    if kind == "mag":
        if ref.field_nt is None:
            raise ReferenceValueError("the stand-free magnetometer fit needs --ref-field")
        magnitude = ref.field_nt
    else:
        magnitude = ref.gravity_g
    rate = series.rate_hz
    n_init = round(args.init_s * rate)
    min_samples = round(args.min_still_s * rate)
    result = stand_free_fit(
        series.v,
        kind,
        magnitude,
        series.temp_c,
        args.params,
        args.tc,
        StillSearch(n_init=n_init, window=args.window, min_samples=min_samples),
    )
    fit = result.fit
    stations = [str(i + 1) for i in range(len(result.intervals))]
    lines = [0] * len(stations)
    stats = fit_mapping(
        fit,
        stations,
        lines,
        magnitude,
        start="the hand method: per axis SF = "
        "(V_max - V_min) / 2g and B = (V_max + V_min) / (2 SF) over the still intervals",
    )
    stats["still_intervals"] = {
        "method": "imu_tk: norm of the per-axis variance over a centred window below "
        "multiplier x its value over the initial still period",
        "window_samples": args.window,
        "init_samples": n_init,
        "min_samples": min_samples,
        "multiplier": result.multiplier,
        "threshold": result.threshold,
        "tried": result.tried,
        "intervals": [
            {"start_s": float(series.t_s[s]), "end_s": float(series.t_s[e - 1]), "samples": e - s}
            for s, e in result.intervals
        ],
    }
    unit = "g" if kind == "accel" else "nT"
    stats["magnitude_residual_rms"] = {"value": result.residual_rms, "unit": unit}
    extra: dict[str, Any] = {
        "source": "pipeline calibrate --no-stand",
        "created": dt.date.today().isoformat(),
        "bench": {"file": str(args.bench), "sha256": _digest(args.bench), "samples": len(series)},
        "reference": ref.to_mapping(),
        "fit": {kind: stats},
    }
    if args.serial is not None:
        extra["serial"] = args.serial
    cal = Calibration(
        fit.coefficients if kind == "accel" else None,
        fit.coefficients if kind == "mag" else None,
        args.tc,
        extra,
    )
    save_calibration(_as_others_read_it(cal), args.out)
    if not args.quiet:
        print(
            f"{kind}: {len(result.intervals)} still intervals in {len(series)} samples at "
            f"{rate:.4g} Hz (threshold multiplier {result.multiplier:g}); RMS of "
            f"|{'G' if kind == 'accel' else 'H'}| - {magnitude:g} over them: "
            f"{result.residual_rms:.3g} {unit}"
        )
        print("\n".join(summary_lines(fit, magnitude)))
    info(CMD, f"wrote {args.out}", args.quiet)
    return 0
