"""The files the pipeline reads and writes itself: bench CSV, calibration JSON, raw series,
well files.

Owns the bench and survey CSV of bench-csv.md (``bench_csv``), the calibration file of cli.md
(``calibration_file``), the raw time series of the stand-free check (``raw_series``), the well
files of ``uncertainty`` and ``clearance`` (``well_file``), each with messages naming the file and
line, WITSML 2.1 trajectories out and in (``witsml``), the well plan (``well_plan``: CSV or
WITSML), and how every command writes its outputs (``outputs``: never over an input, through a
temporary renamed into place). Imports estimators, :mod:`pipeline.errors` and
:mod:`pipeline.messages`.
"""

from pipeline.files.bench_csv import (
    ACCEL_COLUMNS,
    MAG_COLUMNS,
    ROW_LINES_LIMIT,
    SURVEY_COLUMNS,
    BenchTable,
    format_cell,
    problem_lines,
    read_bench_csv,
    reading_limits,
    write_columns,
    write_rows,
)
from pipeline.files.calibration_file import load_calibration, save_calibration
from pipeline.files.outputs import (
    STDOUT,
    PendingFile,
    refuse_overwrite,
    replacing,
    replacing_path,
    same_file,
    write_text,
)
from pipeline.files.raw_series import read_raw_series
from pipeline.files.well_file import VERTICAL_INC_DEG, AziRef, WellFile, read_well_file
from pipeline.files.well_plan import PLAN_COLUMNS, read_plan
from pipeline.files.witsml import RunOut, StationOut, read_trajectory, write_trajectory

__all__ = [
    "ACCEL_COLUMNS",
    "MAG_COLUMNS",
    "PLAN_COLUMNS",
    "ROW_LINES_LIMIT",
    "STDOUT",
    "SURVEY_COLUMNS",
    "VERTICAL_INC_DEG",
    "AziRef",
    "BenchTable",
    "PendingFile",
    "RunOut",
    "StationOut",
    "WellFile",
    "format_cell",
    "load_calibration",
    "problem_lines",
    "read_bench_csv",
    "read_plan",
    "read_raw_series",
    "read_trajectory",
    "read_well_file",
    "reading_limits",
    "refuse_overwrite",
    "replacing",
    "replacing_path",
    "same_file",
    "save_calibration",
    "write_columns",
    "write_rows",
    "write_text",
    "write_trajectory",
]
