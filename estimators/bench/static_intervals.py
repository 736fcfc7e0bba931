"""Still intervals in a raw sensor time series, by imu_tk's method (Tedaldi et al., ICRA 2014).

A sample is still when the norm of the per-axis sample variance over a centred window of ``w``
samples (101 by default) is below a threshold:

.. math::

    \\left\\| \\left(\\operatorname{var}_w(x), \\operatorname{var}_w(y),
    \\operatorname{var}_w(z)\\right) \\right\\| < k\\, \\tau_0

``tau_0`` is that same norm over an initial interval the tool is known to be still in (imu_tk:
the first 3000 samples), and ``k`` a multiplier (imu_tk tries 2..10 and keeps the one whose
calibration fits best). Runs of still samples at least ``min_samples`` long are the intervals.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray
from estimators.errors import InsufficientDataError

DEFAULT_WINDOW = 101
DEFAULT_MIN_SAMPLES = 100
DEFAULT_INIT_SAMPLES = 3000


def moving_variance_norm(x: ArrayLike, window: int = DEFAULT_WINDOW) -> FloatArray:
    """Norm over the axes of the sample variance in a centred window, NaN where it does not fit.

    Computed from running sums of the data less its median (so the sums stay small and the
    variance does not lose digits to cancellation).
    """
    a = np.asarray(x, dtype=np.float64)
    if window % 2 == 0:
        window += 1
    n = len(a)
    out = np.full(n, np.nan)
    if n < window:
        return out
    d = a - np.median(a, axis=0)
    c1 = np.vstack([np.zeros((1, a.shape[1])), np.cumsum(d, axis=0)])
    c2 = np.vstack([np.zeros((1, a.shape[1])), np.cumsum(d**2, axis=0)])
    s1 = c1[window:] - c1[:-window]
    s2 = c2[window:] - c2[:-window]
    var = np.clip((s2 - s1**2 / window) / (window - 1), 0.0, None)
    h = window // 2
    out[h : n - h] = np.linalg.norm(var, axis=1)
    return out


def init_threshold(x: ArrayLike, n_init: int = DEFAULT_INIT_SAMPLES) -> float:
    """``tau_0``: the variance norm over the first ``n_init`` samples (the tool at rest)."""
    a = np.asarray(x, dtype=np.float64)
    if len(a) < max(n_init, 2):
        raise InsufficientDataError(
            f"{len(a)} samples: the still interval at the start needs {n_init} samples"
        )
    return float(np.linalg.norm(np.var(a[:n_init], axis=0, ddof=1)))


def static_intervals(
    x: ArrayLike,
    threshold: float,
    window: int = DEFAULT_WINDOW,
    min_samples: int = DEFAULT_MIN_SAMPLES,
) -> list[tuple[int, int]]:
    """``[start, end)`` sample ranges of the still intervals at least ``min_samples`` long."""
    still = moving_variance_norm(x, window) < threshold  # NaN edges compare False
    edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True) if e - s >= min_samples]


def interval_means(x: ArrayLike, intervals: list[tuple[int, int]]) -> tuple[FloatArray, FloatArray]:
    """Mean of each interval ``(K, 3)``, and the standard error of each mean ``(K, 3)``."""
    a = np.asarray(x, dtype=np.float64)
    means = np.array([a[s:e].mean(axis=0) for s, e in intervals]).reshape(-1, a.shape[1])
    sem = np.array([a[s:e].std(axis=0, ddof=1) / np.sqrt(e - s) for s, e in intervals]).reshape(
        -1, a.shape[1]
    )
    return means, sem
