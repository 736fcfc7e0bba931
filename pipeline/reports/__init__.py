"""What a person reads about a calibration or a diagnosis: figures and text.

Owns the calibration figures (``calibration_plots``, like the paper's figures 5-8), a fit's
statistics as the file stores and the summary prints them (``fit_stats``), the doctor's verdict as
text (``doctor_text``) and its figures (``doctor_plots``). Imports estimators.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from pipeline.reports.doctor_text import render
from pipeline.reports.fit_stats import fit_mapping, outlier_text, summary_lines

if TYPE_CHECKING:  # matplotlib takes a second to import: imported on first use (__getattr__)
    from pipeline.reports.calibration_plots import StandReadings, plot_accel, plot_mag
    from pipeline.reports.doctor_plots import PLOT_NAMES, write_plots

_LAZY = {
    "PLOT_NAMES": "pipeline.reports.doctor_plots",
    "StandReadings": "pipeline.reports.calibration_plots",
    "plot_accel": "pipeline.reports.calibration_plots",
    "plot_mag": "pipeline.reports.calibration_plots",
    "write_plots": "pipeline.reports.doctor_plots",
}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "PLOT_NAMES",
    "StandReadings",
    "fit_mapping",
    "outlier_text",
    "plot_accel",
    "plot_mag",
    "render",
    "summary_lines",
    "write_plots",
]
