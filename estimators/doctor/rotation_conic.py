"""Evidence from rotating drilling: the circle the cross-axis magnetometers trace.

While the string rotates, ``(H_X, H_Y)`` goes round a circle of radius ``sqrt(F^2 - H_Z^2)``
centred on zero. A fitted conic (axes normalised by the field ``F``),

.. math::

    x^2 + \\alpha y^2 + \\varepsilon x y + \\beta x + \\gamma y + \\delta
    + \\zeta z^2 = 0

(the ``z^2`` term lets the radius follow the axial component as inclination changes while the
tool drills ahead) shows each change of X or Y separately: a bias moves the centre
(``c = -[2, eps; eps, 2 alpha]^{-1} [beta, gamma]``; a shift ``b_X`` gives ``c_x = b_X / F``);
a scale change stretches one axis
(``alpha = (1 + k_X)^2`` for X, ``1 / (1 + k_Y)^2`` for Y); an axis tilt toward the other
cross axis shears it (``epsilon``), one toward Z moves the centre by ``m H_Z``. The statistics
``s = [c_x, c_y, alpha - 1, epsilon]`` of each stretch after the change, with a hypothesis'
correction applied, are compared with those before (or with zero and a prior when there is no
rotation before): the normalised differences are the block's residuals.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.sensor_model import FloatArray
from estimators.doctor.faults import Correction, triad_axes, vectors_from_axes

MAX_SAMPLES = 600  # per stretch: the conic is overdetermined long before this


@dataclass(frozen=True)
class Stretch:
    """The magnetometer samples of one rotating stretch."""

    t_s: FloatArray
    v_mag: FloatArray  # (N, 3) volts
    temp_c: FloatArray


def conic_statistics(H: FloatArray, field_nt: float) -> FloatArray:
    """``[c_x, c_y, alpha - 1, epsilon]`` of the conic through ``(H_X, H_Y) / F``."""
    x, y, z = H[:, 0] / field_nt, H[:, 1] / field_nt, H[:, 2] / field_nt
    # z^2 lets the radius follow the axial component as inclination changes while drilling
    D = np.column_stack([y * y, x * y, x, y, np.ones_like(x), z * z])
    p, *_ = np.linalg.lstsq(D, -x * x, rcond=None)
    alpha, eps, beta, gamma = p[0], p[1], p[2], p[3]
    M = np.array([[2.0, eps], [eps, 2.0 * alpha]])
    centre = np.linalg.solve(M, -np.array([beta, gamma]))
    return np.array([centre[0], centre[1], alpha - 1.0, eps])


@dataclass(frozen=True)
class RotationBlock:
    """Rotating stretches before and after a change, as evidence on X and Y.

    ``sigma`` (4,) is the scatter of one stretch's statistics with no change (centre as a
    fraction of F, ``alpha - 1``, ``epsilon``); ``prior`` (4,) what a healthy calibration may
    show when there is no rotation before the change to compare with. The centre also drifts
    as a random walk of ``drift_rt_s`` (fraction of F per sqrt(s)) between the stretches
    compared (or from ``t_s``, the change, when there is none before).
    """

    cal: Calibration
    field_nt: float
    before: tuple[Stretch, ...]
    after: tuple[Stretch, ...]
    sigma: FloatArray
    prior: FloatArray
    fixed: tuple[Correction, ...] = ()
    drift_rt_s: float = 0.0
    t_s: float = 0.0

    @cached_property
    def _axes(self) -> list[tuple[Stretch, FloatArray, FloatArray]]:
        out = []
        for st in self.before + self.after:
            step = max(1, len(st.t_s) // MAX_SAMPLES)
            thin = Stretch(st.t_s[::step], st.v_mag[::step], st.temp_c[::step])
            u, b = triad_axes(self.cal, "mag", thin.v_mag, thin.temp_c)
            out.append((thin, u, b))
        return out

    def _stats(self, corrections: Sequence[Correction]) -> FloatArray:
        m = self.cal.require("mag").m
        every = (*self.fixed, *corrections)
        return np.array(
            [
                conic_statistics(vectors_from_axes("mag", u, b, m, st.t_s, every), self.field_nt)
                for st, u, b in self._axes
            ]
        ).reshape(-1, 4)

    @cached_property
    def _reference(self) -> tuple[FloatArray, FloatArray]:
        """The statistics each stretch after should show, ``(4,)``, and their sigma ``(M, 4)``."""
        n_before = len(self.before)
        mid = np.array([0.5 * (st.t_s[0] + st.t_s[-1]) for st in self.after])
        if n_before:
            s = self._stats(())[:n_before]
            t_ref = float(np.mean([0.5 * (st.t_s[0] + st.t_s[-1]) for st in self.before]))
            base = self.sigma**2 * (1.0 + 1.0 / n_before)
            centre = s.mean(axis=0)
        else:
            t_ref = self.t_s
            base = self.sigma**2 + self.prior**2
            centre = np.zeros(4)
        drift2 = self.drift_rt_s**2 * np.abs(mid - t_ref)
        spread = np.sqrt(base[None, :] + np.outer(drift2, [1.0, 1.0, 0.0, 0.0]))
        return centre, spread

    def residuals(self, corrections: Sequence[Correction]) -> FloatArray:
        if not self.after:
            return np.zeros(0)
        mine = [c for c in corrections if c.kind == "mag"]
        stats = self._stats(mine) if mine else self._plain
        centre, spread = self._reference
        return np.asarray(((stats[len(self.before) :] - centre[None, :]) / spread).ravel())

    @cached_property
    def _plain(self) -> FloatArray:
        return self._stats(())
