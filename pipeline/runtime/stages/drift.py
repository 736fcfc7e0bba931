"""The drift-tracking stage: each stream's surveys corrected by the EKF of estimators.drift.tracker.

It sits between the bench survey and field QC. Per station it feeds the stream's
``DriftTracker`` (between stations, when the string rotated, the lateral magnetometer circle of
the stretch first: fitted and taken by the tracker when the drilling ends, the pumps going
off, so that the frame completing the next station carries neither; see ``_Ahead``), and
makes the survey's best estimate the tracker's corrected solution (its vectors and survey,
computed once, by the tracker); the bench solution stays as it was. The tracker's record of
the station (state, 1-sigma, NIS, accepted / rejected / frozen with the reason) goes into the
survey as ``drift``. At the end of input, where ``ctx.drift.smooth`` is set (replay), a
Rauch-Tung-Striebel pass over the whole run revises every survey (``revision`` 1).

After an impact, each survey is made by the doctor's verdict (``state.solutions``, which the
alert stage keeps: :mod:`estimators.doctor.solution`). A bias or scale change the doctor fitted
restarts the tracker around it (:meth:`estimators.drift.tracker.DriftTracker.restart`: ``x``
moved by the fitted size, ``P`` given its variance, from the impact on) instead of being learnt
as drift, and the RTS pass smooths either side of the restart on its own (either side of every
impact the doctor judged, whatever it found: :meth:`DriftTracker.cut`); with a sensor judged
failed, the survey is the solution without it, from the tracked calibration. Whenever the
verdict after an impact changes, the surveys since it are made again by the new one and added
as ``revision`` 1.

With ``ctx.drift.tracker`` giving the tracker its optional states (``--soft-iron``,
``--reference-offsets``), the survey rows carry them after the core 12, each with its sigma
(:func:`estimators.drift.tracker.tracked_columns`): the chain takes :class:`DriftStage` for
such a tracker, whose columns are its states'. Each BHA change the run is told of
(``ctx.drift.bha_changes``, ``--bha-change``) calls ``new_bha()`` before the first station
after it (by time, or by MD as the run knows it at that station: the feed's bit depth, else
the course estimate); the rotating stretch between that station and the one before holds the
trip, so it is not taken.

With ``ctx.drift.second_shots`` (the monitor's simulated ``--second-shot``), a station that
follows the last one within ``MAX_SHOT_GAP_S`` with no pumping between is a second shot at the
same depth, the tool turned on bottom: the tracker takes it as its difference from the first
(:meth:`estimators.drift.tracker.DriftTracker.update_second_shot`), and its survey is the
better for it; the first shot's survey was streamed before it and stays as it was. Each row
then says which shot it is and, for a second shot, how its pair was taken (``PAIR_COLUMNS``:
the chain takes :class:`DriftStage` with ``second_shots``); a rejected pair (the two shots
disagree: the second taken as a station on its own) is an ``EventKind.PAIR`` line.

The stream's tracker is published in the per-stream state as ``state.drift``, so that later work
can read it and other stages can steer it: the doctor's alert stage
(:mod:`pipeline.runtime.stages.alerts`) reads its history for evidence and calls ``hold`` /
``resume`` on it when a sensor is judged failed or changed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from estimators.core.samples import FLOW, Samples
from estimators.core.stations import SampleBuffer
from estimators.doctor import SolutionPlan, restart_step
from estimators.drift.model import N_STATES
from estimators.drift.rotation_circle import RotationReading, rotation_reading
from estimators.drift.second_shot import MAX_SHOT_GAP_S
from estimators.drift.tracker import (
    TRACKED_COLUMNS,
    Checkpoint,
    DriftTracker,
    TrackedSecondShot,
    TrackedSurvey,
    TrackerConfig,
    tracked_columns,
)
from pipeline.runtime.context import BhaChange, RunContext
from pipeline.runtime.records import PAIR_COLUMNS, StreamBatch, StreamState, Survey
from pipeline.runtime.stages.base import Stage
from pipeline.runtime.stages.survey import with_solution
from transports.decode import Event, EventKind

# a drilling stretch longer than this (samples, to its last with the pumps on) is cut to its
# last part: enough for a circle
MAX_STRETCH_SAMPLES = 200_000


class DriftTracking(Stage):
    """One ``DriftTracker`` per stream around the bench calibration."""

    name = "drift"
    extra_columns: ClassVar[tuple[str, ...]] = TRACKED_COLUMNS

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        if ctx.calibration is None:
            raise ValueError("the drift stage needs a calibration")
        self.tracker = DriftTracker(ctx.calibration, ctx.reference, ctx.drift.tracker)
        state.drift = self.tracker
        self._surveys: list[Survey] = []  # in the order the tracker saw them
        self._stretch = SampleBuffer()  # the samples since the last station's end
        self._t_last_end = -np.inf
        self._t_flow_s = -np.inf  # the last sample with the pumps on
        # the circle fitted when the drilling stretch ended: (its window, the reading)
        self._circle: _Circle | None = None
        self._ahead: _Ahead | None = None  # that circle taken by the tracker already
        self._use_rotation = ctx.calibration.mag is not None
        self._followed: dict[float, SolutionPlan] = {}
        self._bha_due: list[BhaChange] = list(ctx.drift.bha_changes)

    def process(self, batch: StreamBatch) -> None:
        if self._ahead is not None and self._ahead_changed():
            self._roll_back_ahead()
        batch.surveys += self._follow_verdicts()
        new = batch.samples
        if len(new) and self._use_rotation:
            self._stretch.append(new)
            flow = (new.status & FLOW) != 0
            if flow.any():
                self._t_flow_s = float(new.t_s[flow][-1])
        for k, survey in enumerate(batch.surveys):
            if survey.revision:
                continue
            second_shot = self._is_second_shot(survey)
            if self.ctx.drift.second_shots:
                shot = self._surveys[-1].shot + 1 if second_shot else 1
                survey = dataclasses.replace(survey, shot=shot)
            bha = self._bha_change(survey)
            self._rotation_before(survey, take=bha is None)
            if bha is not None:
                self.tracker.new_bha(bha)
                batch.events.append(self._bha_event(survey, bha))
            if second_shot:
                rec = self.tracker.update_second_shot(survey.reading)
            else:
                rec = self.tracker.update(survey.reading)
            self._surveys.append(_tracked(survey, rec))
            tracked = self._solved(survey, rec)
            batch.surveys[k] = tracked
            event = self._event(tracked)
            if event is not None:
                batch.events.append(event)
            if tracked.pair is not None and tracked.pair.status == "rejected":
                batch.events.append(self._pair_event(tracked, tracked.pair))
        if len(new) and self._use_rotation and (int(new.status[-1]) & FLOW) == 0:
            self._fit_at_drilling_end()

    def finish(self, batch: StreamBatch) -> None:
        self.process(batch)
        self._roll_back_ahead()  # a stretch no station came after: never taken
        for change in self._bha_due:  # told, but no station came after it
            batch.events.append(
                Event(
                    self._surveys[-1].time_s if self._surveys else 0.0,
                    EventKind.WARNING,
                    f"{change.text}: no station after it, the drift tracker never took it",
                    self.state.stream,
                    {"bha_change": change.text},
                )
            )
        if not self.ctx.drift.smooth or not self._surveys:
            return
        for survey, rec in zip(self._surveys, self.tracker.smooth(), strict=True):
            batch.surveys.append(dataclasses.replace(self._solved(survey, rec), revision=1))

    # --- the doctor's verdict -----------------------------------------------------------------
    def _follow_verdicts(self) -> list[Survey]:
        """Restart the tracker around each verdict's fitted changes where it changed, and the
        surveys since that impact made again by it (revision 1)."""
        out: list[Survey] = []
        for t_s, plan in self.state.solutions.items():
            if self._followed.get(t_s) == plan:
                continue
            self._followed[t_s] = plan
            self.tracker.cut(t_s)  # judged or not, the jar is no drift to smooth across
            dx, var = restart_step(plan, self.tracker.x)
            old = next((r for r in self.tracker.restarts if r.t_s == t_s), None)
            unchanged = (
                not (np.any(dx) or np.any(var))
                if old is None
                else np.array_equal(old.dx, dx) and np.array_equal(old.var, var)
            )
            if not unchanged:  # a new or revised step (or one withdrawn): the filter again
                why = f"the doctor's verdict after the impact at {t_s:.1f} s: {plan.label}"
                self.tracker.restart(t_s, dx, var, why)
            history = self.tracker.history
            for k, s in enumerate(self._surveys):
                if s.time_s > t_s and s.drift is not None:
                    rec = history[s.drift.index]
                    self._surveys[k] = _tracked(s, rec)
                    out.append(dataclasses.replace(self._solved(s, rec), revision=1))
        return out

    def _solved(self, survey: Survey, rec: TrackedSurvey) -> Survey:
        """The survey with the tracker's solution under the verdict in force at its time (and
        a second shot's pair as the tracker took it last)."""
        tracked = _tracked(survey, rec)
        if survey.shot > 1:
            pair = next((p for p in self.tracker.second_shots if p.second == rec.index), None)
            tracked = dataclasses.replace(tracked, pair=pair)
        plans = self.state.solutions
        if not plans:
            return tracked
        cal = self.tracker.model.corrected(rec.x)
        return with_solution(tracked, plans, cal, self.ctx, fold_corrections=False)

    def _is_second_shot(self, survey: Survey) -> bool:
        """With ``ctx.drift.second_shots``: whether the station follows the last one within
        ``MAX_SHOT_GAP_S`` and with no pumping between (no drilling: the same depth, the tool
        turned on bottom), as the samples between say (none: not a second shot). Called before
        ``_rotation_before`` drops the samples between.

        A mud-pulse tool's stations come without samples: the surface decoder names the
        pumps-off stretch each SURVEY frame's readings were taken in (its ``t_start_s`` to
        ``t_end_s``), so two from one stretch had no pumping between them. A frame without
        it (its times the frame's own) is never a second shot."""
        if not self.ctx.drift.second_shots or not self._surveys:
            return False
        last, r = self._surveys[-1].reading, survey.reading
        if r.source == "mudpulse":
            stretch = (r.t_start_s, r.t_end_s)
            return (
                last.source == r.source
                and stretch == (last.t_start_s, last.t_end_s)
                and stretch[1] > stretch[0]
            )
        if r.t_start_s - last.t_end_s > MAX_SHOT_GAP_S:
            return False
        if not len(self._stretch):  # no samples between: nothing to tell by
            return False
        samples = self._stretch.samples()
        t = samples.t_s
        between = (t > last.t_end_s) & (t < survey.reading.t_start_s)
        return bool(between.any()) and not bool(np.any(between & ((samples.status & FLOW) != 0)))

    def _pair_event(self, survey: Survey, pair: TrackedSecondShot) -> Event:
        return Event(
            survey.time_s,
            EventKind.PAIR,
            f"station {survey.station} (shot {survey.shot}): its pair with shot "
            f"{survey.shot - 1} rejected: {pair.reason}",
            self.state.stream,
            {
                "station": survey.station,
                "shot": survey.shot,
                "status": pair.status,
                "nis": float(pair.nis) if math.isfinite(pair.nis) else None,
            },
        )

    # --- BHA changes --------------------------------------------------------------------------
    def _bha_change(self, survey: Survey) -> str | None:
        """The BHA changes this station is the first after, as ``new_bha``'s reason (None:
        none); each is taken once."""
        md_m = math.nan
        if any(c.unit == "m" for c in self._bha_due):
            md_m = self.ctx.depth.station_md_m(survey.station, survey.run_clock_s)
        due = [c for c in self._bha_due if (survey.time_s if c.unit == "s" else md_m) >= c.at]
        if not due:
            return None
        self._bha_due = [c for c in self._bha_due if c not in due]
        return "; ".join(c.text for c in due)

    def _bha_event(self, survey: Survey, reason: str) -> Event:
        return Event(
            survey.time_s,
            EventKind.BHA,
            f"station {survey.station}: {reason}: the drift tracker takes a new BHA (soft iron "
            "back to its prior, magnetometer biases opened by its hard iron)",
            self.state.stream,
            {"station": survey.station, "bha_change": reason},
        )

    # --- helpers ------------------------------------------------------------------------------
    def _event(self, survey: Survey) -> Event | None:
        """A line for a station the tracker did not learn from (rejected: a warning)."""
        rec = survey.drift
        if rec is None or rec.status == "accepted":
            return None
        return Event(
            survey.time_s,
            EventKind.WARNING if rec.status == "rejected" else EventKind.DRIFT,
            f"station {survey.station}: drift tracking {rec.status}: {rec.reason}",
            self.state.stream,
            {
                "station": survey.station,
                "status": rec.status,
                "nis": float(rec.nis) if math.isfinite(rec.nis) else None,
            },
        )

    def _rotation_before(self, survey: Survey, take: bool = True) -> None:
        """The rotating stretch between the previous station and this one, if the tool turned:
        its circle as fitted when the drilling ended (``_fit_at_drilling_end``), or fitted now
        where it was not, with its largest shock over every sample of the stretch up to the
        station's start (``take`` False: passed over, a BHA change's trip)."""
        if not len(self._stretch):
            return
        samples = self._stretch.samples()
        t = samples.t_s
        window = (t > self._t_last_end) & (t < survey.reading.t_start_s)
        flow_t = t[window & ((samples.status & FLOW) != 0)]
        key = (self._t_last_end, float(flow_t[-1]) if flow_t.size else -np.inf)
        fitted = self._circle if self._circle is not None and self._circle.key == key else None
        circle = (
            fitted
            if fitted is not None or not flow_t.size or not take
            else self._fit(samples, *key)
        )
        self._circle = None
        ahead, self._ahead = self._ahead, None
        if take and circle is not None and circle.reading is not None:
            shock_g = float(samples.shock_g[window & (t >= circle.t_from_s)].max())
            if ahead is None or ahead.circle is not circle or ahead.shock_max_g != shock_g:
                if ahead is not None:
                    self.tracker.rollback(ahead.checkpoint)
                reading = dataclasses.replace(circle.reading, shock_max_g=shock_g)
                self.tracker.update_rotation(reading)
        elif ahead is not None:
            self.tracker.rollback(ahead.checkpoint)
        self._stretch.keep(t > survey.reading.t_end_s)
        self._t_last_end = survey.reading.t_end_s

    def _fit_at_drilling_end(self) -> None:
        """The circle of the drilling stretch that has just ended (the pumps went off), fitted
        now rather than on the frame that completes the next station, the one a driller waits
        for; the station takes it if no pumping came between (else it is fitted again)."""
        key = (self._t_last_end, self._t_flow_s)
        if key[1] > key[0] and (self._circle is None or self._circle.key != key):
            self._roll_back_ahead()
            self._circle = self._fit(self._stretch.samples(), *key)
            self._take_ahead(self._circle)

    # --- the circle taken ahead of its station ------------------------------------------------
    def _take_ahead(self, circle: _Circle) -> None:
        """The tracker takes ``circle`` now, with the largest shock of the stretch so far; the
        station after it keeps that if it would have taken the same (``_rotation_before``)."""
        if circle.reading is None:
            return
        samples = self._stretch.samples()
        t = samples.t_s
        shock_g = float(samples.shock_g[(t > self._t_last_end) & (t >= circle.t_from_s)].max())
        checkpoint = self.tracker.checkpoint()
        self.tracker.update_rotation(dataclasses.replace(circle.reading, shock_max_g=shock_g))
        self._ahead = _Ahead(circle, shock_g, self.tracker.hold_state, checkpoint)

    def _ahead_changed(self) -> bool:
        """Whether what the circle taken ahead depends on has changed since: a hold or resume,
        a verdict the tracker is to follow (its restart comes before the circle's turn)."""
        assert self._ahead is not None
        if self.tracker.hold_state != self._ahead.hold_state:
            return True
        return any(self._followed.get(t_s) != plan for t_s, plan in self.state.solutions.items())

    def _roll_back_ahead(self) -> None:
        if self._ahead is not None:
            self.tracker.rollback(self._ahead.checkpoint)
            self._ahead = None

    def _fit(self, samples: Samples, t_after_s: float, t_flow_s: float) -> _Circle:
        """The circle of the samples after ``t_after_s`` up to the last with the pumps on
        (``t_flow_s``), the last ``MAX_STRETCH_SAMPLES`` of them where there are more."""
        t = samples.t_s
        stretch = samples.select((t > t_after_s) & (t <= t_flow_s))
        t_from_s = -np.inf
        if len(stretch) > MAX_STRETCH_SAMPLES:
            stretch = stretch.select(slice(len(stretch) - MAX_STRETCH_SAMPLES, None))
            t_from_s = float(stretch.t_s[0])
        cal = self.ctx.calibration
        assert cal is not None
        reading = rotation_reading(stretch, cal, stream=self.state.stream)
        return _Circle((t_after_s, t_flow_s), t_from_s, reading)


