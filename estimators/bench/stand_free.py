"""The stand-free check: a magnitude-only fit to still orientations found in a raw time series.

What a rig-site engineer can do without a stand: hold the tool still in many orientations,
record the raw outputs, and fit the model to the one thing known at every still interval, the
magnitude of gravity (or of the field). Magnitude alone cannot see a rotation of the triad, so
the gauge is fixed by convention (the symmetric-m frame, see :mod:`estimators.bench.observability`)
and the 12-parameter model has 9 free coefficients (3 SF, 3 B, 3 non-orthogonalities): the
9-parameter model of imu_tk.

Intervals are found as in imu_tk (:mod:`estimators.bench.static_intervals`) for each threshold
multiplier 2..10, each set is fitted, and the multiplier whose fit leaves the lowest RMS
magnitude residual per interval is kept. Each interval is one position, its mean the reading;
the weight is the standard error of the interval means (the data's own noise).

The start is the hand method, not the data sheet, since the raw series carries no sheet: per
axis, ``SF = (V_max - V_min) / 2 g`` and ``B = (V_max + V_min) / (2 SF)`` over the interval means.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from estimators.bench.fit import TriadFit, fit_triad
from estimators.bench.stand import AccelStand, MagStand, Noise
from estimators.bench.static_intervals import (
    DEFAULT_INIT_SAMPLES,
    DEFAULT_MIN_SAMPLES,
    DEFAULT_WINDOW,
    init_threshold,
    interval_means,
    static_intervals,
)
from estimators.core.sensor_model import FloatArray, TriadCoefficients, TriadKind
from estimators.core.sheets import SHEETS
from estimators.errors import InsufficientDataError, MwdError

MIN_INTERVALS = 9
MULTIPLIERS = tuple(range(2, 11))


@dataclass(frozen=True)
class StandFreeFit:
    fit: TriadFit
    intervals: list[tuple[int, int]]
    multiplier: float
    threshold: float
    means: FloatArray  # (K, 3) volts
    residual_rms: float  # RMS of |G| - g (g) or |H| - F (nT) over the intervals
    tried: list[dict[str, float | str]] = field(default_factory=list)


def hand_start(kind: TriadKind, means: FloatArray, magnitude: float) -> FloatArray:
    """Per axis ``SF = (max - min) / 2 g``, ``B = (max + min) / (2 SF)``; m zero."""
    hi, lo = means.max(axis=0), means.min(axis=0)
    sf = (hi - lo) / (2.0 * magnitude)
    sf = np.where(sf > 0, sf, SHEETS[kind].sf_nominal)
    c = TriadCoefficients.nominal(kind, 1.0)
    s = np.array(c.sf)
    b = np.array(c.bias)
    s[:, 0] = sf
    b[:, 0] = (hi + lo) / (2.0 * sf)
    return TriadCoefficients(kind, s, b, c.m).to_vector()


@dataclass(frozen=True)
class StillSearch:
    """How still intervals are looked for (imu_tk's way, samples of the series).

    Attributes
    ----------
    n_init : the still stretch at the start that sets the variance threshold
    window : the variance window
    min_samples : the shortest still interval kept
    multipliers : threshold multipliers tried, the best fit kept
    """

    n_init: int = DEFAULT_INIT_SAMPLES
    window: int = DEFAULT_WINDOW
    min_samples: int = DEFAULT_MIN_SAMPLES
    multipliers: Sequence[float] = MULTIPLIERS


def stand_free_fit(
    volts: ArrayLike,
    kind: TriadKind,
    magnitude: float,
    temp_c: ArrayLike | None = None,
    n_params: int = 12,
    T_C: float = 30.0,
    search: StillSearch = StillSearch(),
) -> StandFreeFit:
    """Find still intervals and fit the magnitude-only model; see the module docstring."""
    v = np.asarray(volts, dtype=np.float64)
    temp = None if temp_c is None else np.asarray(temp_c, dtype=np.float64)
    window, min_samples = search.window, search.min_samples
    tau0 = init_threshold(v, search.n_init)
    best: StandFreeFit | None = None
    tried: list[dict[str, float | str]] = []
    most = 0
    for k in search.multipliers:
        intervals = static_intervals(v, k * tau0, window, min_samples)
        most = max(most, len(intervals))
        if len(intervals) < MIN_INTERVALS:
            tried.append({"multiplier": k, "intervals": len(intervals)})
            continue
        means, sem = interval_means(v, intervals)
        t = (
            np.full(len(means), T_C)
            if temp is None
            else np.array([temp[s:e].mean() for s, e in intervals])
        )
        x0 = hand_start(kind, means, magnitude)
        noise = Noise(float(np.median(sem / x0[[0, 8, 16]])))
        stand = (
            AccelStand(means, t, np.full(len(means), magnitude))
            if kind == "accel"
            else MagStand(means, t, None, magnitude)
        )
        try:
            fit = fit_triad(stand, n_params, T_C, noise, x_start=x0)
        except MwdError as exc:
            tried.append({"multiplier": k, "intervals": len(intervals), "error": str(exc)})
            continue
        V = fit.coefficients.to_vector_frame(means, t, T_C)
        rms = float(np.sqrt(np.mean((np.linalg.norm(V, axis=1) - magnitude) ** 2)))
        tried.append({"multiplier": k, "intervals": len(intervals), "E": fit.E, "rms": rms})
        if best is None or rms < best.residual_rms:
            best = StandFreeFit(fit, intervals, k, k * tau0, means, rms)
    if best is None:
        raise InsufficientDataError(
            f"found at most {most} still intervals of {min_samples} samples or more: a "
            f"magnitude-only fit needs {MIN_INTERVALS} (12 or more recommended)"
        )
    return StandFreeFit(
        best.fit,
        best.intervals,
        best.multiplier,
        best.threshold,
        best.means,
        best.residual_rms,
        tried,
    )
