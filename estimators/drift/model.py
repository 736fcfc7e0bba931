"""The drift tracker's state and measurement model: the sensor model with deviations applied.

State
-----
The state ``x`` (12,) is the deviation of the tool from its bench calibration, in units chosen
so that every entry is of order one to a few hundred (a well-conditioned ``P``):

====================  ========  ===============================================================
``b_A_mg`` .. C       mG        added to the bias ``B_i`` of accelerometer i
``b_X_nt`` .. Z       nT        added to the bias ``B_i`` of magnetometer i
``sf_A_ppm`` .. Z     ppm       relative change of the whole scale factor polynomial of sensor i
====================  ========  ===============================================================

so that with the bench polynomials ``SF*_i``, ``B*_i`` (eqs 1, 2) at the station's temperature

.. math::

    u_i = \\frac{V_i}{SF^*_i\\,(1 + 10^{-6} s_i)} - (B^*_i + \\kappa_i b_i), \\qquad
    \\mathbf G = D (I - m_a) \\mathbf u_a, \\qquad \\mathbf H = (I - m_m) \\mathbf u_m

(eqs 3-8; ``kappa`` is 1e-3 g/mG for the accelerometers and 1 for the magnetometers). This is the
same deviation the simulator applies (``pipeline/sim/run.py``), and the one temperature history
and ageing produce: an offset of the bias and a relative change of the gain.

Process
-------
By default each state is an independent random walk, ``F = I`` and ``Q = diag(q) dt`` with
``q_i = sigma_walk,i^2 / 3600`` per second, ``sigma_walk`` the sensor sheet's
``bias_walk_per_sqrt_h`` / ``sf_walk_per_sqrt_h`` (:mod:`estimators.core.sheets`).

Drift rates (optional, :class:`DriftProcess` with ``rate_tau_s``): a temperature history and
ageing move a coefficient smoothly over a station, not by independent steps. Each core state
``x`` then has a rate ``r`` (state units per hour, ``RATE_NAMES``, after every other state), a
first-order Gauss-Markov process of correlation time ``tau``, and ``x`` is its integral:

.. math::

    \\dot x = r, \\qquad \\dot r = -r / \\tau + w, \\qquad E[w(t) w(s)] = q\\,\\delta(t - s),
    \\qquad q = \\sigma_{walk}^2 / \\tau^2

so that over times much longer than ``tau`` ``x`` walks at the sheet's ``sigma_walk`` (its
increments' variance ``q tau^2 dt``), and over a station it moves along its rate. With
``a = dt / tau`` and ``e = exp(-a)`` the exact discretisation (Van Loan's
``expm([[-A, G q G^T], [0, A^T]] dt)``, ``tests/test_drift_process.py``) is

.. math::

    F = \\begin{bmatrix} 1 & \\tau (1 - e) \\\\ 0 & e \\end{bmatrix}, \\quad
    Q = \\sigma_{walk}^2 \\begin{bmatrix}
        \\tau\\,(a - (1 - e) - (1 - e)^2 / 2) & (1 - e)^2 / 2 \\\\
        (1 - e)^2 / 2 & (1 - e^2) / (2 \\tau) \\end{bmatrix}

(``tau`` and ``dt`` in hours), the rate's stationary variance ``sigma_walk^2 / (2 tau)`` its
prior. Over a lag ``L`` the state's increments have ``1 - (tau / L)(1 - exp(-L / tau))`` of a
random walk's variance: ``tau`` says how smooth the drift is over the time between stations
(the default, ``DRIFT_RATE_TAU_S`` of :mod:`estimators.drift.tracker`, and why).

Measurement
-----------
``z = [G_L (mG), H_L (nT), dip (deg)]`` from those vectors (eqs 9, 10 and the dip of
conventions.md), compared with the references ``[1000 g_ref, F_ref, dip_ref]``. The analytic
Jacobian is the chain

.. math::

    \\frac{\\partial z}{\\partial x} = \\frac{\\partial z}{\\partial (\\mathbf G, \\mathbf H)}
    \\frac{\\partial (\\mathbf G, \\mathbf H)}{\\partial \\mathbf u}
    \\frac{\\partial \\mathbf u}{\\partial x},\\quad
    \\frac{\\partial G_L}{\\partial \\mathbf G} = \\hat{\\mathbf G}^T,\\quad
    \\frac{\\partial \\delta}{\\partial \\mathbf G} =
        \\frac{(\\hat{\\mathbf H} - \\sin\\delta\\,\\hat{\\mathbf G})^T}{G_L \\cos\\delta},\\quad
    \\frac{\\partial u_i}{\\partial b_i} = -\\kappa_i,\\quad
    \\frac{\\partial u_i}{\\partial s_i} = -10^{-6}\\frac{u_i + B^*_i + \\kappa_i b_i}
        {1 + 10^{-6} s_i}

(and symmetrically for ``H``). Everything is vectorised over stations: ``x`` may be ``(12,)``
(one state for every station) or ``(N, 12)`` (one per station).

Soft iron (optional)
--------------------
With ``DriftModel(bench, soft_iron=True)`` the state has two more entries, the drillstring's
induced (soft-iron) field as a fraction of the earth's field, in ppm (``SOFT_IRON_NAMES``):
``si_axial_ppm`` along the tool axis, ``si_cross_ppm`` across it (x and y alike: a string
symmetric about its axis). The magnetometers see ``H_s = (I + S) H_e + h`` with
``S = 10^-6 diag(c, c, a)`` (:mod:`pipeline.sim.interference` writes the same physics), so the
earth's field the survey needs is

.. math::

    \\mathbf H_e = (I + S)^{-1} (I - m_m) \\mathbf u_m, \\qquad
    \\frac{\\partial H_{e,i}}{\\partial s_i} = -10^{-6} \\frac{H_{e,i}}{1 + 10^{-6} s_i}

and the magnetometer rows of the chain above are scaled by ``(1 + 10^-6 s_i)^-1``. The hard
iron ``h`` is a constant field in the tool frame: the magnetometer bias states carry it. Along
the axis a soft-iron term and the Z magnetometer's scale factor act alike on the reading (they
differ by the bias times the deviation, a part in 10^5): the measurements see their sum. The two
are kept apart for what they do over a run: the scale factor walks at the sheet's rate and
stays through a BHA change; the soft iron is constant while the BHA is in the hole, its prior is
that of a steel BHA, and a BHA change resets it.

Reference offsets (optional)
----------------------------
With ``reference_offsets=True`` three more states follow (``REFERENCE_OFFSET_NAMES``): a
constant offset ``d`` of the references over the run (gravity mG, total field nT, dip deg), so
the prediction is ``h(x) - d`` and ``dz/dd = -I``. An offset of the field model at the site is
not white from station to station (``ReferenceSigma``): left out, the tracker learns it as
sensor drift, and through the dip it moves the accelerometer states, and the inclination.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import (
    ALL_SENSORS,
    SIGN,
    FloatArray,
    TriadCoefficients,
    axes_to_vector,
    volts_to_axes,
)
from estimators.core.sheets import SHEETS
from estimators.core.survey import Surveys, compute_surveys, dip_rad, total
from estimators.core.survey_one import totals_and_dip

N_STATES = 12  # the core states; soft iron adds N_SOFT_IRON
N_MEASUREMENTS = 3
SOFT_IRON_NAMES: tuple[str, ...] = ("si_axial_ppm", "si_cross_ppm")
N_SOFT_IRON = len(SOFT_IRON_NAMES)
# offsets of the site's references over the run, added to [1000 g, F, dip]: what an MSA solves
# for beside the sensor terms (a geomagnetic model's error at the site is not white)
REFERENCE_OFFSET_NAMES: tuple[str, ...] = ("ref_g_mg", "ref_field_nt", "ref_dip_deg")
N_REFERENCE_OFFSETS = len(REFERENCE_OFFSET_NAMES)
# which magnetometer axis (x, y, z) each soft-iron state scales
_SOFT_AXES = np.array([[0.0, 0.0, 1.0], [1.0, 1.0, 0.0]])
BIAS_UNITS = ("mg",) * 3 + ("nt",) * 3
STATE_NAMES: tuple[str, ...] = tuple(
    [f"b_{s}_{u}" for s, u in zip(ALL_SENSORS, BIAS_UNITS, strict=True)]
    + [f"sf_{s}_ppm" for s in ALL_SENSORS]
)
MEASUREMENT_NAMES = ("gl_mg", "hl_nt", "dip_deg")
# the drift rate of each core state (DriftProcess.rate_tau_s), state units per hour
RATE_NAMES: tuple[str, ...] = tuple(f"rate_{n}_per_h" for n in STATE_NAMES)

# state unit -> physical unit: mG -> g for accelerometer biases, ppm -> relative for SF
BIAS_SCALE = np.array([1e-3] * 3 + [1.0] * 3)
SF_SCALE = 1e-6
GL_SCALE = 1e3  # g -> mG in z
_DEG = 180.0 / np.pi
_SECONDS_PER_HOUR = 3600.0


def walk_sigma_per_sqrt_h() -> FloatArray:
    """The random-walk intensity of every state from the sheets, state units per sqrt(hour)."""
    a, m = SHEETS["accel"], SHEETS["mag"]
    bias = np.array([a.bias_walk_per_sqrt_h] * 3 + [m.bias_walk_per_sqrt_h] * 3) / BIAS_SCALE
    sf = np.array([a.sf_walk_per_sqrt_h] * 3 + [m.sf_walk_per_sqrt_h] * 3) / SF_SCALE
    return np.concatenate([bias, sf])


def process_noise(dt_s: float, walk: FloatArray | None = None) -> FloatArray:
    """``Q`` for a step of ``dt_s`` seconds: ``diag(walk^2 / 3600) dt``.

    A state that does not walk (soft iron: constant while its BHA is in the hole) has a walk of
    zero.
    """
    w = walk_sigma_per_sqrt_h() if walk is None else np.asarray(walk, dtype=np.float64)
    return np.diag(w**2 * (max(dt_s, 0.0) / _SECONDS_PER_HOUR))


def state_names(n_states: int) -> tuple[str, ...]:
    """The names of a state of ``n_states`` entries: the core ones, then any soft iron, then
    any reference offsets (12, 14, 15 and 17 entries tell which), then any drift rates (12
    more: 24, 26, 27, 29)."""
    rates = RATE_NAMES if n_states >= 2 * N_STATES else ()
    extra = n_states - N_STATES - len(rates)
    soft = SOFT_IRON_NAMES if extra in (N_SOFT_IRON, N_SOFT_IRON + N_REFERENCE_OFFSETS) else ()
    ref = REFERENCE_OFFSET_NAMES if extra - len(soft) == N_REFERENCE_OFFSETS else ()
    return STATE_NAMES + soft + ref + rates


@dataclass(frozen=True)
class DriftProcess:
    """The drift's process model: ``F`` and ``Q`` of a step (the module docstring).

    Attributes
    ----------
    walk : (n,) long-term random-walk intensity of every state, state units per sqrt(hour)
        (zero: a constant state), the drift rates' entries left out
    rate_tau_s : correlation time of the drift rates, seconds; None: each state a random walk
        (``F = I``), no rate states
    """

    walk: FloatArray
    rate_tau_s: float | None = None

    @property
    def n_rates(self) -> int:
        return 0 if self.rate_tau_s is None else N_STATES

    @property
    def n_states(self) -> int:
        """The filter's state: the walking states and any rates after them."""
        return int(self.walk.size) + self.n_rates

    def rate_prior(self) -> FloatArray:
        """The rates' stationary 1-sigma, state units per hour (``sigma_walk / sqrt(2 tau)``)."""
        if self.rate_tau_s is None:
            return np.zeros(0)
        tau_h = self.rate_tau_s / _SECONDS_PER_HOUR
        return np.asarray(self.walk[:N_STATES] / math.sqrt(2.0 * tau_h), dtype=np.float64)

    def transition(self, dt_s: float) -> tuple[FloatArray, FloatArray]:
        """``F`` and ``Q`` (n, n) of a step of ``dt_s`` seconds (none backwards)."""
        dt_s = max(dt_s, 0.0)
        n = self.n_states
        if self.rate_tau_s is None:
            return np.eye(n), process_noise(dt_s, self.walk)
        tau_h = self.rate_tau_s / _SECONDS_PER_HOUR
        a = dt_s / self.rate_tau_s
        one_less = -math.expm1(-a)  # 1 - e, exact for small steps
        w2 = self.walk[:N_STATES] ** 2
        F: FloatArray = np.eye(n)
        Q = process_noise(dt_s, np.concatenate([np.zeros(N_STATES), self.walk[N_STATES:]]))
        Q = np.pad(Q, ((0, N_STATES), (0, N_STATES)))
        x = np.arange(N_STATES)
        r = x + self.walk.size
        F[x, r] = tau_h * one_less
        F[r, r] = 1.0 - one_less
        # a - (1 - e) - (1 - e)^2 / 2 is a^3 / 3 to first order: clipped at zero, not negative
        Q[x, x] = w2 * tau_h * max(a - one_less - 0.5 * one_less**2, 0.0)
        Q[x, r] = Q[r, x] = w2 * 0.5 * one_less**2
        Q[r, r] = w2 * one_less * (2.0 - one_less) / (2.0 * tau_h)
        return F, Q


