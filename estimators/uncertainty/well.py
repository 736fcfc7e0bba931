"""One well's positions and position uncertainty at every station: what the commands write.

Positions are minimum curvature (:func:`estimators.core.wellpath.minimum_curvature`) from the
tie-on; the covariance is the error model's (:mod:`estimators.uncertainty.propagation`) on the
same stations and TVDs, in the north-east-vertical frame of the azimuths given.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray
from estimators.core.wellpath import minimum_curvature
from estimators.uncertainty.clearance import UncertainPath
from estimators.uncertainty.closest_approach import PathGeometry
from estimators.uncertainty.hla import hla_sigmas
from estimators.uncertainty.models import ErrorModel
from estimators.uncertainty.propagation import SourceTerms, position_covariance
from estimators.uncertainty.stations import Stations, SurveyReference


@dataclass(frozen=True)
class WellUncertainty:
    """Per station: ``position_m`` ``(n, 3)`` north, east, TVD; ``cov_nev`` ``(n, 3, 3)`` m^2
    (1 sigma); ``sigma_hla_m`` ``(n, 3)`` highside, lateral, along-hole."""

    stations: Stations
    position_m: FloatArray
    cov_nev: FloatArray
    sigma_hla_m: FloatArray

    @property
    def md_m(self) -> FloatArray:
        return self.stations.md_m

    def path(self) -> UncertainPath:
        st = self.stations
        return UncertainPath(
            PathGeometry.of(st.md_m, self.position_m, st.inc_rad, st.azi_true_rad), self.cov_nev
        )


def well_uncertainty(
    md_m: ArrayLike,
    inc_deg: ArrayLike,
    azi_true_deg: ArrayLike,
    model: ErrorModel,
    reference: SurveyReference,
    tie_on_m: Sequence[float] = (0.0, 0.0, 0.0),
    extra: Sequence[SourceTerms] = (),
) -> WellUncertainty:
    """Positions and covariance of a well whose first station is the tie-on ``(N, E, TVD)``."""
    path = minimum_curvature(md_m, inc_deg, azi_true_deg, tvd0_m=tie_on_m[2])
    st = Stations.build(md_m, inc_deg, azi_true_deg, path.tvd_m, reference)
    cov = position_covariance(model, st, reference, extra)
    position = np.stack(
        [path.north_m + tie_on_m[0], path.east_m + tie_on_m[1], path.tvd_m], axis=-1
    )
    return WellUncertainty(st, position, cov, hla_sigmas(cov, st.inc_rad, st.azi_true_rad))
