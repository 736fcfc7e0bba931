"""The survey without the one failed sensor, at every station of a diagnosis since it failed."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import ALL_SENSORS, SENSORS, FloatArray, TriadKind, triad_of
from estimators.doctor.channel_stats import StationChannels
from estimators.doctor.degraded_survey import DegradedSurveys, ErrorBudget, degraded_surveys
from estimators.doctor.drift_evidence import TrackedState
from estimators.doctor.episode_judgement import residual_sigma
from estimators.doctor.fault_fit import StationBlock
from estimators.doctor.faults import Correction, corrected_vectors, vectors_without_axis
from estimators.doctor.sensor_judgement import DoctorConfig, Episode, SensorJudgement, StationSet


@dataclass(frozen=True)
class _Failure:
    """The one failed sensor: the impact it failed at, the stations since, what came before."""

    sensor: str
    episode: Episode  # its stations before give the other sensors' bias errors
    after: NDArray[np.intp]  # the stations to survey without it
    earlier: list[Correction]  # the changes found before it failed


def degraded_for(
    sensors: dict[str, SensorJudgement],
    episodes: Sequence[Episode],
    cal: Calibration,
    ref: Reference,
    stations: StationSet,
    cfg: DoctorConfig,
    notes: list[str],
    tracked: Sequence[TrackedState] = (),
) -> tuple[DegradedSurveys | None, NDArray[np.intp]]:
    """The survey without the one failed sensor, at every station since it failed.

    The healthy axes start from the drift tracker's calibration at the last station before
    the failure where ``tracked`` has one (every bias and scale factor as tracked over the
    whole run so far; its sigmas are the prior below), else from ``cal``. They then get the
    bias error the stations before the failure still show (a multi-station estimate: the
    common-bias nuisance of the residual fit, read out), and the error budget is that
    estimate's posterior sigma plus the drift since, with floors.
    """
    failed = [s for s, j in sensors.items() if j.status == "failed"]
    empty = np.zeros(0, dtype=np.intp)
    if len(failed) != 1 or not ref.has_field:
        return None, empty
    sensor = failed[0]
    t_fail = sensors[sensor].t_s
    t_fail = -np.inf if t_fail is None else t_fail
    idx = np.flatnonzero(stations.t_mid_s > t_fail)
    if idx.size == 0:
        return None, empty
    found = [c for e in episodes for c in e.found]
    ep = next((e for e in episodes if e.t_s == t_fail), episodes[0])
    failure = _Failure(sensor, ep, idx, [c for c in found if c.t_s < t_fail])
    common: list[Correction] = []
    budget = ErrorBudget()
    state = max((s for s in tracked if s.t_s < t_fail), key=lambda s: s.t_s, default=None)
    if state is not None:
        cal = state.calibration
    if len(ep.before) >= 2:
        common, budget = _common_biases(failure, cal, ref, stations, cfg, state)
    else:
        notes.append(
            "no stations before the failure to estimate the other sensors' bias errors: the "
            f"degraded survey assumes {ErrorBudget.accel_g * 1e3:.1f} mg and "
            f"{ErrorBudget.mag_nt:.0f} nT"
        )
    G, H, c = _vectors_without(failure, cal, stations, [*common, *found])
    return degraded_surveys(G, H, sensor, ref, budget, cfg.limits, column=c), idx


def _vectors_without(
    failure: _Failure, cal: Calibration, st: StationSet, every: Sequence[Correction]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """G and H at the stations since the failure with the failed axis read as 0, and the
    column that axis' reading adds to its vector."""
    idx, sensor = failure.after, failure.sensor
    kind = triad_of(sensor)
    cols = slice(0, 3) if kind == "accel" else slice(3, 6)
    other: TriadKind = "mag" if kind == "accel" else "accel"
    other_cols = slice(3, 6) if kind == "accel" else slice(0, 3)
    v, temp, t_mid = st.v[idx], st.temp_c[idx], st.t_mid_s[idx]
    V0, c = vectors_without_axis(
        cal, kind, v[:, cols], temp, t_mid, every, SENSORS[kind].index(sensor)
    )
    W = corrected_vectors(cal, other, v[:, other_cols], temp, t_mid, every)
    G, H = (V0, W) if kind == "accel" else (W, V0)
    return G, H, c


