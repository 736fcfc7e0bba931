"""The doctor live: alerts as soon as a shock is seen, and a judgement after each station.

Feed :class:`ImpactWatch` whatever arrives (blocks of samples, new station readings); it
returns alerts:

- ``impact``: right away, from the samples: time, peak, duration, saturated channels;
- ``judgement``: at each of the first ``max_after`` stations after an impact, the same
  :func:`estimators.doctor.diagnosis.diagnose` as ``pipeline doctor`` on everything kept so far, so
  the verdict firms up station by station (one station after can already show a dead or stuck
  channel; a bias or scale change needs a few at different toolfaces).

It keeps the samples of the last ``keep_s`` seconds and every station; nothing is written.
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
from estimators.doctor.diagnosis import Diagnosis, DoctorConfig, diagnose
from estimators.doctor.drift_evidence import JumpConfig, drift_inputs
from estimators.doctor.fault_fit import EvidenceBlock
from estimators.doctor.impacts import Impact, detect_impacts, impacts_from_readings, may_hold_impact
from estimators.drift.tracker import TrackedSurvey

AlertKind = Literal["impact", "judgement"]


JOIN_BLOCKS = 256  # pushed sample blocks joined into one past this many


@dataclass(frozen=True)
class Alert:
    kind: AlertKind
    t_s: float  # the time of the data that raised it
    impact: Impact
    text: str
    diagnosis: Diagnosis | None = None
    stations_after: int = 0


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
    _n_tail: int = 0  # blocks pushed since the last join (the last ones of _blocks)
    _latest: Diagnosis | None = None
    _seen_samples: bool = False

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
            self._n_tail += 1
            if self._n_tail >= JOIN_BLOCKS:
                # live blocks hold a sample or two: hours of them as separate arrays would
                # cost more in Python objects than in data
                n = min(self._n_tail, len(self._blocks))  # old blocks may have been let go
                self._blocks[-n:] = [Samples.concatenate(self._blocks[-n:])]
                self._n_tail = 0
            alerts += self._scan(samples)
        for st in sorted(stations, key=lambda s: s.t_start_s):
            self._stations.append(st)
            if not self._seen_samples:
                alerts += self._from_reading()
            alerts += self._judge(st)
        return alerts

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

    def _recent(self, start: float) -> Samples:
        """The samples from ``start`` on, joining only the blocks that hold them (live blocks
        are small and the buffer hours long: no copy of it per block); blocks older than
        ``keep_s`` are let go."""
        t_end = float(self._blocks[-1].t_s[-1])
        while len(self._blocks) > 1 and self._blocks[1].t_s[0] < t_end - self.keep_s:
            self._blocks.pop(0)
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
        found = detect_impacts(tail, rail_v, cfg)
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
        tracked = drift_inputs(
            history, self.cal, self.ref, self._stations, self._impacts, self.jumps
        )
        d = diagnose(
            samples, self._stations, self.cal, self.ref, impacts=self._impacts, evidence=extra,
            config=self.config, drift=tracked,
        )  # fmt: skip
        self._latest = d
        flagged = [
            f"{s} {j.status} ({j.fault}, {j.confidence:.0%})"
            for s, j in d.sensors.items()
            if j.status != "ok"
        ]
        what = "; ".join(flagged) if flagged else "every sensor ok"
        text = (
            f"after the {last.kind} at {last.time_s:.1f} s, {len(after)} station"
            f"{'s' if len(after) != 1 else ''}: {d.verdict.upper()}: {what}. {d.next_step}"
        )
        return [Alert("judgement", station.t_end_s, last, text, d, len(after))]
