"""The live view's reduction of raw samples: one row per ``dt_s`` of tool time, and shock marks.

A live display cannot take every raw sample of every tool (10 Hz to 1 kHz each) and need not:
this stage reduces the stream's samples, with the tool's bench calibration, to one row per
``dt_s`` (``ctx.live_view``, default 0.5 s) of tool time, a fixed grid so the result does not
depend on how the input was cut into batches. Each row's solution is the interval's last
sample's (:func:`estimators.core.survey.compute_surveys` over the samples, then one row an
interval), except:

- inclination and azimuth: the mean over the interval of the per-sample values (both are
  invariant to the rotation about the tool axis; averaging the vectors instead would cancel
  the lateral components), azimuth as a circular mean, of the quiet samples: pumps off
  (FLOW clear) and G_L within ``gate_g`` (0.01 g) of the reference. Drilling vibration
  (tenths of a g) makes a sample's inclination and azimuth meaningless, so while drilling
  there are none (NaN: the survey points are the values then);
- toolface: the last sample's (instantaneous: at 100 rpm a mean means nothing). Gravity
  toolface suffers the same vibration, magnetic toolface does not, and the two differ by an
  offset that changes only with inclination and azimuth, so the live toolface is
  ``MTF + (GTF - MTF)`` of the last survey once there is one (gravity toolface before, or
  without magnetometers);
- temperature: the mean; shock: the largest peak (an impact is never decimated away).

Shock episodes, intervals whose peak exceeds ``shock_event_g`` (100 g, the drift tracker's
freeze level) back to back, become one ``shock`` event each when they end, with their peak.
The rows go to the sinks as ``batch.live`` (:class:`pipeline.runtime.records.LiveRows`).

Live (``ctx.live``), the frame that completes a station is the one a driller waits on: its
survey goes out first, and the intervals it completes are reduced with the next batch (a
sample later: 10 ms at 100 Hz), the same rows with the survey's toolface offset; a replay
reduces them where they complete.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.samples import FLOW, Samples
from estimators.core.sensor_model import FloatArray
from estimators.core.survey import compute_surveys
from pipeline.runtime.context import LiveViewSettings, RunContext
from pipeline.runtime.records import LiveRows, StreamBatch, StreamState
from pipeline.runtime.stages.base import Stage
from transports.decode import Event, EventKind


def _nanmean_at(x: FloatArray, starts: Any, n_rows: int) -> FloatArray:
    ok = np.isfinite(x)
    s = np.add.reduceat(np.where(ok, x, 0.0), starts)
    c = np.add.reduceat(ok.astype(np.float64), starts)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(c > 0, s / np.maximum(c, 1), np.nan)[:n_rows]


def reduce_samples(
    samples: Samples,
    cal: Calibration,
    dt_s: float,
    min_inc_deg: float,
    gravity_g: float = 1.0,
    gate_g: float = LiveViewSettings.gate_g,
    tf_offset_deg: float = float("nan"),
) -> LiveRows:
    """One row per ``dt_s`` interval of ``samples`` (every interval complete).

    Per sample: ``G = cal.gravity(v_abc, T)``, ``H = cal.field(v_xyz, T)``, then the survey
    angles (estimators.core.survey); per interval the reductions of the module docstring, the
    circular mean of azimuth being ``atan2(sum sin A, sum cos A)`` over the samples with the
    pumps off and ``|G_L - g| <= gate_g``; toolface ``MTF + tf_offset_deg`` where both are
    finite.
    """
    t = samples.t_s
    idx = np.floor(t / dt_s).astype(np.int64)
    starts = np.flatnonzero(np.concatenate([[True], idx[1:] != idx[:-1]]))
    ends = np.append(starts[1:], len(t)) - 1
    G = cal.gravity(samples.v[:, :3], samples.temp_c)
    H = (
        cal.field(samples.v[:, 3:], samples.temp_c)
        if cal.mag is not None
        else np.full_like(G, np.nan)
    )
    sv = compute_surveys(G, H, min_inc_deg)
    quiet = ((samples.status & FLOW) == 0) & (np.abs(sv.gl_g - gravity_g) <= gate_g)
    inc_q = np.where(quiet, sv.inc_deg, np.nan)
    azi = np.radians(np.where(quiet, sv.azi_deg, np.nan))
    ok = np.isfinite(azi)
    s = np.add.reduceat(np.where(ok, np.sin(azi), 0.0), starts)
    c = np.add.reduceat(np.where(ok, np.cos(azi), 0.0), starts)
    n_ok = np.add.reduceat(ok.astype(np.float64), starts)
    azi_mean = np.where(n_ok > 0, np.mod(np.degrees(np.arctan2(s, c)), 360.0), np.nan)
    n_rows = len(starts)
    last = sv.select(ends)
    steadied = last.mtf_deg + tf_offset_deg
    attitude = dataclasses.replace(
        last,
        inc_deg=_nanmean_at(inc_q, starts, n_rows),
        azi_deg=azi_mean,
        gtf_deg=np.where(np.isfinite(steadied), np.mod(steadied, 360.0), last.gtf_deg),
    )
    return LiveRows(
        t_s=t[ends],
        n=np.diff(np.append(starts, len(t))).astype(np.float64),
        temp_c=_nanmean_at(samples.temp_c, starts, n_rows),
        shock_max_g=np.maximum.reduceat(samples.shock_g, starts),
        attitude=attitude,
    )


class LiveAttitude(Stage):
    """Raw samples reduced for the live view (see the module docstring)."""

    name = "attitude"

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        if ctx.calibration is None:
            raise ValueError("the live attitude stage needs a calibration")
        self.cal = ctx.calibration
        self.view = ctx.live_view
        self._carry: Samples | None = None
        self._episode: tuple[float, float] | None = None  # start time, peak
        self._tf_offset_deg = float("nan")
        self._deferred = False  # the last batch's intervals were left for this one

    def process(self, batch: StreamBatch) -> None:
        station = any(not sv.revision for sv in batch.surveys)
        # never twice in a row: a view is never more than a batch behind
        defer = self.ctx.live and station and not self._deferred
        self._reduce(batch, final=False, defer=defer)
        self._deferred = defer

    def finish(self, batch: StreamBatch) -> None:
        self._reduce(batch, final=True)

    def _reduce(self, batch: StreamBatch, final: bool, defer: bool = False) -> None:
        for sv in batch.surveys:  # this stage runs after the survey stages
            if not sv.revision and np.isfinite(sv.gtf_deg - sv.mtf_deg):
                self._tf_offset_deg = float(np.mod(sv.gtf_deg - sv.mtf_deg, 360.0))
        parts = [p for p in (self._carry, batch.samples) if p is not None and len(p)]
        self._carry = None
        if not parts:
            if final:
                self._end_episode(batch, None)
            return
        s = Samples.concatenate(parts) if len(parts) > 1 else parts[0]
        if defer:
            self._carry = s
            return
        if not final:
            idx = np.floor(s.t_s / self.view.dt_s)
            done = int(np.searchsorted(idx, idx[-1], side="left"))  # the last interval may go on
            if done < len(s):
                self._carry = s.select(slice(done, None))
            s = s.select(slice(0, done))
        if not len(s):
            return
        rows = reduce_samples(
            s,
            self.cal,
            self.view.dt_s,
            self.ctx.min_inc_deg,
            self.ctx.reference.gravity_g,
            self.view.gate_g,
            self._tf_offset_deg,
        )
        batch.live = rows
        self._shocks(batch, rows)
        if final:
            self._end_episode(batch, None)

    def _shocks(self, batch: StreamBatch, rows: LiveRows) -> None:
        above = rows.shock_max_g > self.view.shock_event_g
        if self._episode is None and not above.any():
            return
        for k in range(len(rows)):  # per interval (2 a second), not per sample
            if above[k]:
                peak = float(rows.shock_max_g[k])
                if self._episode is None:
                    self._episode = (float(rows.t_s[k]), peak)
                else:
                    self._episode = (self._episode[0], max(self._episode[1], peak))
            elif self._episode is not None:
                self._end_episode(batch, float(rows.t_s[k]))

    def _end_episode(self, batch: StreamBatch, t_end: float | None) -> None:
        if self._episode is None:
            return
        t0, peak = self._episode
        self._episode = None
        batch.events.append(
            Event(
                t0,
                EventKind.SHOCK,
                f"shock {peak:.0f} g at {t0:.1f} s",
                self.state.stream,
                {"peak_g": peak, "t_end_s": t_end, "source": "samples"},
            )
        )
