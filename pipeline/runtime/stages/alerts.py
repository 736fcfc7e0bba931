"""The doctor live: a runtime stage that raises alerts after each shock and steers drift tracking.

``ImpactAlerts`` runs one :class:`estimators.doctor.live_watch.ImpactWatch` per stream (tool) on
what the stream's batches carry (the samples, the stations the station stage found or a mud-pulse
decoder delivered) and adds ``transports.decode.Event`` objects of kind ``EventKind.ALERT``:

- an *impact* alert from the samples block that holds the shock (time, peak, duration,
  saturated channels); ``data``: ``{"alert": "impact", "impact": {...}}``;
- a *judgement* alert at each of the first ``max_after`` stations after it (``ctx.alerts.
  stations``, default 6): the same judgement as ``pipeline doctor`` on everything seen
  so far, firming up station by station; ``data``: ``{"alert": "judgement", "impact": {...},
  "stations_after": n, "final": bool, "verdict": what the alert tells, "sensors": {sensor:
  status told}, "kept_from": n or null, "diagnosis": <the pipeline doctor --json object of the
  fresh judgement>, "drift": ...}``.

The rule of what a judgement alert tells (:mod:`estimators.doctor.live_watch`): **only
escalate**. Every judgement before the ``max_after``-th station is provisional and says so, with
the stations behind it ("PROVISIONAL (1 of 6 stations after the jar)"); a provisional judgement
tells a verdict, and a status of each sensor, at least as bad as every earlier one after the same
impact (where the fresh diagnosis reads better, the alert keeps the worse one and says what the
latest reads). Only the final judgement, at the ``max_after``-th station, may tell better than
what was told, and then it says what changed (each sensor whose status improved, with what the
earlier and the final judgement found). So a driller told to pull the tool is never told to
continue one station later on the same evidence: at most, once the evidence is complete, with
the reason.

Drift tracking: the stage finds the stream's tracker where the drift stage publishes it, in the
per-stream state (``state.drift``, :mod:`pipeline.runtime.stages.drift`), looked up at
each batch so the order the stages were made in does not matter, and uses its records as
``pipeline doctor`` does (residual baseline, coefficient jumps, calibration before the failure).
After each judgement it steers the tracker by what the alert tells, so that a broken sensor
does not teach it drift:

- a sensor judged *failed* (or noisy beyond what station averages beat): ``hold()``; the hold
  stays (the readings of a failed sensor are never drift), though with the failed sensors in
  one triad (and no other change still being judged) the tracker goes on learning the other
  triad's drift from the measurement they do not enter (``hold(reason, failed)``: G_L after a
  dead magnetometer), and, around failed accelerometers, the magnetometer biases from the
  rotating stretches' circles;
- a change judged *degraded* (a bias or scale change the tracker can follow once it is known):
  ``hold()`` while the judgement firms up, ``resume()`` at the last judged station, so the
  tracker then follows the changed sensor (cli.md: "a bias step the drift tracker can follow");
- an axis tilt judged *degraded*: at the last judged station the hold narrows to the tilted
  sensor's triad (``hold(reason, (sensor,))``, as for a failed sensor): the tracker has no
  state for a tilt, and learning from that triad it would take the tilt for bias and scale
  drift; the survey folds the tilt in (:func:`estimators.doctor.solution.solve`), and the
  other triad's drift is followed on, as are X and Y from the rotating stretches' circles
  after a tilted Z (``circles``: its reading, unlike a failed one, is still right);
- every sensor *ok* (an earlier judgement withdrawn): ``resume()`` if held.

The verdict drives the survey stream: after each judgement the stage puts what it tells in
force for the stations after the impact (``state.solutions[impact time]``, a
:class:`estimators.doctor.solution.SolutionPlan`: without the one failed sensor, with the fitted
bias, scale or tilt changes of the degraded ones corrected, or full), which the survey and drift
stages survey by (the drift stage restarting its tracker around a fitted change); the alert's
``data["solution"]`` names it.

At the end of a replay (not live), the verdict on the whole recording, the latest diagnosis
(``pipeline doctor``'s on the same stations), is put in force after the last impact, for the RTS
pass's revision of every survey.

Place it right after station detection (``insert_after(stages, "stations", ImpactAlerts)``):
then it judges a station before the drift stage learns from it, and a hold applies to that
very station; the runtime hands the stages one station at a time (station detection cuts the
batch), so each judgement sees what the tracker learnt from every station before, however the
frames were batched. ``with_alerts(stages)`` does that.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from estimators.core.sensor_model import ALL_SENSORS
from estimators.doctor import Alert, ImpactWatch, plan_of
from estimators.drift.tracker import DriftTracker, TrackedSurvey
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import StreamBatch, StreamState
from pipeline.runtime.stages.base import Stage
from transports.decode import Event, EventKind


class ImpactAlerts(Stage):
    """Impact and judgement alerts per stream (see the module docstring)."""

    name = "alerts"

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        cal = ctx.calibration
        self.watch: ImpactWatch | None = None
        self.disabled = ""
        if cal is None or cal.accel is None or cal.mag is None:
            self.disabled = "the doctor's alerts need a calibration of both triads"
        else:
            self.watch = ImpactWatch(
                cal,
                ctx.reference,
                drift=self._history,
                max_after=ctx.alerts.stations,
            )
        self.held: str | None = None
        self._held_failed: tuple[str, ...] = ()  # the sensors the hold learns around
        self._warned = False

    @property
    def tracker(self) -> DriftTracker | None:
        """The stream's drift tracker, if a drift stage runs for this stream."""
        return self.state.drift

    def _history(self) -> Sequence[TrackedSurvey]:
        t = self.tracker
        return t.history if t is not None else ()

    def process(self, batch: StreamBatch) -> None:
        if self.watch is None:
            if not self._warned and (len(batch.samples) or batch.stations):
                self._warned = True
                batch.events.append(
                    Event(
                        0.0,
                        EventKind.WARNING,
                        f"no impact alerts: {self.disabled}",
                        self.state.stream,
                    )
                )
            return
        samples = batch.samples if len(batch.samples) else None
        for alert in self.watch.push(samples, batch.stations):
            steer = None
            if alert.kind == "judgement" and alert.told is not None:
                t_s = alert.impact.time_s
                self.state.solutions[t_s] = plan_of(alert.told.sensors, t_s)
                steer = self._steer(alert)
            batch.events.append(self._event(alert, steer))

    def finish(self, batch: StreamBatch) -> None:
        """The end of input; in a replay, the verdict on the whole recording (what ``pipeline
        doctor`` judges: the latest diagnosis, not what a provisional alert kept) drives the
        surveys after the last impact in the revision at the end, where fewer than
        ``max_after`` stations came after it."""
        self.process(batch)
        if self.watch is None or self.ctx.live:
            return
        latest, impacts = self.watch.latest, self.watch.impacts
        if latest is not None and impacts:
            t_s = impacts[-1].time_s
            self.state.solutions[t_s] = plan_of(latest.sensors, t_s)

    def _steer(self, alert: Alert) -> str | None:
        """Hold or resume the tracker after a judgement; returns what was done, if anything."""
        told = alert.told
        tracker = self.tracker
        if told is None or tracker is None:
            return None
        failed = [s for s in ALL_SENSORS if told.sensors[s].status == "failed"]
        changed = [s for s in ALL_SENSORS if told.sensors[s].status == "degraded"]
        tracked_change = [s for s in changed if told.sensors[s].fault != "noisy"]
        final = alert.final
        when = f"the {alert.impact.kind} at {alert.impact.time_s:.1f} s"
        if failed:
            reason = f"the doctor judged {', '.join(failed)} failed after {when}"
            # the other triad's drift is followed on, unless a change is still being judged
            return self._hold(tracker, reason, () if tracked_change and not final else failed)
        if tracked_change and not final:
            reason = f"the doctor judged {', '.join(tracked_change)} changed after {when}"
            return self._hold(tracker, reason)
        tilted = [s for s in changed if told.sensors[s].fault == "misalignment"]
        if tilted:
            reason = f"the doctor judged {', '.join(tilted)} tilted after {when}"
            # a tilt leaves the sensor's reading, only its row of m changed: a tilted Z's does
            # not enter the lateral circles, which go on teaching X and Y
            return self._hold(tracker, reason, tilted, circles=True)
        if self.held is not None:
            tracker.resume()
            was, self.held, self._held_failed = self.held, None, ()
            why = "the change is known" if tracked_change else "every sensor ok"
            return f"resumed ({why}; had been held: {was})"
        return None

    def _hold(
        self,
        tracker: DriftTracker,
        reason: str,
        failed: Sequence[str] = (),
        *,
        circles: bool = False,
    ) -> str | None:
        if self.held == reason and self._held_failed == tuple(failed):
            return None
        tracker.hold(reason, tuple(failed), circles=circles)
        self.held, self._held_failed = reason, tuple(failed)
        return f"held: {reason}"

    def _event(self, alert: Alert, steer: str | None) -> Event:
        data: dict[str, Any] = {"alert": alert.kind, "impact": alert.impact.to_mapping()}
        text = alert.text
        if alert.kind == "judgement":
            data["stations_after"] = alert.stations_after
            data["final"] = alert.final
            if alert.told is not None:
                data["verdict"] = alert.told.verdict
                data["sensors"] = {s: j.status for s, j in alert.told.sensors.items()}
            data["kept_from"] = alert.kept_from
            if alert.diagnosis is not None:
                data["diagnosis"] = alert.diagnosis.to_mapping()
            data["drift"] = steer
            plan = self.state.solutions.get(alert.impact.time_s)
            data["solution"] = plan.label if plan is not None else None
            if steer:
                text += f" Drift tracking {steer}."
        return Event(alert.t_s, EventKind.ALERT, text, self.state.stream, data)
