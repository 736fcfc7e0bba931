"""The doctor live: alerts as soon as a shock is seen, and a judgement after each station.

Feed :class:`ImpactWatch` whatever arrives (blocks of samples, new station readings); it
returns alerts:

- ``impact``: right away, from the samples: time, peak, duration, saturated channels;
- ``judgement``: at each of the first ``max_after`` stations after an impact, the same
  :func:`estimators.doctor.diagnosis.diagnose` as ``pipeline doctor`` on everything so far, so
  the verdict firms up station by station (one station after can already show a dead or stuck
  channel; a bias or scale change needs a few at different toolfaces).

What a judgement alert tells (:class:`Told`) only escalates: the judgements before the
``max_after``-th station are *provisional* ("PROVISIONAL, 2 of 6 stations after the jar"), and a
provisional one never tells a better verdict, or a better status of any sensor, than an earlier
one after the same impact: where the fresh diagnosis reads better, the alert keeps the worse
judgement and says what the latest reads. Only the *final* judgement (``max_after`` stations
after) may be better than what was told, and then it says what changed: each sensor whose
status improved, with what the earlier judgement and the final one found. A driller is never
told to pull the tool and then, one station later and on a few more readings, to continue
without the reason.

It keeps every station and, of the samples, what a judgement takes of them
(:class:`estimators.doctor.diagnosis.SampleSummary`), as small summaries made as they come:
each station's channel statistics (on the frame after the one that brought the station: the
survey waits on that one), each pumps-on stretch's rotating stretches (their swings, and, for
the rotation circle, the stretches themselves where a judgement may take them: the last
``max_stretches`` before each impact, the first after it, and the last ones of all, for an
impact to come) once it has ended and the scan has passed the burst an impact just after it
would cut from it, and the gaps of the samples let go. Nothing is written. The samples
themselves are let go, before an impact and after it alike, as soon as nothing is left to make
of them: it holds the newest station's window on (the next one's is after it), the pumps-on
stretches not summarised yet and the next scan's start, so a run holds a station cycle or two
of samples whatever its length and its impacts, and never more than ``keep_s`` seconds of them
(a pumps-on stretch hours long). Where the doctor takes a typical step over the whole
recording, the summaries take that of what they summarise (a station's for its spectrum's
frequencies, the samples let go for their gaps): the same at the tool's steady rate.

A drift tracker's records (``drift``: a callable returning
:attr:`estimators.drift.tracker.DriftTracker.history`) give each judgement what they give
``pipeline doctor`` (:func:`estimators.doctor.drift_evidence.drift_inputs`): its residual baseline,
its coefficient jumps and its calibration for the degraded survey. A stream of station
readings only (mud-pulse) has its impacts from the readings' shock peaks, raised with the
first station after them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.samples import Samples
from estimators.core.sensor_model import FloatArray
from estimators.core.sheets import SHEETS
from estimators.core.stations import StationReading
from estimators.doctor.channel_stats import RotationSwing, StationChannels, station_channels
from estimators.doctor.diagnosis import (
    Diagnosis,
    DoctorConfig,
    SampleSummary,
    diagnose,
    rotation_of,
)
from estimators.doctor.drift_evidence import JumpConfig, drift_inputs
from estimators.doctor.fault_fit import EvidenceBlock
from estimators.doctor.faults import SEVERITY, Verdict
from estimators.doctor.gaps import Gap, find_gaps
from estimators.doctor.impacts import (
    Impact,
    detect_impacts,
    impacts_from_readings,
    may_hold_impact,
    pinned_channels,
)
from estimators.doctor.rotation_conic import Stretch
from estimators.doctor.sensor_judgement import SensorJudgement
from estimators.drift.tracker import TrackedSurvey

AlertKind = Literal["impact", "judgement"]


JOIN_BLOCKS = 256  # pushed sample blocks joined into one past this many


@dataclass(frozen=True)
class Told:
    """What a judgement alert tells: the verdict, each sensor's judgement and the next step, as
    of ``stations_after`` stations after the impact at ``impact_t_s``."""

    impact_t_s: float
    stations_after: int
    verdict: Verdict
    sensors: dict[str, SensorJudgement]
    next_step: str

    @classmethod
    def of(cls, d: Diagnosis, impact: Impact, stations_after: int) -> Told:
        return cls(impact.time_s, stations_after, d.verdict, dict(d.sensors), d.next_step)

    def at_least(self, other: Told) -> bool:
        """As bad as ``other`` or worse: its verdict and every sensor's status."""
        return SEVERITY[self.verdict] >= SEVERITY[other.verdict] and all(
            SEVERITY[j.status] >= SEVERITY[other.sensors[s].status] for s, j in self.sensors.items()
        )

    def flagged(self) -> str:
        found = [
            f"{s} {j.status} ({j.fault}, {j.confidence:.0%})"
            for s, j in self.sensors.items()
            if j.status != "ok"
        ]
        return "; ".join(found) if found else "every sensor ok"

    def worst_with(self, fresh: Told) -> Told:
        """The worse of the two, sensor by sensor, as of ``fresh``'s station."""
        sensors = {
            s: j if SEVERITY[j.status] >= SEVERITY[fresh.sensors[s].status] else fresh.sensors[s]
            for s, j in self.sensors.items()
        }
        worse = self if SEVERITY[self.verdict] >= SEVERITY[fresh.verdict] else fresh
        return Told(self.impact_t_s, fresh.stations_after, worse.verdict, sensors, worse.next_step)


