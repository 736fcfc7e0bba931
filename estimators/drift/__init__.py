"""Drift tracking: an extended Kalman filter of the slow drift around the bench calibration.

Owns the state and measurement model (``model``), the guarded Kalman update with Schmidt consider
states (``update``), the tracker itself (``tracker``: one per tool, per station and per rotating
stretch), the lateral-magnetometer circle of a rotating stretch (``rotation_circle``) and the RTS
smoother (``smoothing``). Imports :mod:`estimators.core`.
"""

from estimators.drift.model import BIAS_SCALE, SF_SCALE, DriftModel
from estimators.drift.rotation_circle import rotation_reading
from estimators.drift.tracker import (
    STATE_NAMES,
    TRACKED_COLUMNS,
    DriftTracker,
    TrackedSurvey,
    TrackerConfig,
)

__all__ = [
    "BIAS_SCALE",
    "SF_SCALE",
    "STATE_NAMES",
    "TRACKED_COLUMNS",
    "DriftModel",
    "DriftTracker",
    "TrackedSurvey",
    "TrackerConfig",
    "rotation_reading",
]
