"""The files the pipeline reads and writes itself: bench CSV, calibration JSON, raw series.

Owns the bench and survey CSV of bench-csv.md (``bench_csv``), the calibration file of cli.md
(``calibration_file``) and the raw time series of the stand-free check (``raw_series``), each
with messages naming the file and line, and how every command writes its outputs (``outputs``:
never over an input, through a temporary renamed into place), WITSML 2.1 trajectories out and in
(``witsml``) and the well plan (``well_plan``: CSV or WITSML). Imports estimators,
:mod:`pipeline.errors` and :mod:`pipeline.messages`.
"""

from pipeline.files.bench_csv import (
    ACCEL_COLUMNS,
    MAG_COLUMNS,
    SURVEY_COLUMNS,
    BenchTable,
    format_cell,
    read_bench_csv,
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
from pipeline.files.well_plan import PLAN_COLUMNS, read_plan
from pipeline.files.witsml import RunOut, StationOut, read_trajectory, write_trajectory

__all__ = [
    "ACCEL_COLUMNS",
    "MAG_COLUMNS",
    "PLAN_COLUMNS",
    "STDOUT",
    "SURVEY_COLUMNS",
    "BenchTable",
    "PendingFile",
    "RunOut",
    "StationOut",
    "format_cell",
    "load_calibration",
    "read_bench_csv",
    "read_plan",
    "read_raw_series",
    "read_trajectory",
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
