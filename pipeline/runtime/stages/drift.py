"""The drift-tracking stage: each stream's surveys corrected by the EKF of estimators.drift.tracker.

It sits between the bench survey and field QC. Per station it feeds the stream's
``DriftTracker`` (between stations, when the string rotated, the lateral magnetometer circle of
the stretch too), and replaces the survey's best estimate (``G``, ``H``, ``inc_deg`` ...) with
the bench calibration plus the tracked drift; ``*_bench_*`` stay as they were. The state, its
1-sigma, NIS and accepted / rejected / frozen with the reason go into the survey's extra
columns. At the end of input, where ``ctx.options["smooth"]`` is set (replay), a
Rauch-Tung-Striebel pass over the whole run revises every survey (``revision`` 1).

The stream's tracker is published in the per-stream state as ``state.data["drift"]`` (the
stage's name), so that later work can read it and other stages can steer it: the doctor's
alert stage (:mod:`pipeline.runtime.stages.alerts`) reads its history for evidence and calls
``hold`` / ``resume`` on it when a sensor is judged failed or changed.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from estimators.core.samples import Samples
from estimators.core.stations import COMPACT_PARTS
from estimators.core.survey import true_azimuth_deg
from estimators.drift.rotation_circle import rotation_reading
from estimators.drift.tracker import TRACKED_COLUMNS, DriftTracker, TrackedSurvey, TrackerConfig
from pipeline.runtime.records import RunContext, StreamBatch, StreamState, Survey
from pipeline.runtime.stages.base import Stage
from transports.decode import Event

# a drilling stretch longer than this (samples) is cut to its last part: enough for a circle
MAX_STRETCH_SAMPLES = 200_000


class DriftTracking(Stage):
    """One ``DriftTracker`` per stream around the bench calibration."""

    name = "drift"
    extra_columns: ClassVar[tuple[str, ...]] = TRACKED_COLUMNS

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        if ctx.calibration is None:
            raise ValueError("the drift stage needs a calibration")
        config = ctx.options.get("drift_config") or TrackerConfig(tolerances=ctx.tolerances)
        self.tracker = DriftTracker(ctx.calibration, ctx.reference, config)
        state.data[self.name] = self.tracker
        self._surveys: list[Survey] = []  # in the order the tracker saw them
        self._stretch: list[Samples] = []
        self._t_last_end = -np.inf
        self._use_rotation = ctx.calibration.mag is not None

    def process(self, batch: StreamBatch) -> None:
        if len(batch.samples) and self._use_rotation:
            self._stretch.append(batch.samples)
            if len(self._stretch) > COMPACT_PARTS:  # a live bus gives blocks of a sample or two
                self._stretch = [Samples.concatenate(self._stretch)]
        for survey in batch.surveys:
            if survey.revision:
                continue
            self._rotation_before(survey)
            rec = self.tracker.update(survey.reading)
            self._apply(survey, rec)
            self._surveys.append(survey)
            if rec.status != "accepted":
                batch.events.append(
                    Event(
                        survey.time_s,
                        "warning" if rec.status == "rejected" else "drift",
                        f"station {survey.station}: drift tracking {rec.status}: {rec.reason}",
                        self.state.stream,
                        {"station": survey.station, "status": rec.status, "nis": _num(rec.nis)},
                    )
                )

    def finish(self, batch: StreamBatch) -> None:
        self.process(batch)
        if not self.ctx.options.get("smooth") or not self._surveys:
            return
        for survey, rec in zip(self._surveys, self.tracker.smooth(), strict=True):
            revised = dataclasses.replace(survey, extra=dict(survey.extra), revision=1)
            self._apply(revised, rec)
            batch.surveys.append(revised)

    # --- helpers ------------------------------------------------------------------------------
    def _rotation_before(self, survey: Survey) -> None:
        """The rotating stretch between the previous station and this one, if the tool turned."""
        if not self._stretch:
            return
        samples = Samples.concatenate(self._stretch)
        t = samples.t_s
        start = survey.reading.t_start_s
        stretch = samples.select((t > self._t_last_end) & (t < start))
        self._stretch = [samples.select(t > survey.reading.t_end_s)]
        self._t_last_end = survey.reading.t_end_s
        if len(stretch) > MAX_STRETCH_SAMPLES:
            stretch = stretch.select(slice(len(stretch) - MAX_STRETCH_SAMPLES, None))
        cal = self.ctx.calibration
        assert cal is not None
        circle = rotation_reading(stretch, cal, stream=self.state.stream)
        if circle is not None:
            self.tracker.update_rotation(circle)

    def _apply(self, survey: Survey, rec: TrackedSurvey) -> None:
        cal = self.tracker.model.corrected(rec.x)
        r = survey.reading
        survey.G = cal.gravity(r.v[None, :3], [r.temp_c])[0]
        if cal.mag is not None:
            survey.H = cal.field(r.v[None, 3:], [r.temp_c])[0]
        c = rec.corrected
        survey.inc_deg, survey.azi_deg, survey.gtf_deg = c.inc_deg, c.azi_deg, c.gtf_deg
        survey.mtf_deg, survey.gl_g, survey.hl_nt, survey.dip_deg = (
            c.mtf_deg,
            c.gl_g,
            c.hl_nt,
            c.dip_deg,
        )
        survey.azi_true_deg = float(
            true_azimuth_deg([c.azi_deg], self.ctx.reference.declination_deg)[0]
        )
        row = rec.as_row()
        survey.extra.update({k: row[k] for k in TRACKED_COLUMNS})


def _num(x: float) -> Any:
    return float(x) if np.isfinite(x) else None
