"""North-east-vertical covariance in the borehole's highside, lateral, along-hole axes.

Williamson (SPE 67616, eq A-28), as the ISCWSA example workbooks' ``TOTALS`` sheet: the rows of

.. math::

    T = \\begin{pmatrix}
        \\cos I \\cos A & \\cos I \\sin A & -\\sin I \\\\
        -\\sin A & \\cos A & 0 \\\\
        \\sin I \\cos A & \\sin I \\sin A & \\cos I
    \\end{pmatrix}

are the highside, lateral and along-hole unit vectors, and ``C_HLA = T C_NEV T^T``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray


def nev_to_hla(inc_rad: ArrayLike, azi_rad: ArrayLike) -> FloatArray:
    """``T`` at each station, ``(n, 3, 3)``."""
    i = np.atleast_1d(np.asarray(inc_rad, dtype=np.float64))
    a = np.atleast_1d(np.asarray(azi_rad, dtype=np.float64))
    si, ci, sa, ca = np.sin(i), np.cos(i), np.sin(a), np.cos(a)
    return np.stack(
        [
            np.stack([ci * ca, ci * sa, -si], axis=-1),
            np.stack([-sa, ca, np.zeros_like(a)], axis=-1),
            np.stack([si * ca, si * sa, ci], axis=-1),
        ],
        axis=-2,
    )


def hla_sigmas(cov_nev: ArrayLike, inc_rad: ArrayLike, azi_rad: ArrayLike) -> FloatArray:
    """1-sigma highside, lateral and along-hole, ``(n, 3)`` in m."""
    T = nev_to_hla(inc_rad, azi_rad)
    var = np.einsum("nai,nij,naj->na", T, np.asarray(cov_nev, dtype=np.float64), T)
    sigmas: FloatArray = np.sqrt(np.maximum(var, 0.0))
    return sigmas