@dataclasses.dataclass(frozen=True)
class _Circle:
    """A drilling stretch's circle: the stretch (after the previous station's end, to its last
    sample with the pumps on), where a long one was cut (-inf: not cut), the reading (None:
    the tool did not rotate)."""

    key: tuple[float, float]
    t_from_s: float
    reading: RotationReading | None


@dataclasses.dataclass(frozen=True)
class _Ahead:
    """A drilling stretch's circle the tracker took when the drilling ended, before its
    station: with the largest shock so far and the hold then in force. The station keeps it
    where it would take the same reading under the same hold, with nothing between; else the
    tracker goes back to ``checkpoint`` and the station takes the circle as it is then."""

    circle: _Circle
    shock_max_g: float
    hold_state: tuple[object, ...]
    checkpoint: Checkpoint


@dataclass(frozen=True)
class DriftStage:
    """The drift stage of a chain whose tracker is ``config`` (the run's ``ctx.drift.tracker``):
    its survey columns are that tracker's states (:func:`drift_stage`), then ``PAIR_COLUMNS``
    where it looks for second shots (``second_shots``: the run's ``ctx.drift.second_shots``)."""

    config: TrackerConfig
    second_shots: bool = False
    name: ClassVar[str] = DriftTracking.name

    @property
    def extra_columns(self) -> tuple[str, ...]:
        pairs = PAIR_COLUMNS if self.second_shots else ()
        return tracked_columns(self.config.n_states) + pairs

    def __call__(self, ctx: RunContext, state: StreamState) -> DriftTracking:
        if ctx.drift.tracker != self.config or ctx.drift.second_shots != self.second_shots:
            raise ValueError("the drift stage's columns were made for another tracker")
        return DriftTracking(ctx, state)


def drift_stage(
    config: TrackerConfig, second_shots: bool = False
) -> type[DriftTracking] | DriftStage:
    """The drift stage for a tracker: :class:`DriftTracking` itself for the 12 states and no
    second shots."""
    if config.n_states == N_STATES and not second_shots:
        return DriftTracking
    return DriftStage(config, second_shots)


def _tracked(survey: Survey, rec: TrackedSurvey) -> Survey:
    """The survey with the tracker's corrected solution as its best estimate."""
    return dataclasses.replace(survey, best=rec.corrected, drift=rec)
