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
The first shot was a station like any other: its ``G_L``, ``H_L`` and dip against the
references. The second adds only what the first did not have, its difference from the first:

.. math::

    h(x_1, x_2) = f(x_2, u_2) - f(x_1, u_1), \\qquad
    f = [G_L\\ (mG),\\ H_L\\ (nT),\\ dip,\\ I,\\ A\\ (deg)], \\qquad z = 0

(eq 12 azimuth, the difference wrapped). The references do not enter: the shots share the
place and the minute, so their error is the first shot's, counted once, there. Set against
the references again, the second shot would count it twice. ``J_s = df/dx`` at each shot's
state (the analytic ``G_L, H_L, dip`` rows of :meth:`estimators.drift.model.DriftModel.linearise`,
central differences of the survey maths for ``I, A``, steps of ``DIFF_STEP`` state units);
``J_u,s = df/du`` (a bias state moves its axis reading by ``-kappa``,
:mod:`estimators.drift.model`, so the ``I, A`` rows come from the bias columns) and the
readings' noise of the difference is ``w = J_u,2 n_2 - J_u,1 n_1``,
``R_w = J_u,1 Sigma_1 J_u,1^T + J_u,2 Sigma_2 J_u,2^T``.

The filter holds the second shot's state; the first shot's is in the past, its estimate
``m_1`` and covariance ``P_1`` those the first shot's update left (:class:`FirstShot`). With
``e = x_est - x_true``, the predict and any restart between the shots (the doctor's step,
``dx`` added to the estimate, ``var`` to ``P``) give ``e_2 = e_1 + q``, ``q`` independent of
the rest: ``Cov(e_2, e_1) = P_1``, ``Var(e_2) = P_2`` (the filter's own prior), so a pair
across a restart compares the stepped state with the unstepped one and stays exact. The
first shot's update used its readings, ``e_1 = (I - K_1 H_1) e_1^- - K_1 (J^u_1 n_1 + e_ref)``,
so it has already told something of the noise the pair takes again. Given it, ``n_1`` is
``N(n_hat, n_cov)`` with ``n_hat = L y_1``, ``L = -Sigma_1 J^u_1^T S_1^-1`` (``J^u_1`` the rows
of ``dz/du`` the update used): the pair's prediction takes ``J_u,1 n_hat`` off ``h``, ``R_w``
has ``n_cov`` in place of ``Sigma_1``, and the state error's covariance with what is left of
``w`` is ``C`` (:func:`first_shot`; ``K_1 J^u_1 Sigma_1 J_u,1^T`` for the optimal gain). The
pair's innovation ``y = -(J_2 e_2 - J_1 e_1 + w)`` then has

.. math::

    B = Cov(J_2 e_2 - J_1 e_1 + w,\\ e_2) = J_2 P_2 - J_1 P_1 + C^T, \\qquad
    S = J_2 P_2 J_2^T + J_1 P_1 J_1^T - J_2 P_1 J_1^T - J_1 P_1 J_2^T + R_w
        + (J_2 - J_1) C + C^T (J_2 - J_1)^T

and is a measurement of ``x_2`` alone (:meth:`ShotPair.of_second`) with ``H = B P_2^-1`` and
``R = S - H P_2 H^T`` (the first shot's state marginalised, as a stochastic clone): for a
linear model the same as conditioning on both shots at once, the references counted once
(``tests/test_second_shot_pairs.py``). A third shot at the depth pairs with the second the
same way, the second's pair update in the place of a station's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.core.survey import wrap_deg
from estimators.drift.model import BIAS_SCALE, DriftModel, StationTerms

SECOND_SHOT_NAMES = ("d_gl_mg", "d_hl_nt", "d_dip_deg", "d_inc_deg", "d_azi_deg")
SECOND_SHOT_UNITS = ("mG", "nT", "deg", "deg", "deg")
N_PAIR = len(SECOND_SHOT_NAMES)
DIFF_STEP = 1e-2  # state units (mG, nT, ppm): truncation far below the readings' noise
# two stations with no pumping between them and their starts at most this far apart are two
# shots at one depth: a turn on bottom takes a minute, a stand drilled far longer
MAX_SHOT_GAP_S = 600.0


@dataclass(frozen=True)
class StationUpdate:
    """One update the filter applied: the prior ``P`` (n, n), ``H`` (m, n), the gain ``K``
    (n, m) applied (consider rows zero), the innovation ``y`` (m,) and its covariance ``S``."""

    P: FloatArray
    H: FloatArray
    K: FloatArray
    y: FloatArray
    S: FloatArray


@dataclass(frozen=True)
class FirstShot:
    """What a shot's update left for the shot after it at its depth: the posterior ``P``
    (n, n), its readings' noise ``n`` (6,) as that update estimated it (``n_hat``), what is
    left of it (``n_cov``, (6, 6)), the state error's covariance with that rest (``cross``,
    (n, 6)), and the readings' own noise ``sigma_u`` (6,)."""

    P: FloatArray
    n_hat: FloatArray
    n_cov: FloatArray
    cross: FloatArray
    sigma_u: FloatArray


def first_shot(
    update: StationUpdate | None, P: FloatArray, J_u: FloatArray, sigma_u: FloatArray
) -> FirstShot:
    """The :class:`FirstShot` of a shot whose update was ``update`` (None: nothing learnt),
    ``P`` after it, ``J_u`` (m, 6) the rows of ``dz/du`` it used, ``sigma_u`` its axis noise.

    The update's innovation carries ``-J_u n``: ``Cov(n, y) = -Sigma J_u^T``, so
    ``n_hat = L y`` and ``n_cov = Sigma - L S L^T`` with ``L = Cov(n, y) S^-1``; the state
    error after it, ``e = e^- + K y``, has ``Cov(e, n) = -K J_u Sigma`` and
    ``Cov(e, y) = K S - P^- H^T`` (zero for the optimal gain), so
    ``cross = Cov(e, n) - Cov(e, y) L^T``.
    """
    Sigma = np.diag(sigma_u**2)
    if update is None:
        return FirstShot(
            P, np.zeros(sigma_u.size), Sigma, np.zeros((P.shape[0], sigma_u.size)), sigma_u
        )
    cov_ny = -Sigma @ J_u.T
    L = np.linalg.solve(update.S.T, cov_ny.T).T
    n_cov = Sigma - L @ update.S @ L.T
    cov_ey = update.K @ update.S - update.P @ update.H.T
    cross = -update.K @ J_u @ Sigma - cov_ey @ L.T
    return FirstShot(P, L @ update.y, 0.5 * (n_cov + n_cov.T), cross, sigma_u)


@dataclass(frozen=True)
class ShotPair:
    """The two shots' difference at their states' estimates: ``h`` (5,) the second shot's
    ``f`` less the first's, ``J1``, ``J2`` (5, n) each shot's ``df/dx``, ``J_u1``, ``J_u2``
    (5, 6) each shot's ``df/du``, ``R`` (5, 5) both shots' readings' noise."""

    h: FloatArray
    J1: FloatArray
    J2: FloatArray
    J_u1: FloatArray
    J_u2: FloatArray
    R: FloatArray

    def of_second(
        self, first: FirstShot, P2: FloatArray, F: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``H`` (5, n), ``R`` (5, 5) and the innovation ``y`` (5,) of the pair as a
        measurement of the second shot's state, ``P2`` its prior covariance, given what the
        first shot's update left (the module docstring); ``F`` the transition from the first
        shot to the second (None: the identity of random walks). With drift rates
        ``e_2 = F e_1 + q``: ``Cov(e_2, e_1) = F P_1``, and the first shot's state error
        reaches the second's correlation with the readings' rest as ``F C``."""
        Ju1 = self.J_u1
        h = self.h + Ju1 @ first.n_hat
        R_w = self.R - Ju1 @ (np.diag(first.sigma_u**2) - first.n_cov) @ Ju1.T
        C = -first.cross @ Ju1.T
        J1, J2, P1 = self.J1, self.J2, first.P
        if F is None:
            B = J2 @ P2 - J1 @ P1 + C.T
            D = J2 - J1
            S = J2 @ P2 @ J2.T + J1 @ P1 @ J1.T - J2 @ P1 @ J1.T - J1 @ P1 @ J2.T + R_w
            S = S + D @ C + C.T @ D.T
        else:
            P21, C2 = F @ P1, F @ C  # Cov(e_2, e_1), Cov(e_2, w)
            B = J2 @ P2 - J1 @ P21.T + C2.T
            S = J2 @ P2 @ J2.T + J1 @ P1 @ J1.T - J2 @ P21 @ J1.T - J1 @ P21.T @ J2.T + R_w
            E = J2 @ C2 - J1 @ C
            S = S + E + E.T
        H = np.linalg.solve(P2, B.T).T
        R = S - H @ B.T
        return (
            np.asarray(H, dtype=np.float64),
            np.asarray(0.5 * (R + R.T), dtype=np.float64),
            np.asarray(-h, dtype=np.float64),
        )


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
    """``(I, A)`` of one shot at ``x`` (n,) and its Jacobian ``(2, n)`` by central differences."""
    n = x.size
    steps = DIFF_STEP * np.eye(n)
    f = _shot_surveys(model, terms, np.vstack([x[None, :], x + steps, x - steps]))
    up, down = f[1 : n + 1], f[n + 1 :]
    J = np.column_stack([up[:, 0] - down[:, 0], wrap_deg(up[:, 1] - down[:, 1])]).T
    return f[0], J / (2.0 * DIFF_STEP)


def shot_values(
    model: DriftModel, terms: StationTerms, x: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``f`` (5,) of one shot at ``x``, ``df/dx`` (5, n) and ``df/du`` (5, 6)."""
    h, H, J_u = (a[0] for a in model.linearise(terms, x))
    f_ia, J_ia = shot_jacobian(model, terms, x)
    J_u_ia = -J_ia[:, :6] / BIAS_SCALE
    return np.concatenate([h, f_ia]), np.vstack([H, J_ia]), np.vstack([J_u, J_u_ia])


def shot_pair(
    model: DriftModel,
    first: StationTerms,
    second: StationTerms,
    x: tuple[FloatArray, FloatArray],
    sigma_u: tuple[FloatArray, FloatArray],
) -> ShotPair:
    """The two shots' difference: ``first``, ``second`` the shots' terms (one station each),
    ``x`` each shot's state estimate, ``sigma_u`` each shot's axis noise (6,) as
    :func:`estimators.drift.model.axis_noise` gives it."""
    (f1, J1, Ju1), (f2, J2, Ju2) = (
        shot_values(model, t, xs) for t, xs in zip((first, second), x, strict=True)
    )
    R = Ju1 @ np.diag(sigma_u[0] ** 2) @ Ju1.T + Ju2 @ np.diag(sigma_u[1] ** 2) @ Ju2.T
    h = f2 - f1
    h[-1] = float(wrap_deg(h[-1]))
    return ShotPair(h, J1, J2, Ju1, Ju2, np.asarray(0.5 * (R + R.T), dtype=np.float64))


def shot_difference(f1: FloatArray, f2: FloatArray) -> FloatArray:
    """The second shot's ``(I, A)`` less the first's, deg, the azimuth wrapped."""
    return np.array([f2[0] - f1[0], float(wrap_deg(f2[1] - f1[1]))])


def reading_R(J: FloatArray, sigma_u: FloatArray) -> FloatArray:
    """What one shot's axis noise ``sigma_u`` (6,) puts on its ``(I, A)``, ``(2, 2)`` deg^2:
    its bias columns of ``J`` (2, n) are ``-kappa`` times ``d(I, A)/du``."""
    J_u = -J[:, :6] / BIAS_SCALE
    return np.asarray(J_u @ np.diag(sigma_u**2) @ J_u.T, dtype=np.float64)


__all__ = [
    "DIFF_STEP",
    "MAX_SHOT_GAP_S",
    "N_PAIR",
    "SECOND_SHOT_NAMES",
    "SECOND_SHOT_UNITS",
    "FirstShot",
    "ShotPair",
    "StationUpdate",
    "first_shot",
    "reading_R",
    "shot_difference",
    "shot_jacobian",
    "shot_pair",
    "shot_values",
]
