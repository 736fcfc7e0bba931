"""Where the well is and how sure: the ISCWSA error models, the tool's own, and clearance.

Owns the survey an error model is evaluated on and its references (``stations``), the
derivatives of the interval displacements (``derivatives``, SPE 67616 appendix A), the ISCWSA
weighting functions (``weighting``, and ``course_length`` for Rev 5's XCLA/XCLH), the ISCWSA MWD
Rev 4 and Rev 5 models with their published magnitudes (``models``), propagation along the well,
vectorised over stations (``propagation``) or one station at a time (``incremental``), the
highside/lateral/along-hole frame (``hla``), the tool's own sensor terms from its calibration
covariance or drift tracker sigmas (``tool_sensors``), a well's positions and covariance
(``well``), the closest point of a minimum-curvature path (``closest_approach``) and the ISCWSA
separation factor (``clearance``). Imports :mod:`estimators.core`; the tracker's sigmas come in
as plain arrays.
"""

from estimators.uncertainty.clearance import (
    K_ISCWSA,
    SIGMA_PA_M,
    SURFACE_MARGIN_M,
    ClearanceRule,
    Separation,
    UncertainPath,
    separation,
)
from estimators.uncertainty.closest_approach import PathGeometry, closest_points
from estimators.uncertainty.hla import hla_sigmas, nev_to_hla
from estimators.uncertainty.incremental import IncrementalCovariance
from estimators.uncertainty.models import (
    ISCWSA_MODELS,
    ISCWSA_MWD_REV4,
    ISCWSA_MWD_REV5,
    SENSOR_CODES,
    TOOL_BASE,
    ErrorModel,
    ErrorSource,
)
from estimators.uncertainty.propagation import (
    SourceTerms,
    evaluate,
    position_covariance,
    source_covariances,
    total_covariance,
)
from estimators.uncertainty.stations import STANDARD_GRAVITY_MS2, Stations, SurveyReference
from estimators.uncertainty.tool_sensors import (
    STATE_CODES,
    CoefficientCovariance,
    SensorJacobian,
    StationAttitudes,
    calibration_sources,
    sensor_jacobian,
    tracker_sources,
)
from estimators.uncertainty.well import WellUncertainty, well_uncertainty

__all__ = [
    "ISCWSA_MODELS",
    "ISCWSA_MWD_REV4",
    "ISCWSA_MWD_REV5",
    "K_ISCWSA",
    "SENSOR_CODES",
    "SIGMA_PA_M",
    "STANDARD_GRAVITY_MS2",
    "STATE_CODES",
    "SURFACE_MARGIN_M",
    "TOOL_BASE",
    "ClearanceRule",
    "CoefficientCovariance",
    "ErrorModel",
    "ErrorSource",
    "IncrementalCovariance",
    "PathGeometry",
    "SensorJacobian",
    "Separation",
    "SourceTerms",
    "StationAttitudes",
    "Stations",
    "SurveyReference",
    "UncertainPath",
    "WellUncertainty",
    "calibration_sources",
    "closest_points",
    "evaluate",
    "hla_sigmas",
    "nev_to_hla",
    "position_covariance",
    "sensor_jacobian",
    "separation",
    "source_covariances",
    "total_covariance",
    "tracker_sources",
    "well_uncertainty",
]
