"""The doctor live: alerts as soon as a shock is seen, and a judgement after each station.

Feed :class:`ImpactWatch` whatever arrives (blocks of samples, new station readings); it
returns alerts:

- ``impact``: right away, from the samples: time, peak, duration, saturated channels;
- ``judgement``: at each of the first ``max_after`` stations after an impact, the same
  :func:`estimators.doctor.diagnosis.diagnose` as ``pipeline doctor`` on everything kept so far, so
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

It keeps every station and, of the samples, what a judgement will look at; nothing is
written. Until the first impact that is the window a judgement of an impact now would take
its evidence from (:func:`estimators.doctor.diagnosis.diagnose`): the ``max_before`` stations
before it, the last ``max_stretches`` rotating stretches before it, and every sample since, at
full rate (each pumps-on stretch is looked at for rotation once, as it ends); older samples
are let go as each station comes, so a run without an impact holds a few stations' worth
whatever its length. From the first impact on it keeps every sample (a later impact's
judgement judges the earlier ones again, on every station and rotating stretch between them),
back to ``keep_s`` seconds before the newest.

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
from estimators.core.sheets import SHEETS
from estimators.core.stations import StationReading
from estimators.doctor.channel_stats import rotating_stretches
from estimators.doctor.diagnosis import Diagnosis, DoctorConfig, diagnose
from estimators.doctor.drift_evidence import JumpConfig, drift_inputs
from estimators.doctor.fault_fit import EvidenceBlock
from estimators.doctor.faults import SEVERITY, Verdict
from estimators.doctor.gaps import find_gaps
from estimators.doctor.impacts import (
    Impact,
    detect_impacts,
    impacts_from_readings,
    may_hold_impact,
    pinned_channels,
)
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
    _keep_from_s: float = -np.inf  # samples before it were let go: no judgement looks at them
    _flow_on: bool = False  # the pumps were on at the newest sample
    _flow_since_s: float | None = None  # where the pumps-on stretch still going on started
    _rotating_s: list[float] = field(default_factory=list)  # starts of the last that turned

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
            if not self._impacts:
                self._track_rotation(samples)
        for st in sorted(stations, key=lambda s: s.t_start_s):
            self._stations.append(st)
            if not self._seen_samples:
                alerts += self._from_reading()
            alerts += self._judge(st)
        if stations and self._blocks and not self._impacts and not self._pending:
            newest = float(self._blocks[-1].t_s[-1])
            self._forget_before(max(self._needed_from(), newest - self.keep_s))
        return alerts

    def _needed_from(self) -> float:
        """Where the evidence of an impact still to come would start: the first of the
        ``max_before`` stations before it (one more, for an impact before the newest station
        that is not reported yet) and of the last ``max_stretches`` rotating stretches."""
        cfg = self.config
        if len(self._stations) <= cfg.max_before:
            return -np.inf
        first = self._stations[-(cfg.max_before + 1)].t_start_s
        return min([first, *self._rotating_s]) if cfg.max_stretches else first

    def _track_rotation(self, new: Samples) -> None:
        """Each pumps-on stretch looked at once, as it ends (a plain frame, never the one that
        completes a station), for the rotation :func:`estimators.doctor.diagnosis.diagnose`
        would find in it: the starts of the last ``max_stretches`` that turned."""
        flow = new.flow
        edges = np.diff(flow.astype(np.int8), prepend=np.int8(self._flow_on))
        for i in np.flatnonzero(edges):
            if edges[i] > 0:
                self._flow_since_s = float(new.t_s[i])
            elif self._flow_since_s is not None:
                if self._turned(self._flow_since_s, float(new.t_s[i])):
                    keep = self.config.max_stretches
                    self._rotating_s = [*self._rotating_s, self._flow_since_s][-keep:]
                self._flow_since_s = None
        self._flow_on = bool(flow[-1])

    def _turned(self, start_s: float, end_s: float) -> bool:
        """Whether the pumps-on stretch from ``start_s`` to ``end_s`` holds a rotating stretch,
        with the gaps in it left out or not (the doctor finds the gaps over the whole buffer:
        either way, the stretch is kept if it might count)."""
        run = self._recent(start_s)
        run = run.select(run.t_s < end_s)
        if not self.config.max_stretches or len(run) < 2:
            return False
        H = self.cal.field(run.mag_v, run.temp_c)
        gaps = [(g.start_s, g.end_s) for g in find_gaps(run.t_s)]
        return bool(rotating_stretches(run, H) or rotating_stretches(run, H, gaps))

    def _forget_before(self, t_s: float) -> None:
        """The samples before ``t_s`` let go (the buffer only ever moves on)."""
        if t_s <= self._keep_from_s:
            return
        self._keep_from_s = t_s
        while self._blocks and self._blocks[0].t_s[-1] < t_s:
            self._blocks.pop(0)
        if self._blocks and self._blocks[0].t_s[0] < t_s:
            self._blocks[0] = self._blocks[0].select(self._blocks[0].t_s >= t_s)
        self._n_tail = min(self._n_tail, len(self._blocks))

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
        if len(buf) and buf.t_s[-1] - buf.t_s[0] > self.keep_s:
            buf = buf.select(buf.t_s >= buf.t_s[-1] - self.keep_s)
        self._blocks = [buf]
        self._n_tail = 0
        return buf

    def _let_go(self) -> None:
        """Blocks wholly older than ``keep_s`` before the newest sample let go, as each block
        comes (else a long run keeps every sample it had: hours of them per tool)."""
        t_end = float(self._blocks[-1].t_s[-1])
        while len(self._blocks) > 1 and self._blocks[1].t_s[0] < t_end - self.keep_s:
            self._blocks.pop(0)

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
        samples = self._buffer() if self._blocks else None
        extra = list(self.evidence()) if self.evidence is not None else []
        history = list(self.drift()) if self.drift is not None else []
        gaps = find_gaps(samples.t_s) if samples is not None else ()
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
