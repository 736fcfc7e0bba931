"""The words of a judgement: thresholds, per-sensor judgements, sizes against tolerances.

Shared by the judgement of one impact (:mod:`estimators.doctor.episode_judgement`), the
degraded survey of a diagnosis (:mod:`estimators.doctor.degraded_run`) and the whole diagnosis
(:mod:`estimators.doctor.diagnosis`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference, Tolerances
from estimators.core.sensor_model import FloatArray, triad_of
from estimators.core.sheets import SHEETS
from estimators.doctor.channel_checks import ChannelLimits, ChannelVerdict
from estimators.doctor.channel_stats import StationChannels
from estimators.doctor.degraded_survey import DegradedLimits
from estimators.doctor.fault_fit import Ranking
from estimators.doctor.faults import Correction, FaultClass, Status
from estimators.doctor.impacts import Impact, ImpactConfig


@dataclass(frozen=True)
class DoctorConfig:
    """Every threshold of the judgement (units: g, nT, deg unless named)."""

    tolerances: Tolerances = field(default_factory=Tolerances)
    materiality: float = 0.5
    chi2_threshold: float = 16.0
    min_z: float = 4.0
    gross: float = 10.0  # a change above this many QC tolerances is not trusted to compensation
    well_determined: float = 0.25  # ... nor one whose sigma exceeds this fraction of a tolerance
    # ... but for an accelerometer's axis tilt this fraction, from issue 16's tilt sweep (A, B,
    # C, X, Y, Z tilted 0.2 to 0.4 deg, seeds 1 to 4): every A and C tilt judged (0.16 to 0.46
    # at the final judgement) is then corrected, none worse than the bench calibration alone,
    # the pooled figures better than surveying without the sensor; with no limit the earlier
    # judgements' tilts, from fewer stations, are corrected too and azimuth is worse (the README
    # has the figures). Magnetometer tilts stay at the quarter: at 0.35 the earlier corrections
    # of a Z tilt took one run to 1.06x the bench-only azimuth
    well_determined_accel_tilt: float = 0.5
    explained: float = 6.0  # reduced chi-square above which the best fit does not explain it
    residual_floor: tuple[float, float, float] = (0.3e-3, 40.0, 0.04)
    offset_sigma: tuple[float, float, float] = (0.5e-3, 300.0, 0.3)
    bias_sigma: tuple[float, float] = (2e-3, 200.0)  # error each axis may carry already
    # a calibrated tool's per-axis bias error (ISCWSA MWD Rev 5, 1 sigma: 0.4 mg, 70 nT), the
    # prior the degraded survey's error budget starts from before drift and the stations
    cal_bias_sigma: tuple[float, float] = (0.4e-3, 70.0)
    # random-walk drift of a healthy tool's biases, per sqrt(second) (the simulator's default
    # run: 2 mg and 200 nT over ~4.7 h); the drift filter (issue 5) knows the tool's own
    drift_accel_g_rt_s: float = 1.5e-5
    drift_mag_nt_rt_s: float = 1.5
    max_before: int = 6
    max_stretches: int = 2  # rotating stretches each side of the impact
    max_after: int = 8  # the residual fit looks at the change, not at hours of drift after it
    # rotating stretches: scatter of the circle's centre (nT), alpha - 1 and epsilon between
    # stretches without a change, and what a healthy calibration may show with none before
    rotation_sigma: tuple[float, float, float, float] = (30.0, 30.0, 1e-3, 1e-3)
    rotation_prior: tuple[float, float, float, float] = (200.0, 200.0, 4e-3, 4e-3)
    burst_s: float = 1.0  # around an impact, samples are left out of rotation checks
    channel: ChannelLimits = field(default_factory=ChannelLimits)
    impact: ImpactConfig = field(default_factory=ImpactConfig)
    limits: DegradedLimits = field(default_factory=DegradedLimits)


@dataclass(frozen=True)
class SensorJudgement:
    sensor: str
    status: Status
    fault: FaultClass | None
    confidence: float
    evidence: str
    correction: Correction | None = None
    t_s: float | None = None  # the impact after which it was found
    summary: str = ""  # a few words for the table; ``evidence`` tells the whole story
    # why the judgement could not be made (``"no reference"``), None when it was: the status
    # is then ``ok`` (cli.md's words: nothing found wrong) and the text shows "inconclusive"
    inconclusive: str | None = None

    @property
    def shown_status(self) -> str:
        """The status as the text shows it: ``inconclusive`` where the judgement was not made."""
        return "inconclusive" if self.inconclusive else self.status

    def to_mapping(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "status": self.status,
            "fault": self.fault,
            "evidence": self.evidence,
            "confidence": round(float(self.confidence), 3),
        }
        if self.inconclusive:
            out["inconclusive"] = self.inconclusive
        return out


@dataclass(frozen=True)
class StationSet:
    """The static stations a diagnosis judges by, in time order.

    Attributes
    ----------
    v : (K, 6) mean volts A, B, C, X, Y, Z; temp_c : (K,) degC; t_mid_s : (K,) mid-times
    channels : the per-channel statistics of each station
    baseline : (K, 3) or None: the residuals the drift tracker accounts for
        (:func:`estimators.doctor.drift_evidence.tracked_baseline`), subtracted before judging
    """

    v: FloatArray
    temp_c: FloatArray
    t_mid_s: FloatArray
    channels: StationChannels
    baseline: FloatArray | None = None

    def select(self, idx: NDArray[np.intp]) -> StationSet:
        """The stations ``idx``, in that order."""
        baseline = None if self.baseline is None else self.baseline[idx]
        return StationSet(
            self.v[idx], self.temp_c[idx], self.t_mid_s[idx], self.channels.select(idx), baseline
        )


@dataclass(frozen=True)
class Episode:
    """One impact (or several with no station between them) and the judgement across it."""

    impacts: tuple[Impact, ...]
    t_s: float  # changes are looked for from here (-inf when there is no impact)
    before: NDArray[np.intp]
    after: NDArray[np.intp]
    sensors: dict[str, SensorJudgement]
    channels: dict[str, ChannelVerdict]
    ranking: Ranking | None
    found: tuple[Correction, ...]


# The source of the reference a diagnosis makes for itself when none was given: the tool's own
# total field and dip before the first impact (:func:`estimators.doctor.diagnosis.diagnose`).
SELF_REFERENCE = "self (before impact)"


def tolerance(sensor: str, fault: str, cfg: DoctorConfig, ref: Reference) -> float:
    """The QC tolerance a change of this kind eats into, in the change's own unit."""
    accel = triad_of(sensor) == "accel"
    field_nt = ref.field_nt or 50000.0
    if fault == "bias_jump":
        return cfg.tolerances.gl_g if accel else cfg.tolerances.hl_nt
    # a relative scale change or an axis tilt (rad) moves a full-scale component by that much
    return cfg.tolerances.gl_g / ref.gravity_g if accel else cfg.tolerances.hl_nt / field_nt


