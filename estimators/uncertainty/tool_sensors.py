"""The tool's own sensor error: what this tool's biases and scale factors do to each survey.

ISCWSA's sensor terms (ABXY-TI1S ... MSZ) stand for a typical tool in every toolface; here the
toolface, the attitude and the field of each station are known, and so are this tool's errors:
the calibration's coefficient covariance (from ``calibrate``) or, during a run, the drift
tracker's per-station posterior sigmas. Each station's measured G and H (rebuilt in the tool frame
from its inclination, magnetic azimuth, gravity toolface, G_L, H_L and dip with
:func:`estimators.core.attitude.tool_vectors`) give the Jacobian of inclination and azimuth with
respect to each sensor's axis reading ``u_i = V_i / SF*_i - B*_i`` (eqs 1-8):

.. math::

    \\delta u_i = -\\delta B^*_i - (u_i + B^*_i)\\,\\frac{\\delta SF^*_i}{SF^*_i},\\qquad
    (\\delta I, \\delta A) = \\frac{\\partial (I, A)}{\\partial \\mathbf u}\\,\\delta\\mathbf u

by central differences through the project's own survey maths (:mod:`estimators.core.survey`),
so the sensor model is written once. A source is then a direction in the space of the errors,
systematic along the well (one calibration, one drift history), with weights
``(0, dI, sin(I) dA)`` per unit.

- From a calibration covariance ``Sigma`` over the fitted coefficients: the bias and scale factor
  of each sensor at the station's temperature are linear in the coefficients (eqs 1, 2), so the
  error is ``T_k dc`` with ``dc ~ N(0, Sigma)``; ``Sigma = L L^T`` gives one source per column of
  ``L``.
- From the tracker: its posterior covariance at each station (the tracker's prior is the bench
  calibration's uncertainty, so it replaces the calibration's), one source per column of its
  Cholesky factor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.attitude import tool_vectors
from estimators.core.calibration import Calibration
from estimators.core.sensor_model import (
    ALL_SENSORS,
    SENSORS,
    SIGN,
    FloatArray,
    TriadKind,
    axes_to_vector,
    coefficient_names,
    temperature_powers,
    vector_to_axes,
)
from estimators.core.survey import azimuth_rad, inclination_rad
from estimators.uncertainty.models import ActsOn, Propagation
from estimators.uncertainty.propagation import SourceTerms

# where azimuth and toolface are undefined the Jacobian is taken this close to vertical: its
# sin(I)-weighted azimuth term is finite there, and its value at 0.1 deg is the limit's
WEIGHTS_MIN_INC_DEG = 0.1
_STEP = {"accel": 1e-6, "mag": 1e-2}  # g, nT: central differences exact to ~1e-12 relative


@dataclass(frozen=True)
class StationAttitudes:
    """What the survey rows say of each station, ``(n,)`` each, degrees, g, nT, degC."""

    inc_deg: FloatArray
    azi_mag_deg: FloatArray
    gtf_deg: FloatArray
    gl_g: FloatArray
    hl_nt: FloatArray
    dip_deg: FloatArray
    temp_c: FloatArray

    @classmethod
    def of(cls, **columns: ArrayLike) -> StationAttitudes:
        return cls(**{k: np.asarray(v, dtype=np.float64) for k, v in columns.items()})


@dataclass(frozen=True)
class SensorJacobian:
    """``d(I, A)/d(state)`` per station ``(n, 2, 12)``: states are the biases of A, B, C (g),
    X, Y, Z (nT), then the relative scale factors of the same six sensors; radians."""

    J: FloatArray
    sin_inc: FloatArray


def _misalignment(cal: Calibration | None, kind: TriadKind) -> FloatArray:
    t = None if cal is None else cal.triad(kind)
    return np.zeros((3, 3)) if t is None else t.m


def _angles(u: FloatArray, cal: Calibration | None) -> tuple[FloatArray, FloatArray]:
    """Inclination and azimuth from the six axis readings ``(n, 6)``."""
    G = axes_to_vector(u[:, :3], _misalignment(cal, "accel"), SIGN["accel"])
    H = axes_to_vector(u[:, 3:], _misalignment(cal, "mag"), SIGN["mag"])
    return inclination_rad(G), azimuth_rad(G, H)


def _vectors(st: StationAttitudes, gravity_g: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """G and H in the tool frame from each station's survey, and the inclination used."""
    inc = np.radians(np.maximum(np.nan_to_num(st.inc_deg, nan=0.0), WEIGHTS_MIN_INC_DEG))
    azi = np.radians(np.nan_to_num(st.azi_mag_deg, nan=0.0))
    tf = np.radians(np.nan_to_num(st.gtf_deg, nan=0.0))
    gl = np.where(np.isfinite(st.gl_g), st.gl_g, gravity_g)
    dip = np.radians(st.dip_deg)
    h_ned = np.stack([st.hl_nt * np.cos(dip), np.zeros_like(dip), st.hl_nt * np.sin(dip)], axis=-1)
    G, H = tool_vectors(inc, azi, tf, 1.0, h_ned)
    return G * gl[:, None], H, inc


