"""The doctor: after each shock, which sensor broke, how sure we are, and can we survey on.

:func:`diagnose` takes raw samples, or what it takes of them kept as they come (a
:class:`SampleSummary`, the live watch's), or neither (mud-pulse sources only have station
averages), station readings, the calibration and the references, and for each impact (or group
of impacts with no station between them) judges every sensor on the stations before and after:

1. channel checks (:mod:`estimators.doctor.channel_checks`): pinned, dead, at the rail, noisy;
2. station residuals (:mod:`estimators.doctor.fault_fit`): the best single-sensor change (bias,
   scale factor or axis misalignment of one sensor) against no change, on G_L, H_L and dip and their
   pattern over attitude, plus any extra evidence block (a drift filter's coefficient jumps);
3. the verdict per sensor: ``ok``, ``degraded`` (a change that can be compensated: its size
   is well determined and not gross, or noise that station averaging still beats), or
   ``failed``; and for the tool: ``healthy``, ``degraded`` (survey on, with the fitted
   corrections or the two-sensor solution of :mod:`estimators.doctor.degraded_survey`) or
   ``failed``.

A change counts when it is significant (chi-square gain ``chi2_threshold``, size over ``min_z``
sigma) *and* material (at least ``materiality`` of the QC tolerance the sensor's error would
eat into: 3 mg and 300 nT for a bias, 0.003 and 300 nT / F for a scale factor or an axis tilt),
so drift the tracker follows anyway is not called damage.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.samples import OVERFLOW_BITS, Samples
from estimators.core.sensor_model import ALL_SENSORS, FloatArray, triad_of
from estimators.core.stations import StationCriteria, StationReading
from estimators.core.survey import compute_surveys
from estimators.doctor.channel_checks import ChannelWindow, channel_verdicts
from estimators.doctor.channel_stats import (
    RotationSwing,
    StationChannels,
    rotating_stretches,
    rotation_swings,
    station_channels,
)
from estimators.doctor.degraded_run import degraded_for
from estimators.doctor.degraded_survey import DegradedSurveys
from estimators.doctor.drift_evidence import DriftInputs
from estimators.doctor.episode_judgement import EarlierFindings, EpisodeWindow, judge_episode
from estimators.doctor.fault_fit import (
    EvidenceBlock,
    StationBlock,
)
from estimators.doctor.faults import (
    SEVERITY,
    Correction,
    Verdict,
    corrected_calibration,
)
from estimators.doctor.gaps import Gap, find_gaps, station_cadence_s, station_slots
from estimators.doctor.impacts import Impact, detect_impacts, impacts_from_readings
from estimators.doctor.rotation_conic import Stretch
from estimators.doctor.sensor_judgement import (
    SELF_REFERENCE,
    DoctorConfig,
    Episode,
    SensorJudgement,
    StationSet,
    rails,
)
from estimators.errors import InsufficientDataError

__all__ = [
    "STATION_CRITERIA",
    "Diagnosis",
    "DoctorConfig",
    "Episode",
    "SampleSummary",
    "SensorJudgement",
    "diagnose",
    "rotation_of",
    "summarise",
]

# The doctor's stations: the runtime's detection (one noisy channel tolerated), keeping samples
# with an overflow bit, since a sensor pinned at its rail is what the doctor must see.
STATION_CRITERIA = StationCriteria(reject_overflow=False)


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
    gaps: tuple[Gap, ...] = ()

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
        if self.gaps:
            out["gaps"] = [g.to_mapping() for g in self.gaps]
        return out


def _r(x: float, nd: int) -> float | None:
    return None if not np.isfinite(x) else round(float(x), nd)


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


@dataclass(frozen=True)
class SampleSummary:
    """What the doctor takes of the raw samples (:func:`summarise`), kept as they come by the
    live watch (:class:`estimators.doctor.live_watch.ImpactWatch`) in place of the samples:

    - ``channels``: each station's channel statistics, in the order of the stations given;
    - ``swings``: each rotating stretch's swing per cross-axis channel;
    - ``stretches``: the rotating stretches themselves (magnetometer volts) for the
      rotation-circle evidence (a live watch keeps those near an impact, and the last ones);
    - ``gaps``: the stretches with no samples, which split the rotating stretches and the
      station windows' counts.
    """

    channels: StationChannels
    swings: list[RotationSwing] = field(default_factory=list)
    stretches: list[Stretch] = field(default_factory=list)
    gaps: tuple[Gap, ...] = ()


def diagnose(
    samples: Samples | SampleSummary | None,
    stations: Sequence[StationReading],
    cal: Calibration,
    ref: Reference,
    *,
    impacts: Sequence[Impact] | None = None,
    evidence: Sequence[EvidenceBlock] = (),
    config: DoctorConfig | None = None,
    drift: DriftInputs | None = None,
) -> Diagnosis:
    """Judge every sensor across every impact in a recording (or the live buffer so far).

    Parameters
    ----------
    samples : raw samples in time order, or what the doctor takes of them (:func:`summarise`,
        its channels in the order of ``stations``; then give ``impacts``), or None where only
        station averages exist
    stations : static station readings (any order)
    cal : the tool's calibration (both triads); ref : gravity and, for the magnetometer checks,
        the field references (without them H_L and dip are judged against their own level
        before the impact)
    impacts : the shocks, if already known; found in ``samples`` (or in the readings' shock
        peaks) otherwise
    evidence : extra evidence blocks (e.g. :class:`estimators.doctor.fault_fit.CoefficientJumps`);
        one with a ``t_s`` attribute only joins the impact it belongs to
    drift : what the drift tracker adds (:func:`estimators.doctor.drift_evidence.drift_inputs`,
        ``baseline`` in the order of ``stations``): its coefficient jumps join ``evidence``; the
        residual fit judges what its baseline leaves (drift is not damage; after an impact,
        the tracker's innovations); the degraded survey starts from its calibration before
        each impact
    """
    config = config or DoctorConfig()
    drift = drift or DriftInputs()
    cal.require("accel")
    cal.require("mag")
    if not stations:
        raise InsufficientDataError("no static survey station to judge the sensors by")
    order = sorted(range(len(stations)), key=lambda k: stations[k].t_start_s)
    stations = [stations[k] for k in order]
    baseline = None if drift.baseline is None else np.asarray(drift.baseline, np.float64)[order]
    raw = samples if isinstance(samples, Samples) and len(samples) else None
    notes: list[str] = []
    impacts = _impacts(raw, stations, cal, impacts, config)
    ref_used = _self_reference(ref, stations, cal, impacts, notes)
    if isinstance(samples, SampleSummary):
        summary = replace(samples, channels=samples.channels.select(np.array(order)))
    elif raw is not None:
        summary = summarise(raw, stations, cal, impacts, config)
    else:
        summary = SampleSummary(StationChannels.from_readings(stations))
    channels = summary.channels
    station_set = StationSet(
        np.array([s.v for s in stations]),
        np.array([s.temp_c for s in stations]),
        np.array([s.t_mid_s for s in stations]),
        channels,
        baseline,
    )
    episodes = _judge_episodes(
        stations, station_set, impacts, summary, [*evidence, *drift.evidence], cal, ref_used, config
    )
    sensors = _accumulate(episodes)
    found = [c for ep in episodes for c in ep.found]
    degraded, degraded_idx = degraded_for(
        sensors, episodes, cal, ref_used, station_set, config, notes, drift.tracked
    )
    verdict, next_step = _verdict(sensors, degraded, found, notes)
    k = len(stations)
    block0 = StationBlock(
        cal, ref_used, station_set.v, station_set.temp_c, station_set.t_mid_s, np.ones((k, 3)),
        np.ones(3), np.ones(3, dtype=bool),
    )  # fmt: skip
    return Diagnosis(
        impacts=list(impacts),
        episodes=episodes,
        sensors=sensors,
        verdict=verdict,
        next_step=next_step,
        degraded=degraded,
        degraded_stations=degraded_idx,
        station_t_s=station_set.t_mid_s,
        residuals=block0.raw_residuals(),
        compensated_residuals=block0.raw_residuals(found),
        channels=channels,
        swings=summary.swings,
        corrections=tuple(found),
        compensated=corrected_calibration(cal, found),
        notes=tuple(notes),
        gaps=summary.gaps,
    )


def _impacts(
    samples: Samples | None,
    stations: Sequence[StationReading],
    cal: Calibration,
    impacts: Sequence[Impact] | None,
    config: DoctorConfig,
) -> list[Impact]:
    """The impacts given, or found in the samples (in the readings' shock peaks without)."""
    if impacts is None:
        if samples is not None:
            impacts = detect_impacts(samples, rails(cal)[0][:3], config.impact)
        else:
            impacts = impacts_from_readings(stations, config.impact)
    return sorted(impacts, key=lambda i: i.time_s)


def summarise(
    samples: Samples,
    stations: Sequence[StationReading],
    cal: Calibration,
    impacts: Sequence[Impact],
    config: DoctorConfig,
) -> SampleSummary:
    """What :func:`diagnose` takes of time-ordered raw samples (:class:`SampleSummary`)."""
    # the stretches with no samples are lost evidence (estimators.doctor.gaps says what they do
    # to the judgement, and why)
    gaps = find_gaps(samples.t_s)
    swings, stretches = rotation_of(samples, cal, impacts, gaps, config)
    return SampleSummary(station_channels(samples, stations), swings, stretches, gaps)


def rotation_of(
    samples: Samples,
    cal: Calibration,
    impacts: Sequence[Impact],
    gaps: Sequence[Gap],
    config: DoctorConfig,
) -> tuple[list[RotationSwing], list[Stretch]]:
    """The rotating stretches of the samples, each stretch's swings and its magnetometer
    samples; none runs across an impact's burst or a gap: the samples either side of a gap,
    the last before and the first after, end and start a stretch."""
    G_all = cal.gravity(samples.accel_v, samples.temp_c)
    H_all = cal.field(samples.mag_v, samples.temp_c)
    exclude = [(i.time_s - config.burst_s, i.t_end_s + config.burst_s) for i in impacts]
    exclude += [(g.start_s, g.end_s) for g in gaps]
    stretches = rotating_stretches(samples, H_all, exclude)
    return (
        rotation_swings(samples, G_all, H_all, stretches),
        [Stretch(samples.t_s[sl], samples.mag_v[sl], samples.temp_c[sl]) for sl in stretches],
    )


def _judge_episodes(
    stations: Sequence[StationReading],
    station_set: StationSet,
    impacts: Sequence[Impact],
    motion: SampleSummary,
    evidence: Sequence[EvidenceBlock],
    cal: Calibration,
    ref: Reference,
    config: DoctorConfig,
) -> list[Episode]:
    """Every impact group in time order, each judged with what the earlier ones found."""
    groups = _episodes(impacts, stations) or [([], -np.inf, -np.inf)]
    episodes: list[Episode] = []
    found: list[Correction] = []
    failed: set[str] = set()
    for n, (members, t0, t1) in enumerate(groups):
        prev_end = groups[n - 1][2] if n > 0 else -np.inf
        next_start = groups[n + 1][1] if n + 1 < len(groups) else np.inf
        window = _window(
            stations, station_set, (members, t0, t1), (prev_end, next_start), motion, evidence,
            cal, config,
        )  # fmt: skip
        episode = judge_episode(
            window, station_set, cal, ref, EarlierFindings(tuple(found), frozenset(failed)), config
        )
        episodes.append(episode)
        found.extend(episode.found)
        failed |= {s for s, j in episode.sensors.items() if j.status == "failed"}
    return episodes


@dataclass(frozen=True)
class _Slots:
    """The gaps of the recording and its station cadence: the residual fit's windows are
    counted in station slots, a gap taking those of the stations it hid
    (:func:`estimators.doctor.gaps.station_slots`)."""

    gaps: Sequence[Gap]
    cadence_s: float

    def nearest(
        self, idx: NDArray[np.intp], times_s: FloatArray, origin_s: float, n: int
    ) -> NDArray[np.intp]:
        """The stations of ``idx`` (time order) within ``n`` slots of ``origin_s``, whichever
        side of it they lie, in time order."""
        before = bool(idx.size) and float(times_s[idx[0]]) < origin_s
        near_first = idx[::-1] if before else idx
        keep = station_slots(times_s[near_first], origin_s, self.gaps, self.cadence_s) < n
        return np.sort(near_first[keep])


def _window(
    stations: Sequence[StationReading],
    station_set: StationSet,
    group: tuple[list[Impact], float, float],
    neighbours: tuple[float, float],
    motion: SampleSummary,
    evidence: Sequence[EvidenceBlock],
    cal: Calibration,
    config: DoctorConfig,
) -> EpisodeWindow:
    """The stations, channel checks, evidence and rotating stretches of one impact group,
    bounded by the groups either side (``neighbours``: the one before ends, the next starts)."""
    members, t0, t1 = group
    prev_end, next_start = neighbours
    t_start = np.array([s.t_start_s for s in stations])
    t_end = np.array([s.t_end_s for s in stations])
    status = np.array([s.status for s in stations], dtype=np.int64)
    slots = _Slots(motion.gaps, station_cadence_s(t_start, motion.gaps))
    before_all = np.flatnonzero((t_end < t0) & (t_start > prev_end))
    before_idx = slots.nearest(before_all, t_end, t0, config.max_before)
    after_idx = np.flatnonzero((t_start > t1) & (t_end < next_start))
    before = np.zeros(len(stations), dtype=bool)
    after = np.zeros(len(stations), dtype=bool)
    before[before_idx] = True
    after[after_idx] = True
    overflow_after = np.array([bool(np.any(status[after] & OVERFLOW_BITS[s])) for s in ALL_SENSORS])
    channel_window = ChannelWindow(
        before,
        after,
        overflow_after,
        [s for s in motion.swings if prev_end < s.t_start_s and s.t_end_s < t0],
        [s for s in motion.swings if t1 < s.t_start_s and s.t_end_s < next_start],
    )
    rail_v, sf = rails(cal)
    verdicts = channel_verdicts(station_set.channels, channel_window, rail_v, sf, config.channel)
    # a block measured across an impact joins that impact's judgement only: its time lies
    # between the last station before and the first station after
    lo = float(t_end[before_idx[-1]]) if before_idx.size else prev_end
    hi = float(t_start[after_idx[0]]) if after_idx.size else next_start
    used_after = slots.nearest(after_idx, t_start, t1, config.max_after)
    t_last = float(t_end[used_after[-1]]) if used_after.size else t1
    nearest = config.max_stretches
    rot_before = tuple(r for r in motion.stretches if prev_end < r.t_s[0] and r.t_s[-1] < t0)
    rot_before = rot_before[len(rot_before) - nearest :] if nearest else ()
    rot_after = tuple(r for r in motion.stretches if t1 < r.t_s[0] and r.t_s[-1] < t_last)
    return EpisodeWindow(
        tuple(members), t0, before_idx, after_idx, used_after, verdicts,
        [b for b in evidence if _joins(b, lo, hi)], (rot_before, rot_after[:nearest]),
    )  # fmt: skip


def _joins(block: EvidenceBlock, lo: float, hi: float) -> bool:
    t_s = getattr(block, "t_s", None)
    return t_s is None or lo <= float(t_s) <= hi


def _self_reference(
    ref: Reference,
    stations: Sequence[StationReading],
    cal: Calibration,
    impacts: Sequence[Impact],
    notes: list[str],
) -> Reference:
    """Without a field reference, the magnetometers are judged against their own level before
    the first impact (total field and dip), which still shows a change at the impact; with no
    station before it, nothing is (:func:`estimators.doctor.episode_judgement.judge_episode`:
    inconclusive)."""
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
        if impacts
        else "no field reference given and no impact: the station residuals are inconclusive "
        "(there is no level before an impact to judge them against)"
    )
    return Reference(ref.gravity_g, field_nt, dip, ref.declination_deg, SELF_REFERENCE)


def _accumulate(episodes: Sequence[Episode]) -> dict[str, SensorJudgement]:
    """The state now: the most severe judgement of each sensor over the impacts."""
    out: dict[str, SensorJudgement] = {}
    for s in ALL_SENSORS:
        chosen = episodes[-1].sensors[s]
        for ep in episodes:
            j = ep.sensors[s]
            if SEVERITY[j.status] > SEVERITY[chosen.status]:
                chosen = j
        if (
            chosen.status != "ok"
            and len(episodes) > 1
            and chosen.t_s is not None
            and f"{chosen.t_s:.1f} s" not in chosen.evidence
        ):
            chosen = SensorJudgement(
                s, chosen.status, chosen.fault, chosen.confidence,
                f"[impact at {chosen.t_s:.1f} s] {chosen.evidence}", chosen.correction,
                chosen.t_s, chosen.summary,
            )  # fmt: skip
        out[s] = chosen
    return out


def _verdict(
    sensors: dict[str, SensorJudgement],
    degraded: DegradedSurveys | None,
    found: Sequence[Correction],
    notes: list[str],
) -> tuple[Verdict, str]:
    failed = [s for s, j in sensors.items() if j.status == "failed"]
    degraded_s = [s for s, j in sensors.items() if j.status == "degraded"]
    if not failed and not degraded_s:
        unjudged = [s for s, j in sensors.items() if j.inconclusive]
        if unjudged:
            return "healthy", (
                "continue: no sensor failed a check that needs no reference (noise, pinned, "
                f"dead, at the rail); the station residuals of {', '.join(unjudged)} are "
                "inconclusive: no reference (give --site and --date, or --ref-field and "
                "--ref-dip)"
            )
        return "healthy", "continue: every sensor is as it was"
    per_triad = {k: [s for s in failed if triad_of(s) == k] for k in ("accel", "mag")}
    if len(failed) >= 2:
        what = ", ".join(failed)
        if any(len(x) >= 2 for x in per_triad.values()):
            why = "two sensors of one triad failed: the missing components cannot be rebuilt"
        else:
            why = "a sensor failed in each triad: neither can be rebuilt from the other"
        return "failed", f"pull the tool: {what} failed; {why}"
    fixes = [f"{s} {sensors[s].fault}" for s in degraded_s if sensors[s].correction is not None]
    noisy = [s for s in degraded_s if sensors[s].fault == "noisy"]
    parts = []
    if fixes:
        parts.append(
            f"apply the fitted corrections ({', '.join(fixes)}; `--corrected-cal`) and let "
            "the drift tracker follow them"
        )
    if noisy:
        parts.append(
            f"average {', '.join(noisy)} over whole stations (noisy; station averages still "
            "good), and do not steer on its toolface while drilling"
        )
    fix_txt = "; ".join(parts)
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