def size_text(sensor: str, fault: str, params: FloatArray, sigma: FloatArray) -> str:
    accel = triad_of(sensor) == "accel"
    if fault == "bias_jump":
        if accel:
            return f"{params[0] * 1e3:+.2f} mg (+-{sigma[0] * 1e3:.2f})"
        return f"{params[0]:+.0f} nT (+-{sigma[0]:.0f})"
    if fault == "scale_change":
        return f"{params[0] * 100:+.3f} % (+-{sigma[0] * 100:.3f})"
    return ", ".join(
        f"{p * 1e3:+.2f} mrad (+-{s * 1e3:.2f})" for p, s in zip(params, sigma, strict=True)
    )


CLASS_WORDS = {
    "bias_jump": "a bias shift",
    "scale_change": "a scale-factor change",
    "misalignment": "an axis tilt (misalignment)",
}


SHORT_WORDS = {
    "bias_jump": "bias shift",
    "scale_change": "scale change",
    "misalignment": "axis tilt",
}


def rails(cal: Calibration) -> tuple[FloatArray, FloatArray]:
    sf = np.concatenate([cal.require("accel").sf[:, 0], cal.require("mag").sf[:, 0]])
    rng = np.array([SHEETS["accel"].range] * 3 + [SHEETS["mag"].range] * 3)
    return np.abs(sf) * rng, sf
