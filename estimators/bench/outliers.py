"""Stand positions with a gross error (a misread tilt, a bumped stand), found by their residual.

Each residual is already in units of its expected noise. Its robust scale over the positions is
``s = max(1, 1.4826 median|r|)`` (so that a model error or a misjudged noise level, which
raises every residual alike, does not make every position an outlier), and a position's score
is its largest ``|r| / s``. A gross error also pulls the fit, which spreads part of it over the
other positions; so positions are removed one at a time, worst first, refitting each time, until
no score exceeds the threshold. Each one is then reported with its residual at the fit without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estimators.bench.fit import TriadFit, fit_triad
from estimators.bench.problem import station_residuals
from estimators.bench.stand import Stand
from estimators.bench.triad_jacobian import vectors
from estimators.core.sensor_model import FloatArray
from estimators.errors import InsufficientDataError, NotConvergedError

OUTLIER_SCORE = 8.0  # robust sigmas
MAX_OUTLIER_FRACTION = 0.1


@dataclass(frozen=True)
class Outlier:
    """One position found to disagree with the others."""

    position: int  # index into the stand data given
    residual: str  # which residual: g, tilt, toolface, field, dip, azimuth
    score: float  # robust sigmas when it was removed
    value: float  # the residual at the fit without it, in the residual's unit
    unit: str
    sigmas: float  # the same in expected-noise units


def robust_scores(residuals: dict[str, FloatArray]) -> tuple[FloatArray, list[str]]:
    """Per position: the largest robustly scaled residual, and which residual it is."""
    names = list(residuals)
    z = []
    for name in names:
        r = np.abs(residuals[name])
        scale = max(1.0, 1.4826 * float(np.nanmedian(r)))
        z.append(np.nan_to_num(r / scale, nan=0.0))
    Z = np.vstack(z)
    worst = np.argmax(Z, axis=0)
    return Z.max(axis=0), [names[i] for i in worst]


def find_outliers(
    stand: Stand,
    threshold: float = OUTLIER_SCORE,
    max_fraction: float = MAX_OUTLIER_FRACTION,
    fit: TriadFit | None = None,
    **fit_args: Any,
) -> tuple[list[Outlier], NDArray[np.bool_], TriadFit]:
    """Remove the worst position while its score exceeds ``threshold``; see the module docstring.

    ``fit`` is the fit of every position where the caller has it (else it is made here). The
    search stops early where the positions left no longer give a fit (too few, or one that does
    not converge): what it found until then stands. Returns the outliers (worst first), the mask
    of positions kept, and the fit of those (``fit`` itself when none were found).
    """
    n = len(stand)
    keep = np.ones(n, dtype=bool)
    found: list[tuple[int, str, float]] = []
    args = {**fit_args, "design": False}
    clean = fit if fit is not None else fit_triad(stand, **args)
    while len(found) < max_fraction * n:
        scores, which = robust_scores(clean.station_residuals)
        j = int(np.argmax(scores))
        if scores[j] < threshold:
            break
        pos = int(np.flatnonzero(keep)[j])
        trial = keep.copy()
        trial[pos] = False
        try:
            clean = fit_triad(stand.select(trial), **args)
        except (InsufficientDataError, NotConvergedError):
            break
        keep = trial
        found.append((pos, which[j], float(scores[j])))
    if not found:
        return [], keep, clean
    T_C = fit_args.get("T_C", clean.T_C)
    V = vectors(stand.kind, clean.coefficients.to_vector(), stand.volts, stand.temp_c, T_C)
    blocks = stand.blocks(V, clean.noise)
    sigma = np.concatenate([b.sigma for b in blocks])
    weighted, raw = station_residuals(blocks, sigma, n)
    units = {b.name: b.unit for b in blocks}
    out = [
        Outlier(pos, name, score, float(raw[name][pos]), units[name], float(weighted[name][pos]))
        for pos, name, score in found
    ]
    return out, keep, clean
