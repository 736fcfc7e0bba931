"""The ISCWSA separation factor of a reference well against an offset well.

Sawaryn et al., *Well-Collision-Avoidance Separation Rule*, SPE 187073 (2019), the rule of the
ISCWSA Collision Avoidance work group: at a reference station ``r`` and the closest point ``o``
of the offset well, with the centre-to-centre distance ``D = |p_o - p_r|`` and its unit vector
``n``,

.. math::

    SF = \\frac{D - R_r - R_o - S_m}{k \\sqrt{\\sigma_S^2 + \\sigma_{pa}^2}},\\qquad
    \\sigma_S^2 = n^T (C_r + C_o)\\, n

(``R`` the hole radii, ``S_m`` the surface margin, ``sigma_pa`` the projection-ahead
uncertainty, ``k`` 3.5 by default; the two wells' covariances added as independent, as ISCWSA's
common practice does). The offset's covariance at a point between stations is interpolated
linearly in measured depth, and where the two centres coincide (``D = 0``, a shared slot) there
is no direction and ``sigma_S`` is taken as 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray
from estimators.uncertainty.closest_approach import PathGeometry, closest_points

K_ISCWSA = 3.5
SURFACE_MARGIN_M = 0.3
SIGMA_PA_M = 0.5


@dataclass(frozen=True)
class ClearanceRule:
    """The rule's constants and the two hole radii, m."""

    k: float = K_ISCWSA
    surface_margin_m: float = SURFACE_MARGIN_M
    sigma_pa_m: float = SIGMA_PA_M
    reference_radius_m: float = 0.0
    offset_radius_m: float = 0.0


@dataclass(frozen=True)
class UncertainPath:
    """A well with its covariance at every station: ``cov_nev`` ``(m, 3, 3)`` m^2."""

    path: PathGeometry
    cov_nev: FloatArray


@dataclass(frozen=True)
class Separation:
    """At each reference station: the closest point of the offset (its MD), the centre-to-centre
    distance, and the separation factor."""

    offset_md_m: FloatArray
    ctc_m: FloatArray
    sf: FloatArray


def separation(
    reference_m: ArrayLike,
    reference_cov: ArrayLike,
    offset: UncertainPath,
    rule: ClearanceRule = ClearanceRule(),
) -> Separation:
    """The separation factor of reference stations (positions ``(n, 3)`` NEV and covariances
    ``(n, 3, 3)``) against one offset well."""
    p_r = np.atleast_2d(np.asarray(reference_m, dtype=np.float64))
    C_r = np.asarray(reference_cov, dtype=np.float64).reshape(-1, 3, 3)
    cp = closest_points(offset.path, p_r)
    j = cp.interval.astype(int)
    f = cp.fraction[:, None, None]
    C_o = (1.0 - f) * offset.cov_nev[j] + f * offset.cov_nev[j + 1]
    d = cp.position_m - p_r
    D = cp.distance_m
    n = d / np.where(D > 0, D, 1.0)[:, None]
    sigma_s2 = np.einsum("ni,nij,nj->n", n, C_r + C_o, n)
    gap = D - rule.reference_radius_m - rule.offset_radius_m - rule.surface_margin_m
    sf = gap / (rule.k * np.sqrt(np.maximum(sigma_s2, 0.0) + rule.sigma_pa_m**2))
    return Separation(cp.md_m, D, sf)
