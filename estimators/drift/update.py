"""One guarded Kalman measurement update: Schmidt consider states, Joseph form, NIS.

.. math::

    S = H P H^T + R, \\qquad K = P H^T S^{-1}, \\qquad K_{c,:} = 0 \\text{ for consider states } c

    x^+ = x + K y, \\qquad P^+ = (I - K H) P (I - K H)^T + K R K^T

Zeroing the consider rows of the optimal gain gives the Schmidt-Kalman gain: those states are not
moved by the measurement, but their covariance and cross-covariances are propagated exactly
(the Joseph form holds for any gain), so the estimated states still account for their
uncertainty. ``NIS = y^T S^{-1} y``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimators.core.sensor_model import FloatArray


@dataclass(frozen=True)
class Innovation:
    """``y``, ``S`` and what follows from them before any state is changed."""

    y: FloatArray
    S: FloatArray
    nis: float
    excitation: FloatArray  # per state: largest share of a measurement's innovation variance


def innovation(P: FloatArray, H: FloatArray, R: FloatArray, y: FloatArray) -> Innovation:
    """``S``, ``NIS`` and each state's excitation ``max_j H_ji^2 P_ii / S_jj``.

    The excitation is the fraction of the station's innovation variance on its most sensitive
    measurement that one state's own uncertainty accounts for: near zero, the station carries
    no information on that state, whatever reaches it would come through its correlations.
    """
    S = H @ P @ H.T + R
    S = 0.5 * (S + S.T)
    L = np.linalg.cholesky(S)
    w = np.linalg.solve(L, y)
    excitation = np.max(H**2 * np.diag(P)[None, :] / np.diag(S)[:, None], axis=0)
    return Innovation(y, S, float(w @ w), excitation)


def schmidt_joseph_update(
    x: FloatArray,
    P: FloatArray,
    H: FloatArray,
    R: FloatArray,
    y: FloatArray,
    consider: NDArray[np.bool_] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``x+``, ``P+`` (symmetric) and the gain ``K`` actually applied."""
    S = H @ P @ H.T + R
    PHT = P @ H.T
    K = np.linalg.solve(S.T, PHT.T).T
    if consider is not None:
        K[consider] = 0.0
    x_post = x + K @ y
    I_KH = np.eye(x.size) - K @ H
    P_post = I_KH @ P @ I_KH.T + K @ R @ K.T
    return x_post, symmetrise(P_post), K


def symmetrise(P: FloatArray) -> FloatArray:
    return np.asarray(0.5 * (P + P.T))


def ensure_positive_definite(P: FloatArray, floor: float = 1e-12) -> tuple[FloatArray, bool]:
    """``P`` itself when Cholesky succeeds; else its eigenvalues floored at ``floor * max``.

    Returns the matrix and whether it had to be repaired (which the tracker records).
    """
    P = symmetrise(P)
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(P)
        w = np.maximum(w, floor * max(float(np.max(np.abs(w))), 1e-300))
        return symmetrise((V * w) @ V.T), True
    return P, False
