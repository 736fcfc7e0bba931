"""The survey core: the paper's sensor model and the survey maths every other room builds on.

Owns the sensor model both ways (eqs 1-8, ``sensor_model``), the calibration value
(``calibration``), attitude to tool-frame vectors (``attitude``) and back (``survey``: G_L, H_L,
inclination, the corrected eq 12 azimuth, toolfaces, dip; one station in plain floats, to the
bit, ``survey_one``), minimum-curvature well paths
(``wellpath``) and the well against its plan (``plan_compare``: closest point, high/low and
left/right, projection to the bit), reference values and field QC (``reference``), the
sensors' data sheets (``sheets``), raw samples as arrays (``samples``) and static survey stations
(``stations``).
Imports only :mod:`estimators.errors`.
"""

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.calibration import Calibration
from estimators.core.plan_compare import (
    BitProjection,
    PlanOffsets,
    Trajectory,
    closest_on_plan,
    closure_azimuth_deg,
    project_to_bit,
    vertical_section,
)
from estimators.core.reference import Reference, Tolerances, normal_gravity_g, qc_flags, qc_text
from estimators.core.samples import FLOW, OVERFLOW_BITS, POWER_GOOD, Samples
from estimators.core.sensor_model import (
    ALL_SENSORS,
    DEFAULT_T_C,
    SENSORS,
    SIGN,
    FloatArray,
    TriadCoefficients,
    TriadKind,
    axes_to_vector,
    axes_to_volts,
    coefficient_names,
    m_names,
    temperature_powers,
    triad_of,
    vector_to_axes,
    volts_to_axes,
)
from estimators.core.sheets import FLUXGATE, JA5M36, SEVERE_SHOCK_G, SHEETS, SensorSheet
from estimators.core.stations import (
    SampleBuffer,
    StationCriteria,
    StationDetector,
    StationReading,
)
from estimators.core.survey import (
    Surveys,
    azimuth_rad,
    compute_surveys,
    dip_rad,
    gravity_toolface_rad,
    inclination_rad,
    magnetic_toolface_rad,
    total,
    true_azimuth_deg,
    wrap_deg,
)
from estimators.core.survey_one import totals_and_dip
from estimators.core.wellpath import minimum_curvature

__all__ = [
    "ALL_SENSORS",
    "DEFAULT_T_C",
    "FLOW",
    "FLUXGATE",
    "JA5M36",
    "OVERFLOW_BITS",
    "POWER_GOOD",
    "SENSORS",
    "SEVERE_SHOCK_G",
    "SHEETS",
    "SIGN",
    "BitProjection",
    "Calibration",
    "FloatArray",
    "PlanOffsets",
    "Reference",
    "SampleBuffer",
    "Samples",
    "SensorSheet",
    "StationCriteria",
    "StationDetector",
    "StationReading",
    "Surveys",
    "Tolerances",
    "Trajectory",
    "TriadCoefficients",
    "TriadKind",
    "axes_to_vector",
    "axes_to_volts",
    "azimuth_rad",
    "closest_on_plan",
    "closure_azimuth_deg",
    "coefficient_names",
    "compute_surveys",
    "dip_rad",
    "earth_field_ned",
    "gravity_toolface_rad",
    "inclination_rad",
    "m_names",
    "magnetic_toolface_rad",
    "minimum_curvature",
    "normal_gravity_g",
    "project_to_bit",
    "qc_flags",
    "qc_text",
    "temperature_powers",
    "tool_vectors",
    "total",
    "totals_and_dip",
    "triad_of",
    "true_azimuth_deg",
    "vector_to_axes",
    "vertical_section",
    "volts_to_axes",
    "wrap_deg",
]