@dataclass(frozen=True)
class Alert:
    """An impact alert, or a judgement alert: the fresh ``diagnosis``, what the alert tells
    (``told``: never better than before while provisional), whether it is ``final``, and, when
    it keeps an earlier worse judgement, the station count of that one (``kept_from``)."""

    kind: AlertKind
    t_s: float  # the time of the data that raised it
    impact: Impact
    text: str
    diagnosis: Diagnosis | None = None
    stations_after: int = 0
    told: Told | None = None
    final: bool = False
    kept_from: int | None = None


@dataclass
class ImpactWatch:
    """Live impact detection and sensor judgement (see the module docstring).

    ``evidence`` is called at every judgement for extra evidence blocks; ``drift`` for the
    drift tracker's records so far (see the module docstring).
    """

    cal: Calibration
    ref: Reference
    config: DoctorConfig = field(default_factory=DoctorConfig)
    evidence: Callable[[], Sequence[EvidenceBlock]] | None = None
    drift: Callable[[], Sequence[TrackedSurvey]] | None = None
    jumps: JumpConfig | None = None
    max_after: int = 6
    keep_s: float = 6 * 3600.0
    _blocks: list[Samples] = field(default_factory=list)
    _stations: list[StationReading] = field(default_factory=list)
    _impacts: list[Impact] = field(default_factory=list)
    _scanned_to: float = -np.inf
    _pending: bool = False  # an event was still going on at the end of the last scan
    _pinned: frozenset[str] = frozenset()  # accelerometers seen held at their rail: no events
    _n_tail: int = 0  # blocks pushed since the last join (the last ones of _blocks)
    _latest: Diagnosis | None = None
    _told: Told | None = None  # what the judgement alerts after the last impact have told
    _seen_samples: bool = False
    _keep_from_s: float = -np.inf  # samples before it were let go: summarised, or no use
    _newest_s: float = -np.inf  # the newest sample's time
    _flow_on: bool = False  # the pumps were on at the newest sample
    # where the pumps-on stretch still going on starts: the sample before its first (a gap
    # there is one of the doctor's, which starts a rotating stretch)
    _flow_since_s: float | None = None
    # pumps-on stretches that have ended but are not summarised yet: (from, first sample off)
    _ended: list[tuple[float, float]] = field(default_factory=list)
    # what a judgement takes of the samples that were let go (SampleSummary's parts)
    _rows: list[StationChannels] = field(default_factory=list)  # one per station
    _swings: list[RotationSwing] = field(default_factory=list)
    _stretches: list[Stretch] = field(default_factory=list)  # only those a judgement takes
    _gaps: list[Gap] = field(default_factory=list)
    _step_s: float | None = None  # the typical step of the samples let go

    @property
    def impacts(self) -> list[Impact]:
        return list(self._impacts)

    @property
    def latest(self) -> Diagnosis | None:
        """The last judgement made, if any."""
        return self._latest

    def push(
        self, samples: Samples | None = None, stations: Sequence[StationReading] = ()
    ) -> list[Alert]:
        alerts: list[Alert] = []
        if samples is not None and len(samples):
            self._seen_samples = True
            self._blocks.append(samples)
            self._let_go()
            self._n_tail += 1
            if self._n_tail >= JOIN_BLOCKS:
                # live blocks hold a sample or two: hours of them as separate arrays would
                # cost more in Python objects than in data
                n = min(self._n_tail, len(self._blocks))  # old blocks may have been let go
                self._blocks[-n:] = [Samples.concatenate(self._blocks[-n:])]
                self._n_tail = 0
            alerts += self._scan(samples)
            self._track_flow(samples)
            # the summaries are made on a plain frame, not on one that completes a station
            # (station -> survey is the latency that counts); a judgement makes them at once
            if not stations and (len(self._rows) < len(self._stations) or self._ended):
                self._summarise_stations()
                self._summarise_ended()
                self._forget_before(self._horizon_s())
        for st in sorted(stations, key=lambda s: s.t_start_s):
            self._stations.append(st)
            if not self._seen_samples:
                alerts += self._from_reading()
            alerts += self._judge(st)
        return alerts

    def _horizon_s(self) -> float:
        """The oldest sample still to be looked at: the windows of the stations not summarised
        yet, or the next station's (it starts after the newest station's start), the pumps-on
        stretches not summarised yet, and where the next scan starts (a little before the last
        one ended)."""
        starts = [self._scanned_to - 2 * self.config.impact.merge_s]
        waiting = self._stations[len(self._rows) :] or self._stations[-1:]
        starts.append(waiting[0].t_start_s if waiting else -np.inf)
        starts += [a for a, _ in self._ended[:1]]
        if self._flow_since_s is not None:
            starts.append(self._flow_since_s)
        return min(starts)

    def _track_flow(self, new: Samples) -> None:
        """The pumps-on stretches as they start and end (each summarised once, when no impact
        still to be reported could reach into it)."""
        flow = new.flow
        t_end_s = float(new.t_s[-1])
        if flow.all() if self._flow_on else not flow.any():
            # no edge: the cheap path of almost every live block
            self._newest_s = t_end_s
            return
        edges = np.diff(flow.astype(np.int8), prepend=np.int8(self._flow_on))
        for i in np.flatnonzero(edges):
            if edges[i] > 0:
                self._flow_since_s = float(new.t_s[i - 1]) if i else self._newest_s
            elif self._flow_since_s is not None:
                self._ended.append((self._flow_since_s, float(new.t_s[i])))
                self._flow_since_s = None
        self._flow_on = bool(flow[-1])
        self._newest_s = t_end_s

    def _summarise_stations(self) -> None:
        """Each station's channel statistics, from the samples of its window."""
        for st in self._stations[len(self._rows) :]:
            window = self._recent(st.t_start_s) if self._blocks else Samples.empty()
            self._rows.append(station_channels(window, [st]))

    def _summarise_ended(self) -> None:
        """The ended pumps-on stretches summarised (their rotating stretches' swings and, where
        a judgement may take them, the stretches) once the scan has passed the burst an impact
        just after them would cut from them."""
        done = 0
        for from_s, off_s in self._ended:
            if self._pending or off_s + self.config.burst_s >= self._scanned_to:
                break
            run = self._recent(from_s)
            run = run.select(run.t_s <= off_s)
            # only the gaps inside it cut its stretches: found in it, not the whole buffer
            gaps = find_gaps(run.t_s)
            swings, stretches = rotation_of(run, self.cal, self._impacts, gaps, self.config)
            self._swings += swings
            self._stretches += stretches
            done += 1
        del self._ended[:done]
        if done:
            self._stretches = self._needed_stretches()

    def _needed_stretches(self) -> list[Stretch]:
        """The rotating stretches a judgement may take (``max_stretches`` either side of an
        impact group, :func:`estimators.doctor.diagnosis.diagnose`): the last ones before
        each impact and the first after it, and the last ones of all, for an impact to come."""
        k, kept = self.config.max_stretches, self._stretches
        if not k:
            return []
        keep = set(range(max(len(kept) - k, 0), len(kept)))
        for imp in self._impacts:
            keep.update([i for i, r in enumerate(kept) if r.t_s[-1] < imp.time_s][-k:])
            keep.update([i for i, r in enumerate(kept) if r.t_s[0] > imp.t_end_s][:k])
        return [r for i, r in enumerate(kept) if i in keep]

    def _all_gaps(self) -> list[Gap]:
        """The gaps of the samples let go and of those kept."""
        return [*self._gaps, *find_gaps(self._buffer().t_s)] if self._blocks else self._gaps

    def _summary(self) -> SampleSummary:
        """What a judgement takes of every sample so far: what was kept of those let go, and
        the rotation in the samples still held that is not summarised yet."""
        self._summarise_stations()
        gaps = self._all_gaps()
        swings, stretches = self._swings, self._stretches
        pieces = [a for a, _ in self._ended[:1]]
        if self._flow_since_s is not None:
            pieces.append(self._flow_since_s)
        if pieces:
            more = rotation_of(self._recent(pieces[0]), self.cal, self._impacts, gaps, self.config)
            swings, stretches = [*swings, *more[0]], [*stretches, *more[1]]
        return SampleSummary(StationChannels.stack(self._rows), swings, stretches, tuple(gaps))

    def _forget_before(self, t_s: float) -> None:
        """The samples before ``t_s`` let go (the buffer only ever moves on)."""
        if t_s <= self._keep_from_s:
            return
        self._keep_from_s = t_s
        n = 0
        while n < len(self._blocks) and self._blocks[n].t_s[-1] < t_s:
            n += 1
        self._drop(n, t_s)

    def _drop(self, n: int, t_s: float = -np.inf) -> None:
        """The first ``n`` blocks let go, and of the next one its samples before ``t_s``; the
        gaps of all they held kept (up to the first sample kept), found in one pass."""
        gone = [b.t_s for b in self._blocks[:n]]
        del self._blocks[:n]
        if self._blocks:
            first = self._blocks[0]
            k = int(np.searchsorted(first.t_s, t_s))
            gone.append(first.t_s[: k + 1])
            if k:
                self._blocks[0] = first.select(slice(k, None))
        if gone:
            self._note_gaps(np.concatenate(gone))
        self._n_tail = min(self._n_tail, len(self._blocks))

    def _note_gaps(self, t_s: FloatArray) -> None:
        """The gaps of samples let go (up to the first kept), against their typical step, or,
        for a piece too short to tell, that of the last piece that was long enough."""
        if len(t_s) >= 3:
            self._step_s = float(np.median(np.diff(t_s)))
        self._gaps += find_gaps(t_s, typical_step_s=self._step_s)

    def _from_reading(self) -> list[Alert]:
        """A shock known only from the newest reading's peak (no samples to time it by)."""
        new = self._stations[-1]
        if new.shock_max_g < self.config.impact.shock_g:
            return []
        found = impacts_from_readings(self._stations[-2:], self.config.impact)
        imp = found[-1]
        if any(abs(imp.time_s - old.time_s) < self.config.impact.merge_s for old in self._impacts):
            return []
        self._impacts.append(imp)
        return [
            Alert(
                "impact",
                new.t_start_s,
                imp,
                f"{imp.kind} of {imp.peak_g:.0f} g before the station at {new.t_start_s:.1f} s "
                "(the survey's shock peak); judging the sensors",
            )
        ]

    def _buffer(self) -> Samples:
        buf = Samples.concatenate(self._blocks)
        self._blocks = [buf]
        self._n_tail = 0
        return buf

    def _let_go(self) -> None:
        """Blocks wholly older than ``keep_s`` before the newest sample let go, as each block
        comes (a pumps-on stretch hours long is summarised only as it ends)."""
        t_end = float(self._blocks[-1].t_s[-1])
        n = 0
        while n + 1 < len(self._blocks) and self._blocks[n + 1].t_s[0] < t_end - self.keep_s:
            n += 1
        if n:
            self._drop(n)

    def _recent(self, start: float) -> Samples:
        """The samples from ``start`` on, joining only the blocks that hold them (live blocks
        are small and the buffer hours long: no copy of it per block); blocks older than
        ``keep_s`` are let go."""
        self._let_go()
        k = len(self._blocks)
        while k > 0 and self._blocks[k - 1].t_s[0] > start:
            k -= 1
        recent = Samples.concatenate(self._blocks[max(k - 1, 0) :])
        return recent.select(recent.t_s >= start)

    def _scan(self, new: Samples) -> list[Alert]:
        cfg = self.config.impact
        sf = np.abs(self.cal.require("accel").sf[:, 0])
        rail_v = sf * SHEETS["accel"].range
        if not self._pending and not may_hold_impact(new, rail_v, cfg):
            # nothing over the threshold in the new samples and no event left open: a scan
            # would find only events already reported (the per-sample cost live)
            self._scanned_to = float(new.t_s[-1])
            return []
        # look again a little before the last scan so an event across two blocks is whole
        start = self._scanned_to - 2 * cfg.merge_s
        tail = self._recent(start)
        self._scanned_to = float(self._blocks[-1].t_s[-1])
        found = detect_impacts(tail, rail_v, cfg, self._pinned)
        self._pinned |= pinned_channels(tail, rail_v, cfg)
        alerts = []
        self._pending = False
        for imp in found:
            # an event still going on at the end of the block is reported when it is over
            if imp.t_end_s > self._scanned_to - cfg.merge_s:
                self._scanned_to = min(self._scanned_to, imp.time_s - 1e-9)
                self._pending = True
                continue
            if any(abs(imp.time_s - old.time_s) < cfg.merge_s for old in self._impacts):
                continue
            self._impacts.append(imp)
            sat = (
                f"; {', '.join(imp.saturated)} saturated {imp.saturated_s:.2f} s"
                if imp.saturated
                else ""
            )
            alerts.append(
                Alert(
                    "impact",
                    imp.t_end_s,
                    imp,
                    f"{imp.kind} at {imp.time_s:.2f} s: peak {imp.peak_g:.0f} g, "
                    f"{imp.duration_s * 1e3:.0f} ms{sat}; judging the sensors at the next "
                    "stations",
                )
            )
        return alerts

    def _judge(self, station: StationReading) -> list[Alert]:
        if not self._impacts:
            return []
        last = self._impacts[-1]
        after = [s for s in self._stations if s.t_start_s > last.t_end_s]
        if station.t_start_s <= last.t_end_s or len(after) > self.max_after:
            return []
        samples = self._summary() if self._seen_samples else None
        extra = list(self.evidence()) if self.evidence is not None else []
        history = list(self.drift()) if self.drift is not None else []
        gaps = samples.gaps if samples is not None else ()
        tracked = drift_inputs(
            history, self.cal, self.ref, self._stations, self._impacts, self.jumps, gaps
        )
        d = diagnose(
            samples, self._stations, self.cal, self.ref, impacts=self._impacts, evidence=extra,
            config=self.config, drift=tracked,
        )  # fmt: skip
        self._latest = d
        n = len(after)
        final = n >= self.max_after
        fresh = Told.of(d, last, n)
        prev = self._told if self._told and self._told.impact_t_s == last.time_s else None
        told, kept_from, why = fresh, None, ""
        if prev is not None and not fresh.at_least(prev):
            if final:
                why = f" Better than the provisional judgement: {_what_changed(prev, fresh)}."
            else:
                told = prev.worst_with(fresh)
                kept_from = prev.stations_after
                why = (
                    f" (Kept from {kept_from} station{'s' if kept_from != 1 else ''}: a "
                    f"provisional judgement only escalates; the latest reads "
                    f"{fresh.verdict.upper()}: {fresh.flagged()}.)"
                )
        self._told = told
        stage = "FINAL" if final else "PROVISIONAL"
        text = (
            f"after the {last.kind} at {last.time_s:.1f} s, {stage} ({n} of {self.max_after} "
            f"stations after the {last.kind}): {told.verdict.upper()}: {told.flagged()}. "
            f"{told.next_step}.{why}"
        )
        return [Alert("judgement", station.t_end_s, last, text, d, n, told, final, kept_from)]


def _what_changed(prev: Told, final: Told) -> str:
    """Each sensor whose status improved from ``prev`` to ``final``, with what each found; or
    the verdict, where only it improved (the degraded survey holds where it did not)."""

    def at(t: Told) -> str:
        return f"{t.stations_after} station{'s' if t.stations_after != 1 else ''}"

    parts = [
        f"{s} {prev.sensors[s].status} at {at(prev)} ({prev.sensors[s].summary}), "
        f"{j.status} at {at(final)} ({j.summary})"
        for s, j in final.sensors.items()
        if SEVERITY[j.status] < SEVERITY[prev.sensors[s].status]
    ]
    if SEVERITY[final.verdict] < SEVERITY[prev.verdict] or not parts:
        parts.append(
            f"{prev.verdict.upper()} at {at(prev)} ({prev.next_step}), "
            f"{final.verdict.upper()} at {at(final)}"
        )
    return "; ".join(parts)
