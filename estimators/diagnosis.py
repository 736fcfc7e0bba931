"""The doctor: after each shock, which sensor broke, how sure we are, and can we survey on.

:func:`diagnose` takes raw samples (optional: mud-pulse sources only have station averages),
station readings, the calibration and the references, and for each impact (or group of impacts
with no station between them) judges every sensor on the stations before and after:

1. channel checks (:mod:`estimators.channel_verdicts`): pinned, dead, at the rail, noisy;
2. station residuals (:mod:`estimators.fault_fit`): the best single-sensor change (bias, scale
   factor or axis misalignment of one sensor) against no change, on G_L, H_L and dip and their
   pattern over attitude, plus any extra evidence block (a drift filter's coefficient jumps);
3. the verdict per sensor: ``ok``, ``degraded`` (a change that can be compensated: its size
   is well determined and not gross, or noise that station averaging still beats), or
   ``failed``; and for the tool: ``healthy``, ``degraded`` (survey on, with the fitted
   corrections or the two-sensor solution of :mod:`estimators.degraded`) or ``failed``.

A change counts when it is significant (chi-square gain ``chi2_threshold``, size over ``min_z``
sigma) *and* material (at least ``materiality`` of the QC tolerance the sensor's error would
eat into: 3 mg and 300 nT for a bias, 0.003 and 300 nT / F for a scale factor or an axis tilt),
so drift the tracker follows anyway is not called damage.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from math import erf, sqrt
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estimators.calibration import Calibration
from estimators.channel_verdicts import ChannelLimits, ChannelVerdict, channel_verdicts
from estimators.channels import (
    RotationSwing,
    StationChannels,
    rotating_stretches,
    rotation_swings,
    station_channels,
)
from estimators.degraded import DegradedLimits, DegradedSurveys, ErrorBudget, degraded_surveys
from estimators.errors import InsufficientDataError
from estimators.fault_fit import (
    EvidenceBlock,
    HypothesisFit,
    Ranking,
    StationBlock,
    rank_hypotheses,
)
from estimators.faults import (
    Correction,
    FaultClass,
    Status,
    Verdict,
    corrected_calibration,
    corrected_vectors,
    vectors_without_axis,
)
from estimators.impacts import Impact, ImpactConfig, detect_impacts, impacts_from_readings
from estimators.model import ALL_SENSORS, SENSORS, FloatArray, TriadKind, triad_of
from estimators.reference import Reference, Tolerances
from estimators.rotation_fit import RotationBlock, Stretch
from estimators.samples import OVERFLOW_BITS, Samples
from estimators.sheets import SHEETS
from estimators.stations import StationReading
from estimators.survey import compute_surveys

_FAILED_CLASSES = ("stuck", "dead", "saturated", "other")
_SEVERITY = {"ok": 0, "degraded": 1, "failed": 2}


@dataclass(frozen=True)
class DoctorConfig:
    """Every threshold of the judgement (units: g, nT, deg unless named)."""

    tolerances: Tolerances = field(default_factory=Tolerances)
    materiality: float = 0.5
    chi2_threshold: float = 16.0
    min_z: float = 4.0
    gross: float = 10.0  # a change above this many QC tolerances is not trusted to compensation
    well_determined: float = 0.25  # ... nor one whose sigma exceeds this fraction of a tolerance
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

    def to_mapping(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "fault": self.fault,
            "evidence": self.evidence,
            "confidence": round(float(self.confidence), 3),
        }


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


@dataclass(frozen=True)
class Diagnosis:
    impacts: list[Impact]
    episodes: list[Episode]
    sensors: dict[str, SensorJudgement]
    verdict: Verdict
    next_step: str
    degraded: DegradedSurveys | None
    degraded_stations: NDArray[np.intp]
    station_t_s: FloatArray
    residuals: FloatArray  # (K, 3) G_L - g, H_L - F, dip - dip_ref with the bench calibration
    compensated_residuals: FloatArray  # (K, 3) with the fitted corrections applied
    channels: StationChannels
    swings: list[RotationSwing]
    corrections: tuple[Correction, ...]
    compensated: Calibration
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def flagged(self) -> list[str]:
        return [s for s, j in self.sensors.items() if j.status != "ok"]

    def to_mapping(self) -> dict[str, Any]:
        """The ``pipeline doctor --json`` object (cli.md); extra fields after the fixed ones."""
        out: dict[str, Any] = {
            "verdict": self.verdict,
            "impacts": [
                {"time_s": round(i.time_s, 4), "peak_g": round(i.peak_g, 1)}
                | {k: v for k, v in i.to_mapping().items() if k not in ("time_s", "peak_g")}
                for i in self.impacts
            ],
            "sensors": {s: self.sensors[s].to_mapping() for s in ALL_SENSORS},
            "next_step": self.next_step,
        }
        if self.degraded is not None:
            d = self.degraded
            out["degraded_survey"] = {
                "without": d.sensor,
                "method": d.method,
                "breaks_down": d.breaks_down,
                "stations": [
                    {
                        "time_s": round(float(self.station_t_s[k]), 2),
                        "inc_deg": _r(d.inc_deg[n], 3),
                        "azi_deg": _r(d.azi_deg[n], 2),
                        "gtf_deg": _r(d.gtf_deg[n], 1),
                        "inc_err_deg": _r(d.inc_err_deg[n], 3),
                        "azi_err_deg": _r(d.azi_err_deg[n], 2),
                        "gtf_err_deg": _r(d.gtf_err_deg[n], 1),
                        "holds": bool(d.holds[n]),
                        "inc_holds": bool(d.inc_holds[n]),
                        "within_limits": bool(d.within_limits[n]),
                        "reason": d.reasons[n],
                    }
                    for n, k in enumerate(self.degraded_stations)
                ],
            }
        if self.corrections:
            out["corrections"] = [
                {"sensor": c.sensor, "fault": c.fault, "params": list(c.params), "time_s": c.t_s}
                for c in self.corrections
            ]
        if self.notes:
            out["notes"] = list(self.notes)
        return out


def _r(x: float, nd: int) -> float | None:
    return None if not np.isfinite(x) else round(float(x), nd)


# --- sizes in words -----------------------------------------------------------------------------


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


_CLASS_WORDS = {
    "bias_jump": "a bias shift",
    "scale_change": "a scale-factor change",
    "misalignment": "an axis tilt (misalignment)",
}
_SHORT = {"bias_jump": "bias shift", "scale_change": "scale change", "misalignment": "axis tilt"}


# --- the judgement ------------------------------------------------------------------------------


def _rails(cal: Calibration) -> tuple[FloatArray, FloatArray]:
    sf = np.concatenate([cal.require("accel").sf[:, 0], cal.require("mag").sf[:, 0]])
    rng = np.array([SHEETS["accel"].range] * 3 + [SHEETS["mag"].range] * 3)
    return np.abs(sf) * rng, sf


def _episodes(
    impacts: Sequence[Impact], stations: Sequence[StationReading]
) -> list[tuple[list[Impact], float, float]]:
    """Impacts grouped when no station lies between them: (impacts, first time, last end)."""
    starts = np.array([s.t_start_s for s in stations])
    groups: list[tuple[list[Impact], float, float]] = []
    for imp in sorted(impacts, key=lambda i: i.time_s):
        if groups:
            members, t0, t1 = groups[-1]
            if not np.any((starts > t1) & (starts < imp.time_s)):
                groups[-1] = ([*members, imp], t0, max(t1, imp.t_end_s))
                continue
        groups.append(([imp], imp.time_s, imp.t_end_s))
    return groups


def diagnose(
    samples: Samples | None,
    stations: Sequence[StationReading],
    cal: Calibration,
    ref: Reference,
    *,
    impacts: Sequence[Impact] | None = None,
    evidence: Sequence[EvidenceBlock] = (),
    config: DoctorConfig = DoctorConfig(),
) -> Diagnosis:
    """Judge every sensor across every impact in a recording (or the live buffer so far).

    Parameters
    ----------
    samples : raw samples in time order, or None where only station averages exist
    stations : static station readings (any order)
    cal : the tool's calibration (both triads); ref : gravity and, for the magnetometer checks,
        the field references (without them H_L and dip are judged against their own level
        before the impact)
    impacts : the shocks, if already known; found in ``samples`` (or in the readings' shock
        peaks) otherwise
    evidence : extra evidence blocks (e.g. :class:`estimators.fault_fit.CoefficientJumps` from
        the drift filter); one with a ``t_s`` attribute only joins the impact it belongs to
    """
    cal.require("accel")
    cal.require("mag")
    stations = sorted(stations, key=lambda s: s.t_start_s)
    if not stations:
        raise InsufficientDataError("no static survey station to judge the sensors by")
    rail_v, sf = _rails(cal)
    notes: list[str] = []
    if impacts is None:
        if samples is not None and len(samples):
            impacts = detect_impacts(samples, rail_v[:3], config.impact)
        else:
            impacts = impacts_from_readings(stations, config.impact)
    impacts = sorted(impacts, key=lambda i: i.time_s)
    ref_used = _self_reference(ref, stations, cal, impacts, notes)

    have_samples = samples is not None and len(samples) > 0
    ch = (
        station_channels(samples, stations)
        if samples is not None and have_samples
        else StationChannels.from_readings(stations)
    )
    swings: list[RotationSwing] = []
    rotating: list[Stretch] = []
    if samples is not None and have_samples:
        G_all = cal.gravity(samples.accel_v, samples.temp_c)
        H_all = cal.field(samples.mag_v, samples.temp_c)
        exclude = [(i.time_s - config.burst_s, i.t_end_s + config.burst_s) for i in impacts]
        stretches = rotating_stretches(samples, H_all, exclude)
        swings = rotation_swings(samples, G_all, H_all, stretches)
        rotating = [
            Stretch(samples.t_s[sl], samples.mag_v[sl], samples.temp_c[sl]) for sl in stretches
        ]

    t_start = np.array([s.t_start_s for s in stations])
    t_end = np.array([s.t_end_s for s in stations])
    t_mid = np.array([s.t_mid_s for s in stations])
    v = np.array([s.v for s in stations])
    temp = np.array([s.temp_c for s in stations])
    status = np.array([s.status for s in stations], dtype=np.int64)

    groups = _episodes(impacts, stations) or [([], -np.inf, -np.inf)]
    episodes: list[Episode] = []
    found: list[Correction] = []
    failed: set[str] = set()
    for n, (members, t0, t1) in enumerate(groups):
        prev_end = groups[n - 1][2] if n > 0 else -np.inf
        next_start = groups[n + 1][1] if n + 1 < len(groups) else np.inf
        before_idx = np.flatnonzero((t_end < t0) & (t_start > prev_end))[-config.max_before :]
        after_idx = np.flatnonzero((t_start > t1) & (t_end < next_start))
        before = np.zeros(len(stations), dtype=bool)
        after = np.zeros(len(stations), dtype=bool)
        before[before_idx] = True
        after[after_idx] = True
        overflow_after = np.array(
            [bool(np.any(status[after] & OVERFLOW_BITS[s])) for s in ALL_SENSORS]
        )
        sw_before = [s for s in swings if prev_end < s.t_start_s and s.t_end_s < t0]
        sw_after = [s for s in swings if t1 < s.t_start_s and s.t_end_s < next_start]
        verdicts = channel_verdicts(
            ch, before, after, rail_v, sf, overflow_after, sw_before, sw_after, config.channel
        )
        window = (prev_end, next_start)
        blocks_extra = [
            b
            for b in evidence
            if getattr(b, "t_s", None) is None or window[0] < float(b.t_s) < window[1]  # type: ignore[attr-defined]
        ]
        used_after = after_idx[: config.max_after]
        t_last = float(t_end[used_after[-1]]) if used_after.size else t1
        nearest = config.max_stretches
        rot_before = tuple(r for r in rotating if prev_end < r.t_s[0] and r.t_s[-1] < t0)
        rot_before = rot_before[len(rot_before) - nearest :] if nearest else ()
        rot_after = tuple(r for r in rotating if t1 < r.t_s[0] and r.t_s[-1] < t_last)
        rot_after = rot_after[:nearest]
        episode = _judge_episode(
            tuple(members), t0, before_idx, after_idx, verdicts, ch, cal, ref_used,
            v, temp, t_mid, found, failed, blocks_extra, (rot_before, rot_after), config,
        )  # fmt: skip
        episodes.append(episode)
        found.extend(episode.found)
        failed |= {s for s, j in episode.sensors.items() if j.status == "failed"}

    sensors = _accumulate(episodes)
    block0 = StationBlock(
        cal, ref_used, v, temp, t_mid, np.ones((len(stations), 3)), np.ones(3),
        np.ones(3, dtype=bool),
    )  # fmt: skip
    residuals = block0.raw_residuals()
    compensated_res = block0.raw_residuals(found)
    last = episodes[-1]
    degraded, degraded_idx = _degraded(
        sensors, last, cal, ref_used, v, temp, t_mid, found, episodes, block0, config, notes
    )
    verdict, next_step = _verdict(sensors, degraded, found, notes)
    return Diagnosis(
        impacts=list(impacts),
        episodes=episodes,
        sensors=sensors,
        verdict=verdict,
        next_step=next_step,
        degraded=degraded,
        degraded_stations=degraded_idx,
        station_t_s=t_mid,
        residuals=residuals,
        compensated_residuals=compensated_res,
        channels=ch,
        swings=swings,
        corrections=tuple(found),
        compensated=corrected_calibration(cal, found),
        notes=tuple(notes),
    )


def _self_reference(
    ref: Reference,
    stations: Sequence[StationReading],
    cal: Calibration,
    impacts: Sequence[Impact],
    notes: list[str],
) -> Reference:
    """Without a field reference, the magnetometers are judged against their own level before
    the first impact (total field and dip), which still shows a change at the impact."""
    if ref.has_field:
        return ref
    t_first = impacts[0].time_s if impacts else np.inf
    pre = [s for s in stations if s.t_end_s < t_first] or list(stations)
    v = np.array([s.v for s in pre])
    temp = np.array([s.temp_c for s in pre])
    G, H = cal.gravity(v[:, :3], temp), cal.field(v[:, 3:], temp)
    sv = compute_surveys(G, H)
    field_nt = float(np.median(sv.hl_nt)) if ref.field_nt is None else ref.field_nt
    dip = float(np.median(sv.dip_deg)) if ref.dip_deg is None else ref.dip_deg
    notes.append(
        f"no field reference given: total field and dip judged against their own level "
        f"before the impact ({field_nt:.0f} nT, {dip:.2f} deg)"
    )
    return Reference(ref.gravity_g, field_nt, dip, ref.declination_deg, "self (before impact)")


def _residual_sigma(
    block: StationBlock,
    t0: float,
    before_idx: NDArray[np.intp],
    ch: StationChannels,
    cal: Calibration,
    ref: Reference,
    config: DoctorConfig,
) -> FloatArray:
    """Per-station sigma of each residual: drift/calibration scatter (the floor, or what the
    stations before showed) plus the averaged sensor noise of each station."""
    floor = np.array(config.residual_floor)
    scatter = np.zeros(3)
    if len(before_idx) >= 3:
        r = block.raw_residuals()[before_idx]
        scatter = np.nan_to_num(np.nanstd(r, axis=0))
    base = np.maximum(floor, scatter)
    a_sf = np.abs(cal.require("accel").sf[:, 0])
    m_sf = np.abs(cal.require("mag").sf[:, 0])
    n = np.maximum(ch.n, 1)[:, None]
    noise = np.nan_to_num(ch.noise_v)
    s_g = np.sqrt(((noise[:, :3] / a_sf) ** 2 / n).sum(axis=1))
    s_h = np.sqrt(((noise[:, 3:] / m_sf) ** 2 / n).sum(axis=1))
    field_nt = ref.field_nt or 50000.0
    s_dip = np.degrees(np.hypot(s_g / ref.gravity_g, s_h / field_nt))
    meas = np.column_stack([s_g, s_h, s_dip])
    # the common bias nuisance is the tool's error at the impact; stations away from it have
    # drifted from that by a random walk
    dt = np.abs(block.t_s - t0) if np.isfinite(t0) else np.zeros(len(block.t_s))
    d_g = config.drift_accel_g_rt_s * np.sqrt(dt)
    d_h = config.drift_mag_nt_rt_s * np.sqrt(dt)
    d_dip = np.degrees(np.hypot(d_g / ref.gravity_g, d_h / field_nt))
    drift = np.column_stack([d_g, d_h, d_dip])
    return np.asarray(np.sqrt(base[None, :] ** 2 + meas**2 + drift**2), dtype=np.float64)


def _accepted(
    fit: HypothesisFit, null_chi2: float, cfg: DoctorConfig, ref: Reference
) -> tuple[bool, float]:
    """Significant and material? Returns (accepted, size in tolerances)."""
    assert fit.sensor is not None
    assert fit.fault is not None
    tol = tolerance(fit.sensor, fit.fault, cfg, ref)
    size = float(np.linalg.norm(fit.params))
    try:
        z = float(np.sqrt(fit.params @ np.linalg.solve(fit.cov, fit.params)))
    except np.linalg.LinAlgError:
        z = 0.0
    gain = null_chi2 - fit.chi2
    ok = gain >= cfg.chi2_threshold and z >= cfg.min_z and size >= cfg.materiality * tol
    return ok, size / tol


def _judge_episode(
    members: tuple[Impact, ...],
    t0: float,
    before_idx: NDArray[np.intp],
    after_idx: NDArray[np.intp],
    verdicts: dict[str, ChannelVerdict],
    ch: StationChannels,
    cal: Calibration,
    ref: Reference,
    v: FloatArray,
    temp: FloatArray,
    t_mid: FloatArray,
    fixed: Sequence[Correction],
    failed_before: set[str],
    extra: Sequence[EvidenceBlock],
    rotation: tuple[tuple[Stretch, ...], tuple[Stretch, ...]],
    cfg: DoctorConfig,
) -> Episode:
    sensors: dict[str, SensorJudgement] = {}
    n_after = len(after_idx)
    when = f"the impact at {t0:.1f} s" if np.isfinite(t0) else "the start of the recording"
    # 1. channel-level faults
    pinned = {s for s, c in verdicts.items() if c.fault in ("stuck", "dead", "saturated")}
    broken = pinned | failed_before
    # 2. station residuals on the triads that still hold together
    usable: dict[TriadKind, bool] = {k: not (set(SENSORS[k]) & broken) for k in ("accel", "mag")}
    use = np.array([usable["accel"], usable["mag"], usable["accel"] and usable["mag"]])
    idx = np.concatenate([before_idx, after_idx[: cfg.max_after]])
    ranking: Ranking | None = None
    found: list[Correction] = []
    residual_text: dict[str, str] = {}
    residual_fault: dict[str, _Finding] = {}
    ok_conf: dict[str, float] = {}
    if n_after and use.any():
        block_all = StationBlock(
            cal, ref, v[idx], temp[idx], t_mid[idx], np.ones((len(idx), 3)),
            np.array(cfg.offset_sigma), use, fixed=tuple(fixed),
        )  # fmt: skip
        local_before = np.arange(len(before_idx))
        sub = StationChannels(
            ch.t_mid_s[idx], ch.n[idx], ch.mean_v[idx], ch.noise_v[idx], ch.ptp_v[idx],
            ch.lf_ratio[idx], ch.psd_freq_hz, ch.psd[idx],
        )  # fmt: skip
        sigma = _residual_sigma(block_all, t0, local_before, sub, cal, ref, cfg)
        # with stations before, a change is judged against the error the tool already had
        common = cfg.bias_sigma if len(before_idx) else None
        block = StationBlock(
            cal, ref, v[idx], temp[idx], t_mid[idx], sigma, np.array(cfg.offset_sigma), use,
            common, fixed=tuple(fixed),
        )  # fmt: skip
        candidates = [s for s in ALL_SENSORS if usable[triad_of(s)] and s not in broken]
        quiet_xy = all(verdicts[s].fault is None for s in ("X", "Y"))
        if usable["mag"] and quiet_xy and rotation[1] and np.isfinite(t0):
            field_nt = float(ref.field_nt or 50000.0)
            extra = [
                RotationBlock(
                    cal, field_nt, rotation[0], rotation[1],
                    np.array(cfg.rotation_sigma) / [field_nt, field_nt, 1, 1],
                    np.array(cfg.rotation_prior) / [field_nt, field_nt, 1, 1],
                    tuple(fixed), cfg.drift_mag_nt_rt_s / field_nt, t0,
                ),
                *extra,
            ]  # fmt: skip
        blocks: list[EvidenceBlock] = [block, *extra]
        ranking = rank_hypotheses(blocks, t0, candidates)
        p_null, p_fits = ranking.posterior()
        for pass_no in range(2):
            best = ranking.best if pass_no == 0 else None
            if pass_no == 1:
                if not found:
                    break
                # a second change in the other triad, with the first one held
                other = "mag" if found[0].kind == "accel" else "accel"
                cands2 = [s for s in candidates if triad_of(s) == other]
                if not cands2:
                    break
                block2 = StationBlock(
                    cal, ref, v[idx], temp[idx], t_mid[idx], sigma,
                    np.array(cfg.offset_sigma), use, common, fixed=(*fixed, *found),
                )  # fmt: skip
                extra2 = [
                    replace(b, fixed=(*fixed, *found)) if isinstance(b, RotationBlock) else b
                    for b in extra
                ]
                r2 = rank_hypotheses([block2, *extra2], t0, cands2)
                best = r2.best
                null_chi2 = r2.null.chi2
            else:
                null_chi2 = ranking.null.chi2
            if best is None or best.sensor is None:
                break
            ok, in_tol = _accepted(best, null_chi2, cfg, ref)
            if not ok:
                break
            corr = best.correction(t0)
            assert corr is not None
            found.append(corr)
            same = [
                k
                for k, f in enumerate(ranking.fits)
                if f.sensor == best.sensor and f.fault == best.fault
            ]
            conf = float(p_fits[same[0]]) if (pass_no == 0 and same) else 0.9
            reduced = best.chi2 / max(best.n_obs - best.n_params, 1)
            unexplained = reduced > cfg.explained
            residual_fault[best.sensor] = _Finding(
                best, in_tol, 0.5 * conf if unexplained else conf, unexplained
            )
            residual_text[best.sensor] = _residual_evidence(
                best, ranking if pass_no == 0 else None, block, len(before_idx), in_tol,
                unexplained, when,
            )  # fmt: skip
        # confidence that an unflagged sensor did not change materially
        for k, f in enumerate(ranking.fits):
            if f.sensor is None or f.fault is None:
                continue
            tol = tolerance(f.sensor, f.fault, cfg, ref) * cfg.materiality
            size = float(np.linalg.norm(f.params))
            spread = float(np.linalg.norm(f.sigma)) + 1e-30
            p_big = 0.5 * (1 - erf((tol - size) / (spread * sqrt(2))))
            risk = float(p_fits[k]) * p_big
            ok_conf[f.sensor] = min(ok_conf.get(f.sensor, 1.0), 1.0 - risk)
        del p_null
    # 3. one judgement per sensor
    for s in ALL_SENSORS:
        cv = verdicts[s]
        if s in failed_before and cv.fault is None:
            sensors[s] = SensorJudgement(
                s, "ok", None, 0.5, "failed at an earlier impact; " + cv.evidence, None, t0,
                "failed earlier",
            )  # fmt: skip
            continue
        if cv.fault is not None and cv.fault != "noisy":
            sensors[s] = SensorJudgement(
                s, "failed", cv.fault, cv.confidence, cv.evidence, None, t0, cv.summary
            )
            continue
        if cv.fault == "noisy":
            status: Status = _noise_status(s, cv, ch, after_idx, _rails(cal)[1], cfg, ref)
            extra_txt = f"; residuals also suggest {residual_text[s]}" if s in residual_text else ""
            usable_txt = "averages still good" if status == "degraded" else "too noisy to use"
            sensors[s] = SensorJudgement(
                s, status, "noisy", cv.confidence, cv.evidence + extra_txt, None, t0,
                f"{cv.summary}, station {usable_txt}",
            )  # fmt: skip
            continue
        if s in residual_fault:
            finding = residual_fault[s]
            fit, in_tol, conf, unexplained = (
                finding.fit,
                finding.in_tol,
                finding.confidence,
                finding.unexplained,
            )
            assert fit.fault is not None
            fault: FaultClass = "other" if unexplained else fit.fault
            tol = tolerance(s, fit.fault, cfg, ref)
            sigma_tol = float(np.linalg.norm(fit.sigma)) / tol
            status = (
                "failed"
                if unexplained or in_tol > cfg.gross or sigma_tol > cfg.well_determined
                else "degraded"
            )
            text = residual_text[s] + "; " + cv.evidence
            if status == "degraded":
                text += "; compensate with the fitted change (the drift tracker can follow it)"
            elif not unexplained:
                text += "; too large to trust the sensor after it"
            words = "unexplained change, closest" if unexplained else _SHORT[fit.fault]
            summary = f"{words} {size_text(s, fit.fault, fit.params, fit.sigma)}, {in_tol:.1f}x tol"
            sensors[s] = SensorJudgement(
                s, status, fault, conf, text, fit.correction(t0), t0, summary
            )
            continue
        if n_after == 0:
            sensors[s] = SensorJudgement(
                s, "ok", None, 0.0, cv.evidence, None, t0, "not judged: no station after"
            )
            continue
        if not usable[triad_of(s)]:
            why = ", ".join(sorted(set(SENSORS[triad_of(s)]) & broken))
            text = f"{cv.evidence}; residual check not possible while {why} is failed"
            sensors[s] = SensorJudgement(
                s, "ok", None, min(cv.confidence, 0.8), text, None, t0,
                f"{cv.summary}; residuals not checkable",
            )  # fmt: skip
            continue
        conf = min(cv.confidence, ok_conf.get(s, 0.99))
        text = f"no change at {when}: {_ok_residual_text(s, ranking, cfg, ref)}; {cv.evidence}"
        sensors[s] = SensorJudgement(
            s, "ok", None, conf, text, None, t0, f"no change, {cv.summary}"
        )
    return Episode(members, t0, before_idx, after_idx, sensors, verdicts, ranking, tuple(found))


@dataclass(frozen=True)
class _Finding:
    fit: HypothesisFit
    in_tol: float
    confidence: float
    unexplained: bool


def _noise_status(
    sensor: str,
    cv: ChannelVerdict,
    ch: StationChannels,
    after_idx: NDArray[np.intp],
    sf: FloatArray,
    cfg: DoctorConfig,
    ref: Reference,
) -> Status:
    """Noise that averaging at a station still beats is degraded; beyond that, failed."""
    j = ALL_SENSORS.index(sensor)
    per_v = 1.0 / abs(float(sf[j]))
    n = float(np.median(ch.n[after_idx])) if len(after_idx) else 1.0
    per_sample = cv.noise_after_v * per_v
    averaged = per_sample / np.sqrt(max(n, 1.0))
    tol = tolerance(sensor, "bias_jump", cfg, ref)
    return "degraded" if averaged <= 0.2 * tol and per_sample <= 20 * tol else "failed"


def _residual_evidence(
    fit: HypothesisFit,
    ranking: Ranking | None,
    block: StationBlock,
    n_before: int,
    in_tol: float,
    unexplained: bool,
    when: str,
) -> str:
    assert fit.sensor is not None
    assert fit.fault is not None
    r = block.raw_residuals()
    pre = r[:n_before]
    post = r[n_before:]
    base = np.nanmean(pre, axis=0) if n_before else np.zeros(3)
    jump = np.nanmax(np.abs(post - base), axis=0)
    parts = []
    if block.use[0]:
        parts.append(f"G_L by up to {jump[0] * 1e3:.1f} mg")
    if block.use[1]:
        parts.append(f"H_L by up to {jump[1]:.0f} nT")
    if block.use[2]:
        parts.append(f"dip by up to {jump[2]:.2f} deg")
    moved = ", ".join(parts)
    what = f"{_CLASS_WORDS[fit.fault]} of {size_text(fit.sensor, fit.fault, fit.params, fit.sigma)}"
    n_post = len(post)
    text = (
        f"after {when} the station residuals ({moved} at {n_post} station"
        f"{'s' if n_post != 1 else ''}) follow {what} on {fit.sensor}, "
        f"{in_tol:.1f}x its QC tolerance"
    )
    if unexplained:
        text = (
            f"after {when} the station residuals changed ({moved}) in a way no single "
            f"bias, scale or tilt of one sensor explains; closest: {what} on {fit.sensor}"
        )
    elif ranking is not None and len(ranking.fits) > 1:
        second = ranking.fits[1]
        gap = float(ranking.scores[1] - ranking.scores[0])
        text += (
            f"; next best {_CLASS_WORDS[str(second.fault)]} on {second.sensor} "
            f"(chi-square worse by {gap:.0f})"
        )
    return text


def _ok_residual_text(
    sensor: str, ranking: Ranking | None, cfg: DoctorConfig, ref: Reference
) -> str:
    if ranking is None:
        return "residuals not checked"
    mine = [f for f in ranking.fits if f.sensor == sensor and f.fault == "bias_jump"]
    if not mine:
        return "residuals not checked"
    f = mine[0]
    assert f.fault is not None
    return f"best-fitting bias shift {size_text(sensor, f.fault, f.params, f.sigma)}, not material"


def _accumulate(episodes: Sequence[Episode]) -> dict[str, SensorJudgement]:
    """The state now: the most severe judgement of each sensor over the impacts."""
    out: dict[str, SensorJudgement] = {}
    for s in ALL_SENSORS:
        chosen = episodes[-1].sensors[s]
        for ep in episodes:
            j = ep.sensors[s]
            if _SEVERITY[j.status] > _SEVERITY[chosen.status]:
                chosen = j
        if chosen.status != "ok" and len(episodes) > 1 and chosen.t_s is not None:
            chosen = SensorJudgement(
                s, chosen.status, chosen.fault, chosen.confidence,
                f"[impact at {chosen.t_s:.1f} s] {chosen.evidence}", chosen.correction,
                chosen.t_s, chosen.summary,
            )  # fmt: skip
        out[s] = chosen
    return out


def _degraded(
    sensors: dict[str, SensorJudgement],
    last: Episode,
    cal: Calibration,
    ref: Reference,
    v: FloatArray,
    temp: FloatArray,
    t_mid: FloatArray,
    found: Sequence[Correction],
    episodes: Sequence[Episode],
    block0: StationBlock,
    cfg: DoctorConfig,
    notes: list[str],
) -> tuple[DegradedSurveys | None, NDArray[np.intp]]:
    """The survey without the one failed sensor, at every station since it failed.

    The healthy axes first get the bias error the stations before the failure show (a
    multi-station estimate: the common-bias nuisance of the residual fit, read out), and the
    error budget is that estimate's posterior sigma plus the drift since, with floors.
    """
    failed = [s for s, j in sensors.items() if j.status == "failed"]
    empty = np.zeros(0, dtype=np.intp)
    if len(failed) != 1 or not ref.has_field:
        return None, empty
    sensor = failed[0]
    t_fail = sensors[sensor].t_s
    t_fail = -np.inf if t_fail is None else t_fail
    idx = np.flatnonzero(t_mid > t_fail)
    if idx.size == 0:
        return None, empty
    ep = next((e for e in episodes if e.t_s == t_fail), episodes[0])
    earlier = [c for c in found if c.t_s < t_fail]
    common: list[Correction] = []
    budget = ErrorBudget()
    if len(ep.before) >= 2:
        common, budget = _common_biases(
            sensor, ep, cal, ref, v, temp, t_mid, earlier, t_mid[idx], float(t_mid[0]), cfg
        )
    else:
        notes.append(
            "no stations before the failure to estimate the other sensors' bias errors: the "
            f"degraded survey assumes {ErrorBudget.accel_g * 1e3:.1f} mg and "
            f"{ErrorBudget.mag_nt:.0f} nT"
        )
    every = [*common, *found]
    kind = triad_of(sensor)
    cols = slice(0, 3) if kind == "accel" else slice(3, 6)
    other: TriadKind = "mag" if kind == "accel" else "accel"
    other_cols = slice(3, 6) if kind == "accel" else slice(0, 3)
    V0, c = vectors_without_axis(
        cal, kind, v[idx, cols], temp[idx], t_mid[idx], every, SENSORS[kind].index(sensor)
    )
    W = corrected_vectors(cal, other, v[idx, other_cols], temp[idx], t_mid[idx], every)
    G, H = (V0, W) if kind == "accel" else (W, V0)
    d = degraded_surveys(G, H, sensor, ref, budget, cfg.limits, column=c)
    return d, idx


def _common_biases(
    failed: str,
    ep: Episode,
    cal: Calibration,
    ref: Reference,
    v: FloatArray,
    temp: FloatArray,
    t_mid: FloatArray,
    fixed: Sequence[Correction],
    t_after: FloatArray,
    t_first: float,
    cfg: DoctorConfig,
) -> tuple[list[Correction], ErrorBudget]:
    """Bias corrections of the healthy axes from the stations before ``ep``, and the budget.

    Prior per axis: the calibration's error (``cal_bias_sigma``) grown by drift from the first
    station to those before the failure; the stations update it; then it drifts on to the
    stations surveyed without the failed sensor.
    """
    pre = ep.before
    k = len(pre)
    t_pre = float(np.mean(t_mid[pre]))
    grown = max(t_pre - t_first, 0.0)
    prior = (
        float(np.hypot(cfg.cal_bias_sigma[0], cfg.drift_accel_g_rt_s * np.sqrt(grown))),
        float(np.hypot(cfg.cal_bias_sigma[1], cfg.drift_mag_nt_rt_s * np.sqrt(grown))),
    )
    probe = StationBlock(
        cal, ref, v[pre], temp[pre], t_mid[pre], np.ones((k, 3)), np.array(cfg.offset_sigma),
        np.ones(3, dtype=bool), fixed=tuple(fixed),
    )  # fmt: skip
    zeros = np.zeros((k, 6))
    quiet = StationChannels(
        t_mid[pre], np.ones(k, dtype=int), zeros, zeros, zeros, zeros, np.zeros(0),
        np.zeros((k, 0, 6)),
    )  # fmt: skip
    sigma = _residual_sigma(probe, ep.t_s, np.zeros(0, dtype=np.intp), quiet, cal, ref, cfg)
    block = StationBlock(
        cal, ref, v[pre], temp[pre], t_mid[pre], sigma, np.array(cfg.offset_sigma),
        np.ones(3, dtype=bool), prior, fixed=tuple(fixed),
    )  # fmt: skip
    names, b, cov = block.common_biases()
    keep = [n for n, s in enumerate(names) if s != failed]
    corrections = [Correction(names[n], "bias_jump", (float(b[n]),), -np.inf) for n in keep]
    dt = np.maximum(t_after - t_pre, 0.0)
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


def _verdict(
    sensors: dict[str, SensorJudgement],
    degraded: DegradedSurveys | None,
    found: Sequence[Correction],
    notes: list[str],
) -> tuple[Verdict, str]:
    failed = [s for s, j in sensors.items() if j.status == "failed"]
    degraded_s = [s for s, j in sensors.items() if j.status == "degraded"]
    if not failed and not degraded_s:
        return "healthy", "continue: every sensor is as it was"
    per_triad = {k: [s for s in failed if triad_of(s) == k] for k in ("accel", "mag")}
    if len(failed) >= 2:
        what = ", ".join(failed)
        if any(len(x) >= 2 for x in per_triad.values()):
            why = "two sensors of one triad failed: the missing components cannot be rebuilt"
        else:
            why = "a sensor failed in each triad: neither can be rebuilt from the other"
        return "failed", f"pull the tool: {what} failed; {why}"
    fixes = [f"{s} ({sensors[s].fault})" for s in degraded_s]
    fix_txt = (
        f"apply the fitted corrections ({', '.join(fixes)}) and let the drift tracker follow them"
        if fixes
        else ""
    )
    if failed:
        s = failed[0]
        if degraded is None:
            return (
                "failed",
                f"pull the tool: {s} failed and no field reference to survey without it",
            )
        n = len(degraded.holds)
        held = int(degraded.holds.sum())
        if not degraded.holds[-1]:
            return "failed", (
                f"pull the tool, or drill on and re-survey: {s} failed and the survey without "
                f"it does not hold at the latest station ({degraded.reasons[-1]}); it holds at "
                f"{held} of {n} stations since the impact"
            )
        step = (
            f"continue with the degraded solution: survey without {s} ({degraded.method}); "
            f"holds at {held} of {n} stations since the impact, the latest included; "
            f"breaks down {degraded.breaks_down}"
        )
        if fix_txt:
            step += f"; {fix_txt}"
        return "degraded", step
    return "degraded", f"continue with the degraded solution: {fix_txt}"