def _bias_prior(
    failure: _Failure, t_pre: float, t_first: float, cfg: DoctorConfig, tracked: TrackedState | None
) -> tuple[float, float]:
    """Prior sigma of each healthy axis' bias error (g, nT) at the stations before the failure.

    The calibration's error (``cal_bias_sigma``) grown by drift from the first station, or,
    with the drift tracker's calibration, the tracker's own sigma (largest of the healthy axes
    of each triad).
    """
    grown = max(t_pre - t_first, 0.0)
    prior = (
        float(np.hypot(cfg.cal_bias_sigma[0], cfg.drift_accel_g_rt_s * np.sqrt(grown))),
        float(np.hypot(cfg.cal_bias_sigma[1], cfg.drift_mag_nt_rt_s * np.sqrt(grown))),
    )
    if tracked is None:
        return prior
    healthy = np.array([s != failure.sensor for s in ALL_SENSORS])
    sig = tracked.bias_sigma
    prior = (
        float(np.max(sig[:3][healthy[:3]], initial=0.0)),
        float(np.max(sig[3:][healthy[3:]], initial=0.0)),
    )
    # the tracker's sigma at the last station before; the stations before it drifted
    # from it by a random walk, which the residual sigma below already carries
    return (
        max(prior[0], 0.2 * cfg.cal_bias_sigma[0]),
        max(prior[1], 0.2 * cfg.cal_bias_sigma[1]),
    )


def _common_biases(
    failure: _Failure,
    cal: Calibration,
    ref: Reference,
    st: StationSet,
    cfg: DoctorConfig,
    tracked: TrackedState | None = None,
) -> tuple[list[Correction], ErrorBudget]:
    """Bias corrections of the healthy axes from the stations before the failure, and the
    budget: the prior (:func:`_bias_prior`) updated by those stations, then drifting on to the
    stations surveyed without the failed sensor."""
    ep, failed, fixed = failure.episode, failure.sensor, failure.earlier
    pre = ep.before
    k = len(pre)
    v, temp, t_mid = st.v, st.temp_c, st.t_mid_s
    t_pre = float(np.mean(t_mid[pre]))
    prior = _bias_prior(failure, t_pre, float(t_mid[0]), cfg, tracked)
    probe = StationBlock(
        cal, ref, v[pre], temp[pre], t_mid[pre], np.ones((k, 3)), np.array(cfg.offset_sigma),
        np.ones(3, dtype=bool), fixed=tuple(fixed),
    )  # fmt: skip
    zeros = np.zeros((k, 6))
    quiet = StationChannels(
        t_mid[pre], np.ones(k, dtype=int), zeros, zeros, zeros, zeros, np.zeros(0),
        np.zeros((k, 0, 6)),
    )  # fmt: skip
    sigma = residual_sigma(probe, ep.t_s, np.zeros(0, dtype=np.intp), quiet, cal, ref, cfg)
    block = StationBlock(
        cal, ref, v[pre], temp[pre], t_mid[pre], sigma, np.array(cfg.offset_sigma),
        np.ones(3, dtype=bool), prior, fixed=tuple(fixed),
    )  # fmt: skip
    names, b, cov = block.common_biases()
    keep = [n for n, s in enumerate(names) if s != failed]
    corrections = [Correction(names[n], "bias_jump", (float(b[n]),), -np.inf) for n in keep]
    dt = np.maximum(t_mid[failure.after] - t_pre, 0.0)
    floor = ErrorBudget()

    def spread(kind: TriadKind, drift: float, least: float) -> FloatArray:
        var = [cov[n, n] for n in keep if triad_of(names[n]) == kind]
        worst = float(np.sqrt(max(var))) if var else least
        # a floor for what no model here holds (temperature, hysteresis after the shock)
        return np.asarray(np.hypot(max(worst, 0.2 * least), drift * np.sqrt(dt)))

    corrected = block.raw_residuals(corrections)
    rms = np.sqrt(np.nanmean((corrected - np.nanmean(corrected, axis=0)) ** 2, axis=0))
    budget = ErrorBudget(
        accel_g=spread("accel", cfg.drift_accel_g_rt_s, float(floor.accel_g)),
        mag_nt=spread("mag", cfg.drift_mag_nt_rt_s, float(floor.mag_nt)),
        gravity_g=floor.gravity_g,
        field_nt=max(floor.field_nt, float(np.nan_to_num(rms[1]))),
        dip_deg=max(floor.dip_deg, float(np.nan_to_num(rms[2]))),
    )
    return corrections, budget
