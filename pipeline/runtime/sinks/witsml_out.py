"""``--witsml OUT.xml``: the run's surveys as one WITSML 2.1 Trajectory, written at the end.

Every survey's last revision (the RTS-smoothed one at the end of a replay) becomes a station
(:mod:`pipeline.files.witsml`); the file is written through a temporary and a rename, so a run
that fails half way leaves the old file as it was. Times are the source's clock (``t0_s``).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from pipeline.files.witsml import RunOut, StationOut, write_trajectory
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import RunSummary, StreamBatch, Survey
from pipeline.runtime.sinks.base import Sink


def station_out(s: Survey, t0_s: float) -> StationOut:
    """One survey as a WITSML station, at its measured depth ``s.md_m``."""
    g_raw, h_raw = np.asarray(s.bench.G[0]), np.asarray(s.bench.H[0])
    return StationOut(
        station=s.station,
        time_utc=datetime.fromtimestamp(t0_s + s.time_s, UTC),
        md_m=s.md_m,
        inc_deg=s.inc_deg,
        azi_true_deg=s.azi_true_deg,
        mtf_deg=s.mtf_deg,
        gtf_deg=s.gtf_deg,
        g_raw=g_raw.tolist(),
        h_raw_nt=h_raw.tolist(),
        g_cor=(s.G - g_raw).tolist(),
        h_cor_nt=(s.H - h_raw).tolist(),
        gl_g=s.gl_g,
        hl_nt=s.hl_nt,
        dip_deg=s.dip_deg,
        qc_pass=s.qc == "pass",
        tracked=s.drift is not None,
    )


class WitsmlSink(Sink):
    """See the module docstring; one trajectory per run (several tools: the stream's name in
    each station's wellbore title is the first tool's; give one tool per file)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._ctx: RunContext | None = None

    def open(self, ctx: RunContext) -> None:
        self._ctx = ctx

    def write(self, batch: StreamBatch) -> None:
        """Nothing until the end: the summary holds every survey's last revision."""

    def close(self, summary: RunSummary) -> None:
        ctx = self._ctx or RunContext()
        surveys = sorted(summary.surveys.values(), key=lambda s: (s.stream, s.station))
        t0 = ctx.t0_s or 0.0
        ref = ctx.reference
        # a station is located by its MD (Md is required): one whose depth is unknown has none
        stations = [station_out(s, t0) for s in surveys if math.isfinite(s.md_m)]
        run = RunOut(
            name=(surveys[0].stream if surveys else "") or "tool",
            declination_deg=ref.declination_deg,
            gravity_ref_g=ref.gravity_g,
            field_ref_nt=ref.field_nt,
            dip_ref_deg=ref.dip_deg,
            sensor_offset_m=ctx.depth.sensor_offset_m,
        )
        write_trajectory(self.path, stations, run)
