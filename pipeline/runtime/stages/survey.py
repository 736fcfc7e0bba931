"""The bench survey: every station surveyed with the bench calibration."""

from __future__ import annotations

import numpy as np

from estimators.core.survey import compute_surveys, true_azimuth_deg
from pipeline.runtime.records import RunContext, StreamBatch, StreamState, Survey
from pipeline.runtime.stages.base import Stage
from transports.decode import Event


class BenchSurvey(Stage):
    """Every station surveyed with the bench calibration: the ``*_bench_*`` values, and the
    best estimate until a later stage corrects it. Stations are numbered per stream from 0."""

    name = "survey"

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        if ctx.calibration is None:
            raise ValueError("the survey stage needs a calibration")
        self.cal = ctx.calibration.require("accel")
        self._serial_checked = False

    def _check_serial(self, batch: StreamBatch) -> None:
        cal = self.ctx.calibration
        for e in batch.events:
            if e.kind != "tool" or cal is None or cal.serial is None:
                continue
            said = str(e.data.get("serial"))
            if said != cal.serial:
                batch.events.append(
                    Event(
                        e.t_s,
                        "warning",
                        f"the calibration is for serial {cal.serial}, but the tool on "
                        f"{self.state.stream or 'the bus'} says serial {said}",
                        self.state.stream,
                        {"calibration_serial": cal.serial, "tool_serial": said},
                    )
                )

    def process(self, batch: StreamBatch) -> None:
        self._check_serial(batch)
        if not batch.stations:
            return
        cal = self.ctx.calibration
        assert cal is not None
        # one station at a time: the calibration's matrix products (BLAS) round a row
        # differently with the number of rows, and a live bus brings stations one by one
        # where a file brings them several at a time: a survey must not depend on that
        G = np.concatenate([cal.gravity(s.v[None, :3], [s.temp_c]) for s in batch.stations])
        H = np.concatenate(
            [
                cal.field(s.v[None, 3:], [s.temp_c])
                if cal.mag is not None
                else np.full((1, 3), np.nan)
                for s in batch.stations
            ]
        )
        sv = compute_surveys(G, H, self.ctx.min_inc_deg)
        azi_true = true_azimuth_deg(sv.azi_deg, self.ctx.reference.declination_deg)
        for k, st in enumerate(batch.stations):
            note = ""
            if np.isnan(sv.gtf_deg[k]):
                note = (
                    f"inclination below {self.ctx.min_inc_deg:g} deg: "
                    "azimuth and gravity toolface undefined"
                )
            survey = Survey(
                stream=self.state.stream,
                station=self.state.stations,
                reading=st,
                G_bench=G[k].copy(),
                H_bench=H[k].copy(),
                inc_bench_deg=float(sv.inc_deg[k]),
                azi_bench_deg=float(sv.azi_deg[k]),
                gtf_bench_deg=float(sv.gtf_deg[k]),
                G=G[k].copy(),
                H=H[k].copy(),
                inc_deg=float(sv.inc_deg[k]),
                azi_deg=float(sv.azi_deg[k]),
                gtf_deg=float(sv.gtf_deg[k]),
                mtf_deg=float(sv.mtf_deg[k]),
                gl_g=float(sv.gl_g[k]),
                hl_nt=float(sv.hl_nt[k]),
                dip_deg=float(sv.dip_deg[k]),
                azi_true_deg=float(azi_true[k]),
                note=note,
            )
            self.state.stations += 1
            batch.surveys.append(survey)
