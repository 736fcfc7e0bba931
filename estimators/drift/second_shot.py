"""A second shot at another toolface: two surveys at one depth must give one attitude.

Near vertical a sideways accelerometer bias moves the azimuth by about ``cot(inc)`` (1.6 deg
per mG at 2 deg), and a station sees almost none of it: ``G_L`` takes only the part along the
small lateral gravity, the dip only the part toward magnetic north. Turned on bottom between
two shots (pumps off, the string at one depth), the tool keeps its inclination and azimuth
while a bias fixed in the tool frame turns with it: the difference of the two shots'
corrected surveys measures the cross-axial accelerometer and magnetometer biases apart from
the attitude (a half turn doubles them; the attitude cancels).

Measurement
-----------
With the deviation ``x_s`` of each shot's time applied to its readings,

.. math::

    h(x_1, x_2) = \\begin{bmatrix} I_2(x_2) - I_1(x_1) \\\\ A_2(x_2) - A_1(x_1) \\end{bmatrix},
    \\qquad z = 0

(inclination and eq 12 azimuth, deg, the azimuth difference wrapped), ``J_s = d(I_s, A_s)/dx``
by central differences of the survey maths (smooth at these scales: steps of ``DIFF_STEP``
state units). A bias state moves its axis reading by ``-kappa`` (:mod:`estimators.drift.model`),
so the bias columns of ``J_s`` also give ``d(I_s, A_s)/du``, and each shot's readings' noise
enters as ``R = J_u diag(sigma_u^2) J_u^T``. No reference enters: the shots share the place
and the minute, so neither the field model's error nor its station-to-station variation does.

The filter holds the second shot's state; the first shot's is in the past. Its estimate
``m_1``, covariance ``P_1`` and cross-covariance with the present ``C_21`` are those of a
copy of the state made at the first shot, carried through the predict to the second
(``P_1 + Q``, ``P_1``) and the second shot's own update (:func:`first_shot_now`). Given the
second shot's state, the first's is ``N(m_1 + G (x_2 - m_2), P_1 - G C_21)`` with
``G = C_21^T P_2^-1``, so the pair is a measurement of ``x_2`` alone (:meth:`ShotPair.of_second`),

.. math::

    H = J_2 - J_1 G, \\qquad R' = R + J_1 (P_1 - G C_{21}) J_1^T,

exact for a linear model (the stochastic clone of the first state, marginalised), and the
drift between the shots is in it through ``P_2``, counted once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.core.survey import wrap_deg
from estimators.drift.model import BIAS_SCALE, DriftModel, StationTerms

SECOND_SHOT_NAMES = ("d_inc_deg", "d_azi_deg")
DIFF_STEP = 1e-2  # state units (mG, nT, ppm): truncation far below the readings' noise
# two stations with no pumping between them and their starts at most this far apart are two
# shots at one depth: a turn on bottom takes a minute, a stand drilled far longer
MAX_SHOT_GAP_S = 600.0


@dataclass(frozen=True)
class ShotPair:
    """The two shots' agreement at their states' estimates: ``h`` (2,) the second shot's
    ``(I, A)`` less the first's, ``J1``, ``J2`` (2, n) each shot's Jacobian, ``R`` (2, 2) the
    readings' noise, deg."""

    h: FloatArray
    J1: FloatArray
    J2: FloatArray
    R: FloatArray

    def of_second(
        self, P1: FloatArray, P2: FloatArray, C21: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``H`` (2, n) and ``R`` (2, 2) of the pair as a measurement of the second shot's
        state (the module docstring): ``P1`` the first shot's covariance, ``P2`` the second's,
        ``C21`` the second's cross-covariance with the first."""
        G = np.linalg.solve(P2, C21).T
        H = self.J2 - self.J1 @ G
        R = self.R + self.J1 @ (P1 - G @ C21) @ self.J1.T
        return np.asarray(H, dtype=np.float64), np.asarray(0.5 * (R + R.T), dtype=np.float64)


@dataclass(frozen=True)
class StationUpdate:
    """What a station's update did: ``H``, ``R``, the gain ``K`` applied (consider rows zero),
    the innovation ``y`` and its covariance ``S``."""

    H: FloatArray
    R: FloatArray
    K: FloatArray
    y: FloatArray
    S: FloatArray


def first_shot_now(
    m1: FloatArray, P1: FloatArray, Q: FloatArray, update: StationUpdate | None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The first shot's state as the second shot's update leaves it: ``(m_1, P_1, C_21)``.

    The copy ``[x_2; x_1]`` starts at ``[m_1; m_1]`` with ``[[P_1 + Q, P_1], [P_1, P_1]]``
    (the predict, ``F = I``); the second shot's update acts on ``x_2`` with its own gain and
    on the copy with the optimal one, ``P_1 H^T S^-1``, in Joseph form (``update`` None: the
    station was not learnt from).
    """
    n = m1.size
    A = np.block([[P1 + Q, P1], [P1, P1]])
    if update is not None:
        K1 = np.linalg.solve(update.S.T, (P1 @ update.H.T).T).T
        K = np.vstack([update.K, K1])
        I_KH = np.eye(2 * n) - K @ np.hstack([update.H, np.zeros_like(update.H)])
        A = I_KH @ A @ I_KH.T + K @ update.R @ K.T
        m1 = m1 + K1 @ update.y
    A = 0.5 * (A + A.T)
    return m1, A[n:, n:], A[:n, n:]


def _shot_surveys(model: DriftModel, terms: StationTerms, X: FloatArray) -> FloatArray:
    """``(I, A)`` deg of one shot (``terms`` of one station) under each row of ``X``."""
    rows = X.shape[0]
    many = StationTerms(
        *(np.repeat(a, rows, axis=0) for a in (terms.v, terms.sf_star, terms.bias_star))
    )
    sv = model.surveys(many, X)
    return np.column_stack([sv.inc_deg, sv.azi_deg])


def shot_jacobian(
    model: DriftModel, terms: StationTerms, x: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``(I, A)`` of one shot at ``x`` (2,) and its Jacobian ``(2, n)`` by central differences."""
    n = x.size
    steps = DIFF_STEP * np.eye(n)
    f = _shot_surveys(model, terms, np.vstack([x[None, :], x + steps, x - steps]))
    up, down = f[1 : n + 1], f[n + 1 :]
    J = np.column_stack([up[:, 0] - down[:, 0], wrap_deg(up[:, 1] - down[:, 1])]).T
    return f[0], J / (2.0 * DIFF_STEP)


def shot_pair(
    model: DriftModel,
    first: StationTerms,
    second: StationTerms,
    x: tuple[FloatArray, FloatArray],
    sigma_u: tuple[FloatArray, FloatArray],
) -> ShotPair:
    """The two shots' agreement: ``first``, ``second`` the shots' terms (one station each),
    ``x`` each shot's state estimate, ``sigma_u`` each shot's axis noise (6,) as
    :func:`estimators.drift.model.axis_noise` gives it."""
    (f1, J1), (f2, J2) = (
        shot_jacobian(model, t, xs) for t, xs in zip((first, second), x, strict=True)
    )
    R = reading_R(J1, sigma_u[0]) + reading_R(J2, sigma_u[1])
    return ShotPair(shot_difference(f1, f2), J1, J2, R)


def shot_difference(f1: FloatArray, f2: FloatArray) -> FloatArray:
    """The second shot's ``(I, A)`` less the first's, deg, the azimuth wrapped."""
    return np.array([f2[0] - f1[0], float(wrap_deg(f2[1] - f1[1]))])


def reading_R(J: FloatArray, sigma_u: FloatArray) -> FloatArray:
    """What one shot's axis noise ``sigma_u`` (6,) puts on its ``(I, A)``, ``(2, 2)`` deg^2:
    its bias columns of ``J`` are ``-kappa`` times ``d(I, A)/du``."""
    J_u = -J[:, :6] / BIAS_SCALE
    return np.asarray(J_u @ np.diag(sigma_u**2) @ J_u.T, dtype=np.float64)


__all__ = [
    "DIFF_STEP",
    "MAX_SHOT_GAP_S",
    "SECOND_SHOT_NAMES",
    "ShotPair",
    "StationUpdate",
    "first_shot_now",
    "reading_R",
    "shot_difference",
    "shot_jacobian",
    "shot_pair",
]
