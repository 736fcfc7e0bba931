"""Which sensor changed, and how: single-sensor fault hypotheses fitted to the evidence.

Evidence comes in blocks; each block turns a set of hypothesised coefficient changes
(:class:`estimators.doctor.faults.Correction`) into normalised residuals ``y`` (unit variance when
the hypothesis is right). A hypothesis ``h`` is one sensor with one fittable class and its size
``theta``; its misfit is

.. math::

    \\chi^2_h = \\min_\\theta \\sum_{blocks} \\lVert y(\\theta) \\rVert^2

found by damped Gauss-Newton with a numerical Jacobian ``J`` (1 or 2 parameters); the size's
covariance is ``P = (J^T J + I / s_p^2)^{-1}`` (a weak prior ``s_p`` keeps a direction the data
do not see finite but huge) scaled by the reduced chi-square when that exceeds 1.

:class:`StationBlock` is the station residuals (G_L, H_L and dip against the references),
before and after the change, with a constant offset per residual (reference error, drift so
far) profiled out under a Gaussian prior. After a change of sensor ``i`` the residuals follow
the attitude: a bias ``b`` on an accelerometer moves ``G_L`` by ``b G_i / G_L`` and a scale
change ``k`` by ``k G_i^2 / G_L``, so stations at different toolface and inclination tell one
axis and one class from another.

:class:`CoefficientJumps` is the hook for a drift filter (issue 5): the jump of its tracked
coefficients across the impact, with their standard deviations, compared with what each
hypothesis predicts. Any other evidence is a class with a ``residuals(corrections)`` method.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import ALL_SENSORS, SENSORS, FloatArray, TriadKind, triad_of
from estimators.core.survey import total, wrap_deg
from estimators.doctor.faults import (
    FITTABLE,
    N_PARAMS,
    Correction,
    FittableFault,
    triad_axes,
    vectors_from_axes,
)

RESIDUALS = ("gl", "hl", "dip")


class EvidenceBlock(Protocol):
    """Anything that scores hypothesised coefficient changes (normalised residuals)."""

    def residuals(self, corrections: Sequence[Correction]) -> FloatArray: ...


@dataclass(frozen=True)
class StationBlock:
    """Station residuals ``[G_L - g, H_L - F, dip - dip_ref]`` as evidence of a change.

    The residuals are whitened by ``sigma`` and two kinds of nuisance are profiled out, both
    linear and with Gaussian priors, so that what is scored is a *change* at the hypothesis'
    time rather than the calibration error the tool already had:

    - a constant offset of each residual (reference error): ``offset_sigma``;
    - a bias error of every axis common to the stations before and after (drift so far,
      calibration error): ``bias_sigma`` = (accelerometer g, magnetometer nT), or None to
      judge the readings absolutely (no station before the change to compare with).

    With ``y`` the whitened residuals and ``A`` their Jacobian with respect to the nuisance
    scaled to unit prior, the profiled residual is ``[y + A b, b]`` with
    ``b = -(A^T A + I)^{-1} A^T y``: a fixed linear map of ``y``, built once.

    Attributes
    ----------
    cal, ref : the calibration the readings are turned into vectors with, and the references
    v : (K, 6) mean station volts; temp_c : (K,); t_s : (K,) station times
    sigma : (K, 3) standard deviation of each residual with no fault (g, nT, deg)
    offset_sigma : (3,) prior standard deviation of a constant offset of each residual
    use : (3,) which residuals count (a failed triad leaves its own and the dip out)
    bias_sigma : prior of the common per-axis bias error, or None
    baseline : (K, 3) or None: residuals expected without a fault (a drift filter's
        prediction), subtracted first; with it the block scores the filter's innovations
    fixed : corrections held fixed (faults already found), applied before the hypothesis
    """

    cal: Calibration
    ref: Reference
    v: FloatArray
    temp_c: FloatArray
    t_s: FloatArray
    sigma: FloatArray
    offset_sigma: FloatArray
    use: NDArray[np.bool_]
    bias_sigma: tuple[float, float] | None = None
    baseline: FloatArray | None = None
    fixed: tuple[Correction, ...] = ()

    @cached_property
    def _axes(self) -> dict[TriadKind, tuple[FloatArray, FloatArray]]:
        return {
            "accel": triad_axes(self.cal, "accel", self.v[:, :3], self.temp_c),
            "mag": triad_axes(self.cal, "mag", self.v[:, 3:], self.temp_c),
        }

    @cached_property
    def _plain(self) -> tuple[FloatArray, FloatArray]:
        return self._vectors("accel", ()), self._vectors("mag", ())

    def _vectors(self, kind: TriadKind, corrections: Sequence[Correction]) -> FloatArray:
        u, bias_star = self._axes[kind]
        every = (*self.fixed, *corrections)
        m = self.cal.require(kind).m
        return vectors_from_axes(kind, u, bias_star, m, self.t_s, every)

    def vectors(self, corrections: Sequence[Correction] = ()) -> tuple[FloatArray, FloatArray]:
        """G (g) and H (nT) with ``fixed`` and the corrections applied."""
        plain_G, plain_H = self._plain
        kinds = {c.kind for c in corrections}
        G = self._vectors("accel", corrections) if "accel" in kinds else plain_G
        H = self._vectors("mag", corrections) if "mag" in kinds else plain_H
        return G, H

    def raw_residuals(self, corrections: Sequence[Correction] = ()) -> FloatArray:
        """``(K, 3)`` residuals in g, nT and deg with the corrections (and ``fixed``) applied."""
        G, H = self.vectors(corrections)
        out = np.full((len(self.t_s), 3), np.nan)
        out[:, 0] = total(G) - self.ref.gravity_g
        if self.ref.field_nt is not None:
            out[:, 1] = total(H) - self.ref.field_nt
        if self.ref.dip_deg is not None:
            out[:, 2] = wrap_deg(np.degrees(_dip_rad(G, H)) - self.ref.dip_deg)
        if self.baseline is not None:
            out -= self.baseline
        return out

    def _whitened(self, corrections: Sequence[Correction]) -> FloatArray:
        r = self.raw_residuals(corrections)[:, self.use]
        return np.asarray((r / self.sigma[:, self.use]).ravel())

    @cached_property
    def _nuisance(self) -> tuple[FloatArray, list[str], FloatArray]:
        """Jacobian ``A`` of the whitened residuals w.r.t. the nuisance in prior units, the
        sensors of its bias columns (after the offset columns), and their prior sigmas."""
        y0 = self._whitened(())
        cols: list[FloatArray] = []
        k_used = np.flatnonzero(self.use)
        for n, j in enumerate(k_used):
            col = np.zeros((len(self.t_s), len(k_used)))
            col[:, n] = self.offset_sigma[j] / self.sigma[:, j]
            cols.append(col.ravel())
        sensors: list[str] = []
        priors: list[float] = []
        if self.bias_sigma is not None:
            for sensor in ALL_SENSORS:
                kind = triad_of(sensor)
                s = self.bias_sigma[0] if kind == "accel" else self.bias_sigma[1]
                shifted = self._whitened([Correction(sensor, "bias_jump", (s,), -np.inf)])
                col = shifted - y0
                if np.any(col != 0.0):
                    cols.append(col)
                    sensors.append(sensor)
                    priors.append(s)
        A = np.column_stack(cols) if cols else np.zeros((y0.size, 0))
        return A, sensors, np.array(priors)

    @cached_property
    def _projection(self) -> FloatArray:
        A = self._nuisance[0]
        p = A.shape[1]
        solve = np.linalg.solve(A.T @ A + np.eye(p), A.T)  # b = -solve @ y
        return np.asarray(np.vstack([np.eye(A.shape[0]) - A @ solve, -solve]), dtype=np.float64)

    def common_biases(self) -> tuple[list[str], FloatArray, FloatArray]:
        """The per-axis bias error the readings show (no change hypothesised): sensors, the
        estimate (g or nT) and its posterior covariance, from ``b = -(A^T A + I)^{-1} A^T y``
        (linearised; in prior units, then scaled)."""
        A, sensors, priors = self._nuisance
        if not sensors:
            return [], np.zeros(0), np.zeros((0, 0))
        n_off = A.shape[1] - len(sensors)
        y = self._whitened(())
        P = np.linalg.inv(A.T @ A + np.eye(A.shape[1]))
        b = -P @ A.T @ y
        scale = priors
        cov = P[n_off:, n_off:] * np.outer(scale, scale)
        return sensors, b[n_off:] * scale, cov

    def residuals(self, corrections: Sequence[Correction]) -> FloatArray:
        return np.asarray(self._projection @ self._whitened(corrections))


def _dip_rad(G: FloatArray, H: FloatArray) -> FloatArray:
    """Dip as :func:`estimators.core.survey.dip_rad`, without the cross product (hot loop)."""
    along = np.einsum("ij,ij->i", G, H)
    across2 = np.einsum("ij,ij->i", G, G) * np.einsum("ij,ij->i", H, H) - along**2
    return np.asarray(np.arctan2(along, np.sqrt(np.maximum(across2, 0.0))), dtype=np.float64)


@dataclass(frozen=True)
class CoefficientJumps:
    """Jumps of tracked coefficients across a change, e.g. a drift filter's state after minus
    before the impact.

    ``names`` are coefficient names (``B_A`` in g or nT, ``SF_A`` as a *relative* jump
    ``dSF / SF``, ``m_AB`` in rad); ``jump`` and ``sigma`` are ``(n,)``; ``t_s``, when given,
    ties the block to the impact it was measured across (it joins only that judgement).

    ``tilt_response``: for a tracker with no ``m`` states, what a tilt of a sensor makes it
    learn as bias and scale jumps instead: sensor -> ``(n, 2)`` matrix ``T`` with the jumps
    ``T d`` for a tilt ``d`` (rad, the misalignment's two params). It depends on the attitudes
    of the stations the jump was learnt from, so it comes with the block
    (:func:`estimators.doctor.drift_evidence.impact_jumps`); without it a tilt predicts no jump
    of these coefficients. ``fixed``: changes already found at the same impact, whose jumps
    are predicted before the hypothesis' (a second change is scored on what the first leaves).
    """

    names: tuple[str, ...]
    jump: FloatArray
    sigma: FloatArray
    t_s: float | None = None
    tilt_response: Mapping[str, FloatArray] = field(default_factory=dict)
    fixed: tuple[Correction, ...] = ()

    def predicted(self, corrections: Sequence[Correction]) -> FloatArray:
        out = np.zeros(len(self.names))
        for c in (*self.fixed, *corrections):
            if c.fault == "misalignment" and c.sensor in self.tilt_response:
                out += self.tilt_response[c.sensor] @ np.asarray(c.params)
            others = [s for s in SENSORS[c.kind] if s != c.sensor]
            if c.fault == "bias_jump":
                want = {f"B_{c.sensor}": c.params[0]}
            elif c.fault == "scale_change":
                want = {f"SF_{c.sensor}": c.params[0]}
            else:
                want = {f"m_{c.sensor}{o}": p for o, p in zip(others, c.params, strict=True)}
            for i, name in enumerate(self.names):
                out[i] += want.get(name, 0.0)
        return out

    def residuals(self, corrections: Sequence[Correction]) -> FloatArray:
        return np.asarray((self.jump - self.predicted(corrections)) / self.sigma)

    def without(self, sensors: Collection[str]) -> CoefficientJumps:
        """The block without the coefficients of ``sensors`` (a sensor found stuck, dead or
        pinned: what its coefficients did is no calibration change, and says nothing of the
        others)."""
        keep = [i for i, n in enumerate(self.names) if n.split("_", 1)[1][:1] not in sensors]
        return CoefficientJumps(
            tuple(self.names[i] for i in keep),
            self.jump[keep],
            self.sigma[keep],
            self.t_s,
            {s: T[keep] for s, T in self.tilt_response.items()},
            self.fixed,
        )


@dataclass(frozen=True)
class HypothesisFit:
    """One hypothesis fitted: ``sensor``/``fault`` None for "nothing changed"."""

    sensor: str | None
    fault: FittableFault | None
    params: FloatArray
    cov: FloatArray
    chi2: float
    n_obs: int

    @property
    def sigma(self) -> FloatArray:
        return np.sqrt(np.diag(self.cov)) if self.cov.size else np.zeros(0)

    @property
    def n_params(self) -> int:
        return len(self.params)

    def correction(self, t_s: float) -> Correction | None:
        if self.sensor is None or self.fault is None:
            return None
        return Correction(
            self.sensor,
            self.fault,
            tuple(float(p) for p in self.params),
            t_s,
            tuple(float(s) for s in self.sigma),
        )


def _step(sensor: str, fault: FittableFault) -> float:
    if fault == "bias_jump":
        return 1e-4 if triad_of(sensor) == "accel" else 1.0
    return 1e-4


def _stack(blocks: Sequence[EvidenceBlock], corrections: Sequence[Correction]) -> FloatArray:
    parts = [np.asarray(b.residuals(corrections), dtype=np.float64) for b in blocks]
    return np.concatenate(parts) if parts else np.zeros(0)


def fit_hypothesis(
    blocks: Sequence[EvidenceBlock],
    sensor: str,
    fault: FittableFault,
    t_s: float,
    max_iter: int = 12,
) -> HypothesisFit:
    """Gauss-Newton fit of one hypothesis' size, with a halving line search."""
    n = N_PARAMS[fault]
    h = _step(sensor, fault)
    theta = np.zeros(n)

    def resid(x: FloatArray) -> FloatArray:
        return _stack(blocks, [Correction(sensor, fault, tuple(x.tolist()), t_s)])

    y = resid(theta)
    chi2 = float(y @ y)
    J = np.zeros((y.size, n))
    for _ in range(max_iter):
        for j in range(n):
            dx = np.zeros(n)
            dx[j] = h
            J[:, j] = (resid(theta + dx) - y) / h
        JTJ = J.T @ J
        # damped relative to the problem's own scale: a direction the data do not see (two
        # tilt terms from one station) must not send the step to infinity
        JTJ_d = JTJ + (1e-9 * float(np.max(np.diag(JTJ), initial=0.0)) + 1e-30) * np.eye(n)
        delta = -np.linalg.solve(JTJ_d, J.T @ y)
        lam = 1.0
        improved = False
        gain = 0.0
        for _ in range(8):
            cand = theta + lam * delta
            y_c = resid(cand)
            chi2_c = float(y_c @ y_c)
            if np.isfinite(chi2_c) and chi2_c <= chi2:
                gain = chi2 - chi2_c
                theta, y, chi2, improved = cand, y_c, chi2_c, True
                break
            lam *= 0.5
        # converged: the step is far below the size's own uncertainty, or nothing left to gain
        tiny = np.abs(lam * delta) < 1e-3 / np.sqrt(np.diag(JTJ_d))
        if not improved or np.all(tiny) or gain < 1e-6 * (1.0 + chi2):
            break
    # a weak prior on the size keeps a direction the data do not see finite but huge
    prior = 1.0 if fault != "bias_jump" or triad_of(sensor) == "accel" else 1e5
    cov = np.linalg.inv(J.T @ J + np.eye(n) / prior**2)
    dof = max(y.size - n, 1)
    cov *= max(1.0, chi2 / dof)
    return HypothesisFit(sensor, fault, theta, cov, chi2, int(y.size))


def null_fit(blocks: Sequence[EvidenceBlock]) -> HypothesisFit:
    y = _stack(blocks, [])
    return HypothesisFit(None, None, np.zeros(0), np.zeros((0, 0)), float(y @ y), int(y.size))


@dataclass(frozen=True)
class Ranking:
    """Every hypothesis fitted, best (lowest penalised score) first, and the no-change fit."""

    null: HypothesisFit
    fits: list[HypothesisFit] = field(default_factory=list)
    scores: FloatArray = field(default_factory=lambda: np.zeros(0))
    null_score: float = 0.0

    @property
    def best(self) -> HypothesisFit | None:
        return self.fits[0] if self.fits else None

    def posterior(self) -> tuple[float, FloatArray]:
        """Probabilities of no change and of each fit, from their scores.

        The scores are tempered by the best fit's reduced chi-square: residuals that scatter
        more than their stated sigma (unmodelled drift) make the verdicts less certain.
        """
        if not self.fits:
            return 1.0, np.zeros(0)
        best = self.fits[0]
        temper = max(1.0, best.chi2 / max(best.n_obs - best.n_params, 1))
        allscores = np.concatenate([[self.null_score], self.scores])
        w = np.exp(-(allscores - allscores.min()) / (2 * temper))
        w /= w.sum()
        return float(w[0]), w[1:]


# Prior odds of the fittable classes after a shock: offsets shift most often; a scale factor
# change or a tilted axis less so. In chi-square units: -2 ln(prior).
CLASS_PRIOR: dict[str, float] = {"bias_jump": 0.5, "scale_change": 0.35, "misalignment": 0.15}
PARAM_PENALTY = 2.0  # per extra parameter beyond one (AIC-like Occam factor)


def rank_hypotheses(
    blocks: Sequence[EvidenceBlock],
    t_s: float,
    sensors: Sequence[str] = ALL_SENSORS,
    faults: Sequence[FittableFault] = FITTABLE,
) -> Ranking:
    """Fit every (sensor, class) hypothesis and rank them by penalised chi-square."""
    null = null_fit(blocks)
    fits = [fit_hypothesis(blocks, s, f, t_s) for s in sensors for f in faults]
    n_hyp = max(len(sensors), 1)
    scores = np.array(
        [
            f.chi2
            + PARAM_PENALTY * (f.n_params - 1)
            - 2.0 * np.log(CLASS_PRIOR[str(f.fault)] / n_hyp)
            for f in fits
        ]
    )
    order = np.argsort(scores)
    # no change is as likely a priori as all the changes together
    return Ranking(null, [fits[i] for i in order], scores[order], null.chi2 - 2.0 * np.log(1.0))
