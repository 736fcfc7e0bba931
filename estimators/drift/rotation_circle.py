"""Rotating-stretch statistics: the lateral magnetometer biases from a rotating tool.

While the string rotates, the Earth's field turns about the tool axis, so the lateral components
``H_X``, ``H_Y`` (bench-corrected) trace a circle whose centre would be the origin for a perfect
tool. A bias deviation ``b`` shifts the centre; with the bench's axial coupling ``M = I - m``
and the SF deviations ``s`` (relative), exactly to first order:

.. math::

    \\mathbf c = M_{XY,:}\\,\\big(\\mathbf b + \\mathbf s \\odot
        (\\bar{\\mathbf u}_0 + \\bar{\\mathbf B}^*)\\big), \\qquad
    \\bar{\\mathbf u}_0 = M^{-1} [0, 0, \\bar H_Z]^T

(``B*`` the bench bias polynomial, the ``s`` term a fraction of a nT). The centre is found by an
algebraic (Kasa) circle fit, ``x^2 + y^2 = 2 a x + 2 b y + c_0 + c_1 t`` (the radius may
change along the stretch as the hole builds and turns), which is unbiased however
unevenly the tool turns (stick-slip) and whatever the number of turns, unlike a plain mean. Its
covariance is that of the fit, from the geometric residuals.

The accelerometers get no such measurement: drilling vibration (0.3 g lateral in the simulator)
leaves the centre of a five-minute stretch known to 5.5 mG, against a bias that walks 0.32 mG
between stations (the sheets' 1 mG/sqrt(h)); given to the best linear estimator of the whole run
it changes the azimuth by under 1 % (``tests/test_drift_interference.py``, the bound's
``accel_circles``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.samples import FLOW, OVERFLOW_BITS, Samples
from estimators.core.sensor_model import FloatArray
from estimators.drift.model import SF_SCALE

_SECTORS = 12
# unmodelled wobble of the centre (whirl, a field that changes along the stretch): floor, nT
CENTRE_FLOOR_NT = 1.0


@dataclass(frozen=True)
class RotationReading:
    """The lateral magnetometer circle of one rotating stretch.

    Attributes
    ----------
    stream : which tool
    t_start_s, t_end_s : first and last sample used
    centre_nt : (2,) centre of the bench-corrected (H_X, H_Y) circle, nT
    centre_cov : (2, 2) its covariance, nT^2 (with ``CENTRE_FLOOR_NT`` added)
    radius_nt : the circle's radius (the lateral field), nT
    lever_nt : (3,) ``u_0 + B*`` per magnetometer: through it SF deviations move the centre
    shock_max_g : largest shock peak over the stretch's samples (all of them, not only those used)
    turns : how many turns the tool made over the samples used (unwrapped toolface; an
        undercount if the tool turned more than half a turn between samples)
    n_samples : samples used
    """

    stream: str
    t_start_s: float
    t_end_s: float
    centre_nt: FloatArray
    centre_cov: FloatArray
    radius_nt: float
    lever_nt: FloatArray
    shock_max_g: float
    turns: float
    n_samples: int

    @property
    def t_mid_s(self) -> float:
        return 0.5 * (self.t_start_s + self.t_end_s)

    def jacobian(self, mag_m: FloatArray, n_states: int) -> FloatArray:
        """``d centre / d x``, ``(2, n_states)``: the first-order relation of the module
        docstring over the drift state (magnetometer biases 3:6, their SFs 9:12)."""
        M = np.eye(3) - mag_m
        H = np.zeros((2, n_states))
        H[:, 3:6] = M[:2]
        H[:, 9:12] = M[:2] * self.lever_nt * SF_SCALE
        return H


def rotation_reading(
    samples: Samples,
    bench: Calibration,
    stream: str = "",
    min_per_sector: int = 10,
    floor_nt: float = CENTRE_FLOOR_NT,
) -> RotationReading | None:
    """The circle of a drilling stretch's samples, or None when the tool did not rotate.

    Uses the samples with the pumps on (``FLOW``) and no magnetometer overflow. The tool counts
    as rotating when each of the 12 toolface sectors of 30 deg holds at least a quarter of its
    even share of the samples and ``min_per_sector``: sliding (toolface held) or a few turns
    give None. ``floor_nt`` is added in quadrature to the centre's 1-sigma for what the fit
    cannot see (whirl, a field that is not quite the Earth's alone).
    """
    mag_overflow = OVERFLOW_BITS["X"] | OVERFLOW_BITS["Y"] | OVERFLOW_BITS["Z"]
    keep = ((samples.status & FLOW) != 0) & ((samples.status & mag_overflow) == 0)
    keep &= np.all(np.isfinite(samples.v[:, 3:]), axis=1)
    n = int(keep.sum())
    if n < 10:
        return None
    t = samples.t_s[keep]
    temp = samples.temp_c[keep]
    H = bench.field(samples.v[keep, 3:], temp)
    x, y = H[:, 0], H[:, 1]
    # toolface from the field itself: fine while the bias is small against the lateral field
    tf = np.arctan2(-y, x)
    sector = ((tf + np.pi) // (2 * np.pi / _SECTORS)).astype(np.int64) % _SECTORS
    if np.bincount(sector, minlength=_SECTORS).min() < max(min_per_sector, n / (4 * _SECTORS)):
        return None
    unwrapped = np.unwrap(tf)
    turns = float(abs(unwrapped[-1] - unwrapped[0]) / (2 * np.pi))
    # the radius drifts as the hole builds and turns: r^2 linear in time keeps that out of the
    # residuals (it does not move the centre)
    tau = (t - t.mean()) / max(float(np.ptp(t)), 1e-9)
    A = np.column_stack([2 * x, 2 * y, np.ones(n), tau])
    sol, *_ = np.linalg.lstsq(A, x**2 + y**2, rcond=None)
    a, b = float(sol[0]), float(sol[1])
    r2 = sol[2] + a**2 + b**2 + sol[3] * tau
    if np.any(r2 <= 0.0):
        return None
    r_t = np.sqrt(r2)
    dx, dy = x - a, y - b
    rho = np.hypot(dx, dy)
    resid = rho - r_t
    # Gauss-Newton covariance of the geometric fit (a, b, r0, r1) at the algebraic solution
    J = np.column_stack([-dx / rho, -dy / rho, -np.ones(n), -tau])
    sigma2 = float(resid @ resid) / max(n - 4, 1)
    cov = sigma2 * np.linalg.inv(J.T @ J)[:2, :2] + np.eye(2) * floor_nt**2
    r = float(np.sqrt(sol[2] + a**2 + b**2))

    mag = bench.require("mag")
    M = np.eye(3) - mag.m
    u0 = np.linalg.solve(M, np.array([0.0, 0.0, float(H[:, 2].mean())]))
    lever = u0 + mag.bias_star(temp, bench.T_C).mean(axis=0)
    return RotationReading(
        stream=stream,
        t_start_s=float(t[0]),
        t_end_s=float(t[-1]),
        centre_nt=np.array([a, b]),
        centre_cov=cov,
        radius_nt=r,
        lever_nt=lever,
        shock_max_g=float(samples.shock_g.max()),
        turns=turns,
        n_samples=n,
    )