def sensor_jacobian(
    st: StationAttitudes, cal: Calibration | None = None, gravity_g: float = 1.0
) -> SensorJacobian:
    """The Jacobian at every station; ``cal`` gives the misalignments and ``B*`` (else 0).

    ``gravity_g`` stands in for a missing G_L; H_L and dip must be there.
    """
    G, H, inc = _vectors(st, gravity_g)
    u = np.concatenate(
        [
            vector_to_axes(G, _misalignment(cal, "accel"), SIGN["accel"]),
            vector_to_axes(H, _misalignment(cal, "mag"), SIGN["mag"]),
        ],
        axis=1,
    )
    n = u.shape[0]
    du = np.zeros((n, 2, 6))
    for j in range(6):
        h = _STEP["accel" if j < 3 else "mag"]
        up, dn = u.copy(), u.copy()
        up[:, j] += h
        dn[:, j] -= h
        (i1, a1), (i0, a0) = _angles(up, cal), _angles(dn, cal)
        du[:, 0, j] = (i1 - i0) / (2 * h)
        du[:, 1, j] = (np.mod(a1 - a0 + np.pi, 2 * np.pi) - np.pi) / (2 * h)
    scale = u + _bias_star(cal, st.temp_c, n)
    J = np.concatenate([-du, -du * scale[:, None, :]], axis=2)
    return SensorJacobian(J, np.sin(inc))


def _bias_star(cal: Calibration | None, temp_c: FloatArray, n: int) -> FloatArray:
    if cal is None or cal.accel is None or cal.mag is None:
        return np.zeros((n, 6))
    t = np.nan_to_num(temp_c, nan=cal.T_C)
    return np.concatenate([cal.accel.bias_star(t, cal.T_C), cal.mag.bias_star(t, cal.T_C)], axis=1)


def _terms(codes: Sequence[str], jac: SensorJacobian, dpa: FloatArray) -> SourceTerms:
    """Systematic sources from ``d(I, A)`` per unit of each, ``dpa`` ``(n, 2, S)``."""
    w = np.zeros((dpa.shape[2], dpa.shape[0], 3))
    w[:, :, 1] = dpa[:, 0, :].T
    w[:, :, 2] = (dpa[:, 1, :] * jac.sin_inc[:, None]).T
    systematic = cast(tuple[Propagation, ...], ("systematic",) * len(codes))
    on_survey = cast(tuple[ActsOn, ...], ("survey",) * len(codes))
    return SourceTerms(tuple(codes), systematic, on_survey, w)


STATE_CODES: tuple[str, ...] = tuple(
    [f"TOOL-B{s}" for s in ALL_SENSORS] + [f"TOOL-SF{s}" for s in ALL_SENSORS]
)


def tracker_sources(jac: SensorJacobian, covariance: ArrayLike) -> SourceTerms:
    """Systematic sources from the tracker's posterior covariance at each station.

    ``covariance`` ``(n, 12, 12)``: the states' covariance in g (A, B, C), nT (X, Y, Z) and
    relative scale factor. Its Cholesky factor ``P_k = L_k L_k^T`` gives source ``j`` the weight
    ``J_k L_k[:, j]`` at station ``k``: the factor is continuous in ``P``, so column ``j`` is the
    same direction of error from one station to the next, and systematic. A diagonal covariance
    (the sigmas a survey CSV carries) drops the states' correlations, which the tracker's
    measurements make strong: its ellipsoids are then conservative.
    """
    P = np.asarray(covariance, dtype=np.float64)
    jitter = 1e-12 * np.trace(P, axis1=1, axis2=2)[:, None, None] * np.eye(12)
    L = np.linalg.cholesky(P + jitter)
    return _terms(STATE_CODES, jac, np.einsum("nas,nsc->nac", jac.J, L))


@dataclass(frozen=True)
class CoefficientCovariance:
    """A triad's fitted coefficients' covariance, as ``calibrate`` writes it."""

    kind: TriadKind
    names: tuple[str, ...]
    matrix: FloatArray

    def __post_init__(self) -> None:
        unknown = set(self.names) - set(coefficient_names(self.kind))
        if unknown:
            raise ValueError(f"not {self.kind} coefficients: {', '.join(sorted(unknown))}")
        m = len(self.names)
        if np.shape(self.matrix) != (m, m):
            raise ValueError(f"a covariance of {m} coefficients is {m} x {m}")


def _to_states(cov: CoefficientCovariance, cal: Calibration, temp_c: FloatArray) -> FloatArray:
    """``T_k`` ``(n, 12, m)``: each coefficient's effect on the 12 states at each station."""
    triad = cal.require(cov.kind)
    t = np.nan_to_num(temp_c, nan=cal.T_C)
    powers = temperature_powers(t, cal.T_C)  # (n, 4)
    sf_star = triad.sf_star(t, cal.T_C)  # (n, 3)
    j0 = 0 if cov.kind == "accel" else 3
    T = np.zeros((t.size, 12, len(cov.names)))
    for c, name in enumerate(cov.names):
        if name.startswith("m_"):
            continue  # a misalignment is not a bias or scale factor
        term, sensor = name.split("_")
        i = SENSORS[cov.kind].index(sensor)
        p = 0 if term in ("SF", "B") else int(term[-1])
        if term.startswith("SF"):
            T[:, 6 + j0 + i, c] = powers[:, p] / sf_star[:, i]
        else:
            T[:, j0 + i, c] = powers[:, p]
    return T


def calibration_sources(
    jac: SensorJacobian,
    cal: Calibration,
    covariances: Sequence[CoefficientCovariance],
    temp_c: ArrayLike,
) -> SourceTerms:
    """Systematic sources from the calibration's coefficient covariance, one per direction of
    each triad's ``Sigma = L L^T`` (eigen-decomposition, so a semi-definite one is fine)."""
    t = np.asarray(temp_c, dtype=np.float64)
    blocks, codes = [], []
    for cov in covariances:
        vals, vecs = np.linalg.eigh(np.asarray(cov.matrix, dtype=np.float64))
        L = vecs * np.sqrt(np.maximum(vals, 0.0))
        dpa = np.einsum("nas,nsc,cd->nad", jac.J, _to_states(cov, cal, t), L)
        blocks.append(dpa)
        codes += [f"TOOL-CAL-{cov.kind}-{k + 1}" for k in range(L.shape[1])]
    return _terms(codes, jac, np.concatenate(blocks, axis=2))
