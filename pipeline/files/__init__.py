"""The files the pipeline reads and writes itself: bench CSV, calibration JSON, raw series,
well files.

Owns the bench and survey CSV of bench-csv.md (``bench_csv``), the calibration file of cli.md
(``calibration_file``), the raw time series of the stand-free check (``raw_series``) and the well
files of ``uncertainty`` and ``clearance`` (``well_file``), each with messages naming the file and
line. Imports estimators and :mod:`pipeline.messages`.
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
from pipeline.files.raw_series import read_raw_series
from pipeline.files.well_file import AziRef, WellFile, read_well_file

__all__ = [
    "ACCEL_COLUMNS",
    "MAG_COLUMNS",
    "SURVEY_COLUMNS",
    "AziRef",
    "BenchTable",
    "WellFile",
    "format_cell",
    "load_calibration",
    "read_bench_csv",
    "read_raw_series",
    "read_well_file",
    "save_calibration",
    "write_columns",
    "write_rows",
]
