"""The calibration lab: the paper's model fitted to stand readings, and its roll-test QC.

Owns the damped Newton-Raphson of eqs 21-22 (``newton``), the inverse model with its Jacobian in
the 30 coefficients (``triad_jacobian``), the stand's residuals (``residuals``, eqs 16-17) and
readings (``stand``), what a set of positions can determine (``observability``), the scaled
problem (``problem``) and the fit with its statistics (``fit``), gross errors (``outliers``),
the stand-free check (``static_intervals``, ``stand_free``) and the roll test (``rolltest``,
eqs 13-15). Imports :mod:`estimators.core`.
"""

from estimators.bench.fit import FitProgress, TriadFit, fit_triad
from estimators.bench.newton import EPS_PAPER, NewtonSettings
from estimators.bench.outliers import Outlier, find_outliers
from estimators.bench.rolltest import Criterion, RollLimits, RollTest, roll_test
from estimators.bench.stand import AZIMUTH_MIN_SIN, AccelStand, MagStand, Noise, Stand
from estimators.bench.stand_free import StillSearch, stand_free_fit

__all__ = [
    "AZIMUTH_MIN_SIN",
    "EPS_PAPER",
    "AccelStand",
    "Criterion",
    "FitProgress",
    "MagStand",
    "NewtonSettings",
    "Noise",
    "Outlier",
    "RollLimits",
    "RollTest",
    "Stand",
    "StillSearch",
    "TriadFit",
    "find_outliers",
    "fit_triad",
    "roll_test",
    "stand_free_fit",
]
