"""Field QC: G_L, H_L and dip of every survey's best estimate against the references, once.

The best estimate is the solution the doctor's verdict put in force (``Survey.solution``), so
QC is that solution's: a survey without a failed sensor has its G_L, H_L and dip from the
rebuilt vectors, and fails ``solution`` where the rebuild does not hold at its station
(``note`` says why). The survey's line names a solution other than the full one.

A station may hold one sensor pinned at its rail (station detection keeps it, so that a sensor a
jar left saturated does not stop every survey after it): a survey whose solution uses a sensor
that overflowed at its station fails ``overflow``; once the doctor has judged that sensor failed,
the survey without it does not use it, and passes on its own checks.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from estimators.core import OVERFLOW_BITS
from estimators.core.reference import qc_flags, qc_text
from estimators.doctor import FULL
from pipeline.runtime.records import StreamBatch, Survey
from pipeline.runtime.stages.base import Stage
from pipeline.runtime.text import deg_text, md_text, shot_text
from transports.decode import Event, EventKind


class FieldQC(Stage):
    """Field QC (G_L, H_L, dip against the references) of every survey's best estimate."""

    name = "qc"

    def process(self, batch: StreamBatch) -> None:
        if not batch.surveys:
            return
        ref, tol = self.ctx.reference, self.ctx.tolerances
        gl = np.array([s.gl_g for s in batch.surveys])
        hl = np.array([s.hl_nt for s in batch.surveys])
        dip = np.array([s.dip_deg for s in batch.surveys])
        flags = qc_flags(gl, hl, dip, ref, tol)
        if self.ctx.calibration is None or self.ctx.calibration.mag is None:
            flags = {k: f for k, f in flags.items() if k == "gl"}
        text = qc_text(flags)
        for k, s in enumerate(batch.surveys):
            failed = {name: bool(f[k]) for name, f in flags.items()}
            qc = text[k]
            if s.solution != FULL:
                failed["solution"] = not s.solution_holds
                if not s.solution_holds:
                    qc = "solution" if qc == "pass" else f"{qc};solution"
            over = overflowed_in_use(s)
            if over:
                failed["overflow"] = True
                qc = "overflow" if qc == "pass" else f"{qc};overflow"
            checked = dataclasses.replace(s, qc=qc, qc_flags=failed)
            batch.surveys[k] = checked
            batch.events.append(_event(checked))


def overflowed_in_use(s: Survey) -> list[str]:
    """The sensors whose ADC overflowed at the survey's station and that its solution uses
    (all but the one a ``without X`` solution leaves out)."""
    left_out = {part.removeprefix("without ") for part in s.solution.split("; ")}
    status = s.reading.status
    return [x for x, bit in OVERFLOW_BITS.items() if status & bit and x not in left_out]


def _event(s: Survey) -> Event:
    return Event(
        s.time_s,
        EventKind.SURVEY,
        f"station {s.station}{' rev ' + str(s.revision) if s.revision else ''}"
        f" at {s.time_s:.1f} s: {md_text(s)} inc {s.inc_deg:.3f}"
        f" azi {deg_text(s.azi_true_deg, 2)} true"
        f" (mag {deg_text(s.azi_deg, 2)}, decl {s.declination_deg:.2f})"
        f" gtf {deg_text(s.gtf_deg, 3)} G_L {s.gl_g:.5f} g H_L {s.hl_nt:.0f} nT"
        f" dip {s.dip_deg:.3f}  QC {s.qc}"
        f"{'' if s.solution == FULL else '  solution: ' + s.solution}"
        f"{'  ' + shot_text(s) if s.shot else ''}",
        s.stream,
        {
            "station": s.station,
            "qc": s.qc,
            "revision": s.revision,
            "md_m": s.md_m if math.isfinite(s.md_m) else None,
            "md_source": s.md_source,
        }
        | ({} if s.solution == FULL else {"solution": s.solution})
        | ({"shot": s.shot} if s.shot else {}),
    )