def reference_vector(ref: Reference) -> FloatArray:
    """What ``z`` should read with a perfect tool: ``[1000 g, F, dip]``."""
    if ref.field_nt is None or ref.dip_deg is None:
        raise ValueError("drift tracking needs a field reference")
    return np.array([GL_SCALE * ref.gravity_g, ref.field_nt, ref.dip_deg])


@dataclass(frozen=True)
class StationTerms:
    """The bench calibration evaluated at each station: what does not depend on ``x``.

    Attributes
    ----------
    v : (N, 6) mean volts A, B, C, X, Y, Z
    sf_star, bias_star : (N, 6) eqs (1), (2) of the bench calibration at the station temperature
    """

    v: FloatArray
    sf_star: FloatArray
    bias_star: FloatArray

    def __len__(self) -> int:
        return int(self.v.shape[0])


def _rows(x: ArrayLike, n: int) -> FloatArray:
    out = np.asarray(x, dtype=np.float64)
    if out.ndim != 1:
        return out
    return out[None, :] if n == 1 else np.broadcast_to(out, (n, out.shape[-1]))


class DriftModel:
    """The measurement function ``h(x)`` and its Jacobian around one bench calibration.

    ``soft_iron``: the state carries the two soft-iron terms after the core 12 (see the module
    docstring); ``drift_rates``: the 12 drift rates after every other state, which no
    measurement sees directly (zero columns of the Jacobian).
    """

    def __init__(
        self,
        bench: Calibration,
        soft_iron: bool = False,
        reference_offsets: bool = False,
        drift_rates: bool = False,
    ) -> None:
        self.bench = bench
        self.accel = bench.require("accel")
        self.mag = bench.require("mag")
        self._soft = slice(N_STATES, N_STATES + (N_SOFT_IRON if soft_iron else 0))
        n_ref = N_REFERENCE_OFFSETS if reference_offsets else 0
        self._ref = slice(self._soft.stop, self._soft.stop + n_ref)
        self.n_rates = N_STATES if drift_rates else 0
        self.n_states = self._ref.stop + self.n_rates
        self.soft_iron = soft_iron
        self.names = state_names(self.n_states)
        # dG/du_a and dH/du_m: eqs (3)-(8) are linear in u
        self._M_a = SIGN["accel"][:, None] * (np.eye(3) - self.accel.m)
        self._M_m = SIGN["mag"][:, None] * (np.eye(3) - self.mag.m)

    def terms(self, volts: ArrayLike, temp_c: ArrayLike) -> StationTerms:
        """Evaluate the bench polynomials at each station, ``volts (N, 6)``, ``temp_c (N,)``."""
        v = np.atleast_2d(np.asarray(volts, dtype=np.float64))
        T = np.atleast_1d(np.asarray(temp_c, dtype=np.float64))
        T_C = self.bench.T_C
        sf = np.concatenate([self.accel.sf_star(T, T_C), self.mag.sf_star(T, T_C)], axis=1)
        b = np.concatenate([self.accel.bias_star(T, T_C), self.mag.bias_star(T, T_C)], axis=1)
        return StationTerms(v, sf, b)

    def _axes(self, t: StationTerms, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``u`` (N, 6), the deviated ``SF*`` and ``B*`` (N, 6)."""
        X = _rows(x, len(t))
        sf = t.sf_star * (1.0 + SF_SCALE * X[:, 6:N_STATES])
        b = t.bias_star + BIAS_SCALE * X[:, :6]
        return volts_to_axes(t.v, sf, b), sf, b

    def _soft_scale(self, X: FloatArray) -> FloatArray:
        """``1 + 10^-6 s_i`` per station and magnetometer axis, ``(N, 3)`` (ones without)."""
        if self._soft.stop == self._soft.start:
            return np.ones((X.shape[0], 3))
        return np.asarray(1.0 + SF_SCALE * (X[:, self._soft] @ _SOFT_AXES), dtype=np.float64)

    def vectors(self, t: StationTerms, x: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """G (g) and the earth's H (nT), ``(N, 3)`` each, with the deviations ``x`` applied."""
        u, _, _ = self._axes(t, x)
        G = axes_to_vector(u[:, :3], self.accel.m, SIGN["accel"])
        H = axes_to_vector(u[:, 3:], self.mag.m, SIGN["mag"])
        if not self.soft_iron:  # a scale of ones: dividing by it changes no bit
            return G, H
        return G, H / self._soft_scale(_rows(x, len(t)))

    def measure(self, t: StationTerms, x: ArrayLike) -> FloatArray:
        """``h(x)``: ``[G_L mG, H_L nT, dip deg]`` per station, ``(N, 3)``, less any reference
        offsets (the references are ``z_ref + d``: ``y = z_ref - h(x)`` either way)."""
        G, H = self.vectors(t, x)
        return self._less_offsets(np_measure(G, H), _rows(x, len(t)))

    def _less_offsets(self, z: FloatArray, X: FloatArray) -> FloatArray:
        if self._ref.stop == self._ref.start:
            return z
        return np.asarray(z - X[:, self._ref], dtype=np.float64)

    def surveys(self, t: StationTerms, x: ArrayLike, min_inc_deg: float = 0.0) -> Surveys:
        """Every survey quantity with the deviations applied."""
        G, H = self.vectors(t, x)
        return compute_surveys(G, H, min_inc_deg)

    def axes_jacobian(self, t: StationTerms, x: ArrayLike) -> FloatArray:
        """``dz/du``, ``(N, 3, 6)``: how each axis reading moves each measurement."""
        return self.linearise(t, x)[2]

    def jacobian(self, t: StationTerms, x: ArrayLike) -> FloatArray:
        """``H = dh/dx``, ``(N, 3, n)``, analytic (the chain rule of the module docstring)."""
        return self.linearise(t, x)[1]

    def linearise(self, t: StationTerms, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``h(x)`` (N, 3), ``H = dh/dx`` (N, 3, n) and ``dz/du`` (N, 3, 6) in one pass."""
        u, _, b = self._axes(t, x)
        X = _rows(x, len(t))
        G = axes_to_vector(u[:, :3], self.accel.m, SIGN["accel"])
        H = axes_to_vector(u[:, 3:], self.mag.m, SIGN["mag"])
        scale = self._soft_scale(X)
        if self.soft_iron:  # else a scale of ones: dividing by it changes no bit
            H = H / scale
        dz_dG, dz_dH = _dz_dvectors(G, H)
        dz_dH_m = dz_dH / scale[:, None, :] if self.soft_iron else dz_dH
        J_u = np.concatenate([dz_dG @ self._M_a, dz_dH_m @ self._M_m], axis=2)
        du_db = -BIAS_SCALE  # (6,)
        du_ds = -SF_SCALE * (u + b) / (1.0 + SF_SCALE * X[:, 6:N_STATES])  # (N, 6)
        blocks = [J_u * du_db, J_u * du_ds[:, None, :]]
        if self._soft.stop > self._soft.start:
            dH_ds = -SF_SCALE * H / scale  # (N, 3): each axis by its own term
            blocks.append(np.einsum("nij,nj,kj->nik", dz_dH, dH_ds, _SOFT_AXES))
        if self._ref.stop > self._ref.start:
            blocks.append(np.broadcast_to(-np.eye(N_MEASUREMENTS), (len(t), 3, 3)))
        if self.n_rates:
            blocks.append(np.zeros((len(t), N_MEASUREMENTS, self.n_rates)))
        J = np.concatenate(blocks, axis=2)
        return self._less_offsets(np_measure(G, H), X), J, J_u

    def corrected(self, x: ArrayLike) -> Calibration:
        """The bench calibration with the deviations ``x`` folded into its coefficients.

        Soft iron folds in exactly: ``(I + S)^-1 (I - m) u = (I - m') u'`` with
        ``u'_j = u_j / (1 + s_j)`` (the whole SF polynomial times ``1 + s_j``, the bias one
        divided by it) and ``m'_ij = m_ij (1 + s_j) / (1 + s_i)``.
        """
        X = np.asarray(x, dtype=np.float64)
        soft = self._soft_scale(X[None, :])[0]
        triads = []
        for j0, c in ((0, self.accel), (3, self.mag)):
            bias = c.bias.copy()
            bias[:, 0] += BIAS_SCALE[j0 : j0 + 3] * X[j0 : j0 + 3]
            sf = c.sf * (1.0 + SF_SCALE * X[6 + j0 : 9 + j0])[:, None]
            m = c.m
            if j0 == 3:
                sf, bias = sf * soft[:, None], bias / soft[:, None]
                m = m * soft[None, :] / soft[:, None]
            triads.append(TriadCoefficients(c.kind, sf, bias, m))
        extra = {**self.bench.extra, "source": "bench calibration + tracked drift"}
        return replace(self.bench, accel=triads[0], mag=triads[1], extra=extra)


def np_measure(G: FloatArray, H: FloatArray) -> FloatArray:
    """``[G_L mG, H_L nT, dip deg]`` from vectors, ``(N, 3)``; one station in plain floats
    (:func:`estimators.core.survey_one.totals_and_dip`: the same bits)."""
    if G.shape == H.shape == (1, 3):
        gl, hl, dip = totals_and_dip(G[0].tolist(), H[0].tolist())
        return np.array([[GL_SCALE * gl, hl, _DEG * dip]])
    return np.column_stack([GL_SCALE * total(G), total(H), _DEG * dip_rad(G, H)])


def _dz_dvectors(G: FloatArray, H: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``dz/dG`` and ``dz/dH``, ``(N, 3, 3)`` each (rows G_L, H_L, dip)."""
    one = _dz_dvectors_one(G[0].tolist(), H[0].tolist()) if G.shape == H.shape == (1, 3) else None
    if one is not None:
        return one
    GL, HL = total(G)[:, None], total(H)[:, None]
    g, h = G / GL, H / HL
    sin_d = np.einsum("ij,ij->i", g, h)[:, None]
    cos_d = np.sqrt(np.clip(1.0 - sin_d**2, 0.0, None))
    n = G.shape[0]
    dz_dG, dz_dH = np.zeros((n, 3, 3)), np.zeros((n, 3, 3))
    dz_dG[:, 0] = GL_SCALE * g
    dz_dH[:, 1] = h
    dz_dG[:, 2] = _DEG * (h - sin_d * g) / (GL * cos_d)
    dz_dH[:, 2] = _DEG * (g - sin_d * h) / (HL * cos_d)
    return dz_dG, dz_dH


def _dz_dvectors_one(G: list[float], H: list[float]) -> tuple[FloatArray, FloatArray] | None:
    """:func:`_dz_dvectors` of one station in plain floats, the same operations in the same
    order (the dot product in ``einsum``'s, :mod:`estimators.core.survey_one`); None where a
    total or the dip's cosine is not positive (the vectorised path's infinities then)."""
    GL, HL, _ = totals_and_dip(G, H)
    if not (GL > 0.0 and HL > 0.0):
        return None
    g0, g1, g2 = (c / GL for c in G)
    h0, h1, h2 = (c / HL for c in H)
    sin_d = (g0 * h0 + g2 * h2) + g1 * h1
    cos_d = math.sqrt(max(1.0 - sin_d * sin_d, 0.0))
    if not cos_d > 0.0:
        return None
    a, b = GL * cos_d, HL * cos_d
    dz_dG = np.array(
        [
            [
                [GL_SCALE * g0, GL_SCALE * g1, GL_SCALE * g2],
                [0.0, 0.0, 0.0],
                [_DEG * (h - sin_d * g) / a for g, h in ((g0, h0), (g1, h1), (g2, h2))],
            ]
        ]
    )
    dz_dH = np.array(
        [
            [
                [0.0, 0.0, 0.0],
                [h0, h1, h2],
                [_DEG * (g - sin_d * h) / b for g, h in ((g0, h0), (g1, h1), (g2, h2))],
            ]
        ]
    )
    return dz_dG, dz_dH


def measurement_R(J_u: FloatArray, sigma_u: FloatArray, R_ref: FloatArray) -> FloatArray:
    """``R = J_u diag(sigma_u^2) J_u^T + R_ref`` of one station: the axis noise through the
    survey maths plus the references' uncertainty; ``J_u (3, 6)``, ``sigma_u (6,)``."""
    return np.asarray(J_u @ np.diag(sigma_u**2) @ J_u.T + R_ref, dtype=np.float64)


def axis_noise(
    t: StationTerms, v_std: FloatArray, n_samples: int, quantum_v: FloatArray | None = None
) -> FloatArray:
    """1-sigma noise of each averaged axis reading ``u``, g or nT, ``(N, 6)``.

    The sheet's noise of an averaged static reading is the floor; where the station says how
    much its samples scattered (``v_std`` over ``n_samples``), the larger of the two is used.
    A reading rounded to a step ``q`` (a mud-pulse frame's resolution) carries the rounding
    error on top, independent of the sensor's and uniform over a step:

    .. math:: \\sigma_u^2 = \\sigma_{sensor}^2 + \\frac{(q / |SF^*|)^2}{12}
    """
    sheet = np.array([SHEETS["accel"].noise] * 3 + [SHEETS["mag"].noise] * 3)
    sheet = np.broadcast_to(sheet, t.v.shape)
    std = np.atleast_2d(np.asarray(v_std, dtype=np.float64))
    sensor = np.array(sheet)
    if n_samples >= 2 and np.all(np.isfinite(std)):
        sensor = np.maximum(sheet, std / np.abs(t.sf_star) / np.sqrt(n_samples))
    if quantum_v is None:
        return np.asarray(sensor, dtype=np.float64)
    rounding = np.asarray(quantum_v, dtype=np.float64) / np.abs(t.sf_star) / np.sqrt(12.0)
    return np.asarray(np.hypot(sensor, rounding), dtype=np.float64)
