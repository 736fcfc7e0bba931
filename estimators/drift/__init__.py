"""Drift tracking: an extended Kalman filter of the slow drift around the bench calibration.

Owns the state and measurement model (``model``: with the drillstring's soft iron as an option),
the guarded Kalman update with Schmidt consider states (``update``), the tracker itself
(``tracker``: one per tool, per station and per rotating stretch, a BHA change), the
lateral-magnetometer circle of a rotating stretch (``rotation_circle``), the agreement of two
shots at one depth and two toolfaces (``second_shot``), the RTS smoother (``smoothing``), and
the corrections it is measured against: the classic batch multi-station analysis (``msa``) and
the short-collar correction (``short_collar``). Imports :mod:`estimators.core`.
"""

from estimators.drift.model import (
    BIAS_SCALE,
    N_STATES,
    REFERENCE_OFFSET_NAMES,
    SF_SCALE,
    SOFT_IRON_NAMES,
    DriftModel,
    state_names,
)
from estimators.drift.msa import MsaSolution, msa_runs
from estimators.drift.rotation_circle import RotationReading, rotation_reading
from estimators.drift.second_shot import MAX_SHOT_GAP_S
from estimators.drift.short_collar import short_collar_surveys
from estimators.drift.tracker import (
    DRIFT_RATE_TAU_S,
    REFERENCE_OFFSET_SIGMA,
    STATE_NAMES,
    STEEL_BHA_SOFT_IRON_PPM,
    TRACKED_COLUMNS,
    Checkpoint,
    DriftTracker,
    TrackedSecondShot,
    TrackedSurvey,
    TrackerConfig,
    tracked_columns,
)

__all__ = [
    "BIAS_SCALE",
    "DRIFT_RATE_TAU_S",
    "MAX_SHOT_GAP_S",
    "N_STATES",
    "REFERENCE_OFFSET_NAMES",
    "REFERENCE_OFFSET_SIGMA",
    "SF_SCALE",
    "SOFT_IRON_NAMES",
    "STATE_NAMES",
    "STEEL_BHA_SOFT_IRON_PPM",
    "TRACKED_COLUMNS",
    "Checkpoint",
    "DriftModel",
    "DriftTracker",
    "MsaSolution",
    "RotationReading",
    "TrackedSecondShot",
    "TrackedSurvey",
    "TrackerConfig",
    "msa_runs",
    "rotation_reading",
    "short_collar_surveys",
    "state_names",
    "tracked_columns",
]
