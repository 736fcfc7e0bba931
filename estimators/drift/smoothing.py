"""Rauch-Tung-Striebel smoothing of a filtered sequence.

With the filtered ``x_k|k``, ``P_k|k`` and the transition ``x_{k+1} = F_k x_k + w_k``,
``w_k ~ N(0, Q_k)``, backwards from the last step:

.. math::

    P_{k+1|k} = F_k P_{k|k} F_k^T + Q_k, \\qquad C_k = P_{k|k} F_k^T P_{k+1|k}^{-1}

    x_{k|N} = x_{k|k} + C_k (x_{k+1|N} - F_k x_{k|k}), \\qquad
    P_{k|N} = P_{k|k} + C_k (P_{k+1|N} - P_{k+1|k}) C_k^T

``Fs[k]`` and ``Qs[k]`` take step k to k+1 (filterpy's standalone ``rts_smoother`` convention);
the last entries are unused.

A filter restarted around a known step (:meth:`estimators.drift.tracker.DriftTracker.restart`)
is smoothed a segment at a time (:func:`rts_smooth_segments`): the step is not drift, and a
pass across it would spread it back over the stations before. So is one cut at a jar the
doctor judged unchanged (:meth:`estimators.drift.tracker.DriftTracker.cut`): a change too small
to judge is no drift either.

Why not filterpy's ``KalmanFilter.rts_smoother``: it gives the same result (to 5e-15 of its
size, seen; tested to 1e-9) and is about 1.35 times faster (``python -m benchmarks.run --only
drift``, 48 and 400 stations), but its explicit inverse and unsymmetrised ``P`` move the
doctor's fitted bias jump on ``recordings/jar-damaged`` in the 11th digit, and the shipped
outputs stay byte for byte; half a millisecond a run is not worth that.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray
from estimators.drift.update import symmetrise


def rts_smooth(
    xs: ArrayLike, Ps: ArrayLike, Fs: ArrayLike, Qs: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Smoothed means ``(N, n)``, covariances ``(N, n, n)`` and gains ``C`` ``(N, n, n)``."""
    x = np.array(xs, dtype=np.float64)
    P = np.array(Ps, dtype=np.float64)
    F = np.asarray(Fs, dtype=np.float64)
    Q = np.asarray(Qs, dtype=np.float64)
    if x.ndim != 2 or P.shape != (x.shape[0], x.shape[1], x.shape[1]):
        raise ValueError(f"xs (N, n) and Ps (N, n, n) disagree: {x.shape}, {P.shape}")
    n = x.shape[0]
    C = np.zeros_like(P)
    for k in range(n - 2, -1, -1):
        P_pred = symmetrise(F[k] @ P[k] @ F[k].T + Q[k])
        # C = P F^T P_pred^-1, by a solve on the symmetric P_pred
        C[k] = np.linalg.solve(P_pred, F[k] @ P[k]).T
        x[k] = x[k] + C[k] @ (x[k + 1] - F[k] @ x[k])
        P[k] = symmetrise(P[k] + C[k] @ (P[k + 1] - P_pred) @ C[k].T)
    return x, P, C


def rts_smooth_segments(
    xs: ArrayLike, Ps: ArrayLike, Fs: ArrayLike, Qs: ArrayLike, starts: Sequence[int] = ()
) -> tuple[FloatArray, FloatArray]:
    """:func:`rts_smooth` on each stretch between restarts on its own: each index of ``starts``
    begins a new segment, and nothing is carried across from the one after it."""
    x = np.array(xs, dtype=np.float64)
    P = np.array(Ps, dtype=np.float64)
    F = np.asarray(Fs, dtype=np.float64)
    Q = np.asarray(Qs, dtype=np.float64)
    n = x.shape[0]
    bounds = [0, *sorted(k for k in set(starts) if 0 < k < n), n]
    for a, b in pairwise(bounds):
        x[a:b], P[a:b], _ = rts_smooth(x[a:b], P[a:b], F[a:b], Q[a:b])
    return x, P
